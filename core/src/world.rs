//! Obstacles with analytic signed distance η(q) and unit gradient ∇η(q), written once over
//! [`Real`] so the APF planner gets exact time derivatives through jets ([`crate::jet`]).
//! Frame: world NED, the ground is the plane z = 0 and free space is z < 0; a vertical
//! cylinder stands on the ground and occupies −height ≤ z ≤ 0.
//!
//! Point clouds (the report's "points generation": any shape sampled into points) are
//! searched with a static k-d tree built once when the scenario is validated, so a query
//! over 10⁵ points costs O(log n) and allocates nothing.

use crate::jet::{Real, V3};
use crate::math::Vec3;

/// The geometry of one obstacle.
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// Vertical cylinder on the ground: axis through (x, y), radius, height above ground.
    Cylinder {
        /// Axis position (x, y), m.
        center_xy_m: [f64; 2],
        /// Radius, m.
        radius_m: f64,
        /// Height above the ground, m (top cap at z = −height).
        height_m: f64,
    },
    /// Sphere.
    Sphere {
        /// Centre, m.
        center_m: Vec3,
        /// Radius, m.
        radius_m: f64,
    },
    /// Axis-aligned box.
    Box {
        /// Smallest corner, m.
        min_m: Vec3,
        /// Largest corner, m.
        max_m: Vec3,
    },
    /// The ground plane z = 0 (η = altitude = −z).
    Ground,
    /// A set of points; η is the distance to the nearest one.
    PointCloud(KdTree),
}

/// An obstacle and its optional per-obstacle APF parameters (report §4: k_r,i and η0,i).
#[derive(Clone, Debug, PartialEq)]
pub struct Obstacle {
    /// Geometry.
    pub shape: Shape,
    /// Repulsive gain k_r,i; `None` takes the planner's.
    pub k_repulsive: Option<f64>,
    /// Range of influence η0,i, m; `None` takes the planner's.
    pub influence_m: Option<f64>,
}

/// Everything the vehicle can hit.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct World {
    /// The obstacles, the ground included when enabled.
    pub obstacles: Vec<Obstacle>,
}

#[inline]
fn sign(x: f64) -> f64 {
    if x < 0.0 { -1.0 } else { 1.0 }
}

