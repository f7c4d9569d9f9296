//! `slam_rs.simulate`: synthetic textured stereo sequences with exact ground truth.

use std::path::PathBuf;

use numpy::{PyArray1, PyArray2, PyArray3};
use pyo3::prelude::*;
use slam_sim::{Preset, Sequence, SimConfig};

use crate::arrays::{flat_to_array2, image_to_array, pose_to_array, poses_to_array, vec_to_array1};
use crate::datasets::{PyStereoRig, resolve_index};
use crate::error::PyResultExt;

/// One rendered frame: `left`/`right` `(H, W, 3)` uint8, exact `disparity` (pixels) and
/// `depth` (metres) of the left view as `(H, W)` float32 (NaN where nothing was hit), the
/// left camera's `pose` (`(4, 4)` camera-to-world), `index`, `timestamp` (seconds) and, when
/// requested, `occluded` (`(H, W)` bool: hidden from the right camera).
#[pyclass(name = "SimFrame", module = "slam_rs", frozen, get_all)]
pub struct PySimFrame {
    /// 0-based index.
    pub index: usize,
    /// Seconds from the first frame.
    pub timestamp: f64,
    /// Left image `(H, W, 3)` uint8.
    pub left: Py<PyAny>,
    /// Right image `(H, W, 3)` uint8.
    pub right: Py<PyAny>,
    /// Exact disparity `(H, W)` float32 pixels, NaN = no surface.
    pub disparity: Py<PyArray2<f32>>,
    /// Exact depth `(H, W)` float32 metres, NaN = no surface.
    pub depth: Py<PyArray2<f32>>,
    /// `T_world_camera` of the left camera, `(4, 4)` float64.
    pub pose: Py<PyArray2<f64>>,
    /// Right-view occlusion mask `(H, W)` bool, or None.
    pub occluded: Option<Py<PyArray2<bool>>>,
}

#[pymethods]
impl PySimFrame {
    fn __repr__(&self) -> String {
        format!("SimFrame(index={}, timestamp={:.2})", self.index, self.timestamp)
    }
}

/// A synthetic sequence: indexable and iterable; each frame is rendered on access (GIL
/// released, deterministic: the same index always gives the same bytes).
#[pyclass(name = "SimSequence", module = "slam_rs", frozen)]
pub struct PySimSequence {
    inner: Sequence,
}

impl PySimSequence {
    /// The Rust sequence.
    pub fn sequence(&self) -> &Sequence {
        &self.inner
    }

    fn render(&self, py: Python<'_>, index: usize) -> PyResult<PySimFrame> {
        let seq = &self.inner;
        let f = py.detach(|| seq.frame(index)).py()?;
        let (w, h) = (f.width(), f.height());
        Ok(PySimFrame {
            index: f.index,
            timestamp: f.timestamp_s,
            left: image_to_array(py, f.left.into_raw(), w, h, 3).unbind(),
            right: image_to_array(py, f.right.into_raw(), w, h, 3).unbind(),
            disparity: flat_to_array2(py, f.disparity_px, h as usize, w as usize).unbind(),
            depth: flat_to_array2(py, f.depth_m, h as usize, w as usize).unbind(),
            pose: pose_to_array(py, &f.T_world_camera).unbind(),
            occluded: f.occluded_in_right.map(|m| flat_to_array2(py, m, h as usize, w as usize).unbind()),
        })
    }
}

#[pymethods]
impl PySimSequence {
    fn __len__(&self) -> usize {
        self.inner.len()
    }

    fn __getitem__(&self, py: Python<'_>, index: isize) -> PyResult<PySimFrame> {
        self.render(py, resolve_index(index, self.inner.len())?)
    }

    fn __iter__(slf: Py<Self>) -> SimIter {
        SimIter { sequence: slf, next: 0 }
    }

    /// Preset name.
    #[getter]
    fn name(&self) -> String {
        self.inner.name().to_string()
    }

    /// Ground-truth camera-to-world poses of every frame, `(N, 4, 4)` float64.
    #[getter]
    fn poses<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        poses_to_array(py, self.inner.poses())
    }

    /// Time stamps, seconds, `(N,)`.
    #[getter]
    fn timestamps<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vec_to_array1(py, (0..self.inner.len()).map(|i| self.inner.timestamp_s(i)).collect())
    }

    /// The rig the frames are rendered with.
    #[getter]
    fn rig(&self) -> PyStereoRig {
        PyStereoRig { inner: *self.inner.rig() }
    }

    /// Camera path length, metres.
    #[getter]
    fn path_length_m(&self) -> f64 {
        self.inner.path_length_m()
    }

    /// Writes the sequence in the KITTI-like layout `slam-rs simulate` writes (image_l/,
    /// image_r/, disp_l/, calib.txt, rig.toml, poses.txt, times.txt).
    fn write_kitti(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let seq = &self.inner;
        py.detach(|| slam_sim::write_kitti_layout(seq, &path, &mut |_, _| {})).py()
    }

    fn __repr__(&self) -> String {
        format!("SimSequence({}, {} frames)", self.inner.name(), self.inner.len())
    }
}

/// Iterator over the frames of a `SimSequence`.
#[pyclass(module = "slam_rs")]
pub struct SimIter {
    sequence: Py<PySimSequence>,
    next: usize,
}

#[pymethods]
impl SimIter {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&mut self, py: Python<'_>) -> PyResult<Option<PySimFrame>> {
        let seq = self.sequence.get();
        if self.next >= seq.inner.len() {
            return Ok(None);
        }
        let frame = seq.render(py, self.next)?;
        self.next += 1;
        Ok(Some(frame))
    }
}

/// A synthetic stereo sequence with exact ground truth.
///
/// `preset`: 'lateral', 'frontal', 'circle' or 'corridor'; `frames` overrides the preset's
/// frame count (same path); `width`, `height` in pixels (fx = 500 px * width / 640);
/// `noise_sigma`: image noise in grey levels; `seed`; `baseline_m`; `occlusion_mask`: attach
/// the right-view occlusion mask to each frame.
#[pyfunction]
#[pyo3(signature = (preset, frames=None, width=640, height=480, *, noise_sigma=1.5, seed=42, baseline_m=0.12,
    occlusion_mask=false))]
#[allow(clippy::too_many_arguments)]
pub fn simulate(
    py: Python<'_>,
    preset: &str,
    frames: Option<usize>,
    width: u32,
    height: u32,
    noise_sigma: f64,
    seed: u64,
    baseline_m: f64,
    occlusion_mask: bool,
) -> PyResult<PySimSequence> {
    let preset = Preset::from_name(preset).py()?;
    let config = SimConfig { width, height, frames, noise_sigma, seed, baseline_m, occlusion_mask };
    Ok(PySimSequence { inner: py.detach(|| preset.sequence(&config)).py()? })
}

/// Adds this module's functions and classes.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySimFrame>()?;
    m.add_class::<PySimSequence>()?;
    m.add_class::<SimIter>()?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    Ok(())
}
