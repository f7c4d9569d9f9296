//! `slam_rs.disparity`, `slam_rs.Matcher`, `slam_rs.colorize_disparity`: SAD block matching.

use numpy::PyArray2;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use slam_disparity::{DisparityImage, GrayView, Matcher, MatcherParams, Prefilter, SpeckleFilter, Subpixel};

use crate::arrays::{ImageArg, flat_to_array2, float_image, image_arg};
use crate::error::{PyResultExt, invalid};

/// The matcher's subpixel fit by name ('equiangular', 'intensity', 'parabola' or 'none').
pub(crate) fn parse_subpixel(name: &str) -> PyResult<Subpixel> {
    match name.to_ascii_lowercase().as_str() {
        "equiangular" => Ok(Subpixel::Equiangular),
        "intensity" => Ok(Subpixel::Intensity),
        "parabola" => Ok(Subpixel::Parabola),
        "none" => Ok(Subpixel::None),
        other => Err(invalid(format!(
            "subpixel: unknown '{other}', expected 'equiangular', 'intensity', 'parabola' or 'none'"
        ))),
    }
}

/// Builds `MatcherParams` from the Python keyword arguments (same names as the Rust fields).
#[allow(clippy::too_many_arguments)]
fn params_from_args(
    window_size: u32,
    min_disparity: i32,
    num_disparities: u32,
    prefilter: &str,
    prefilter_cap: u32,
    texture_threshold: u32,
    uniqueness_ratio: u32,
    lr_check_px: Option<f32>,
    speckle: Option<(u32, f32)>,
    subpixel: &str,
    output_step: u32,
) -> PyResult<MatcherParams> {
    let prefilter_cap = u8::try_from(prefilter_cap)
        .map_err(|_| invalid(format!("prefilter_cap = {prefilter_cap}: expected 1..=63 grey levels")))?;
    let prefilter = match prefilter.to_ascii_lowercase().as_str() {
        "xsobel" | "x_sobel" | "sobel" => Prefilter::XSobel { cap: prefilter_cap },
        "normalized" | "normalised" | "normalized_response" => Prefilter::NormalizedResponse { cap: prefilter_cap },
        "none" => Prefilter::None,
        other => {
            return Err(invalid(format!("prefilter: unknown '{other}', expected 'xsobel', 'normalized' or 'none'")));
        }
    };
    let subpixel = parse_subpixel(subpixel)?;
    let params = MatcherParams {
        window_size,
        min_disparity,
        num_disparities,
        prefilter,
        texture_threshold,
        uniqueness_ratio,
        lr_check_px,
        speckle: speckle.map(|(max_size, max_diff_px)| SpeckleFilter { max_size, max_diff_px }),
        subpixel,
        output_step,
        keep_cost: false,
        keep_right_view: false,
    };
    params.validate().py()?;
    Ok(params)
}

/// Runs `matcher` on two images with the GIL released; returns the `(H, W)` float32 disparity.
fn compute<'py>(
    py: Python<'py>,
    matcher: &mut Matcher,
    left: &Bound<'py, PyAny>,
    right: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let l: ImageArg<'py> = image_arg(left, "left")?;
    let r: ImageArg<'py> = image_arg(right, "right")?;
    let ((lw, lh), (rw, rh)) = (l.size(), r.size());
    if (lw, lh) != (rw, rh) {
        return Err(invalid(format!("left is {lw}x{lh} but right is {rw}x{rh}: a rectified pair has equal sizes")));
    }
    let (lp, rp) = (l.pixels(), r.pixels());
    let out = py.detach(|| -> slam_disparity::Result<DisparityImage> {
        let lv = GrayView::new(lp, lw, lh, lw as usize)?;
        let rv = GrayView::new(rp, rw, rh, rw as usize)?;
        matcher.compute(&lv, &rv)
    });
    let d = out.py()?;
    Ok(flat_to_array2(py, d.data_px, d.height as usize, d.width as usize))
}

