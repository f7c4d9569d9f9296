//! AVX-512F batch of [`crate::covariance::regularise`]: eight covariances per step in f64,
//! the same operations in the same order as the scalar functions (smallest eigenvalue by
//! Newton's method with per-lane stopping, eigenvector from cross products, then the
//! plane-to-plane regularisation), so the results are bit for bit the scalar ones. Lanes whose
//! eigenvector needs the scalar code's rare fallback (no usable cross product) take the scalar
//! path.

use std::arch::x86_64::*;

use nalgebra::{Matrix3, Vector3};

use crate::covariance::{GICP_EPSILON, regularise};

/// Most Newton steps, as in `slam_cloud::eigen3::smallest_symmetric_eigenvalue`.
const NEWTON_STEPS: usize = 24;

/// One f64 lane array per entry of eight symmetric 3x3 matrices.
struct Lanes {
    xx: __m512d,
    yy: __m512d,
    zz: __m512d,
    xy: __m512d,
    xz: __m512d,
    yz: __m512d,
}

/// Writes `regularise(raw[i])` into `covs[i]` and `normals[i]` for every `i` (the three slices
/// have the same length; extra output slots are left as they are).
///
/// # Safety
/// The CPU must support AVX-512F.
#[target_feature(enable = "avx512f")]
pub(crate) unsafe fn regularise_into(raw: &[Matrix3<f32>], covs: &mut [Matrix3<f32>], normals: &mut [Vector3<f32>]) {
    for ((batch, cov_out), normal_out) in raw.chunks(8).zip(covs.chunks_mut(8)).zip(normals.chunks_mut(8)) {
        let Some(first) = batch.first() else { continue };
        let mut entries = [[0.0f64; 8]; 6];
        for lane in 0..8 {
            // Short batches repeat their first matrix in the unused lanes.
            let c = batch.get(lane).unwrap_or(first);
            let values = [c[(0, 0)], c[(1, 1)], c[(2, 2)], c[(0, 1)], c[(0, 2)], c[(1, 2)]];
            for (entry, value) in entries.iter_mut().zip(values) {
                entry[lane] = f64::from(value);
            }
        }
        // SAFETY: each entry array holds 8 f64.
        let m = unsafe {
            let load = |e: &[f64; 8]| _mm512_loadu_pd(e.as_ptr());
            Lanes {
                xx: load(&entries[0]),
                yy: load(&entries[1]),
                zz: load(&entries[2]),
                xy: load(&entries[3]),
                xz: load(&entries[4]),
                yz: load(&entries[5]),
            }
        };
        let lambda = smallest_eigenvalue(&m);
        let (normal, usable) = eigenvector(&m, lambda);
        let (cov, n) = plane_to_plane(normal);
        let mut cov_lanes = [[0.0f32; 8]; 6];
        let mut n_lanes = [[0.0f32; 8]; 3];
        // SAFETY: each lane array holds 8 f32.
        unsafe {
            for (dst, v) in cov_lanes.iter_mut().zip(cov) {
                _mm256_storeu_ps(dst.as_mut_ptr(), _mm512_cvtpd_ps(v));
            }
            for (dst, v) in n_lanes.iter_mut().zip(n) {
                _mm256_storeu_ps(dst.as_mut_ptr(), _mm512_cvtpd_ps(v));
            }
        }
        for (lane, ((c, out_c), out_n)) in batch.iter().zip(cov_out.iter_mut()).zip(normal_out.iter_mut()).enumerate() {
            if usable & (1 << lane) == 0 {
                (*out_c, *out_n) = regularise(c);
                continue;
            }
            let at = |e: &[f32; 8]| e[lane];
            let [cxx, cyy, czz, cxy, cxz, cyz] = cov_lanes.each_ref().map(at);
            *out_c = Matrix3::new(cxx, cxy, cxz, cxy, cyy, cyz, cxz, cyz, czz);
            let [nx, ny, nz] = n_lanes.each_ref().map(at);
            *out_n = Vector3::new(nx, ny, nz);
        }
    }
}

/// `x * x + y * y + z * z`, summed left to right.
#[target_feature(enable = "avx512f")]
#[inline]
fn norm_squared(x: __m512d, y: __m512d, z: __m512d) -> __m512d {
    _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(x, x), _mm512_mul_pd(y, y)), _mm512_mul_pd(z, z))
}

