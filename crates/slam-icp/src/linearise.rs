//! Per-pair linearisation of the three Gauss-Newton error models and the reduction type.
//!
//! The pose is perturbed on the left, in the target frame: `T <- (exp(w), v) * T`, so a
//! transformed source point `p' = T q` moves by `w x p' + v` and the Jacobian of `p'` is
//! `[-[p']x | I]`.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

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

    /// Plane-to-plane (GICP): residual `e = p' - p`, information `m` (3x3, symmetric).
    #[inline]
    pub fn add_mahalanobis(&mut self, p_moved: &Vector3<f64>, e: &Vector3<f64>, m: &Matrix3<f64>, w: f64) {
        // J = [A | I] with A = -[p']x.  J^T M J = [[A^T M A, A^T M], [M A, M]].
        let a = -p_moved.cross_matrix();
        let ma = m * a;
        let atma = a.transpose() * ma;
        let atm = a.transpose() * m;
        for c in 0..3 {
            for r in 0..=c {
                self.h[(r, c)] += w * atma[(r, c)];
                self.h[(r + 3, c + 3)] += w * m[(r, c)];
            }
            for r in 0..3 {
                self.h[(r, c + 3)] += w * atm[(r, c)];
            }
        }
        let me = m * e;
        let ate = a.transpose() * me;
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
