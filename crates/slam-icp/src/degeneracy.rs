//! Degeneracy analysis of the 6x6 information matrix at the solution.
//!
//! The information `H = J^T W J` is expressed about the origin of the target frame with
//! rotation in radians and translation in metres. To compare the six directions fairly it
//! is moved to the centroid `c` of the inlier points (`[w; v] = G [w; v_c]`, `G = [[I, 0],
//! [[c]x, I]]`) and the rotation is scaled by the RMS radius `L` of the points about `c`
//! (one radian of rotation moves points by about `L` metres). The ratio of the smallest to
//! the largest eigenvalue of that matrix is 0 for unconstrained directions (a plane: two
//! in-plane translations and the in-plane rotation; a corridor: the translation along it).

use nalgebra::{Matrix3, Matrix6, SymmetricEigen, Vector3, Vector6};

/// Eigenvalues (ascending) of the centred, scaled information and their min/max ratio.
pub fn analyse(h: &Matrix6<f64>, centroid: &Vector3<f64>, rms_radius_m: f64) -> (Vector6<f64>, f64) {
    let mut g = Matrix6::<f64>::identity();
    let cx = centroid.cross_matrix();
    g.fixed_view_mut::<3, 3>(3, 0).copy_from(&cx);
    let l = if rms_radius_m > 1e-9 { rms_radius_m } else { 1.0 };
    let mut s = Matrix6::<f64>::identity();
    s.fixed_view_mut::<3, 3>(0, 0).copy_from(&(Matrix3::identity() / l));
    let m = s * g.transpose() * h * g * s;
    let m = (m + m.transpose()) * 0.5;
    if !m.iter().all(|v| v.is_finite()) {
        return (Vector6::zeros(), 0.0);
    }
    let eig = SymmetricEigen::new(m);
    let mut ev: Vec<f64> = eig.eigenvalues.iter().copied().collect();
    ev.sort_by(|a, b| a.total_cmp(b));
    let values = Vector6::from_iterator(ev.iter().copied());
    let max = values[5];
    let ratio = if max > 0.0 { (values[0] / max).max(0.0) } else { 0.0 };
    (values, ratio)
}
