//! Per-pair linearisation of the three Gauss-Newton error models and the reduction type.
//!
//! The pose is perturbed on the left, in the target frame: `T <- (exp(w), v) * T`, so a
//! transformed source point `p' = T q` moves by `w x p' + v` and the Jacobian of `p'` is
//! `[-[p']x | I]`.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// GICP information of a pair, `(C_t + R C_s R^T)^-1`, from the target and source covariances
/// (symmetric; read and written through their upper triangles), or `None` when the combined
/// covariance is singular (or not finite).
#[inline]
pub fn combined_information(
    r: &Matrix3<f64>,
    source_cov: &Matrix3<f32>,
    target_cov: &Matrix3<f32>,
) -> Option<Matrix3<f64>> {
    let s = source_cov.cast::<f64>();
    let rs = r * s;
    // Upper triangle of C = C_t + (R C_s) R^T.
    let c = |i: usize, j: usize| {
        f64::from(target_cov[(i, j)]) + rs[(i, 0)] * r[(j, 0)] + rs[(i, 1)] * r[(j, 1)] + rs[(i, 2)] * r[(j, 2)]
    };
    let (a, b, cc, d, e, f) = (c(0, 0), c(0, 1), c(0, 2), c(1, 1), c(1, 2), c(2, 2));
    // Cofactors of the symmetric matrix [[a, b, cc], [b, d, e], [cc, e, f]].
    let (i00, i01, i02) = (d * f - e * e, cc * e - b * f, b * e - cc * d);
    let det = a * i00 + b * i01 + cc * i02;
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let inv = 1.0 / det;
    let (i11, i12, i22) = (a * f - cc * cc, b * cc - a * e, a * d - b * b);
    Some(Matrix3::new(i00, i01, i02, i01, i11, i12, i02, i12, i22) * inv)
}

/// Sums of one chunk of pairs: normal equations and residual statistics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Normal {
    /// `sum J^T W J` (6x6, rotation first).
    pub h: Matrix6<f64>,
    /// `sum J^T W r`.
    pub b: Vector6<f64>,
    /// Sum of squared Euclidean pair distances of the inliers, metres squared.
    pub sse_m2: f64,
    /// Number of inlier pairs.
    pub inliers: usize,
    /// Sum of the transformed inlier source points (for the degeneracy scaling).
    pub point_sum: Vector3<f64>,
    /// Sum of their squared norms.
    pub point_sq_sum: f64,
}

impl Default for Normal {
    fn default() -> Self {
        Self {
            h: Matrix6::zeros(),
            b: Vector6::zeros(),
            sse_m2: 0.0,
            inliers: 0,
            point_sum: Vector3::zeros(),
            point_sq_sum: 0.0,
        }
    }
}

impl Normal {
    /// Merges another chunk's sums.
    pub fn merge(&mut self, o: &Normal) {
        self.h += o.h;
        self.b += o.b;
        self.sse_m2 += o.sse_m2;
        self.inliers += o.inliers;
        self.point_sum += o.point_sum;
        self.point_sq_sum += o.point_sq_sum;
    }

    /// Records an inlier's statistics (not its equations).
    #[inline]
    pub fn count(&mut self, p_moved: &Vector3<f64>, d2: f64) {
        self.inliers += 1;
        self.sse_m2 += d2;
        self.point_sum += p_moved;
        self.point_sq_sum += p_moved.norm_squared();
    }

    /// Point-to-point: residual `e = p' - p`, weight `w`.
    #[inline]
    pub fn add_point(&mut self, p_moved: &Vector3<f64>, e: &Vector3<f64>, w: f64) {
        let (x, y, z) = (p_moved.x, p_moved.y, p_moved.z);
        // A = -[p']x; J = [A | I]; J^T J = [[A^T A, A^T], [A, I]], J^T e = [A^T e; e].
        // A^T = [p']x, A^T A = [p']x^T [p']x = |p'|^2 I - p' p'^T.
        let n2 = x * x + y * y + z * z;
        let h = &mut self.h;
        h[(0, 0)] += w * (n2 - x * x);
        h[(1, 1)] += w * (n2 - y * y);
        h[(2, 2)] += w * (n2 - z * z);
        h[(0, 1)] -= w * x * y;
        h[(0, 2)] -= w * x * z;
        h[(1, 2)] -= w * y * z;
        // Upper-right block A^T = [p']x = [[0,-z,y],[z,0,-x],[-y,x,0]].
        h[(0, 4)] -= w * z;
        h[(0, 5)] += w * y;
        h[(1, 3)] += w * z;
        h[(1, 5)] -= w * x;
        h[(2, 3)] -= w * y;
        h[(2, 4)] += w * x;
        h[(3, 3)] += w;
        h[(4, 4)] += w;
        h[(5, 5)] += w;
        let c = p_moved.cross(e); // [p']x e
        self.b[0] += w * c.x;
        self.b[1] += w * c.y;
        self.b[2] += w * c.z;
        self.b[3] += w * e.x;
        self.b[4] += w * e.y;
        self.b[5] += w * e.z;
    }

    /// Point-to-plane: residual `r = n . (p' - p)`, `J = [p' x n ; n]`.
    #[inline]
    pub fn add_plane(&mut self, p_moved: &Vector3<f64>, n: &Vector3<f64>, r: f64, w: f64) {
        let c = p_moved.cross(n);
        let j = Vector6::new(c.x, c.y, c.z, n.x, n.y, n.z);
        for col in 0..6 {
            let wj = w * j[col];
            for row in 0..=col {
                self.h[(row, col)] += j[row] * wj;
            }
        }
        self.b += j * (w * r);
    }

