//! numpy <-> Rust conversions: point/colour/normal arrays, 8-bit images, float images and poses.
//!
//! Inputs are checked (dimensions, dtype, finiteness) with messages that name the argument;
//! any memory layout is accepted (C, Fortran, strided views). Outputs hand a Rust `Vec` to
//! numpy without copying it (`IntoPyArray`).

use nalgebra::{Isometry3, Matrix3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use numpy::ndarray::{Array1, Array2, Array3, ArrayView2, ArrayView3, Axis};
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayDescrMethods, PyArrayMethods, PyReadonlyArray2, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::PyAny;

use crate::error::invalid;

/// `numpy.asarray(obj)` unless `obj` already is an ndarray.
pub fn as_ndarray<'py>(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<Bound<'py, PyUntypedArray>> {
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        return Ok(a.clone());
    }
    let np = obj.py().import("numpy")?;
    let converted = np
        .call_method1("asarray", (obj,))
        .map_err(|e| invalid(format!("{what}: cannot be converted to a numpy array ({e})")))?;
    converted.cast_into::<PyUntypedArray>().map_err(|_| invalid(format!("{what}: numpy.asarray did not give an array")))
}

/// A shape as Python prints it: `(3, 2)`, `(5,)`.
pub fn shape_str(shape: &[usize]) -> String {
    match shape {
        [one] => format!("({one},)"),
        _ => format!("({})", shape.iter().map(usize::to_string).collect::<Vec<_>>().join(", ")),
    }
}

/// The dtype name of an array (`float32`, `uint8`, ...).
fn dtype_name(a: &Bound<'_, PyUntypedArray>) -> String {
    a.dtype().to_string()
}

fn check_n_by_3(a: &Bound<'_, PyUntypedArray>, what: &str) -> PyResult<usize> {
    let shape = a.shape();
    if shape.len() != 2 || shape[1] != 3 {
        return Err(invalid(format!("{what}: expected an array of shape (N, 3), got shape {}", shape_str(shape))));
    }
    Ok(shape[0])
}

/// Rows of an `(N, 3)` float array (float32 or float64, any layout) as `f32` triples; NaN or
/// infinite entries are rejected (naming the first bad row).
pub fn vec3_rows(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<[f32; 3]>> {
    let a = as_ndarray(obj, what)?;
    check_n_by_3(&a, what)?;
    let rows: Vec<[f32; 3]> = if let Ok(a32) = a.cast::<PyArray2<f32>>() {
        let ro = a32.readonly();
        ro.as_array().rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect()
    } else if let Ok(a64) = a.cast::<PyArray2<f64>>() {
        let ro = a64.readonly();
        ro.as_array().rows().into_iter().map(|r| [r[0] as f32, r[1] as f32, r[2] as f32]).collect()
    } else {
        return Err(invalid(format!("{what}: expected dtype float32 or float64, got {}", dtype_name(&a))));
    };
    if let Some(i) = rows.iter().position(|r| !r.iter().all(|v| v.is_finite())) {
        return Err(invalid(format!(
            "{what}: row {i} is not finite ({:?}); drop NaN/inf rows first (e.g. a[np.isfinite(a).all(axis=1)])",
            rows[i]
        )));
    }
    Ok(rows)
}

/// Positions from an `(N, 3)` float array (see [`vec3_rows`]).
pub fn points_from_array(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<Point3<f32>>> {
    Ok(vec3_rows(obj, what)?.into_iter().map(Point3::from).collect())
}

/// Normals from an `(N, 3)` float array (see [`vec3_rows`]).
pub fn vectors_from_array(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<Vector3<f32>>> {
    Ok(vec3_rows(obj, what)?.into_iter().map(Vector3::from).collect())
}

/// Colours from an `(N, 3)` array: uint8 (0..=255) or float in `[0, 1]` (Open3D style, scaled
/// by 255 and rounded).
pub fn colors_from_array(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<[u8; 3]>> {
    let a = as_ndarray(obj, what)?;
    check_n_by_3(&a, what)?;
    if let Ok(a8) = a.cast::<PyArray2<u8>>() {
        let ro = a8.readonly();
        return Ok(ro.as_array().rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect());
    }
    let unit: Vec<[f64; 3]> = if let Ok(a32) = a.cast::<PyArray2<f32>>() {
        let ro = a32.readonly();
        ro.as_array().rows().into_iter().map(|r| [r[0].into(), r[1].into(), r[2].into()]).collect()
    } else if let Ok(a64) = a.cast::<PyArray2<f64>>() {
        let ro = a64.readonly();
        ro.as_array().rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect()
    } else {
        return Err(invalid(format!(
            "{what}: expected dtype uint8 (0..255) or float32/float64 (0..1), got {}",
            dtype_name(&a)
        )));
    };
    if let Some(i) = unit.iter().position(|r| !r.iter().all(|v| (0.0..=1.0).contains(v))) {
        return Err(invalid(format!(
            "{what}: float colours must lie in [0, 1]; row {i} is {:?} (pass uint8 for 0..255)",
            unit[i]
        )));
    }
    Ok(unit.into_iter().map(|r| r.map(|v| (v * 255.0).round() as u8)).collect())
}

/// `(N, 3)` float32 array from `N` triples, handed over without a copy of the flat buffer.
pub fn rows_to_array<'py>(py: Python<'py>, rows: impl ExactSizeIterator<Item = [f32; 3]>) -> Bound<'py, PyArray2<f32>> {
    let n = rows.len();
    let mut flat = Vec::with_capacity(3 * n);
    for r in rows {
        flat.extend_from_slice(&r);
    }
    flat_to_array2(py, flat, n, 3)
}

/// `(N, 3)` uint8 array of colours.
pub fn colors_to_array<'py>(py: Python<'py>, colors: &[[u8; 3]]) -> Bound<'py, PyArray2<u8>> {
    let flat: Vec<u8> = colors.iter().flatten().copied().collect();
    flat_to_array2(py, flat, colors.len(), 3)
}

