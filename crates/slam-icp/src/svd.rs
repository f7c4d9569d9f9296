//! Closed-form rigid alignment of point pairs: centroids, correlation matrix, SVD.
//!
//! Minimises `sum w_i ||p_i - (R q_i + T)||^2` over rotations `R` and translations `T`:
//! `H = sum w_i (q_i - Cq)(p_i - Cp)^T = U S V^T`, `R = V diag(1, 1, d) U^T` with
//! `d = sign(det(V U^T))` (guards the reflection case of planar or noisy configurations),
//! `T = Cp - R Cq`.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// Weighted first and second moments of point pairs, reducible in any fixed order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairMoments {
    /// Sum of weights.
    pub weight_sum: f64,
    /// Weighted sum of source points `q`.
    pub source_sum: Vector3<f64>,
    /// Weighted sum of target points `p`.
    pub target_sum: Vector3<f64>,
    /// Weighted sum of `q p^T`.
    pub cross_sum: Matrix3<f64>,
}

impl Default for PairMoments {
    fn default() -> Self {
        Self {
            weight_sum: 0.0,
            source_sum: Vector3::zeros(),
            target_sum: Vector3::zeros(),
            cross_sum: Matrix3::zeros(),
        }
    }
}

impl PairMoments {
    /// Adds the pair (target `p`, source `q`) with weight `w`.
    #[inline]
    pub fn add(&mut self, p: &Vector3<f64>, q: &Vector3<f64>, w: f64) {
        self.weight_sum += w;
        self.source_sum += q * w;
        self.target_sum += p * w;
        self.cross_sum += (q * w) * p.transpose();
    }

    /// Merges another accumulator into this one.
    pub fn merge(&mut self, other: &PairMoments) {
        self.weight_sum += other.weight_sum;
        self.source_sum += other.source_sum;
        self.target_sum += other.target_sum;
        self.cross_sum += other.cross_sum;
    }

    /// The optimal `T_target_source`, or `None` when the total weight is zero.
    pub fn solve(&self) -> Option<Isometry3<f64>> {
        if self.weight_sum <= 0.0 || !self.weight_sum.is_finite() {
            return None;
        }
        let cq = self.source_sum / self.weight_sum;
        let cp = self.target_sum / self.weight_sum;
        let h = self.cross_sum - (cq * self.weight_sum) * cp.transpose();
        rotation_from_correlation(&h).map(|r| {
            let t = cp - r * cq;
            Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_rotation_matrix(&r))
        })
    }
}

/// The proper rotation `R` maximising `trace(R H)` for `H = sum q p^T` (centred).
pub fn rotation_from_correlation(h: &Matrix3<f64>) -> Option<Rotation3<f64>> {
    if !h.iter().all(|v| v.is_finite()) {
        return None;
    }
    let svd = h.svd(true, true);
    let u = svd.u?;
    let v_t = svd.v_t?;
    let v = v_t.transpose();
    let mut r = v * u.transpose();
    if r.determinant() < 0.0 {
        // Reflection: flip the axis of the smallest singular value (nalgebra sorts them
        // in decreasing order, so it is the last column of V).
        let mut d = Matrix3::identity();
        d[(2, 2)] = -1.0;
        r = v * d * u.transpose();
    }
    Some(Rotation3::from_matrix_unchecked(r))
}

/// Aligns `source` onto `target` (same length, pairwise correspondences), unit weights.
/// Returns `None` for empty or mismatched input.
pub fn align_pairs(target: &[Point3<f64>], source: &[Point3<f64>]) -> Option<Isometry3<f64>> {
    if target.len() != source.len() || target.is_empty() {
        return None;
    }
    let mut m = PairMoments::default();
    for (p, q) in target.iter().zip(source) {
        m.add(&p.coords, &q.coords, 1.0);
    }
    m.solve()
}