    /// Plane-to-plane (GICP): residual `e = p' - p`, information `m` (3x3, symmetric; only
    /// its upper triangle is read).
    #[inline]
    pub fn add_mahalanobis(&mut self, p_moved: &Vector3<f64>, e: &Vector3<f64>, m: &Matrix3<f64>, w: f64) {
        // J = [A | I] with A = -[p']x, so J^T M J = [[A^T M A, A^T M], [M A, M]] and
        // J^T M e = [A^T M e; M e]. Written out on the skew structure (A v = v x p',
        // A^T v = p' x v), which skips the multiplications by A's zeros.
        let (x, y, z) = (p_moved.x, p_moved.y, p_moved.z);
        let (m00, m01, m02, m11, m12, m22) = (m[(0, 0)], m[(0, 1)], m[(0, 2)], m[(1, 1)], m[(1, 2)], m[(2, 2)]);
        // Columns of M A: M (e_j x p'), with e_x x p' = (0, -z, y), e_y x p' = (z, 0, -x),
        // e_z x p' = (-y, x, 0).
        let ma0 = Vector3::new(m02 * y - m01 * z, m12 * y - m11 * z, m22 * y - m12 * z);
        let ma1 = Vector3::new(m00 * z - m02 * x, m01 * z - m12 * x, m02 * z - m22 * x);
        let ma2 = Vector3::new(m01 * x - m00 * y, m11 * x - m01 * y, m12 * x - m02 * y);
        // A^T M A column j = p' x (M A)_j (upper triangle only).
        let c0 = p_moved.cross(&ma0);
        let c1 = p_moved.cross(&ma1);
        let c2 = p_moved.cross(&ma2);
        let h = &mut self.h;
        h[(0, 0)] += w * c0.x;
        h[(0, 1)] += w * c1.x;
        h[(1, 1)] += w * c1.y;
        h[(0, 2)] += w * c2.x;
        h[(1, 2)] += w * c2.y;
        h[(2, 2)] += w * c2.z;
        // Upper-right block A^T M = (M A)^T: row r is column r of M A.
        for (r, col) in [ma0, ma1, ma2].iter().enumerate() {
            h[(r, 3)] += w * col.x;
            h[(r, 4)] += w * col.y;
            h[(r, 5)] += w * col.z;
        }
        h[(3, 3)] += w * m00;
        h[(3, 4)] += w * m01;
        h[(4, 4)] += w * m11;
        h[(3, 5)] += w * m02;
        h[(4, 5)] += w * m12;
        h[(5, 5)] += w * m22;
        let me = Vector3::new(
            m00 * e.x + m01 * e.y + m02 * e.z,
            m01 * e.x + m11 * e.y + m12 * e.z,
            m02 * e.x + m12 * e.y + m22 * e.z,
        );
        let ate = p_moved.cross(&me);
        self.b[0] += w * ate.x;
        self.b[1] += w * ate.y;
        self.b[2] += w * ate.z;
        self.b[3] += w * me.x;
        self.b[4] += w * me.y;
        self.b[5] += w * me.z;
    }

    /// The full symmetric `H` (only the upper triangle is accumulated).
    pub fn symmetric_h(&self) -> Matrix6<f64> {
        let mut h = self.h;
        for c in 0..6 {
            for r in (c + 1)..6 {
                h[(r, c)] = h[(c, r)];
            }
        }
        h
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3x6, Rotation3};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_vector(rng: &mut ChaCha8Rng, scale: f64) -> Vector3<f64> {
        Vector3::new(rng.random_range(-scale..scale), rng.random_range(-scale..scale), rng.random_range(-scale..scale))
    }

    /// A random symmetric positive definite matrix.
    fn random_spd(rng: &mut ChaCha8Rng) -> Matrix3<f64> {
        let a = Matrix3::from_fn(|_, _| rng.random_range(-1.0..1.0));
        a * a.transpose() + Matrix3::identity() * 1e-2
    }

    #[test]
    fn mahalanobis_terms_equal_the_explicit_jacobian_products() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..200 {
            let (p, e) = (random_vector(&mut rng, 30.0), random_vector(&mut rng, 0.5));
            let m = random_spd(&mut rng);
            let w = rng.random_range(0.1..2.0);
            let mut fast = Normal::default();
            fast.add_mahalanobis(&p, &e, &m, w);
            // J = [-[p]x | I], H = w J^T M J, b = w J^T M e.
            let mut j = Matrix3x6::zeros();
            j.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-p.cross_matrix()));
            j.fixed_view_mut::<3, 3>(0, 3).copy_from(&Matrix3::identity());
            let h = j.transpose() * m * j * w;
            let b = j.transpose() * m * e * w;
            let scale = h.abs().max();
            assert!((fast.symmetric_h() - h).abs().max() < 1e-12 * scale, "{} vs {h}", fast.symmetric_h());
            assert!((fast.b - b).abs().max() < 1e-12 * scale);
        }
    }

    #[test]
    fn combined_information_is_the_inverse_of_the_rotated_sum() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        for _ in 0..200 {
            let r = *Rotation3::new(random_vector(&mut rng, 3.0)).matrix();
            let (cs, ct) = (random_spd(&mut rng).cast::<f32>(), random_spd(&mut rng).cast::<f32>());
            let m = combined_information(&r, &cs, &ct).unwrap();
            let c = ct.cast::<f64>() + r * cs.cast::<f64>() * r.transpose();
            assert!((m * c - Matrix3::identity()).abs().max() < 1e-9, "{}", m * c);
            assert_eq!(m, m.transpose());
        }
        // A singular sum has no information.
        let zero = Matrix3::<f32>::zeros();
        assert!(combined_information(&Matrix3::identity(), &zero, &zero).is_none());
        let nan = Matrix3::<f32>::from_element(f32::NAN);
        assert!(combined_information(&Matrix3::identity(), &nan, &zero).is_none());
    }
}
