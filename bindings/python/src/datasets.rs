//! Dataset readers: `read_kitti`, `read_stereo_folder`, `read_middlebury`, trajectories, and
//! the `StereoRig` / `StereoFrame` / `StereoSequence` classes they return.

use std::path::PathBuf;

use numpy::{PyArray1, PyArray2, PyArray3};
use pyo3::exceptions::{PyIndexError, PyStopIteration};
use pyo3::prelude::*;
use slam_camera::{FrameImage, ImageSequence, MiddleburyPair, StereoRig, Trajectory, TrajectoryFormat};

use crate::arrays::{flat_to_array2, image_to_array, pose_to_array, poses_from_array, poses_to_array, vec_to_array1};
use crate::error::{PyResultExt, invalid};

/// An image as numpy: `(H, W)` uint8 grey or `(H, W, 3)` uint8 RGB (no copy of the pixels).
pub fn frame_image_to_array(py: Python<'_>, img: FrameImage) -> Bound<'_, PyAny> {
    let (w, h) = (img.width(), img.height());
    match img {
        FrameImage::Gray(g) => image_to_array(py, g.into_raw(), w, h, 1),
        FrameImage::Rgb(c) => image_to_array(py, c.into_raw(), w, h, 3),
    }
}

/// Calibration of a rectified stereo rig: pinhole intrinsics (pixels), baseline (metres), size.
#[pyclass(name = "StereoRig", module = "slam_rs", frozen)]
#[derive(Clone)]
pub struct PyStereoRig {
    /// The Rust rig.
    pub inner: StereoRig,
}

#[pymethods]
impl PyStereoRig {
    /// A rig; raises `InvalidInputError` for non-positive focal length, baseline or size.
    #[new]
    #[pyo3(signature = (fx, fy, cx, cy, baseline_m, width, height))]
    fn new(fx: f64, fy: f64, cx: f64, cy: f64, baseline_m: f64, width: u32, height: u32) -> PyResult<Self> {
        Ok(Self { inner: StereoRig::new(fx, fy, cx, cy, baseline_m, width, height).py()? })
    }

    /// Reads a `rig.toml` or a KITTI `calib.txt` (then `width`, `height` are required).
    #[staticmethod]
    #[pyo3(signature = (path, width=None, height=None))]
    fn read(path: PathBuf, width: Option<u32>, height: Option<u32>) -> PyResult<Self> {
        let is_toml = path.extension().and_then(|e| e.to_str()) == Some("toml");
        let inner = if is_toml {
            let rig = StereoRig::from_toml_file(&path).py()?;
            match (width, height) {
                (Some(w), Some(h)) => rig.with_size(w, h),
                _ => rig,
            }
        } else {
            let (Some(w), Some(h)) = (width, height) else {
                return Err(invalid("StereoRig.read: a KITTI calib.txt needs width= and height="));
            };
            StereoRig::from_kitti_calib(&path, w, h).py()?
        };
        Ok(Self { inner })
    }

    /// Focal length x, pixels.
    #[getter]
    fn fx(&self) -> f64 {
        self.inner.fx
    }
    /// Focal length y, pixels.
    #[getter]
    fn fy(&self) -> f64 {
        self.inner.fy
    }
    /// Principal point x, pixels.
    #[getter]
    fn cx(&self) -> f64 {
        self.inner.cx
    }
    /// Principal point y, pixels.
    #[getter]
    fn cy(&self) -> f64 {
        self.inner.cy
    }
    /// Baseline, metres.
    #[getter]
    fn baseline_m(&self) -> f64 {
        self.inner.baseline_m
    }
    /// Image width, pixels.
    #[getter]
    fn width(&self) -> u32 {
        self.inner.width
    }
    /// Image height, pixels.
    #[getter]
    fn height(&self) -> u32 {
        self.inner.height
    }

    /// The `(3, 3)` intrinsic matrix.
    #[getter]
    #[allow(non_snake_case)]
    fn K<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let r = &self.inner;
        flat_to_array2(py, vec![r.fx, 0.0, r.cx, 0.0, r.fy, r.cy, 0.0, 0.0, 1.0], 3, 3)
    }

    /// `fx * baseline`, pixel-metres (depth = this / disparity).
    #[getter]
    fn focal_baseline(&self) -> f64 {
        self.inner.focal_baseline()
    }

    /// Depth in metres of a disparity in pixels (None for a non-positive disparity).
    fn depth_from_disparity(&self, disparity_px: f64) -> Option<f64> {
        self.inner.depth_from_disparity(disparity_px)
    }

    /// The rig as `rig.toml` text.
    fn to_toml(&self) -> String {
        self.inner.to_toml_string()
    }

    fn __repr__(&self) -> String {
        let r = &self.inner;
        format!(
            "StereoRig(fx={}, fy={}, cx={}, cy={}, baseline_m={}, width={}, height={})",
            r.fx, r.fy, r.cx, r.cy, r.baseline_m, r.width, r.height
        )
    }
}

