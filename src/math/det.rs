//! The transcendental functions, from one implementation on every target: the `libm` crate,
//! the port of musl's libm that Rust's std itself calls on wasm32 (and that rapier's
//! `enhanced-determinism` uses). Natively std calls the platform's libm (glibc here), whose
//! `sin`, `cos`, `atan2`, `exp`… differ from musl's in the last bit now and then: enough to move
//! a localizer's error in a report's 16th digit between the desktop and the browser (issue 29).
//! So the simulation calls these instead of std's (`clippy.toml` forbids std's outside the
//! command line, the lab and the window), and builds rotations with [`rot_x`], [`rot_y`],
//! [`rot_z`], [`axis_angle`], [`from_angle`], [`to_angle`] instead of glam's (which call std):
//! the same formulas as glam's, with these sines.
//!
//! `sin_cos` is two calls, as std's is (musl's `sincos` can differ from them in the last bit).
#![allow(clippy::disallowed_methods)]

use glam::{DMat3, DVec2, DVec3};

/// [`f64`] and [`f32`] math through `libm`; `det_` keeps the names apart from std's methods
/// (which would win over a trait's).
pub trait DetMath: Sized + Copy {
    fn det_sin(self) -> Self;
    fn det_cos(self) -> Self;
    fn det_tan(self) -> Self;
    fn det_asin(self) -> Self;
    fn det_acos(self) -> Self;
    fn det_atan(self) -> Self;
    fn det_atan2(self, x: Self) -> Self;
    fn det_exp(self) -> Self;
    fn det_ln(self) -> Self;
    fn det_log10(self) -> Self;
    fn det_log2(self) -> Self;
    fn det_powf(self, n: Self) -> Self;
    fn det_hypot(self, other: Self) -> Self;
    fn det_cbrt(self) -> Self;
    fn det_tanh(self) -> Self;
    fn det_exp_m1(self) -> Self;
    fn det_ln_1p(self) -> Self;
    fn det_sin_cos(self) -> (Self, Self) {
        (self.det_sin(), self.det_cos())
    }
}

macro_rules! det_math {
    ($t:ty, $sin:ident, $cos:ident, $tan:ident, $asin:ident, $acos:ident, $atan:ident,
     $atan2:ident, $exp:ident, $ln:ident, $log10:ident, $log2:ident, $pow:ident,
     $hypot:ident, $cbrt:ident, $tanh:ident, $expm1:ident, $log1p:ident) => {
        impl DetMath for $t {
            fn det_sin(self) -> $t {
                libm::$sin(self)
            }
            fn det_cos(self) -> $t {
                libm::$cos(self)
            }
            fn det_tan(self) -> $t {
                libm::$tan(self)
            }
            fn det_asin(self) -> $t {
                libm::$asin(self)
            }
            fn det_acos(self) -> $t {
                libm::$acos(self)
            }
            fn det_atan(self) -> $t {
                libm::$atan(self)
            }
            fn det_atan2(self, x: $t) -> $t {
                libm::$atan2(self, x)
            }
            fn det_exp(self) -> $t {
                libm::$exp(self)
            }
            fn det_ln(self) -> $t {
                libm::$ln(self)
            }
            fn det_log10(self) -> $t {
                libm::$log10(self)
            }
            fn det_log2(self) -> $t {
                libm::$log2(self)
            }
            fn det_powf(self, n: $t) -> $t {
                libm::$pow(self, n)
            }
            fn det_hypot(self, other: $t) -> $t {
                libm::$hypot(self, other)
            }
            fn det_cbrt(self) -> $t {
                libm::$cbrt(self)
            }
            fn det_tanh(self) -> $t {
                libm::$tanh(self)
            }
            fn det_exp_m1(self) -> $t {
                libm::$expm1(self)
            }
            fn det_ln_1p(self) -> $t {
                libm::$log1p(self)
            }
        }
    };
}

#[rustfmt::skip]
det_math!(f64, sin, cos, tan, asin, acos, atan, atan2, exp, log, log10, log2, pow, hypot, cbrt,
    tanh, expm1, log1p);
#[rustfmt::skip]
det_math!(f32, sinf, cosf, tanf, asinf, acosf, atanf, atan2f, expf, logf, log10f, log2f, powf,
    hypotf, cbrtf, tanhf, expm1f, log1pf);

/// glam's `DMat3::from_rotation_x`.
pub fn rot_x(angle: f64) -> DMat3 {
    let (s, c) = angle.det_sin_cos();
    DMat3::from_cols(DVec3::X, DVec3::new(0.0, c, s), DVec3::new(0.0, -s, c))
}

/// glam's `DMat3::from_rotation_y`.
pub fn rot_y(angle: f64) -> DMat3 {
    let (s, c) = angle.det_sin_cos();
    DMat3::from_cols(DVec3::new(c, 0.0, -s), DVec3::Y, DVec3::new(s, 0.0, c))
}

/// glam's `DMat3::from_rotation_z`.
pub fn rot_z(angle: f64) -> DMat3 {
    let (s, c) = angle.det_sin_cos();
    DMat3::from_cols(DVec3::new(c, s, 0.0), DVec3::new(-s, c, 0.0), DVec3::Z)
}

/// glam's `DMat3::from_axis_angle` (`axis` normalised).
pub fn axis_angle(axis: DVec3, angle: f64) -> DMat3 {
    let (sin, cos) = angle.det_sin_cos();
    let (xsin, ysin, zsin) = (axis * sin).into();
    let (x, y, z) = axis.into();
    let (x2, y2, z2) = (axis * axis).into();
    let omc = 1.0 - cos;
    let xyomc = x * y * omc;
    let xzomc = x * z * omc;
    let yzomc = y * z * omc;
    DMat3::from_cols(
        DVec3::new(x2 * omc + cos, xyomc + zsin, xzomc - ysin),
        DVec3::new(xyomc - zsin, y2 * omc + cos, yzomc + xsin),
        DVec3::new(xzomc + ysin, yzomc - xsin, z2 * omc + cos),
    )
}

/// glam's `DVec2::from_angle`: (cos, sin).
pub fn from_angle(angle: f64) -> DVec2 {
    let (s, c) = angle.det_sin_cos();
    DVec2::new(c, s)
}

/// glam's `DVec2::to_angle`.
pub fn to_angle(v: DVec2) -> f64 {
    v.y.det_atan2(v.x)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The same matrices and vectors as glam's wherever std's and libm's sines agree, which
    /// is all but the last bit.
    #[test]
    fn rotations_are_glams() {
        for k in -20..=20 {
            let a = f64::from(k) * 0.37;
            let close = |p: DMat3, q: DMat3| p.abs_diff_eq(q, 1e-15);
            assert!(close(rot_x(a), DMat3::from_rotation_x(a)));
            assert!(close(rot_y(a), DMat3::from_rotation_y(a)));
            assert!(close(rot_z(a), DMat3::from_rotation_z(a)));
            let axis = DVec3::new(0.3, -0.5, 0.8).normalize();
            assert!(close(axis_angle(axis, a), DMat3::from_axis_angle(axis, a)));
            assert!(from_angle(a).abs_diff_eq(DVec2::from_angle(a), 1e-15));
            let v = DVec2::new(a.cos(), -0.4);
            assert!((to_angle(v) - v.to_angle()).abs() < 1e-15);
            assert!((a.det_exp() - a.exp()).abs() <= 1e-15 * a.exp());
            assert!(((a as f32).det_sin() - (a as f32).sin()).abs() < 1e-6);
        }
    }
}