/// A row-major `rows x cols` buffer as a 2-D array (no copy).
pub fn flat_to_array2<T: numpy::Element>(
    py: Python<'_>,
    flat: Vec<T>,
    rows: usize,
    cols: usize,
) -> Bound<'_, PyArray2<T>> {
    match Array2::from_shape_vec((rows, cols), flat) {
        Ok(a) => a.into_pyarray(py),
        // Unreachable by construction (callers pass rows * cols values): an empty array, not a panic.
        Err(_) => PyArray2::zeros(py, [0, cols], false),
    }
}

/// A row-major `d0 x d1 x d2` buffer as a 3-D array (no copy).
pub fn flat_to_array3<T: numpy::Element>(py: Python<'_>, flat: Vec<T>, shape: [usize; 3]) -> Bound<'_, PyArray3<T>> {
    match Array3::from_shape_vec(shape, flat) {
        Ok(a) => a.into_pyarray(py),
        Err(_) => PyArray3::zeros(py, [0, shape[1], shape[2]], false),
    }
}

/// An 8-bit image from numpy: `(H, W)` grey or `(H, W, 3)` RGB.
pub enum ImageArg<'py> {
    /// A C-contiguous `(H, W)` uint8 array, read in place.
    GrayBorrowed(PyReadonlyArray2<'py, u8>),
    /// Grey pixels copied out of a non-contiguous `(H, W)` array, or the luma of an RGB image.
    GrayOwned {
        /// Row-major pixels.
        data: Vec<u8>,
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
    },
}

impl ImageArg<'_> {
    /// Width and height in pixels.
    pub fn size(&self) -> (u32, u32) {
        match self {
            Self::GrayBorrowed(a) => {
                let s = a.shape();
                (s[1] as u32, s[0] as u32)
            }
            Self::GrayOwned { width, height, .. } => (*width, *height),
        }
    }

    /// The grey pixels, row-major, `width * height` bytes.
    pub fn pixels(&self) -> &[u8] {
        match self {
            Self::GrayBorrowed(a) => a.as_slice().unwrap_or(&[]),
            Self::GrayOwned { data, .. } => data,
        }
    }
}