impl Shape {
    /// Signed distance η (negative inside) and its unit gradient at `q`.
    #[inline]
    pub fn distance<T: Real>(&self, q: V3<T>) -> (T, V3<T>) {
        let zero = T::cst(0.0);
        match self {
            Shape::Cylinder {
                center_xy_m,
                radius_m,
                height_m,
            } => {
                let dx = q.0 - T::cst(center_xy_m[0]);
                let dy = q.1 - T::cst(center_xy_m[1]);
                let rho_sq = dx * dx + dy * dy;
                let rho = if rho_sq.value() > 1e-24 {
                    rho_sq.sqrt()
                } else {
                    T::cst(1e-12)
                };
                let d_r = rho - T::cst(*radius_m);
                let d_z = T::cst(-*height_m) - q.2;
                let (ux, uy) = if rho_sq.value() > 1e-24 {
                    (dx / rho, dy / rho)
                } else {
                    (T::cst(1.0), zero)
                };
                if d_r.value() > 0.0 && d_z.value() > 0.0 {
                    let dist = (d_r * d_r + d_z * d_z).sqrt();
                    (dist, V3(d_r * ux / dist, d_r * uy / dist, -d_z / dist))
                } else if d_r.value() >= d_z.value() {
                    (d_r, V3(ux, uy, zero))
                } else {
                    (d_z, V3(zero, zero, T::cst(-1.0)))
                }
            }
            Shape::Sphere { center_m, radius_m } => {
                let d = q.minus(V3::cst(center_m));
                let n = d.norm();
                if n.value() > 1e-12 {
                    (n - T::cst(*radius_m), d.times(T::cst(1.0) / n))
                } else {
                    (n - T::cst(*radius_m), V3(zero, zero, T::cst(-1.0)))
                }
            }
            Shape::Box { min_m, max_m } => {
                let c = (min_m + max_m) * 0.5;
                let h = (max_m - min_m) * 0.5;
                let d = [q.0 - T::cst(c.x), q.1 - T::cst(c.y), q.2 - T::cst(c.z)];
                let s = [sign(d[0].value()), sign(d[1].value()), sign(d[2].value())];
                let a = [
                    d[0].scale(s[0]) - T::cst(h.x),
                    d[1].scale(s[1]) - T::cst(h.y),
                    d[2].scale(s[2]) - T::cst(h.z),
                ];
                if a.iter().any(|ai| ai.value() > 0.0) {
                    let o = [
                        if a[0].value() > 0.0 { a[0] } else { zero },
                        if a[1].value() > 0.0 { a[1] } else { zero },
                        if a[2].value() > 0.0 { a[2] } else { zero },
                    ];
                    let dist = (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt();
                    (
                        dist,
                        V3(
                            o[0].scale(s[0]) / dist,
                            o[1].scale(s[1]) / dist,
                            o[2].scale(s[2]) / dist,
                        ),
                    )
                } else {
                    let k = if a[0].value() >= a[1].value() && a[0].value() >= a[2].value() {
                        0
                    } else if a[1].value() >= a[2].value() {
                        1
                    } else {
                        2
                    };
                    let mut g = [zero, zero, zero];
                    g[k] = T::cst(s[k]);
                    (a[k], V3(g[0], g[1], g[2]))
                }
            }
            Shape::Ground => (-q.2, V3(zero, zero, T::cst(-1.0))),
            Shape::PointCloud(tree) => {
                let p = tree.nearest(&q.value()).map(|(i, _)| tree.points[i]);
                match p {
                    Some(p) => {
                        let d = q.minus(V3::cst(&p));
                        let n = d.norm();
                        if n.value() > 1e-12 {
                            (n, d.times(T::cst(1.0) / n))
                        } else {
                            (n, V3(zero, zero, T::cst(-1.0)))
                        }
                    }
                    // An empty cloud is rejected at validation; this keeps the type total.
                    None => (T::cst(f64::MAX), V3::zero()),
                }
            }
        }
    }

    /// Signed distance η alone, without the gradient: the clearance query of every step and
    /// the range test of the field need only this (about half the cost of [`Shape::distance`]).
    #[inline]
    pub fn signed_distance(&self, q: &Vec3) -> f64 {
        match self {
            Shape::Cylinder {
                center_xy_m,
                radius_m,
                height_m,
            } => {
                // Plain square roots, as in `distance` (hypot is slower and not needed
                // at these magnitudes).
                let (dx, dy) = (q.x - center_xy_m[0], q.y - center_xy_m[1]);
                let d_r = (dx * dx + dy * dy).sqrt() - radius_m;
                let d_z = -height_m - q.z;
                if d_r > 0.0 && d_z > 0.0 {
                    (d_r * d_r + d_z * d_z).sqrt()
                } else {
                    d_r.max(d_z)
                }
            }
            Shape::Sphere { center_m, radius_m } => (q - center_m).norm() - radius_m,
            Shape::Ground => -q.z,
            Shape::Box { .. } | Shape::PointCloud(_) => self.distance(V3::<f64>::cst(q)).0,
        }
    }

    /// True when ∇η always lies in the horizontal plane for this shape's sides (used by
    /// the tangential escape, which turns the repulsion about the vertical).
    pub fn is_ground(&self) -> bool {
        matches!(self, Shape::Ground)
    }
}

impl World {
    /// The smallest signed distance from `p` to any obstacle and that obstacle's index,
    /// or `None` in an empty world.
    #[inline]
    pub fn clearance(&self, p: &Vec3) -> Option<(f64, usize)> {
        clearance(self.obstacles.iter().map(|o| &o.shape), p)
    }
}

/// The smallest signed distance from `p` to any of `shapes` and the first nearest one's
/// index, or `None` for no shape: the world's, and the scenario check's before a world
/// is built.
#[inline]
pub(crate) fn clearance<'a>(
    shapes: impl IntoIterator<Item = &'a Shape>,
    p: &Vec3,
) -> Option<(f64, usize)> {
    let mut best: Option<(f64, usize)> = None;
    for (i, shape) in shapes.into_iter().enumerate() {
        let d = shape.signed_distance(p);
        if best.is_none_or(|(b, _)| d < b) {
            best = Some((d, i));
        }
    }
    best
}

/// A static k-d tree over 3-D points with a tight bounding box per node and leaf buckets.
///
/// Splits are at the median of the widest axis. Each node stores the bounding box of its
/// own points (not the partition cell): for points on a surface a partition cell reaches
/// far along the normal, towards the query, and prunes little, whereas the points' box is
/// thin (measured at 2.3·10⁵ points 1 m off a sampled cylinder: 27 µs per query with
/// partition-cell pruning, 1.0 µs with point boxes; brute force 263 µs).
#[derive(Clone, Debug, PartialEq)]
pub struct KdTree {
    points: Vec<Vec3>,
    nodes: Vec<KdNode>,
}

#[derive(Clone, Debug, PartialEq)]
struct KdNode {
    min: Vec3,
    max: Vec3,
    /// Range of `points` (leaf) or `u32::MAX` children marker in `left`.
    lo: u32,
    hi: u32,
    left: u32,
    right: u32,
}