/// `|v|` (sign bit cleared).
#[target_feature(enable = "avx512f")]
#[inline]
fn abs(v: __m512d) -> __m512d {
    _mm512_castsi512_pd(_mm512_andnot_si512(_mm512_set1_epi64(i64::MIN), _mm512_castpd_si512(v)))
}

/// `-v` (sign bit flipped).
#[target_feature(enable = "avx512f")]
#[inline]
fn neg(v: __m512d) -> __m512d {
    _mm512_castsi512_pd(_mm512_xor_si512(_mm512_set1_epi64(i64::MIN), _mm512_castpd_si512(v)))
}

/// The lanes of `slam_cloud::eigen3::smallest_symmetric_eigenvalue`.
#[target_feature(enable = "avx512f")]
#[inline]
fn smallest_eigenvalue(m: &Lanes) -> __m512d {
    let set = _mm512_set1_pd;
    let p1 = norm_squared(m.xy, m.xz, m.yz);
    let scale = _mm512_add_pd(_mm512_add_pd(abs(m.xx), abs(m.yy)), abs(m.zz));
    let diagonal = _mm512_cmp_pd_mask::<_CMP_LE_OQ>(p1, _mm512_mul_pd(set(f64::EPSILON), _mm512_mul_pd(scale, scale)));
    let diagonal_min = _mm512_min_pd(_mm512_min_pd(m.xx, m.yy), m.zz);
    let q = _mm512_div_pd(_mm512_add_pd(_mm512_add_pd(m.xx, m.yy), m.zz), set(3.0));
    let (a, b, d) = (_mm512_sub_pd(m.xx, q), _mm512_sub_pd(m.yy, q), _mm512_sub_pd(m.zz, q));
    let p = _mm512_sqrt_pd(_mm512_div_pd(_mm512_add_pd(norm_squared(a, b, d), _mm512_mul_pd(set(2.0), p1)), set(6.0)));
    let t1 = _mm512_mul_pd(a, _mm512_sub_pd(_mm512_mul_pd(b, d), _mm512_mul_pd(m.yz, m.yz)));
    let t2 = _mm512_mul_pd(m.xy, _mm512_sub_pd(_mm512_mul_pd(m.xy, d), _mm512_mul_pd(m.yz, m.xz)));
    let t3 = _mm512_mul_pd(m.xz, _mm512_sub_pd(_mm512_mul_pd(m.xy, m.yz), _mm512_mul_pd(b, m.xz)));
    let det = _mm512_add_pd(_mm512_sub_pd(t1, t2), t3);
    let two_p = _mm512_mul_pd(set(2.0), p);
    let r = _mm512_div_pd(det, _mm512_mul_pd(_mm512_mul_pd(two_p, p), p));
    let r = _mm512_max_pd(_mm512_min_pd(r, set(1.0)), set(-1.0));
    let from_zero = _mm512_max_pd(_mm512_div_pd(neg(q), two_p), set(-1.0));
    let q_non_negative = _mm512_cmp_pd_mask::<_CMP_GE_OQ>(q, _mm512_setzero_pd());
    let mut t = _mm512_mask_blend_pd(q_non_negative, set(-1.0), from_zero);
    let mut active: __mmask8 = !diagonal;
    for _ in 0..NEWTON_STEPS {
        if active == 0 {
            break;
        }
        let slope = _mm512_sub_pd(_mm512_mul_pd(_mm512_mul_pd(set(12.0), t), t), set(3.0));
        // A lane stops before its step where the slope is not positive (NaN steps on, as in
        // the scalar loop).
        active &= _mm512_cmp_pd_mask::<_CMP_NLE_UQ>(slope, _mm512_setzero_pd());
        let cubic = _mm512_mul_pd(_mm512_mul_pd(_mm512_mul_pd(set(4.0), t), t), t);
        let step = _mm512_div_pd(_mm512_sub_pd(_mm512_sub_pd(cubic, _mm512_mul_pd(set(3.0), t)), r), slope);
        t = _mm512_mask_mov_pd(t, active, _mm512_min_pd(_mm512_sub_pd(t, step), set(-0.5)));
        active &= _mm512_cmp_pd_mask::<_CMP_NLT_UQ>(abs(step), set(1e-12));
    }
    let lambda = _mm512_add_pd(q, _mm512_mul_pd(two_p, t));
    _mm512_mask_blend_pd(diagonal, lambda, diagonal_min)
}

