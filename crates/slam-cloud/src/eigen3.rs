//! Closed-form eigen-analysis of symmetric 3x3 matrices (covariances), in f64.
//!
//! An iterative solver costs about a microsecond per matrix; normal estimation needs one per
//! point, so the trigonometric closed form is used instead (eigenvalues of `(C - qI)/p`).

use nalgebra::{Matrix3, Vector3};

/// Eigenvalues of a symmetric matrix, ascending.
pub fn symmetric_eigenvalues(c: &Matrix3<f64>) -> [f64; 3] {
    let p1 = c[(0, 1)].powi(2) + c[(0, 2)].powi(2) + c[(1, 2)].powi(2);
    if p1 <= f64::EPSILON * (c[(0, 0)].abs() + c[(1, 1)].abs() + c[(2, 2)].abs()).powi(2) {
        let mut d = [c[(0, 0)], c[(1, 1)], c[(2, 2)]];
        d.sort_by(f64::total_cmp);
        return d;
    }
    let q = c.trace() / 3.0;
    let p2 = (c[(0, 0)] - q).powi(2) + (c[(1, 1)] - q).powi(2) + (c[(2, 2)] - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    let b = (c - Matrix3::identity() * q) / p;
    let r = (b.determinant() / 2.0).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    let largest = q + 2.0 * p * phi.cos();
    let smallest = q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos();
    let middle = 3.0 * q - largest - smallest;
    [smallest, middle, largest]
}

/// The smallest eigenvalue of a symmetric matrix (what a normal needs), without the
/// trigonometric functions of [`symmetric_eigenvalues`]: with `C = qI + 2p B`, the eigenvalues
/// are `q + 2p t` for the roots `t` of `4t^3 - 3t = det(B) / 2` in [-1, 1]. Newton's method from
/// a point left of the smallest root climbs monotonically to it (the cubic is increasing and
/// concave there); it converges quadratically unless the two smallest eigenvalues (nearly)
/// coincide, where any vector of their plane is as good a normal as the exact one.
pub fn smallest_symmetric_eigenvalue(c: &Matrix3<f64>) -> f64 {
    let (xx, yy, zz) = (c[(0, 0)], c[(1, 1)], c[(2, 2)]);
    let (xy, xz, yz) = (c[(0, 1)], c[(0, 2)], c[(1, 2)]);
    let p1 = xy * xy + xz * xz + yz * yz;
    if p1 <= f64::EPSILON * (xx.abs() + yy.abs() + zz.abs()).powi(2) {
        return xx.min(yy).min(zz);
    }
    let q = (xx + yy + zz) / 3.0;
    let (a, b, d) = (xx - q, yy - q, zz - q);
    let p = ((a * a + b * b + d * d + 2.0 * p1) / 6.0).sqrt();
    // det(C - qI) / (2 p^3) = det(B) / 2.
    let det = a * (b * d - yz * yz) - xy * (xy * d - yz * xz) + xz * (xy * yz - b * xz);
    let r = (det / (2.0 * p * p * p)).clamp(-1.0, 1.0);
    // Start at the left end, or at λ = 0 when that is further right: a covariance has no
    // negative eigenvalue, and for a flat neighbourhood (the common case) λ = 0 is nearly the
    // answer.
    let mut t = if q >= 0.0 { (-q / (2.0 * p)).max(-1.0) } else { -1.0 };
    for _ in 0..NEWTON_STEPS {
        let slope = 12.0 * t * t - 3.0;
        if slope <= 0.0 {
            break;
        }
        let step = (4.0 * t * t * t - 3.0 * t - r) / slope;
        t = (t - step).min(-0.5);
        if step.abs() < 1e-12 {
            break;
        }
    }
    q + 2.0 * p * t
}

/// Newton steps of [`smallest_symmetric_eigenvalue`] at most (quadratic convergence needs
/// about five from t = -1; the rest serve near-double roots).
const NEWTON_STEPS: usize = 24;

/// A unit eigenvector of symmetric `c` for eigenvalue `lambda`: the longest cross product of
/// two rows of `c - lambda I` (those rows span the orthogonal complement). Falls back to the
/// axis of the smallest diagonal entry of `c - lambda I` when the eigenvalue is (near) triple.
pub fn symmetric_eigenvector(c: &Matrix3<f64>, lambda: f64) -> Vector3<f64> {
    // Rows of the symmetric C - lambda I, in scalars (the nalgebra row views cost twice as much).
    let (a, b, d) = (c[(0, 0)] - lambda, c[(1, 1)] - lambda, c[(2, 2)] - lambda);
    let (xy, xz, yz) = (c[(0, 1)], c[(0, 2)], c[(1, 2)]);
    let r0 = Vector3::new(a, xy, xz);
    let r1 = Vector3::new(xy, b, yz);
    let r2 = Vector3::new(xz, yz, d);
    let cross = |u: &Vector3<f64>, v: &Vector3<f64>| {
        Vector3::new(u.y * v.z - u.z * v.y, u.z * v.x - u.x * v.z, u.x * v.y - u.y * v.x)
    };
    let (c01, c02, c12) = (cross(&r0, &r1), cross(&r0, &r2), cross(&r1, &r2));
    let (n01, n02, n12) = (c01.norm_squared(), c02.norm_squared(), c12.norm_squared());
    let (best, best_norm) = if n01 >= n02 && n01 >= n12 {
        (c01, n01)
    } else if n02 >= n12 {
        (c02, n02)
    } else {
        (c12, n12)
    };
    if best_norm > 0.0 && best_norm.is_finite() {
        return best / best_norm.sqrt();
    }
    // Degenerate: two rows parallel or zero; any vector orthogonal to the non-zero row works.
    let row = [r0, r1, r2].into_iter().max_by(|a, b| a.norm_squared().total_cmp(&b.norm_squared()));
    match row {
        Some(r) if r.norm_squared() > 0.0 => {
            let axis = if r.x.abs() < 0.9 * r.norm() { Vector3::x() } else { Vector3::y() };
            r.cross(&axis).normalize()
        }
        _ => Vector3::z(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, SymmetricEigen};

    #[test]
    fn matches_iterative_solver() {
        let mut worst = 0.0f64;
        for i in 0..200 {
            let t = f64::from(i);
            let rot = Rotation3::from_euler_angles(t * 0.3, t * 0.17 - 1.0, t * 0.05);
            let d = Matrix3::from_diagonal(&Vector3::new(1e-6 * (t + 1.0), 0.5 + t * 0.01, 2.0 + (t * 0.7).sin()));
            let c = rot.matrix() * d * rot.matrix().transpose();
            let ev = symmetric_eigenvalues(&c);
            let reference = SymmetricEigen::new(c);
            let mut want: Vec<f64> = reference.eigenvalues.iter().copied().collect();
            want.sort_by(f64::total_cmp);
            for k in 0..3 {
                assert!((ev[k] - want[k]).abs() < 1e-9, "{ev:?} vs {want:?}");
            }
            let v = symmetric_eigenvector(&c, ev[0]);
            // The true smallest eigenvector is the rotated z axis... of the smallest diagonal = x.
            let truth = rot * Vector3::x();
            worst = worst.max(1.0 - v.dot(&truth).abs());
        }
        assert!(worst < 1e-9, "worst 1-|cos| = {worst}");
    }

    #[test]
    fn smallest_eigenvalue_without_trigonometry_matches() {
        // Random rotations of spectra from well separated to (nearly) double smallest values.
        for i in 0..2_000 {
            let t = i as f64;
            let rot = Rotation3::from_euler_angles(t * 0.37, t * 0.11 - 1.0, t * 0.029);
            let small = [1e-6, 1e-3, 0.3, 0.499, 0.5][i % 5];
            let d = Matrix3::from_diagonal(&Vector3::new(
                small * (1.0 + (t * 0.3).sin() * 0.1),
                0.5,
                2.0 + (t * 0.7).sin(),
            ));
            let c = rot.matrix() * d * rot.matrix().transpose();
            let want = symmetric_eigenvalues(&c)[0];
            let got = smallest_symmetric_eigenvalue(&c);
            assert!((got - want).abs() < 1e-9 * (1.0 + want.abs()), "{got} vs {want} ({i})");
        }
        assert_eq!(smallest_symmetric_eigenvalue(&Matrix3::from_diagonal(&Vector3::new(3.0, 1.0, 2.0))), 1.0);
        assert!((smallest_symmetric_eigenvalue(&(Matrix3::identity() * 2.0)) - 2.0).abs() < 1e-12);
    }

    #[test]
    fn diagonal_and_isotropic() {
        let c = Matrix3::from_diagonal(&Vector3::new(3.0, 1.0, 2.0));
        assert_eq!(symmetric_eigenvalues(&c), [1.0, 2.0, 3.0]);
        assert!((symmetric_eigenvector(&c, 1.0).abs() - Vector3::y()).norm() < 1e-12);
        let v = symmetric_eigenvector(&Matrix3::identity(), 1.0);
        assert!((v.norm() - 1.0).abs() < 1e-12);
    }
}