fn image_dims(shape: &[usize], what: &str) -> PyResult<(u32, u32)> {
    let (h, w) = (shape[0], shape[1]);
    if h == 0 || w == 0 || h > u32::MAX as usize || w > u32::MAX as usize {
        return Err(invalid(format!("{what}: image of {w}x{h} pixels; pass a non-empty image")));
    }
    Ok((w as u32, h as u32))
}

/// Reads a `(H, W)` or `(H, W, 3)` uint8 image. RGB is reduced to the same integer BT.601 luma the
/// matcher uses for RGB files, so results equal the CLI's on the same PNG.
pub fn image_arg<'py>(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<ImageArg<'py>> {
    let a = as_ndarray(obj, what)?;
    let shape = a.shape().to_vec();
    let grey = shape.len() == 2;
    let rgb = shape.len() == 3 && shape[2] == 3;
    if !grey && !rgb {
        return Err(invalid(format!("{what}: expected shape (H, W) grey or (H, W, 3) RGB, got {}", shape_str(&shape))));
    }
    if !a.dtype().is_equiv_to(&numpy::dtype::<u8>(a.py())) {
        return Err(invalid(format!(
            "{what}: expected dtype uint8, got {} (convert with np.clip(x, 0, 255).astype(np.uint8))",
            dtype_name(&a)
        )));
    }
    let (width, height) = image_dims(&shape, what)?;
    if grey {
        let g = a.cast::<PyArray2<u8>>().map_err(|e| invalid(format!("{what}: {e}")))?.readonly();
        if g.as_slice().is_ok() {
            return Ok(ImageArg::GrayBorrowed(g));
        }
        let data = g.as_array().iter().copied().collect();
        return Ok(ImageArg::GrayOwned { data, width, height });
    }
    let c = a.cast::<PyArray3<u8>>().map_err(|e| invalid(format!("{what}: {e}")))?.readonly();
    let view: ArrayView3<'_, u8> = c.as_array();
    let mut data = Vec::with_capacity(width as usize * height as usize);
    for row in view.outer_iter() {
        for px in row.outer_iter() {
            data.push(slam_disparity::input::luma([px[0], px[1], px[2]]));
        }
    }
    Ok(ImageArg::GrayOwned { data, width, height })
}