/// A SAD block matcher that keeps its buffers between calls (build once, call per frame).
///
/// Keyword arguments are the fields of the Rust `MatcherParams`; see `slam_rs.disparity`.
#[pyclass(name = "Matcher", module = "slam_rs")]
pub struct PyMatcher {
    inner: Matcher,
}

#[pymethods]
impl PyMatcher {
    /// A matcher; defaults suit Middlebury and KITTI (window 9, 64 disparities, full validation).
    #[new]
    #[pyo3(signature = (*, window_size=9, min_disparity=0, num_disparities=64, prefilter="xsobel", prefilter_cap=31,
        texture_threshold=10, uniqueness_ratio=15, lr_check_px=Some(1.0), speckle=Some((100, 2.0)), subpixel="equiangular",
        output_step=1))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        window_size: u32,
        min_disparity: i32,
        num_disparities: u32,
        prefilter: &str,
        prefilter_cap: u32,
        texture_threshold: u32,
        uniqueness_ratio: u32,
        lr_check_px: Option<f32>,
        speckle: Option<(u32, f32)>,
        subpixel: &str,
        output_step: u32,
    ) -> PyResult<Self> {
        let params = params_from_args(
            window_size,
            min_disparity,
            num_disparities,
            prefilter,
            prefilter_cap,
            texture_threshold,
            uniqueness_ratio,
            lr_check_px,
            speckle,
            subpixel,
            output_step,
        )?;
        Ok(Self { inner: Matcher::new(params).py()? })
    }

    /// Disparity of the left image in pixels, `(H, W)` float32, NaN where invalid.
    ///
    /// `left`, `right`: uint8 `(H, W)` grey or `(H, W, 3)` RGB (matched on integer BT.601 luma).
    fn compute<'py>(
        &mut self,
        py: Python<'py>,
        left: &Bound<'py, PyAny>,
        right: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        compute(py, &mut self.inner, left, right)
    }

    /// The SIMD kernel in use (`Avx512`, `Avx2`, `Sse2`, `Neon` or `Scalar`).
    #[getter]
    fn simd(&self) -> String {
        format!("{:?}", self.inner.path())
    }

    /// The matcher settings as a dict (the keyword arguments of the constructor).
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let p = self.inner.params();
        let d = PyDict::new(py);
        d.set_item("window_size", p.window_size)?;
        d.set_item("min_disparity", p.min_disparity)?;
        d.set_item("num_disparities", p.num_disparities)?;
        let (name, cap) = match p.prefilter {
            Prefilter::None => ("none", None),
            Prefilter::XSobel { cap } => ("xsobel", Some(cap)),
            Prefilter::NormalizedResponse { cap } => ("normalized", Some(cap)),
        };
        d.set_item("prefilter", name)?;
        d.set_item("prefilter_cap", cap)?;
        d.set_item("texture_threshold", p.texture_threshold)?;
        d.set_item("uniqueness_ratio", p.uniqueness_ratio)?;
        d.set_item("lr_check_px", p.lr_check_px)?;
        d.set_item("speckle", p.speckle.map(|s| (s.max_size, s.max_diff_px)))?;
        d.set_item("subpixel", p.subpixel.name())?;
        d.set_item("output_step", p.output_step)?;
        Ok(d)
    }

    /// Largest disparity searched, pixels (`min_disparity + num_disparities - 1`).
    #[getter]
    fn max_disparity(&self) -> i32 {
        self.inner.params().max_disparity()
    }

    fn __repr__(&self) -> String {
        let p = self.inner.params();
        format!(
            "Matcher(window_size={}, min_disparity={}, num_disparities={}, simd={:?})",
            p.window_size,
            p.min_disparity,
            p.num_disparities,
            self.inner.path()
        )
    }
}

