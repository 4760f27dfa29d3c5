//! Ground effect: how much more thrust a rotor gives near the ground at the same speed
//! (issue 15, the actuator layer: a rotor set's optional `ground_effect`, acting on each rotor at
//! its hub's height over the plane z = 0; the run loop adds it at every RK4 stage).
//!
//! - Single rotor, Cheeseman & Bennett 1955 ("The effect of the ground on a helicopter
//!   rotor in forward flight", ARC R&M 3021), from the method of images at constant
//!   power: T_IGE / T_OGE = 1 / (1 − (R / 4z)²), R the rotor radius and z its height
//!   above the ground. gym-pybullet-drones (`BaseAviary._groundEffect`) uses the same
//!   (R/4z)² term per propeller.
//! - Multirotor, the image model of Sanchez-Cuevas, Heredia & Ollero 2017
//!   ("Characterization of the aerodynamic ground effect and its influence in multirotor
//!   control", Int. J. Aerospace Eng. 2017, 1823056) as the course projects implement it
//!   (prior-art §1.8; the paper's fuselage term K_b is left out): with d the distance
//!   between neighbouring rotors,
//!   T_IGE / T_OGE = 1 / (1 − (R/4z)² − z R² / (d² + 4z²)^{3/2} − z R² / (2 (2d² + 4z²)^{3/2})),
//!   the images of the two neighbours and of the opposite rotor adding to the own one.
//!
//! - Ceiling, as course project F4 of `prior-art.md` (§1.8) models it, with its rotor
//!   radius R and the distance h from the hub up to the ceiling:
//!   T_ICE / T_OCE = ½ + ½ √(1 + 1 / (8 (h/R)²)). The project names no source and none is
//!   confirmed here: it tends to 1 far from the ceiling and grows like R/(4√2 h) near it,
//!   the shape of the measured ceiling effect (thrust rising as the rotor nears a
//!   ceiling), and it is offered as that project's model, not as a validated one. The
//!   same guards hold (below 0.5 R held, faded out above 2 R).
//!
//! Domain and guards. Both formulas come from potential flow (the method of images) and
//! break down close to the ground: at z = R/4 the single-rotor one has a pole, and the
//! multirotor one reaches its pole higher up, the closer the rotors. Below
//! [`MIN_HEIGHT_RADII`] the height is taken as that (the factor then holds, 1.33 for one
//! rotor), and the factor never exceeds [`MAX_FACTOR`] (the multirotor denominator can
//! otherwise fall to zero for close rotors). Up to [`MAX_HEIGHT_RADII`] (one rotor
//! diameter, where Leishman, "Principles of Helicopter Aerodynamics", §5, puts the end of
//! ground effect) the factor is the formula's; above it the formula's excess over 1 fades
//! out with a smoothstep weight w(u) = 1 − 3u² + 2u³, u = (z/R − 2)/(3 − 2), to exactly 1
//! at [`FADE_END_RADII`]:
//!
//!   f(z) = 1 + (F(z) − 1) w(u).
//!
//! So the thrust is continuous in height, with its slope (w and w′ are 1 and 0 at 2 R, 0
//! and 0 at 3 R): the course projects (and this model before) cut F off at 2 R, where
//! Cheeseman–Bennett still gives 1 / (1 − 1/64) = 1.016, a 1.6 % thrust step that a
//! vehicle hovering there chatters across. Between 2 R and 3 R the factor is below the
//! formula's (which is itself 1.016 … 1.007 there for one rotor): a modelling choice of
//! where the effect ends, not a measurement.

/// The lowest height the formulas are used at, in rotor radii: twice the single-rotor
/// factor's pole (z = R/4), where it is 4/3 and still changing slowly.
pub const MIN_HEIGHT_RADII: f64 = 0.5;
/// The height up to which the formulas are used as they are, in rotor radii (one
/// diameter); above it they fade out.
pub const MAX_HEIGHT_RADII: f64 = 2.0;
/// The height from which there is no ground (or ceiling) effect at all, in rotor radii:
/// the fade's end, one radius above [`MAX_HEIGHT_RADII`].
pub const FADE_END_RADII: f64 = 3.0;