/// A `(H, W)` float image (float32 or float64, any layout) as row-major `f32`; NaN allowed.
pub fn float_image(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<(Vec<f32>, u32, u32)> {
    let a = as_ndarray(obj, what)?;
    let shape = a.shape().to_vec();
    if shape.len() != 2 {
        return Err(invalid(format!("{what}: expected a 2-D (H, W) array, got shape {}", shape_str(&shape))));
    }
    let (w, h) = image_dims(&shape, what)?;
    let data = if let Ok(a32) = a.cast::<PyArray2<f32>>() {
        a32.readonly().as_array().iter().copied().collect()
    } else if let Ok(a64) = a.cast::<PyArray2<f64>>() {
        a64.readonly().as_array().iter().map(|&v| v as f32).collect()
    } else {
        return Err(invalid(format!("{what}: expected dtype float32 or float64, got {}", dtype_name(&a))));
    };
    Ok((data, w, h))
}

/// A `(H, W)` bool mask as row-major flags.
pub fn bool_image(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<(Vec<bool>, u32, u32)> {
    let a = as_ndarray(obj, what)?;
    let shape = a.shape().to_vec();
    if shape.len() != 2 {
        return Err(invalid(format!("{what}: expected a 2-D (H, W) array, got shape {}", shape_str(&shape))));
    }
    let (w, h) = image_dims(&shape, what)?;
    let b = a
        .cast::<PyArray2<bool>>()
        .map_err(|_| invalid(format!("{what}: expected dtype bool, got {}", dtype_name(&a))))?
        .readonly();
    Ok((b.as_array().iter().copied().collect(), w, h))
}

/// An image as a numpy array: `(H, W)` for one channel, `(H, W, C)` otherwise (no copy).
pub fn image_to_array<T: numpy::Element>(
    py: Python<'_>,
    data: Vec<T>,
    width: u32,
    height: u32,
    channels: usize,
) -> Bound<'_, PyAny> {
    let (w, h) = (width as usize, height as usize);
    if channels == 1 {
        flat_to_array2(py, data, h, w).into_any()
    } else {
        flat_to_array3(py, data, [h, w, channels]).into_any()
    }
}

/// A rigid transform from a `(4, 4)` (last row `0 0 0 1`) or `(3, 4)` float array. The rotation
/// block must be a rotation (orthonormal within 1e-4, det +1); it is converted exactly like the
/// CLI's `--init` reader.
pub fn pose_from_view(m: ArrayView2<'_, f64>, what: &str) -> PyResult<Isometry3<f64>> {
    let shape = m.shape();
    if !((shape[0] == 4 || shape[0] == 3) && shape[1] == 4) {
        return Err(invalid(format!("{what}: expected a (4, 4) or (3, 4) matrix, got shape {}", shape_str(shape))));
    }
    if !m.iter().all(|v| v.is_finite()) {
        return Err(invalid(format!("{what}: matrix has NaN or infinite entries")));
    }
    if shape[0] == 4 {
        let last = [m[[3, 0]], m[[3, 1]], m[[3, 2]], m[[3, 3]]];
        if (last[0].abs() + last[1].abs() + last[2].abs() + (last[3] - 1.0).abs()) > 1e-9 {
            return Err(invalid(format!("{what}: last row must be [0, 0, 0, 1], got {last:?}")));
        }
    }
    let r = Matrix3::from_fn(|i, j| m[[i, j]]);
    let orth = (r.transpose() * r - Matrix3::identity()).abs().max();
    if orth > 1e-4 || (r.determinant() - 1.0).abs() > 1e-3 {
        return Err(invalid(format!(
            "{what}: the 3x3 block is not a rotation (|R^T R - I| = {orth:.2e}, det = {:.5}); pass a rigid transform",
            r.determinant()
        )));
    }
    // Closed form, then renormalised: the same steps as the CLI's `--init` reader (nalgebra's
    // iterative `from_matrix` can fail to terminate on exact identities).
    let rotation = UnitQuaternion::from_quaternion(
        *UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r)).quaternion(),
    );
    Ok(Isometry3::from_parts(Translation3::new(m[[0, 3]], m[[1, 3]], m[[2, 3]]), rotation))
}

/// A rigid transform from any `(4, 4)`/`(3, 4)` array-like (see [`pose_from_view`]).
pub fn pose_from_array(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Isometry3<f64>> {
    let a = float64_array(obj, what)?;
    if a.ndim() != 2 {
        return Err(invalid(format!("{what}: expected a (4, 4) or (3, 4) matrix, got shape {}", shape_str(a.shape()))));
    }
    let a2 = a.cast::<PyArray2<f64>>().map_err(|e| invalid(format!("{what}: {e}")))?.readonly();
    pose_from_view(a2.as_array(), what)
}

/// Poses from an `(N, 4, 4)` or `(N, 3, 4)` array (or a sequence of 4x4 matrices).
pub fn poses_from_array(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<Isometry3<f64>>> {
    let a = float64_array(obj, what)?;
    if a.ndim() != 3 {
        return Err(invalid(format!(
            "{what}: expected an (N, 4, 4) or (N, 3, 4) array, got shape {}",
            shape_str(a.shape())
        )));
    }
    let a3 = a.cast::<PyArray3<f64>>().map_err(|e| invalid(format!("{what}: {e}")))?.readonly();
    a3.as_array().axis_iter(Axis(0)).enumerate().map(|(i, m)| pose_from_view(m, &format!("{what}[{i}]"))).collect()
}

/// `obj` as a float64 ndarray (float32/float64/integer inputs are converted).
fn float64_array<'py>(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<Bound<'py, PyUntypedArray>> {
    let a = as_ndarray(obj, what)?;
    let kind = a.dtype().kind();
    if !matches!(kind, b'f' | b'i' | b'u') {
        return Err(invalid(format!("{what}: expected a numeric (float) array, got dtype {}", dtype_name(&a))));
    }
    let converted = a.call_method1("astype", ("float64",))?;
    converted.cast_into::<PyUntypedArray>().map_err(|e| invalid(format!("{what}: {e}")))
}

/// A `(4, 4)` float64 array of a rigid transform.
pub fn pose_to_array<'py>(py: Python<'py>, t: &Isometry3<f64>) -> Bound<'py, PyArray2<f64>> {
    matrix4_to_array(py, &t.to_homogeneous())
}