/// One rectified stereo frame: `left`/`right` uint8 images, `index`, `timestamp` (seconds) and
/// the ground-truth `pose` (`(4, 4)` camera-to-world) when the dataset has one.
#[pyclass(name = "StereoFrame", module = "slam_rs", frozen, get_all)]
pub struct PyStereoFrame {
    /// 0-based index in the sequence.
    pub index: usize,
    /// Capture time, seconds.
    pub timestamp: f64,
    /// Left image, `(H, W)` or `(H, W, 3)` uint8.
    pub left: Py<PyAny>,
    /// Right image, same shape.
    pub right: Py<PyAny>,
    /// Ground-truth `T_world_camera` `(4, 4)`, or None.
    pub pose: Option<Py<PyArray2<f64>>>,
}

#[pymethods]
impl PyStereoFrame {
    fn __repr__(&self, py: Python<'_>) -> String {
        let shape = self.left.bind(py).getattr("shape").map(|s| s.to_string()).unwrap_or_default();
        format!("StereoFrame(index={}, timestamp={:.3}, shape={shape})", self.index, self.timestamp)
    }
}

/// A stereo sequence on disk (KITTI odometry layout or a stereo folder): indexable and
/// iterable; frames are decoded on access (GIL released).
#[pyclass(name = "StereoSequence", module = "slam_rs", frozen)]
pub struct PyStereoSequence {
    /// The Rust sequence.
    pub inner: ImageSequence,
}

impl PyStereoSequence {
    /// Decodes frame `index` into a Python frame.
    pub fn frame_at(&self, py: Python<'_>, index: usize) -> PyResult<PyStereoFrame> {
        let seq = &self.inner;
        let frame = py.detach(|| seq.frame(index)).py()?;
        Ok(PyStereoFrame {
            index: frame.index,
            timestamp: frame.timestamp_s,
            left: frame_image_to_array(py, frame.left).unbind(),
            right: frame_image_to_array(py, frame.right).unbind(),
            pose: frame.ground_truth.map(|p| pose_to_array(py, &p).unbind()),
        })
    }
}

/// Resolves a possibly negative Python index against `len`.
pub fn resolve_index(index: isize, len: usize) -> PyResult<usize> {
    let i = if index < 0 { index + len as isize } else { index };
    if i < 0 || i as usize >= len {
        return Err(PyIndexError::new_err(format!("frame index {index} out of range ({len} frames)")));
    }
    Ok(i as usize)
}

#[pymethods]
impl PyStereoSequence {
    fn __len__(&self) -> usize {
        self.inner.len()
    }

    fn __getitem__(&self, py: Python<'_>, index: isize) -> PyResult<PyStereoFrame> {
        self.frame_at(py, resolve_index(index, self.inner.len())?)
    }

    fn __iter__(slf: Py<Self>) -> SequenceIter {
        SequenceIter { sequence: slf, next: 0 }
    }

    /// The calibration.
    #[getter]
    fn rig(&self) -> PyStereoRig {
        PyStereoRig { inner: self.inner.rig }
    }

    /// Ground-truth camera-to-world poses `(N, 4, 4)` float64, or None.
    #[getter]
    fn poses<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray3<f64>>> {
        self.inner.ground_truth.as_ref().map(|g| poses_to_array(py, g))
    }

    /// Time stamps, seconds, `(N,)` float64.
    #[getter]
    fn timestamps<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vec_to_array1(py, self.inner.timestamps_s.clone())
    }

    /// The folder the sequence was read from.
    #[getter]
    fn root(&self) -> PathBuf {
        self.inner.root.clone()
    }

    /// Layout name ("KITTI odometry", "stereo folder").
    #[getter]
    fn layout(&self) -> &'static str {
        self.inner.layout
    }

    fn __repr__(&self) -> String {
        format!("StereoSequence({}, {} frames, {})", self.inner.layout, self.inner.len(), self.inner.root.display())
    }
}

/// Iterator over the frames of a `StereoSequence`.
#[pyclass(module = "slam_rs")]
pub struct SequenceIter {
    sequence: Py<PyStereoSequence>,
    next: usize,
}

#[pymethods]
impl SequenceIter {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&mut self, py: Python<'_>) -> PyResult<PyStereoFrame> {
        let seq = self.sequence.get();
        if self.next >= seq.inner.len() {
            return Err(PyStopIteration::new_err(()));
        }
        let frame = seq.frame_at(py, self.next)?;
        self.next += 1;
        Ok(frame)
    }
}

/// Opens a KITTI odometry folder (`image_0|image_l`, `image_1|image_r`, `calib.txt`, optional
/// `poses.txt`, `times.txt`). Frames are decoded lazily; `poses` is `(N, 4, 4)` or None.
#[pyfunction]
pub fn read_kitti(py: Python<'_>, path: PathBuf) -> PyResult<PyStereoSequence> {
    Ok(PyStereoSequence { inner: py.detach(|| slam_camera::open_kitti(&path)).py()? })
}

/// Opens a stereo folder (`left/`, `right/` and `rig.toml`, a KITTI `calib.txt` or ROS
/// CameraInfo YAML files), optional `poses.txt`/`groundtruth.txt`; `rig` names a rig file
/// explicitly.
#[pyfunction]
#[pyo3(signature = (path, rig=None))]
pub fn read_stereo_folder(py: Python<'_>, path: PathBuf, rig: Option<PathBuf>) -> PyResult<PyStereoSequence> {
    Ok(PyStereoSequence { inner: py.detach(|| slam_camera::open_folder(&path, rig.as_deref())).py()? })
}

