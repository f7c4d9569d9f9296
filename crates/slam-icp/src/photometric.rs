//! Intensity and its gradient along a target's surface: the photometric term of coloured
//! registration (after Park, Zhou and Koltun, "Colored Point Cloud Registration Revisited",
//! 2017), which constrains sliding along a textured plane that the geometry alone leaves
//! free.
//!
//! A target point `p` with normal `n` gets the intensity gradient `g` (perpendicular to `n`)
//! of the linear model `I(x) = I(p) + g . (x - p)` fitted by least squares to its listed
//! neighbours projected onto its tangent plane. A moved source point `q'` paired with `p` has
//! the residual `r = I(p) + g . (q' - p) - I(q)`.

use nalgebra::{Matrix3, Point3, Vector3};

use crate::neighbourhoods::Neighbourhoods;

/// Intensity of an RGB colour: the mean of its channels, 0..1.
pub fn intensity(rgb: [u8; 3]) -> f32 {
    (f32::from(rgb[0]) + f32::from(rgb[1]) + f32::from(rgb[2])) * (1.0 / 765.0)
}

/// Intensity gradient of every point along its tangent plane, from its neighbour list:
/// zero where the neighbours do not span the plane.
pub fn intensity_gradients(
    points: &[Point3<f32>],
    normals: &[Vector3<f32>],
    intensities: &[f32],
    hoods: &Neighbourhoods,
) -> Vec<Vector3<f32>> {
    use rayon::prelude::*;
    (0..points.len())
        .into_par_iter()
        .with_min_len(1024)
        .map(|i| gradient_at(i, points, normals, intensities, hoods).unwrap_or_else(Vector3::zeros))
        .collect()
}

fn gradient_at(
    i: usize,
    points: &[Point3<f32>],
    normals: &[Vector3<f32>],
    intensities: &[f32],
    hoods: &Neighbourhoods,
) -> Option<Vector3<f32>> {
    let k = hoods.k;
    let list = hoods.indices.get(i * k..(i + 1) * k)?;
    let p = points.get(i)?.coords.cast::<f64>();
    let n = normals.get(i)?.cast::<f64>();
    let ip = f64::from(*intensities.get(i)?);
    let mut a = Matrix3::<f64>::zeros();
    let mut b = Vector3::<f64>::zeros();
    let mut used = 0;
    for &j in list {
        let j = j as usize;
        if j == i {
            continue;
        }
        let (Some(q), Some(iq)) = (points.get(j), intensities.get(j)) else { continue };
        let d = q.coords.cast::<f64>() - p;
        let t = d - n * n.dot(&d);
        a += t * t.transpose();
        b += t * (f64::from(*iq) - ip);
        used += 1;
    }
    if used < 3 {
        return None;
    }
    // The tangent vectors leave `n` out of `a`'s range; adding `n n^T` makes it invertible
    // without changing the solution, which stays perpendicular to `n` (so does `b`).
    let scale = a.trace();
    if scale.is_nan() || scale <= 0.0 {
        return None;
    }
    let g = (a + n * n.transpose() * scale).try_inverse()? * b;
    let g = g - n * n.dot(&g);
    g.iter().all(|v| v.is_finite()).then(|| g.cast::<f32>())
}

/// What the photometric term reads: the source's intensities, the target's intensities and
/// gradients.
#[derive(Debug, Clone, Copy)]
pub struct PhotometricInputs<'a> {
    /// Source intensities.
    pub source: &'a [f32],
    /// Target intensities.
    pub target: &'a [f32],
    /// Target intensity gradients.
    pub gradients: &'a [Vector3<f32>],
}

impl PhotometricInputs<'_> {
    /// Intensity residual of source point `i` paired with target point `t`, the moved source
    /// point lying at `offset` from the target point, and the gradient it is linearised with
    /// (`None` for indices outside the arrays).
    #[inline]
    pub fn residual(&self, i: usize, t: usize, offset: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
        let (iq, ip, g) = (self.source.get(i)?, self.target.get(t)?, self.gradients.get(t)?);
        let g = g.cast::<f64>();
        Some((f64::from(*ip) + g.dot(offset) - f64::from(*iq), g))
    }
}

/// The Huber kernel of one iteration: `huber` times the residuals' spread (`1.2533 x` the mean
/// of `abs_sum` over `count` residuals); none for `huber = 0` or no residuals.
pub fn iteration_kernel(huber: f64, abs_sum: f64, count: usize) -> crate::RobustKernel {
    if huber > 0.0 && count > 0 && abs_sum > 0.0 {
        crate::RobustKernel::Huber(huber * 1.2533 * abs_sum / count as f64)
    } else {
        crate::RobustKernel::None
    }
}
