//! SE(3) exponential and logarithm maps and adjoints for the pose graph.
//!
//! Tangent vectors are `[rho; phi]`: translation part first (metres), rotation part second
//! (radians, axis-angle), so a 6x6 information matrix is ordered `tx, ty, tz, rx, ry, rz`.

use nalgebra::{Isometry3, Matrix3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6};

/// Skew-symmetric matrix `[v]x` with `[v]x w = v x w`.
pub(crate) fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Exponential map of `[rho; phi]` to a rigid transform.
pub fn exp(xi: &Vector6<f64>) -> Isometry3<f64> {
    let rho = Vector3::new(xi[0], xi[1], xi[2]);
    let phi = Vector3::new(xi[3], xi[4], xi[5]);
    let theta = phi.norm();
    let w = skew(&phi);
    let (b, c) = if theta < 1e-6 {
        (0.5 - theta * theta / 24.0, 1.0 / 6.0 - theta * theta / 120.0)
    } else {
        let t2 = theta * theta;
        ((1.0 - theta.cos()) / t2, (theta - theta.sin()) / (t2 * theta))
    };
    let v = Matrix3::identity() + w * b + w * w * c;
    Isometry3::from_parts(Translation3::from(v * rho), UnitQuaternion::from_scaled_axis(phi))
}

/// Logarithm map of a rigid transform to `[rho; phi]` (`|phi| <= pi`).
pub fn log(t: &Isometry3<f64>) -> Vector6<f64> {
    let phi = t.rotation.scaled_axis();
    let theta = phi.norm();
    let w = skew(&phi);
    let d = if theta < 1e-6 {
        1.0 / 12.0 + theta * theta / 720.0
    } else {
        let half = 0.5 * theta;
        (1.0 - half * half.cos() / half.sin()) / (theta * theta)
    };
    let v_inv = Matrix3::identity() - w * 0.5 + w * w * d;
    let rho = v_inv * t.translation.vector;
    Vector6::new(rho.x, rho.y, rho.z, phi.x, phi.y, phi.z)
}

/// Adjoint `Ad(T)` mapping tangent vectors: `T exp(xi) T^-1 = exp(Ad(T) xi)`.
pub fn adjoint(t: &Isometry3<f64>) -> Matrix6<f64> {
    let r = *t.rotation.to_rotation_matrix().matrix();
    let tr = skew(&t.translation.vector) * r;
    let mut ad = Matrix6::zeros();
    ad.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    ad.fixed_view_mut::<3, 3>(0, 3).copy_from(&tr);
    ad.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    ad
}

/// Second-order approximation of the inverse right Jacobian, `I + ad(xi) / 2`.
pub(crate) fn right_jacobian_inv_approx(xi: &Vector6<f64>) -> Matrix6<f64> {
    let rho = Vector3::new(xi[0], xi[1], xi[2]);
    let phi = Vector3::new(xi[3], xi[4], xi[5]);
    let mut ad = Matrix6::zeros();
    let wp = skew(&phi);
    ad.fixed_view_mut::<3, 3>(0, 0).copy_from(&wp);
    ad.fixed_view_mut::<3, 3>(0, 3).copy_from(&skew(&rho));
    ad.fixed_view_mut::<3, 3>(3, 3).copy_from(&wp);
    Matrix6::identity() + ad * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_log_round_trip() {
        for xi in [
            Vector6::new(0.1, -0.2, 0.3, 0.4, -0.5, 0.6),
            Vector6::new(1.0, 2.0, 3.0, 1e-9, 0.0, -1e-9),
            Vector6::new(0.0, 0.0, 0.0, 0.0, 3.0, 0.0),
        ] {
            let back = log(&exp(&xi));
            assert!((back - xi).norm() < 1e-9, "{xi:?} -> {back:?}");
        }
    }

    #[test]
    fn pure_rotation_and_translation() {
        let t = exp(&Vector6::new(1.0, 2.0, 3.0, 0.0, 0.0, 0.0));
        assert!((t.translation.vector - Vector3::new(1.0, 2.0, 3.0)).norm() < 1e-15);
        let r = exp(&Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2));
        assert!((r * nalgebra::Point3::new(1.0, 0.0, 0.0) - nalgebra::Point3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn adjoint_conjugates() {
        let t = exp(&Vector6::new(0.5, -1.0, 2.0, 0.3, 0.2, -0.4));
        let xi = Vector6::new(0.01, 0.02, -0.03, 0.02, -0.01, 0.015);
        let lhs = t * exp(&xi) * t.inverse();
        let rhs = exp(&(adjoint(&t) * xi));
        assert!((log(&lhs.inv_mul(&rhs))).norm() < 1e-12);
    }
}
