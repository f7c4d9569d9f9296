//! Anderson acceleration of the ICP fixed-point iteration.
//!
//! One ICP iteration is a map `u -> G(u)` of the pose parameters `u` (rotation vector,
//! translation). Point-to-point ICP converges only linearly along narrow valleys; Anderson
//! acceleration extrapolates from the last few `(G(u), G(u) - u)` pairs to the point where
//! the fixed-point residual `G(u) - u` would vanish, in the manner of Zhang et al., "Fast
//! and Robust Iterative Closest Point" (2021). The caller keeps the safeguard: it accepts an
//! extrapolated pose only when its nearest-neighbour energy does not exceed the last
//! accepted one, and otherwise falls back to the plain step and [`Anderson::reset`]s.

use nalgebra::{Isometry3, Matrix5, Translation3, UnitQuaternion, Vector3, Vector5, Vector6};

/// Largest history depth kept.
pub const MAX_DEPTH: usize = 5;

/// History of the last fixed-point evaluations (no allocation).
#[derive(Debug, Clone)]
pub struct Anderson {
    depth: usize,
    /// Number of entries stored (at most `depth + 1`).
    len: usize,
    /// Index of the newest entry in the rings.
    newest: usize,
    g: [Vector6<f64>; MAX_DEPTH + 1],
    f: [Vector6<f64>; MAX_DEPTH + 1],
}

impl Anderson {
    /// Acceleration over the last `depth` differences (clamped to `1..=MAX_DEPTH`).
    pub fn new(depth: usize) -> Self {
        Self {
            depth: depth.clamp(1, MAX_DEPTH),
            len: 0,
            newest: 0,
            g: [Vector6::zeros(); MAX_DEPTH + 1],
            f: [Vector6::zeros(); MAX_DEPTH + 1],
        }
    }

    /// Forgets the history (after a rejected extrapolation or a new pyramid level).
    pub fn reset(&mut self) {
        self.len = 0;
    }

    /// Records `g = G(u)` for the iterate `u` and returns the next iterate: `g` itself
    /// until two evaluations are known, then the Anderson extrapolation.
    pub fn step(&mut self, u: &Vector6<f64>, g: &Vector6<f64>) -> Vector6<f64> {
        let ring = self.depth + 1;
        self.newest = if self.len == 0 { 0 } else { (self.newest + 1) % ring };
        self.g[self.newest] = *g;
        self.f[self.newest] = g - u;
        self.len = (self.len + 1).min(ring);
        let m = self.len - 1;
        if m == 0 {
            return *g;
        }
        // Least squares min |f_k - dF theta| with dF_j = f_k - f_{k-j}: normal equations,
        // unused columns padded with the identity so that their theta is zero.
        let f_k = self.f[self.newest];
        let g_k = self.g[self.newest];
        let col = |j: usize| (self.newest + ring - j) % ring;
        let mut a = Matrix5::<f64>::identity();
        let mut rhs = Vector5::<f64>::zeros();
        let mut scale = 0.0f64;
        for r in 1..=m {
            let dr = f_k - self.f[col(r)];
            rhs[r - 1] = dr.dot(&f_k);
            for c in 1..=m {
                a[(r - 1, c - 1)] = dr.dot(&(f_k - self.f[col(c)]));
            }
            scale = scale.max(a[(r - 1, r - 1)]);
        }
        if !(scale.is_finite() && scale > 0.0) {
            return g_k;
        }
        for r in 0..m {
            a[(r, r)] += 1e-10 * scale;
        }
        let Some(theta) = a.cholesky().map(|ch| ch.solve(&rhs)) else { return g_k };
        let mut next = g_k;
        for j in 1..=m {
            next -= (g_k - self.g[col(j)]) * theta[j - 1];
        }
        if next.iter().all(|v| v.is_finite()) { next } else { g_k }
    }
}

/// Pose parameters: rotation vector (radians) then translation (metres).
pub fn to_params(t: &Isometry3<f64>) -> Vector6<f64> {
    let w = t.rotation.scaled_axis();
    let v = t.translation.vector;
    Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z)
}

/// Inverse of [`to_params`].
pub fn from_params(u: &Vector6<f64>) -> Isometry3<f64> {
    let rotation = UnitQuaternion::from_scaled_axis(Vector3::new(u[0], u[1], u[2]));
    Isometry3::from_parts(Translation3::new(u[3], u[4], u[5]), rotation)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On an affine contraction `G(u) = A u + c` the extrapolation over `depth >= 6`
    /// differences finds the fixed point far sooner than the plain iteration.
    #[test]
    fn solves_an_affine_fixed_point_faster_than_plain_iteration() {
        let a = nalgebra::Matrix6::<f64>::from_diagonal(&Vector6::new(0.95, 0.9, 0.5, 0.97, 0.2, 0.8));
        let c = Vector6::new(0.1, -0.2, 0.3, 0.05, 0.0, 0.4);
        let fixed = (nalgebra::Matrix6::identity() - a).try_inverse().map(|m| m * c).unwrap_or_default();
        let g = |u: &Vector6<f64>| a * u + c;
        let mut acc = Anderson::new(MAX_DEPTH);
        let (mut u_acc, mut u_plain) = (Vector6::zeros(), Vector6::zeros());
        for _ in 0..12 {
            u_acc = acc.step(&u_acc, &g(&u_acc));
            u_plain = g(&u_plain);
        }
        let (e_acc, e_plain) = ((u_acc - fixed).norm(), (u_plain - fixed).norm());
        assert!(e_acc < 1e-6, "accelerated error {e_acc}");
        assert!(e_plain > 0.1, "plain error {e_plain}");
    }

    #[test]
    fn params_round_trip() {
        let t = Isometry3::new(Vector3::new(0.3, -1.0, 2.0), Vector3::new(0.2, -0.1, 0.4));
        let back = from_params(&to_params(&t));
        assert!((back.to_homogeneous() - t.to_homogeneous()).norm() < 1e-12);
    }
}