/// The lanes of `slam_cloud::eigen3::symmetric_eigenvector` (its main case) and the mask of
/// the lanes where that case applies (a positive, finite cross product norm).
#[target_feature(enable = "avx512f")]
#[inline]
fn eigenvector(m: &Lanes, lambda: __m512d) -> ([__m512d; 3], __mmask8) {
    let (a, b, d) = (_mm512_sub_pd(m.xx, lambda), _mm512_sub_pd(m.yy, lambda), _mm512_sub_pd(m.zz, lambda));
    let (xy, xz, yz) = (m.xy, m.xz, m.yz);
    let cross = |u: [__m512d; 3], v: [__m512d; 3]| {
        [
            _mm512_sub_pd(_mm512_mul_pd(u[1], v[2]), _mm512_mul_pd(u[2], v[1])),
            _mm512_sub_pd(_mm512_mul_pd(u[2], v[0]), _mm512_mul_pd(u[0], v[2])),
            _mm512_sub_pd(_mm512_mul_pd(u[0], v[1]), _mm512_mul_pd(u[1], v[0])),
        ]
    };
    let (r0, r1, r2) = ([a, xy, xz], [xy, b, yz], [xz, yz, d]);
    let (c01, c02, c12) = (cross(r0, r1), cross(r0, r2), cross(r1, r2));
    let norm = |c: [__m512d; 3]| norm_squared(c[0], c[1], c[2]);
    let (n01, n02, n12) = (norm(c01), norm(c02), norm(c12));
    let pick01 = _mm512_cmp_pd_mask::<_CMP_GE_OQ>(n01, n02) & _mm512_cmp_pd_mask::<_CMP_GE_OQ>(n01, n12);
    let pick02 = !pick01 & _mm512_cmp_pd_mask::<_CMP_GE_OQ>(n02, n12);
    let choose = |x01: __m512d, x02: __m512d, x12: __m512d| {
        _mm512_mask_blend_pd(pick01, _mm512_mask_blend_pd(pick02, x12, x02), x01)
    };
    let best = [choose(c01[0], c02[0], c12[0]), choose(c01[1], c02[1], c12[1]), choose(c01[2], c02[2], c12[2])];
    let best_norm = choose(n01, n02, n12);
    let usable = _mm512_cmp_pd_mask::<_CMP_GT_OQ>(best_norm, _mm512_setzero_pd())
        & _mm512_cmp_pd_mask::<_CMP_LT_OQ>(best_norm, _mm512_set1_pd(f64::INFINITY));
    let length = _mm512_sqrt_pd(best_norm);
    (best.map(|c| _mm512_div_pd(c, length)), usable)
}

/// `regularise`'s last steps: the unit normal (the z axis where it is not finite or shorter than
/// 0.5) and `I - (1 - eps) n n^T` as (xx, yy, zz, xy, xz, yz), with the normal.
#[target_feature(enable = "avx512f")]
#[inline]
fn plane_to_plane(n: [__m512d; 3]) -> ([__m512d; 6], [__m512d; 3]) {
    let set = _mm512_set1_pd;
    let finite = n.iter().fold(0xffu8, |m, &c| m & _mm512_cmp_pd_mask::<_CMP_LT_OQ>(abs(c), set(f64::INFINITY)));
    let length = _mm512_sqrt_pd(norm_squared(n[0], n[1], n[2]));
    let keep = finite & _mm512_cmp_pd_mask::<_CMP_GT_OQ>(length, set(0.5));
    let unit = n.map(|c| _mm512_div_pd(c, length));
    let zero = _mm512_setzero_pd();
    let [x, y, z] = [
        _mm512_mask_blend_pd(keep, zero, unit[0]),
        _mm512_mask_blend_pd(keep, zero, unit[1]),
        _mm512_mask_blend_pd(keep, set(1.0), unit[2]),
    ];
    let s = set(1.0 - f64::from(GICP_EPSILON));
    let outer = |u: __m512d, v: __m512d| _mm512_mul_pd(_mm512_mul_pd(u, v), s);
    let one = set(1.0);
    let cov = [
        _mm512_sub_pd(one, outer(x, x)),
        _mm512_sub_pd(one, outer(y, y)),
        _mm512_sub_pd(one, outer(z, z)),
        _mm512_sub_pd(zero, outer(x, y)),
        _mm512_sub_pd(zero, outer(x, z)),
        _mm512_sub_pd(zero, outer(y, z)),
    ];
    (cov, [x, y, z])
}