/// Points per leaf: scanning 16 contiguous points costs about one tree level of pointer
/// chasing, and keeps the node array ~8× smaller than the points.
const LEAF_POINTS: usize = 16;
const NO_CHILD: u32 = u32::MAX;

impl KdTree {
    /// Builds the tree (O(n log n)); the points are reordered. At most 2³² points (the
    /// scenario limit is far below).
    pub fn build(mut points: Vec<Vec3>) -> KdTree {
        let mut nodes = Vec::with_capacity(2 * points.len() / LEAF_POINTS + 1);
        if !points.is_empty() {
            let n = points.len();
            build_node(&mut points, 0, n, &mut nodes);
        }
        KdTree { points, nodes }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True if the tree has no point.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The points in tree order.
    pub fn points(&self) -> &[Vec3] {
        &self.points
    }

    /// Index (in [`KdTree::points`] order) and squared distance of the nearest point.
    pub fn nearest(&self, q: &Vec3) -> Option<(usize, f64)> {
        if self.points.is_empty() {
            return None;
        }
        let mut best = (0usize, f64::INFINITY);
        self.search(0, q, &mut best);
        Some(best)
    }

    fn search(&self, index: u32, q: &Vec3, best: &mut (usize, f64)) {
        let node = &self.nodes[index as usize];
        if node.left == NO_CHILD {
            for i in node.lo as usize..node.hi as usize {
                let d2 = (self.points[i] - q).norm_squared();
                if d2 < best.1 {
                    *best = (i, d2);
                }
            }
            return;
        }
        let dl = box_distance_sq(&self.nodes[node.left as usize], q);
        let dr = box_distance_sq(&self.nodes[node.right as usize], q);
        let ((first, d_first), (second, d_second)) = if dl <= dr {
            ((node.left, dl), (node.right, dr))
        } else {
            ((node.right, dr), (node.left, dl))
        };
        if d_first < best.1 {
            self.search(first, q, best);
        }
        if d_second < best.1 {
            self.search(second, q, best);
        }
    }
}

#[inline]
fn box_distance_sq(node: &KdNode, q: &Vec3) -> f64 {
    let below = node.min - q;
    let above = q - node.max;
    below.sup(&above).sup(&Vec3::zeros()).norm_squared()
}

fn build_node(points: &mut [Vec3], lo: usize, hi: usize, nodes: &mut Vec<KdNode>) -> u32 {
    let mut min = Vec3::repeat(f64::INFINITY);
    let mut max = Vec3::repeat(f64::NEG_INFINITY);
    for p in &points[lo..hi] {
        min = min.inf(p);
        max = max.sup(p);
    }
    let index = nodes.len() as u32;
    nodes.push(KdNode {
        min,
        max,
        lo: lo as u32,
        hi: hi as u32,
        left: NO_CHILD,
        right: NO_CHILD,
    });
    if hi - lo > LEAF_POINTS {
        let axis = (max - min).imax();
        let mid = lo + (hi - lo) / 2;
        points[lo..hi].select_nth_unstable_by(mid - lo, |a, b| a[axis].total_cmp(&b[axis]));
        let left = build_node(points, lo, mid, nodes);
        let right = build_node(points, mid, hi, nodes);
        let node = &mut nodes[index as usize];
        node.left = left;
        node.right = right;
    }
    index
}

/// How many points [`sample_surface`] makes for `shape` at `spacing_m`, computed without
/// making them, so a resource limit can be checked first. `None` for shapes that cannot be
/// sampled (the ground, a cloud).
pub fn sample_count(shape: &Shape, spacing_m: f64) -> Option<u64> {
    surface_plan(shape, spacing_m).map(|plan| plan.count())
}

/// Samples the surface of `shape` with points about `spacing_m` apart (the report's
/// "points generation"). Returns `None` for the ground and for clouds.
pub fn sample_surface(shape: &Shape, spacing_m: f64) -> Option<Vec<Vec3>> {
    let plan = surface_plan(shape, spacing_m)?;
    let mut out = Vec::with_capacity(usize::try_from(plan.count()).unwrap_or(0));
    plan.emit(&mut out);
    Some(out)
}

enum SurfacePlan {
    Cylinder {
        c: [f64; 2],
        r: f64,
        h: f64,
        n_theta: u64,
        n_z: u64,
        n_rings: u64,
    },
    Sphere {
        c: Vec3,
        r: f64,
        n: u64,
    },
    Box {
        min: Vec3,
        max: Vec3,
        n: [u64; 3],
    },
}

fn steps(length: f64, spacing: f64) -> u64 {
    // Saturating float → int conversion; lengths are bounded by validation anyway.
    ((length / spacing).ceil() as u64).max(1)
}

fn surface_plan(shape: &Shape, spacing: f64) -> Option<SurfacePlan> {
    match shape {
        Shape::Cylinder {
            center_xy_m,
            radius_m,
            height_m,
        } => Some(SurfacePlan::Cylinder {
            c: *center_xy_m,
            r: *radius_m,
            h: *height_m,
            n_theta: steps(std::f64::consts::TAU * radius_m, spacing).max(3),
            n_z: steps(*height_m, spacing).saturating_add(1),
            n_rings: steps(*radius_m, spacing),
        }),
        Shape::Sphere { center_m, radius_m } => Some(SurfacePlan::Sphere {
            c: *center_m,
            r: *radius_m,
            n: steps(
                4.0 * std::f64::consts::PI * radius_m * radius_m,
                spacing * spacing,
            )
            .max(4),
        }),
        Shape::Box { min_m, max_m } => {
            let e = max_m - min_m;
            Some(SurfacePlan::Box {
                min: *min_m,
                max: *max_m,
                n: [
                    steps(e.x, spacing).saturating_add(1),
                    steps(e.y, spacing).saturating_add(1),
                    steps(e.z, spacing).saturating_add(1),
                ],
            })
        }
        Shape::Ground | Shape::PointCloud(_) => None,
    }
}

impl SurfacePlan {
    fn cap_ring_count(n_theta: u64, n_rings: u64, ring: u64) -> u64 {
        // Ring k of the top cap (radius k/n_rings · r) gets a share of the rim's points.
        n_theta.saturating_mul(ring).div_ceil(n_rings).max(1)
    }