/// The fade's weight at `height_radii` (1 up to [`MAX_HEIGHT_RADII`], a smoothstep down
/// to 0 at [`FADE_END_RADII`]).
fn fade(height_radii: f64) -> f64 {
    if height_radii <= MAX_HEIGHT_RADII {
        return 1.0;
    }
    let u = ((height_radii - MAX_HEIGHT_RADII) / (FADE_END_RADII - MAX_HEIGHT_RADII)).min(1.0);
    1.0 - u * u * (3.0 - 2.0 * u)
}
/// The largest factor given: twice the thrust (the single-rotor factor is 1.33 at the
/// lowest height; only the multirotor model's close-rotor terms can exceed this).
pub const MAX_FACTOR: f64 = 2.0;

/// The ground-effect model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GroundEffect {
    /// Cheeseman–Bennett, each rotor on its own.
    SingleRotor {
        /// R, m (> 0).
        radius_m: f64,
    },
    /// The multirotor image model.
    Multirotor {
        /// R, m (> 0).
        radius_m: f64,
        /// d, the distance between neighbouring rotors, m (> 0).
        spacing_m: f64,
    },
}

impl GroundEffect {
    /// T_IGE / T_OGE for a rotor `height_m` above the ground (guarded as the module doc
    /// says; 1 beyond the domain, and for a rotor at or below the ground too, where no
    /// formula applies and a collision ends the run anyway).
    pub fn factor(&self, height_m: f64) -> f64 {
        let r = match *self {
            GroundEffect::SingleRotor { radius_m } | GroundEffect::Multirotor { radius_m, .. } => {
                radius_m
            }
        };
        if height_m.is_nan() || height_m <= 0.0 || height_m >= FADE_END_RADII * r {
            return 1.0;
        }
        let z = height_m.max(MIN_HEIGHT_RADII * r);
        let own = (r / (4.0 * z)).powi(2);
        let denominator = match *self {
            GroundEffect::SingleRotor { .. } => 1.0 - own,
            GroundEffect::Multirotor { spacing_m: d, .. } => {
                let r2z = r * r * z;
                let d2 = d * d;
                let z2 = 4.0 * z * z;
                1.0 - own - r2z / (d2 + z2).powf(1.5) - r2z / (2.0 * (2.0 * d2 + z2).powf(1.5))
            }
        };
        let formula = (1.0 / denominator.max(1.0 / MAX_FACTOR)).min(MAX_FACTOR);
        1.0 + (formula - 1.0) * fade(height_m / r)
    }
}

/// The ceiling effect (see the module doc): a ceiling at NED z = `ceiling_z_m` over rotors
/// of radius `radius_m`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CeilingEffect {
    /// R, m (> 0).
    pub radius_m: f64,
    /// The ceiling plane's z, NED, m (above the vehicle: smaller than its z).
    pub ceiling_z_m: f64,
}

impl CeilingEffect {
    /// T_ICE / T_OCE for a hub at NED z = `hub_z_m` (guarded as the module doc says; 1
    /// beyond the domain and for a hub at or above the ceiling).
    pub fn factor(&self, hub_z_m: f64) -> f64 {
        let r = self.radius_m;
        let below_m = hub_z_m - self.ceiling_z_m;
        if below_m.is_nan() || below_m <= 0.0 || below_m >= FADE_END_RADII * r {
            return 1.0;
        }
        let h = below_m.max(MIN_HEIGHT_RADII * r) / r;
        let formula = (0.5 + 0.5 * (1.0 + 1.0 / (8.0 * h * h)).sqrt()).min(MAX_FACTOR);
        1.0 + (formula - 1.0) * fade(below_m / r)
    }
}