/// Disparity of a rectified pair in pixels: `(H, W)` float32, NaN where invalid.
///
/// `left`, `right`: uint8 `(H, W)` grey or `(H, W, 3)` RGB. Keyword arguments are the
/// `MatcherParams` fields: `window_size` (odd, 3..31), `min_disparity`, `num_disparities`,
/// `prefilter` ('xsobel' | 'normalized' | 'none') with `prefilter_cap` (1..63),
/// `texture_threshold` (0 disables), `uniqueness_ratio` (percent, 0 disables), `lr_check_px`
/// (None disables), `speckle` ((max_size, max_diff_px) or None), `subpixel`
/// ('equiangular' | 'intensity' | 'parabola' | 'none'; 'intensity' refits the subpixel part on
/// the unfiltered intensities, as `run` does), `output_step` (compute only every k-th row and
/// column; others NaN). The GIL is released while matching.
#[pyfunction]
#[pyo3(signature = (left, right, *, window_size=9, min_disparity=0, num_disparities=64, prefilter="xsobel",
    prefilter_cap=31, texture_threshold=10, uniqueness_ratio=15, lr_check_px=Some(1.0), speckle=Some((100, 2.0)),
    subpixel="equiangular", output_step=1))]
#[allow(clippy::too_many_arguments)]
pub fn disparity<'py>(
    py: Python<'py>,
    left: &Bound<'py, PyAny>,
    right: &Bound<'py, PyAny>,
    window_size: u32,
    min_disparity: i32,
    num_disparities: u32,
    prefilter: &str,
    prefilter_cap: u32,
    texture_threshold: u32,
    uniqueness_ratio: u32,
    lr_check_px: Option<f32>,
    speckle: Option<(u32, f32)>,
    subpixel: &str,
    output_step: u32,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let params = params_from_args(
        window_size,
        min_disparity,
        num_disparities,
        prefilter,
        prefilter_cap,
        texture_threshold,
        uniqueness_ratio,
        lr_check_px,
        speckle,
        subpixel,
        output_step,
    )?;
    let mut matcher = Matcher::new(params).py()?;
    compute(py, &mut matcher, left, right)
}

/// False-colour rendering of a disparity image: `(H, W, 3)` uint8, 0 px dark blue,
/// `max_disparity` and beyond dark red, invalid (NaN) black.
#[pyfunction]
#[pyo3(signature = (disparity, max_disparity))]
pub fn colorize_disparity<'py>(
    py: Python<'py>,
    disparity: &Bound<'py, PyAny>,
    max_disparity: f32,
) -> PyResult<Bound<'py, PyAny>> {
    let (data_px, width, height) = float_image(disparity, "disparity")?;
    let img = slam_disparity::colorize(&DisparityImage { width, height, data_px }, max_disparity);
    Ok(crate::arrays::image_to_array(py, img.into_raw(), width, height, 3))
}

/// Reads a disparity file: `.pfm` (float pixels; inf, NaN and <= 0 invalid) or `.png` (16-bit
/// grey, value / 256, 0 invalid: the KITTI convention), as `slam-rs run --disparity-dir` does;
/// `(H, W)` float32, NaN where invalid.
#[pyfunction]
pub fn read_disparity<'py>(py: Python<'py>, path: std::path::PathBuf) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let d = py.detach(|| slam_disparity::read_disparity(&path)).py()?;
    Ok(flat_to_array2(py, d.data_px, d.height as usize, d.width as usize))
}

/// Writes a `(H, W)` disparity (pixels, NaN/inf/<= 0 invalid) by the file's extension: `.pfm`
/// (float) or `.png` (16-bit grey, round(d x 256)).
#[pyfunction]
pub fn write_disparity(path: std::path::PathBuf, disparity: &Bound<'_, PyAny>) -> PyResult<()> {
    let (data_px, width, height) = float_image(disparity, "disparity")?;
    slam_disparity::write_disparity(&path, &DisparityImage { width, height, data_px }).py()
}

/// Adds this module's functions and classes.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyMatcher>()?;
    m.add_function(wrap_pyfunction!(disparity, m)?)?;
    m.add_function(wrap_pyfunction!(colorize_disparity, m)?)?;
    m.add_function(wrap_pyfunction!(read_disparity, m)?)?;
    m.add_function(wrap_pyfunction!(write_disparity, m)?)?;
    Ok(())
}