    fn count(&self) -> u64 {
        match self {
            SurfacePlan::Cylinder {
                n_theta,
                n_z,
                n_rings,
                ..
            } => {
                // Closed form of Σ_k ⌈n_theta·k/n_rings⌉ is not needed: bound the loop
                // instead, since an absurd ring count is rejected by the limit anyway.
                let mut cap: u64 = 0;
                for k in 0..(*n_rings).min(1 << 24) {
                    cap = cap.saturating_add(Self::cap_ring_count(*n_theta, *n_rings, k));
                }
                if *n_rings > 1 << 24 {
                    cap = u64::MAX;
                }
                n_theta.saturating_mul(*n_z).saturating_add(cap)
            }
            SurfacePlan::Sphere { n, .. } => *n,
            SurfacePlan::Box { n, .. } => {
                // Grid points on the boundary of an nx × ny × nz lattice.
                let total = n[0].saturating_mul(n[1]).saturating_mul(n[2]);
                let inner = n[0]
                    .saturating_sub(2)
                    .saturating_mul(n[1].saturating_sub(2))
                    .saturating_mul(n[2].saturating_sub(2));
                if total == u64::MAX {
                    u64::MAX
                } else {
                    total - inner
                }
            }
        }
    }

    fn emit(&self, out: &mut Vec<Vec3>) {
        match self {
            SurfacePlan::Cylinder {
                c,
                r,
                h,
                n_theta,
                n_z,
                n_rings,
            } => {
                for iz in 0..*n_z {
                    let z = -h * iz as f64 / (*n_z - 1).max(1) as f64;
                    for it in 0..*n_theta {
                        let a = std::f64::consts::TAU * it as f64 / *n_theta as f64;
                        out.push(Vec3::new(c[0] + r * a.cos(), c[1] + r * a.sin(), z));
                    }
                }
                for k in 0..*n_rings {
                    let rk = r * k as f64 / *n_rings as f64;
                    let m = Self::cap_ring_count(*n_theta, *n_rings, k);
                    for it in 0..m {
                        let a = std::f64::consts::TAU * it as f64 / m as f64;
                        out.push(Vec3::new(c[0] + rk * a.cos(), c[1] + rk * a.sin(), -h));
                    }
                }
            }
            SurfacePlan::Sphere { c, r, n } => {
                // Fibonacci lattice: near-uniform density with no clustering at the poles.
                let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
                for i in 0..*n {
                    let z = 1.0 - 2.0 * (i as f64 + 0.5) / *n as f64;
                    let rho = (1.0 - z * z).sqrt();
                    let a = golden * i as f64;
                    out.push(c + Vec3::new(rho * a.cos(), rho * a.sin(), z) * *r);
                }
            }
            SurfacePlan::Box { min, max, n } => {
                let at = |i: u64, k: usize| {
                    min[k] + (max[k] - min[k]) * i as f64 / (n[k] - 1).max(1) as f64
                };
                for i in 0..n[0] {
                    for j in 0..n[1] {
                        for k in 0..n[2] {
                            let boundary = i == 0
                                || j == 0
                                || k == 0
                                || i == n[0] - 1
                                || j == n[1] - 1
                                || k == n[2] - 1;
                            if boundary {
                                out.push(Vec3::new(at(i, 0), at(j, 1), at(k, 2)));
                            }
                        }
                    }
                }
            }
        }
    }
}
