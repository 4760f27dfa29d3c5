//! `obstacles`: cylinders, spheres, boxes, point clouds and sampled solids, and their
//! conversion to the core's shapes (clouds built here, against a budget).

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::scenario::schema::bound;
use crate::scenario::wire::v3;
use quadsim_core::world::{Obstacle, Shape};
use quadsim_core::{CloudBudget, Invalid, ObstacleField};

/// One obstacle, tagged by `type`. Every kind may also carry `k_repulsive` and
/// `influence_m` (per-obstacle APF parameters, report §4's k_r,i and η0,i; default the
/// planner's).
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ObstacleFile {
    /// Vertical cylinder standing on the ground (occupies −height ≤ z ≤ 0).
    Cylinder(CylinderObstacle),
    /// Sphere.
    Sphere(SphereObstacle),
    /// Axis-aligned box.
    Box(BoxObstacle),
    /// Explicit points (a cloud): η is the distance to the nearest one.
    Points(PointsObstacle),
    /// A cylinder, sphere or box sampled into points `spacing_m` apart (the report's
    /// "points generation").
    Sampled(SampledObstacle),
}

macro_rules! obstacle_struct {
    ($(#[$doc:meta])* $name:ident { $($(#[$fdoc:meta])* $field:ident : $ty:ty),* $(,)? }) => {
        $(#[$doc])*
        #[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
        #[serde(deny_unknown_fields)]
        pub struct $name {
            $($(#[$fdoc])* pub $field: $ty,)*
            /// Per-obstacle k_r; default the planner's.
            #[serde(default, skip_serializing_if = "Option::is_none")]
            #[schemars(transform = bound::positive)]
            pub k_repulsive: Option<f64>,
            /// Per-obstacle η0, m; default the planner's.
            #[serde(default, skip_serializing_if = "Option::is_none")]
            #[schemars(transform = bound::positive)]
            pub influence_m: Option<f64>,
        }
    };
}

obstacle_struct!(
    /// `{"type": "cylinder"}`.
    CylinderObstacle {
        /// Axis (x, y), m.
        center_xy_m: [f64; 2],
        /// m.
        #[schemars(transform = bound::positive)]
        radius_m: f64,
        /// Height above the ground, m.
        #[schemars(transform = bound::positive)]
        height_m: f64,
    }
);
obstacle_struct!(
    /// `{"type": "sphere"}`.
    SphereObstacle {
        /// m.
        center_m: [f64; 3],
        /// m.
        #[schemars(transform = bound::positive)]
        radius_m: f64,
    }
);
obstacle_struct!(
    /// `{"type": "box"}`.
    BoxObstacle {
        /// Smallest corner, m.
        min_m: [f64; 3],
        /// Largest corner, m.
        max_m: [f64; 3],
    }
);
obstacle_struct!(
    /// `{"type": "points"}`.
    PointsObstacle {
        /// m.
        points_m: Vec<[f64; 3]>,
    }
);
obstacle_struct!(
    /// `{"type": "sampled"}`.
    SampledObstacle {
        /// The shape sampled.
        shape: BasicShapeFile,
        /// m.
        #[schemars(transform = bound::positive)]
        spacing_m: f64,
    }
);

/// A shape that can be sampled into points.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum BasicShapeFile {
    /// Vertical cylinder on the ground.
    Cylinder(CylinderShape),
    /// Sphere.
    Sphere(SphereShape),
    /// Axis-aligned box.
    Box(BoxShape),
}

/// A cylinder's geometry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CylinderShape {
    /// Axis (x, y), m.
    pub center_xy_m: [f64; 2],
    /// m.
    #[schemars(transform = bound::positive)]
    pub radius_m: f64,
    /// m.
    #[schemars(transform = bound::positive)]
    pub height_m: f64,
}

/// A sphere's geometry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SphereShape {
    /// m.
    pub center_m: [f64; 3],
    /// m.
    #[schemars(transform = bound::positive)]
    pub radius_m: f64,
}

/// A box's geometry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BoxShape {
    /// m.
    pub min_m: [f64; 3],
    /// m.
    pub max_m: [f64; 3],
}

tagged!(ObstacleFile by "type" {
    Cylinder(CylinderObstacle) = "cylinder",
    Sphere(SphereObstacle) = "sphere",
    Box(BoxObstacle) = "box",
    Points(PointsObstacle) = "points",
    Sampled(SampledObstacle) = "sampled",
});
tagged!(BasicShapeFile by "type" {
    Cylinder(CylinderShape) = "cylinder",
    Sphere(SphereShape) = "sphere",
    Box(BoxShape) = "box",
});
/// An obstacle that stands in for one that could not be built (its problems are
/// reported): the ground has no fields to check.
pub(crate) fn placeholder() -> Obstacle {
    Obstacle {
        shape: Shape::Ground,
        k_repulsive: None,
        influence_m: None,
    }
}

impl ObstacleFile {
    /// The core obstacle; clouds are built here, charged to `budget`.
    pub(crate) fn to_core(
        &self,
        budget: &mut CloudBudget,
    ) -> Result<Obstacle, Vec<Invalid<ObstacleField>>> {
        let solid = |s: &BasicShapeFile| match s {
            BasicShapeFile::Cylinder(c) => Shape::Cylinder {
                center_xy_m: c.center_xy_m,
                radius_m: c.radius_m,
                height_m: c.height_m,
            },
            BasicShapeFile::Sphere(c) => Shape::Sphere {
                center_m: v3(&c.center_m),
                radius_m: c.radius_m,
            },
            BasicShapeFile::Box(c) => Shape::Box {
                min_m: v3(&c.min_m),
                max_m: v3(&c.max_m),
            },
        };
        let (shape, k_repulsive, influence_m) = match self {
            ObstacleFile::Cylinder(o) => (
                Shape::Cylinder {
                    center_xy_m: o.center_xy_m,
                    radius_m: o.radius_m,
                    height_m: o.height_m,
                },
                o.k_repulsive,
                o.influence_m,
            ),
            ObstacleFile::Sphere(o) => (
                Shape::Sphere {
                    center_m: v3(&o.center_m),
                    radius_m: o.radius_m,
                },
                o.k_repulsive,
                o.influence_m,
            ),
            ObstacleFile::Box(o) => (
                Shape::Box {
                    min_m: v3(&o.min_m),
                    max_m: v3(&o.max_m),
                },
                o.k_repulsive,
                o.influence_m,
            ),
            ObstacleFile::Points(o) => (
                Shape::cloud(o.points_m.iter().map(v3).collect(), budget)?,
                o.k_repulsive,
                o.influence_m,
            ),
            ObstacleFile::Sampled(o) => (
                Shape::sampled(&solid(&o.shape), o.spacing_m, budget)?,
                o.k_repulsive,
                o.influence_m,
            ),
        };
        Ok(Obstacle {
            shape,
            k_repulsive,
            influence_m,
        })
    }
}