/// A `(4, 4)` float64 array of a matrix.
pub fn matrix4_to_array<'py>(py: Python<'py>, m: &Matrix4<f64>) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = (0..4).flat_map(|r| (0..4).map(move |c| m[(r, c)])).collect();
    flat_to_array2(py, flat, 4, 4)
}

/// An `(N, 4, 4)` float64 array of rigid transforms.
pub fn poses_to_array<'py>(py: Python<'py>, poses: &[Isometry3<f64>]) -> Bound<'py, PyArray3<f64>> {
    let mut flat = Vec::with_capacity(16 * poses.len());
    for p in poses {
        let m = p.to_homogeneous();
        flat.extend((0..4).flat_map(|r| (0..4).map(move |c| m[(r, c)])));
    }
    flat_to_array3(py, flat, [poses.len(), 4, 4])
}

/// A 1-D float64 array.
pub fn vec_to_array1(py: Python<'_>, v: Vec<f64>) -> Bound<'_, PyArray1<f64>> {
    Array1::from_vec(v).into_pyarray(py)
}

/// An owned frame image from a `(H, W)` or `(H, W, 3)` uint8 array (the pipeline keeps its
/// frames, so the pixels are copied once).
pub fn frame_image_from_array(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<slam_camera::FrameImage> {
    let a = as_ndarray(obj, what)?;
    let shape = a.shape().to_vec();
    let grey = shape.len() == 2;
    if !(grey || (shape.len() == 3 && shape[2] == 3)) {
        return Err(invalid(format!("{what}: expected shape (H, W) grey or (H, W, 3) RGB, got {}", shape_str(&shape))));
    }
    if !a.dtype().is_equiv_to(&numpy::dtype::<u8>(a.py())) {
        return Err(invalid(format!("{what}: expected dtype uint8, got {}", dtype_name(&a))));
    }
    let (width, height) = image_dims(&shape, what)?;
    let bad = || invalid(format!("{what}: pixel buffer does not match its {width}x{height} shape"));
    if grey {
        let g = a.cast::<PyArray2<u8>>().map_err(|e| invalid(format!("{what}: {e}")))?.readonly();
        let data: Vec<u8> = g.as_array().iter().copied().collect();
        return image::GrayImage::from_raw(width, height, data).map(slam_camera::FrameImage::Gray).ok_or_else(bad);
    }
    let c = a.cast::<PyArray3<u8>>().map_err(|e| invalid(format!("{what}: {e}")))?.readonly();
    let data: Vec<u8> = c.as_array().iter().copied().collect();
    image::RgbImage::from_raw(width, height, data).map(slam_camera::FrameImage::Rgb).ok_or_else(bad)
}

/// A `(H, W)` uint16 image (depth sensors) as row-major values.
pub fn u16_image(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<(Vec<u16>, u32, u32)> {
    let a = as_ndarray(obj, what)?;
    let shape = a.shape().to_vec();
    if shape.len() != 2 {
        return Err(invalid(format!("{what}: expected a 2-D (H, W) array, got shape {}", shape_str(&shape))));
    }
    let (w, h) = image_dims(&shape, what)?;
    let d = a
        .cast::<PyArray2<u16>>()
        .map_err(|_| invalid(format!("{what}: expected dtype uint16 (raw sensor units), got {}", dtype_name(&a))))?
        .readonly();
    Ok((d.as_array().iter().copied().collect(), w, h))
}