/// A Middlebury stereo pair with ground truth (as `read_middlebury` returns it).
#[pyclass(name = "MiddleburyPair", module = "slam_rs", frozen, get_all)]
pub struct PyMiddleburyPair {
    /// Left image, `(H, W, 3)` (or `(H, W)`) uint8.
    pub left: Py<PyAny>,
    /// Right image.
    pub right: Py<PyAny>,
    /// Ground-truth disparity of the left view `(H, W)` float32 pixels, NaN unknown; or None.
    pub disparity_left: Option<Py<PyArray2<f32>>>,
    /// Ground-truth disparity of the right view, when shipped.
    pub disparity_right: Option<Py<PyArray2<f32>>>,
    /// Calibration (2014-style folders with `calib.txt`), or None.
    pub rig: Option<Py<PyStereoRig>>,
    /// Recommended number of disparities (`ndisp`), or None.
    pub num_disparities: Option<u32>,
    /// Largest finite ground-truth disparity, pixels, or None.
    pub max_disparity: Option<f32>,
    /// The folder it was read from.
    pub root: PathBuf,
}

#[pymethods]
impl PyMiddleburyPair {
    fn __repr__(&self) -> String {
        format!("MiddleburyPair({})", self.root.display())
    }
}

/// Reads a Middlebury pair folder (2001/2003 scaled PGM/PNG ground truth, 2014 PFM + calib.txt).
#[pyfunction]
pub fn read_middlebury(py: Python<'_>, path: PathBuf) -> PyResult<PyMiddleburyPair> {
    let pair = py.detach(|| MiddleburyPair::open(&path)).py()?;
    let (w, h) = (pair.width() as usize, pair.height() as usize);
    let max_disparity = pair.max_disparity_px();
    let disp = |d: Option<Vec<f32>>| d.map(|d| flat_to_array2(py, d, h, w).unbind());
    Ok(PyMiddleburyPair {
        max_disparity,
        left: frame_image_to_array(py, pair.left).unbind(),
        right: frame_image_to_array(py, pair.right).unbind(),
        disparity_left: disp(pair.disparity_left_px),
        disparity_right: disp(pair.disparity_right_px),
        rig: pair.rig.map(|inner| Py::new(py, PyStereoRig { inner })).transpose()?,
        num_disparities: pair.num_disparities,
        root: pair.root,
    })
}

/// Time stamps `(N,)` and poses `(N, 4, 4)` of a trajectory.
type TimedPoses<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray3<f64>>);

/// Reads a trajectory file (TUM `t tx ty tz qx qy qz qw` or KITTI 3x4 rows, detected from the
/// content) as `(timestamps (N,), poses (N, 4, 4))`.
#[pyfunction]
pub fn read_trajectory<'py>(py: Python<'py>, path: PathBuf) -> PyResult<TimedPoses<'py>> {
    let t = py.detach(|| Trajectory::read(&path)).py()?;
    Ok((vec_to_array1(py, t.timestamps_s.clone()), poses_to_array(py, &t.poses)))
}

/// Writes `(N, 4, 4)` poses as a trajectory file: `format="tum"` (needs or numbers the
/// timestamps) or `"kitti"` (3x4 rows).
#[pyfunction]
#[pyo3(signature = (path, poses, timestamps=None, format="tum"))]
pub fn write_trajectory(
    path: PathBuf,
    poses: &Bound<'_, PyAny>,
    timestamps: Option<Vec<f64>>,
    format: &str,
) -> PyResult<()> {
    let poses = poses_from_array(poses, "poses")?;
    let format = match format.to_ascii_lowercase().as_str() {
        "tum" => TrajectoryFormat::Tum,
        "kitti" => TrajectoryFormat::Kitti,
        other => return Err(invalid(format!("format: unknown '{other}', expected 'tum' or 'kitti'"))),
    };
    let mut t = Trajectory::from_poses(poses);
    if let Some(ts) = timestamps {
        if ts.len() != t.len() {
            return Err(invalid(format!("timestamps: {} values for {} poses", ts.len(), t.len())));
        }
        t.timestamps_s = ts;
    }
    t.write(&path, format).py()
}

/// Adds this module's functions and classes.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyStereoRig>()?;
    m.add_class::<PyStereoFrame>()?;
    m.add_class::<PyStereoSequence>()?;
    m.add_class::<SequenceIter>()?;
    m.add_class::<PyMiddleburyPair>()?;
    m.add_function(wrap_pyfunction!(read_kitti, m)?)?;
    m.add_function(wrap_pyfunction!(read_stereo_folder, m)?)?;
    m.add_function(wrap_pyfunction!(read_middlebury, m)?)?;
    m.add_function(wrap_pyfunction!(read_trajectory, m)?)?;
    m.add_function(wrap_pyfunction!(write_trajectory, m)?)?;
    Ok(())
}
