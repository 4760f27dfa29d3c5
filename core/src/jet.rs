//! Truncated Taylor arithmetic ("jets") for exact time derivatives of the potential field.
//!
//! A [`Jet`] is a₀ + a₁ h + a₂ h² modulo h³. Evaluating a function on
//! q(t + h) = q + v h + ½ a h² gives its value, first and second time derivatives along
//! the path (f, ḟ = a₁, f̈ = 2 a₂) to rounding: forward-mode automatic differentiation
//! (Griewank & Walther, *Evaluating Derivatives*, ch. 13). The APF planner needs ḟ and f̈
//! of its force for the reference's jerk and snap; this gives them without finite
//! differences and without hand-deriving Hessians per obstacle shape.
//!
//! The field code is written once over [`Real`], implemented by `f64` and [`Jet`]; branches
//! (inside/outside an obstacle, saturation) are taken on the value, so the derivatives are
//! exact wherever the field is smooth.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// The scalar operations the field code uses.
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// A constant.
    fn cst(x: f64) -> Self;
    /// The value (order-0 coefficient).
    fn value(self) -> f64;
    /// Square root (of a positive value).
    fn sqrt(self) -> Self;
    /// Multiplication by a constant.
    #[inline]
    fn scale(self, k: f64) -> Self {
        self * Self::cst(k)
    }
}

impl Real for f64 {
    #[inline]
    fn cst(x: f64) -> f64 {
        x
    }
    #[inline]
    fn value(self) -> f64 {
        self
    }
    #[inline]
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
    #[inline]
    fn scale(self, k: f64) -> f64 {
        self * k
    }
}

/// a₀ + a₁ h + a₂ h², truncated after h².
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Jet(pub f64, pub f64, pub f64);

impl Jet {
    /// d/dt of the jetted function (a₁).
    #[inline]
    pub fn d1(self) -> f64 {
        self.1
    }
    /// d²/dt² of the jetted function (2 a₂).
    #[inline]
    pub fn d2(self) -> f64 {
        2.0 * self.2
    }
}

impl Add for Jet {
    type Output = Jet;
    #[inline]
    fn add(self, o: Jet) -> Jet {
        Jet(self.0 + o.0, self.1 + o.1, self.2 + o.2)
    }
}
impl Sub for Jet {
    type Output = Jet;
    #[inline]
    fn sub(self, o: Jet) -> Jet {
        Jet(self.0 - o.0, self.1 - o.1, self.2 - o.2)
    }
}
impl Neg for Jet {
    type Output = Jet;
    #[inline]
    fn neg(self) -> Jet {
        Jet(-self.0, -self.1, -self.2)
    }
}
impl Mul for Jet {
    type Output = Jet;
    #[inline]
    fn mul(self, o: Jet) -> Jet {
        Jet(
            self.0 * o.0,
            self.0 * o.1 + self.1 * o.0,
            self.0 * o.2 + self.1 * o.1 + self.2 * o.0,
        )
    }
}
impl Div for Jet {
    type Output = Jet;
    #[inline]
    fn div(self, o: Jet) -> Jet {
        let c0 = self.0 / o.0;
        let c1 = (self.1 - c0 * o.1) / o.0;
        let c2 = (self.2 - c0 * o.2 - c1 * o.1) / o.0;
        Jet(c0, c1, c2)
    }
}

impl Real for Jet {
    #[inline]
    fn cst(x: f64) -> Jet {
        Jet(x, 0.0, 0.0)
    }
    #[inline]
    fn value(self) -> f64 {
        self.0
    }
    #[inline]
    fn sqrt(self) -> Jet {
        let c0 = self.0.sqrt();
        let c1 = self.1 / (2.0 * c0);
        let c2 = (self.2 - c1 * c1) / (2.0 * c0);
        Jet(c0, c1, c2)
    }
    #[inline]
    fn scale(self, k: f64) -> Jet {
        Jet(self.0 * k, self.1 * k, self.2 * k)
    }
}

/// A 3-vector over a [`Real`] scalar (nalgebra's `Vector3` needs far more of its scalar).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct V3<T>(pub T, pub T, pub T);

impl<T: Real> V3<T> {
    /// The constant vector `v`.
    #[inline]
    pub fn cst(v: &crate::math::Vec3) -> V3<T> {
        V3(T::cst(v.x), T::cst(v.y), T::cst(v.z))
    }
    /// Componentwise sum.
    #[inline]
    pub fn plus(self, o: V3<T>) -> V3<T> {
        V3(self.0 + o.0, self.1 + o.1, self.2 + o.2)
    }
    /// Componentwise difference.
    #[inline]
    pub fn minus(self, o: V3<T>) -> V3<T> {
        V3(self.0 - o.0, self.1 - o.1, self.2 - o.2)
    }
    /// Product with a scalar.
    #[inline]
    pub fn times(self, k: T) -> V3<T> {
        V3(self.0 * k, self.1 * k, self.2 * k)
    }
    /// Dot product.
    #[inline]
    pub fn dot(self, o: V3<T>) -> T {
        self.0 * o.0 + self.1 * o.1 + self.2 * o.2
    }
    /// Euclidean norm.
    #[inline]
    pub fn norm(self) -> T {
        self.dot(self).sqrt()
    }
    /// The values as a plain vector.
    #[inline]
    pub fn value(self) -> crate::math::Vec3 {
        crate::math::Vec3::new(self.0.value(), self.1.value(), self.2.value())
    }
    /// The zero vector.
    #[inline]
    pub fn zero() -> V3<T> {
        V3(T::cst(0.0), T::cst(0.0), T::cst(0.0))
    }
}

impl V3<Jet> {
    /// The path q(t + h) = q + v h + ½ a h² as a jet vector.
    #[inline]
    pub fn path(q: &crate::math::Vec3, v: &crate::math::Vec3, a: &crate::math::Vec3) -> V3<Jet> {
        V3(
            Jet(q.x, v.x, 0.5 * a.x),
            Jet(q.y, v.y, 0.5 * a.y),
            Jet(q.z, v.z, 0.5 * a.z),
        )
    }
    /// First time derivatives.
    #[inline]
    pub fn d1(self) -> crate::math::Vec3 {
        crate::math::Vec3::new(self.0.d1(), self.1.d1(), self.2.d1())
    }
    /// Second time derivatives.
    #[inline]
    pub fn d2(self) -> crate::math::Vec3 {
        crate::math::Vec3::new(self.0.d2(), self.1.d2(), self.2.d2())
    }
}
