//! `slam_rs.Slam` (frame-by-frame stereo odometry with numpy images) and `slam_rs.run` (a whole
//! sequence, as `slam-rs run` does it).

use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::Isometry3;
use numpy::{PyArray1, PyArray2, PyArray3};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use slam_camera::{Pose, StereoFrame, StereoRig, StereoSource, Trajectory, TrajectoryFormat};
use slam_disparity::{DisparityImage, Subpixel};
use slam_icp::RobustKernel;
use slam_map::odometry::{FrameReport, MotionPrior, OdometrySettings, StereoOdometry};
use slam_map::voxel_map::ExportFilter;
use slam_map::{EvalSettings, TrajectoryMetrics};

use crate::arrays::{
    flat_to_array2, float_image, frame_image_from_array, pose_from_array, pose_to_array, poses_to_array, vec_to_array1,
};
use crate::cloud::PyPointCloud;
use crate::datasets::{PyStereoRig, PyStereoSequence};
use crate::disparity::parse_subpixel;
use crate::error::{Kind, PyResultExt, invalid, new_err};
use crate::metrics::json_to_py;
use crate::registration::parse_method;
use crate::sim::PySimSequence;

/// Disparities searched by default for `rig`: `fx * baseline / 3 m` rounded up to 16, in
/// 64..=128 (as `slam-rs run`).
fn auto_num_disparities(rig: &StereoRig) -> u32 {
    ((rig.focal_baseline() / 3.0 / 16.0).ceil() * 16.0).clamp(64.0, 128.0) as u32
}

/// The `slam-rs run` flags `Slam` and `run` take as keywords (`--huber`, `--huber-spread`,
/// `--prediction-translation-weight`, `--prediction-rotation-weight`, `--disparity-offset`,
/// `--depth-taper`, `--keyframe-overlap`, `--photometric`, `--photometric-huber`, `--subpixel`).
#[derive(Debug, Clone, Copy)]
struct RunFlags {
    /// Huber kernel scale in registration voxels; 0: plain least squares.
    huber: f64,
    /// Huber threshold as a multiple of each iteration's RMS pair distance; 0: `huber`'s scale.
    huber_spread: f64,
    /// Weight of the constant-velocity position in each registration; 0: it only starts the search.
    prediction_translation_weight: f64,
    /// Weight of the predicted orientation in each registration; 0: turns are left to the scene.
    prediction_rotation_weight: f64,
    /// Added to every disparity before back-projection, pixels.
    disparity_offset: f64,
    /// Soft depth limit band, a fraction of the depth limit; 0: a hard cut.
    depth_taper: f32,
    /// A keyframe also when less than this fraction of a frame overlaps the local map; 0: off.
    keyframe_overlap: f64,
    /// Weight of the registration's photometric term; 0: geometry only.
    photometric: f64,
    /// Huber threshold of the photometric term, a multiple of the residuals' spread; 0: none.
    photometric_huber: f64,
    /// The matcher's subpixel fit.
    subpixel: Subpixel,
}

impl RunFlags {
    /// Writes these into `s`; a non-finite or negative kernel, or a non-finite offset, is an error
    /// (the taper, the overlap and the photometric settings are checked by the pipeline itself).
    fn apply(self, s: &mut OdometrySettings) -> PyResult<()> {
        if !(self.huber.is_finite() && self.huber >= 0.0) {
            return Err(invalid(format!("huber = {} must be a non-negative number of voxels", self.huber)));
        }
        if !self.disparity_offset.is_finite() {
            return Err(invalid(format!("disparity_offset = {} must be finite", self.disparity_offset)));
        }
        s.kernel = if self.huber > 0.0 { RobustKernel::Huber(self.huber) } else { RobustKernel::None };
        s.kernel_spread = self.huber_spread;
        s.prediction_translation_weight = self.prediction_translation_weight;
        s.prediction_rotation_weight = self.prediction_rotation_weight;
        s.disparity_offset_px = self.disparity_offset;
        s.depth_taper = self.depth_taper;
        s.keyframe_min_overlap = self.keyframe_overlap;
        s.photometric_weight = self.photometric;
        s.photometric_huber = self.photometric_huber;
        s.matcher.subpixel = self.subpixel;
        Ok(())
    }
}

/// Pipeline settings from the keyword arguments shared by `Slam` and `run`.
#[allow(clippy::too_many_arguments)]
fn settings(
    rig: &StereoRig,
    method: &str,
    voxel: Option<f32>,
    max_depth: Option<f32>,
    num_disparities: Option<u32>,
    loop_closure: bool,
    max_iterations: usize,
    local_map_keyframes: usize,
    min_fitness: f64,
    flags: RunFlags,
) -> PyResult<OdometrySettings> {
    let mut s = OdometrySettings {
        method: parse_method(method)?,
        voxel_m: voxel,
        max_depth_m: max_depth,
        loop_closure,
        max_iterations,
        local_map_keyframes,
        min_fitness,
        ..OdometrySettings::default()
    };
    s.matcher.num_disparities = num_disparities.unwrap_or_else(|| auto_num_disparities(rig));
    flags.apply(&mut s)?;
    Ok(s)
}

/// A frame report as a dict: the Rust `FrameReport` fields, with `T_world_camera` as a `(4, 4)`
/// array under `pose`.
fn report_to_py<'py>(py: Python<'py>, report: &FrameReport) -> PyResult<Bound<'py, PyAny>> {
    let value = serde_json::to_value(report).map_err(|e| new_err(Kind::Slam, format!("frame report: {e}")))?;
    let d = json_to_py(py, &value)?;
    if let Ok(dict) = d.cast::<PyDict>() {
        dict.del_item("T_world_camera")?;
        dict.set_item("pose", pose_to_array(py, &report.T_world_camera))?;
    }
    Ok(d)
}

fn loops_to_py<'py>(py: Python<'py>, odometry: &StereoOdometry) -> PyResult<Bound<'py, PyAny>> {
    let value = serde_json::to_value(odometry.loop_closures())
        .map_err(|e| new_err(Kind::Slam, format!("loop closures: {e}")))?;
    json_to_py(py, &value)
}

/// Stereo odometry and mapping, one frame at a time: disparity -> coloured cloud -> GICP against
/// a keyframe local map, loop closure and pose-graph optimisation.
///
/// `Slam(rig, method="gicp", voxel=None, max_depth=None, num_disparities=None, loop_closure=True,
/// ...)`; then `process(left, right)` per frame (uint8 `(H, W)` or `(H, W, 3)` images of the
/// rig's size). Defaults equal `slam-rs run`'s.
#[pyclass(name = "Slam", module = "slam_rs")]
pub struct PySlam {
    inner: StereoOdometry,
    next_index: usize,
}

#[pymethods]
impl PySlam {
    /// A pipeline for frames of `rig` (a `StereoRig`). `voxel` (metres) defaults to the first
    /// frame's median depth / 60; `max_depth` to `fx * baseline / 3`; `num_disparities` to
    /// `fx * baseline / 3 m` rounded up to 16 within 64..128. `huber` (voxels, 0: none),
    /// `huber_spread` (a multiple of the pairs' RMS distance, 0: `huber`'s fixed scale),
    /// `prediction_translation_weight` and `prediction_rotation_weight` (the predicted position's
    /// and orientation's weights in each registration, 0: off),
    /// `disparity_offset` (pixels), `depth_taper` (0: a hard depth cut), `keyframe_overlap`
    /// (0: keyframes by motion only), `photometric` (0: geometry only), `photometric_huber` and
    /// `subpixel` ('intensity', 'equiangular', 'parabola' or 'none') are the `slam-rs run` flags
    /// of the same names.
    #[new]
    #[pyo3(signature = (rig, *, method="gicp", voxel=None, max_depth=None, num_disparities=None, loop_closure=true,
        max_iterations=30, local_map_keyframes=5, min_fitness=0.3, huber=0.5, huber_spread=0.6,
        prediction_translation_weight=0.1, prediction_rotation_weight=0.0, disparity_offset=0.0, depth_taper=0.0,
        keyframe_overlap=0.0, photometric=100.0, photometric_huber=0.75, subpixel="intensity"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        rig: PyRef<'_, PyStereoRig>,
        method: &str,
        voxel: Option<f32>,
        max_depth: Option<f32>,
        num_disparities: Option<u32>,
        loop_closure: bool,
        max_iterations: usize,
        local_map_keyframes: usize,
        min_fitness: f64,
        huber: f64,
        huber_spread: f64,
        prediction_translation_weight: f64,
        prediction_rotation_weight: f64,
        disparity_offset: f64,
        depth_taper: f32,
        keyframe_overlap: f64,
        photometric: f64,
        photometric_huber: f64,
        subpixel: &str,
    ) -> PyResult<Self> {
        let rig = rig.inner;
        let s = settings(
            &rig,
            method,
            voxel,
            max_depth,
            num_disparities,
            loop_closure,
            max_iterations,
            local_map_keyframes,
            min_fitness,
            RunFlags {
                huber,
                huber_spread,
                prediction_translation_weight,
                prediction_rotation_weight,
                disparity_offset,
                depth_taper,
                keyframe_overlap,
                photometric,
                photometric_huber,
                subpixel: parse_subpixel(subpixel)?,
            },
        )?;
        Ok(Self { inner: StereoOdometry::new(rig, s).py()?, next_index: 0 })
    }

    /// Processes the next stereo pair (GIL released); returns the frame report as a dict:
    /// `index`, `timestamp_s`, `pose` (`(4, 4)` T_world_camera before later loop closures),
    /// `points`, `registration_points`, `fitness`, `rmse_m`, `iterations`, `flags`, `timings`.
    /// `timestamp` defaults to the frame index. `prior` (`(4, 4)`, optional) is an external
    /// odometry's camera motion since the previous frame, `T_previous_current` (wheel odometry,
    /// an IMU): it replaces the constant-velocity prediction (`flags["motion_prior"]`).
    /// `disparity` (`(H, W)` float, pixels, optional) is the left view's disparity computed
    /// elsewhere (a stereo camera's own, another matcher's): it replaces matching the pair;
    /// values that are not finite and positive are invalid.
    #[pyo3(signature = (left, right, timestamp=None, prior=None, disparity=None))]
    fn process<'py>(
        &mut self,
        py: Python<'py>,
        left: &Bound<'py, PyAny>,
        right: &Bound<'py, PyAny>,
        timestamp: Option<f64>,
        prior: Option<&Bound<'py, PyAny>>,
        disparity: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let l = frame_image_from_array(left, "left")?;
        let r = frame_image_from_array(right, "right")?;
        let prior = prior.map(|p| pose_from_array(p, "prior")).transpose()?;
        let disparity = disparity
            .filter(|d| !d.is_none())
            .map(|d| {
                float_image(d, "disparity").map(|(data_px, width, height)| DisparityImage { width, height, data_px })
            })
            .transpose()?;
        let index = self.next_index;
        let frame = StereoFrame::new(index, timestamp.unwrap_or(index as f64), l, r).py()?;
        let odometry = &mut self.inner;
        let report = py
            .detach(|| match &disparity {
                Some(d) => odometry.process_with_disparity(&frame, d, prior.as_ref()),
                None => odometry.process_with_prior(&frame, prior.as_ref()),
            })
            .py()?;
        self.next_index += 1;
        report_to_py(py, &report)
    }

    /// Camera-to-world pose of every processed frame (loop closures applied), `(N, 4, 4)`.
    #[getter]
    fn trajectory<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        poses_to_array(py, &self.inner.trajectory())
    }

    /// Time stamps of the processed frames, seconds, `(N,)`.
    #[getter]
    fn timestamps<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vec_to_array1(py, self.inner.timestamps())
    }

    /// Number of keyframes so far.
    #[getter]
    fn keyframes(&self) -> usize {
        self.inner.keyframes().len()
    }

    /// Accepted loop closures, a list of dicts.
    #[getter]
    fn loop_closures<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        loops_to_py(py, &self.inner)
    }

    /// The registration voxel in use (known after the first frame), metres.
    #[getter]
    fn voxel(&self) -> Option<f32> {
        self.inner.voxel_m()
    }

    /// The disparity of the last frame, `(H, W)` float32, NaN invalid.
    #[getter]
    fn last_disparity<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        let d = self.inner.last_disparity();
        flat_to_array2(py, d.data_px.clone(), d.height as usize, d.width as usize)
    }

    /// The global coloured map: every keyframe cloud at its optimised pose, voxel-merged.
    fn map(&self, py: Python<'_>) -> PyResult<PyPointCloud> {
        let odometry = &self.inner;
        let (_, cloud) = py.detach(|| odometry.build_map(&ExportFilter::default())).py()?;
        Ok(PyPointCloud::from_cloud(cloud))
    }

    fn __repr__(&self) -> String {
        format!("Slam({} frames, {} keyframes)", self.next_index, self.inner.keyframes().len())
    }
}

/// What `run` consumed, all Rust-side so it can run without the GIL.
struct RunOutput {
    reports: Vec<FrameReport>,
    skipped: Vec<String>,
    trajectory: Vec<Isometry3<f64>>,
    timestamps: Vec<f64>,
    map: slam_cloud::PointCloud,
    metrics: Option<TrajectoryMetrics>,
    wall_s: f64,
    odometry: StereoOdometry,
}

fn run_source(
    source: &mut dyn StereoSource,
    settings: OdometrySettings,
    max_frames: Option<usize>,
    mut prior: Option<MotionPrior>,
    disparity_dir: Option<&Path>,
) -> slam_map::Result<RunOutput> {
    let ground_truth: Option<Vec<Pose>> = source.ground_truth().map(<[Pose]>::to_vec);
    let mut odometry = StereoOdometry::new(*source.rig(), settings)?;
    let mut reports = Vec::new();
    let mut skipped = Vec::new();
    let start = Instant::now();
    // One frame of look-ahead: its disparity is computed while the current frame registers.
    let mut frames = (&mut *source).take(max_frames.unwrap_or(usize::MAX)).peekable();
    while let Some(item) = frames.next() {
        match item {
            Ok(frame) => {
                let motion = prior.as_mut().and_then(|p| p.next_motion(&frame));
                match disparity_dir {
                    // As `slam-rs run --disparity-dir`: NNNNNN.pfm (or NNNNNN.png, 16-bit) by frame
                    // index; a frame without its file is skipped.
                    Some(dir) => match slam_disparity::read_indexed_disparity(dir, frame.index) {
                        Ok(disparity) => {
                            reports.push(odometry.process_with_disparity(&frame, &disparity, motion.as_ref())?);
                        }
                        Err(e) => skipped.push(e.to_string()),
                    },
                    None => {
                        let next = frames.peek().and_then(|n| n.as_ref().ok());
                        reports.push(odometry.process_with_lookahead(&frame, motion.as_ref(), next)?);
                    }
                }
            }
            Err(e) => skipped.push(e.to_string()),
        }
    }
    let wall_s = start.elapsed().as_secs_f64();
    let trajectory = odometry.trajectory();
    let (_, map) = odometry.build_map(&ExportFilter::default())?;
    let metrics = match ground_truth {
        Some(gt) => {
            let idx: Vec<usize> = reports.iter().map(|r| r.index).collect();
            let first = idx.first().and_then(|&i| gt.get(i)).map(|p| p.inverse()).unwrap_or_else(Pose::identity);
            let gt_rel: Vec<Pose> = idx.iter().filter_map(|&i| gt.get(i)).map(|p| first * p).collect();
            if gt_rel.len() == trajectory.len() && gt_rel.len() >= 2 {
                Some(slam_map::evaluate(&trajectory, &gt_rel, &EvalSettings::default())?)
            } else {
                None
            }
        }
        None => None,
    };
    Ok(RunOutput { timestamps: odometry.timestamps(), reports, skipped, trajectory, map, metrics, wall_s, odometry })
}

/// Writes trajectory.txt (TUM), trajectory_kitti.txt, map.ply and report.json into `dir`.
fn write_outputs(dir: &Path, out: &RunOutput, summary: &serde_json::Value) -> PyResult<()> {
    std::fs::create_dir_all(dir).map_err(|e| new_err(Kind::DataFile, format!("{}: {e}", dir.display())))?;
    let traj = Trajectory { timestamps_s: out.timestamps.clone(), poses: out.trajectory.clone() };
    traj.write(&dir.join("trajectory.txt"), TrajectoryFormat::Tum).py()?;
    traj.write(&dir.join("trajectory_kitti.txt"), TrajectoryFormat::Kitti).py()?;
    slam_cloud::io::write_cloud(&dir.join("map.ply"), &out.map).py()?;
    let mut full = summary.clone();
    full["per_frame"] = serde_json::to_value(&out.reports).unwrap_or_default();
    let text = serde_json::to_string_pretty(&full).map_err(|e| new_err(Kind::Slam, format!("report.json: {e}")))?;
    let path = dir.join("report.json");
    std::fs::write(&path, text).map_err(|e| new_err(Kind::DataFile, format!("{}: {e}", path.display())))
}

/// Opens what `run` was given: a `SimSequence`, a `StereoSequence`, `"sim:<preset>"`, a ROS 2
/// bag (`.mcap` file or rosbag2 folder) or a KITTI / stereo folder.
fn open_input(input: &Bound<'_, PyAny>) -> PyResult<Box<dyn StereoSource>> {
    if let Ok(sim) = input.cast::<PySimSequence>() {
        return Ok(Box::new(sim.get().sequence().clone().into_source()));
    }
    if let Ok(seq) = input.cast::<PyStereoSequence>() {
        return Ok(Box::new(seq.get().inner.clone()));
    }
    let text: PathBuf = input
        .extract()
        .map_err(|_| invalid("input: expected a path, 'sim:<preset>', a StereoSequence or a SimSequence"))?;
    if let Some(preset) = text.to_str().and_then(|s| s.strip_prefix("sim:")) {
        let preset = slam_sim::Preset::from_name(preset).py()?;
        let seq = preset.sequence(&slam_sim::SimConfig::default()).py()?;
        return Ok(Box::new(seq.into_source()));
    }
    let is_bag = if text.is_file() {
        text.extension().is_some_and(|e| e == "mcap")
    } else {
        text.join("metadata.yaml").is_file()
    };
    if is_bag {
        return Ok(Box::new(slam_camera::bag::BagStereoSource::open(&text).py()?));
    }
    if slam_camera::kitti::is_kitti_layout(&text) {
        return Ok(Box::new(slam_camera::open_kitti(&text).py()?));
    }
    Ok(Box::new(slam_camera::open_folder(&text, None).py()?))
}

/// Runs the whole pipeline over a sequence, like `slam-rs run`, with the GIL released.
///
/// `input`: a KITTI or stereo folder path, a ROS 2 bag (`.mcap` or rosbag2 folder),
/// `"sim:<preset>"`, a `StereoSequence` or a `SimSequence`. With `out`, writes trajectory.txt (TUM), trajectory_kitti.txt, map.ply and
/// report.json there. Returns a dict: `trajectory` `(N, 4, 4)`, `timestamps`, `map`
/// (`PointCloud`), `per_frame` (list of frame reports), `keyframes`, `loop_closures`,
/// `voxel_m`, `num_disparities`, `settings` (what changes the registration: kernel, photometric
/// term, disparity offset, depth taper, ...), `wall_s`, `frames_per_s`, `skipped_frames`, and `metrics`
/// (as `evaluate_trajectory`, against the input's ground truth re-anchored at the first frame)
/// or None. `odometry`: an external odometry's trajectory file (as `slam-rs run --odometry`).
/// `disparity_dir`: a folder of `NNNNNN.pfm` (or 16-bit `NNNNNN.png`, value / 256) disparities used
/// instead of matching (as `slam-rs run --disparity-dir`; frames without one are skipped).
#[pyfunction]
#[pyo3(signature = (input, out=None, *, method="gicp", voxel=None, max_depth=None, num_disparities=None,
    loop_closure=true, max_frames=None, huber=0.5, huber_spread=0.6, prediction_translation_weight=0.1,
    prediction_rotation_weight=0.0, disparity_offset=0.0, depth_taper=0.0, keyframe_overlap=0.0, photometric=100.0,
    photometric_huber=0.75, subpixel="intensity", odometry=None, disparity_dir=None))]
#[allow(clippy::too_many_arguments)]
pub fn run<'py>(
    py: Python<'py>,
    input: &Bound<'py, PyAny>,
    out: Option<PathBuf>,
    method: &str,
    voxel: Option<f32>,
    max_depth: Option<f32>,
    num_disparities: Option<u32>,
    loop_closure: bool,
    max_frames: Option<usize>,
    huber: f64,
    huber_spread: f64,
    prediction_translation_weight: f64,
    prediction_rotation_weight: f64,
    disparity_offset: f64,
    depth_taper: f32,
    keyframe_overlap: f64,
    photometric: f64,
    photometric_huber: f64,
    subpixel: &str,
    odometry: Option<PathBuf>,
    disparity_dir: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let prior = odometry.as_deref().map(MotionPrior::read).transpose().py()?;
    // Frames are read and decoded on a thread of their own, ahead of the odometry.
    let mut source = slam_camera::Prefetched::new(open_input(input)?, slam_camera::Prefetched::DEFAULT_DEPTH).py()?;
    let defaults = OdometrySettings::default();
    let s = settings(
        source.rig(),
        method,
        voxel,
        max_depth,
        num_disparities,
        loop_closure,
        defaults.max_iterations,
        defaults.local_map_keyframes,
        defaults.min_fitness,
        RunFlags {
            huber,
            huber_spread,
            prediction_translation_weight,
            prediction_rotation_weight,
            disparity_offset,
            depth_taper,
            keyframe_overlap,
            photometric,
            photometric_huber,
            subpixel: parse_subpixel(subpixel)?,
        },
    )?;
    let num_disparities = s.matcher.num_disparities;
    let recorded = s.recorded();
    let result = py.detach(|| run_source(&mut source, s, max_frames, prior, disparity_dir.as_deref())).py()?;
    if result.reports.is_empty() {
        return Err(invalid(format!("input: no frame could be processed ({} skipped)", result.skipped.len())));
    }
    let n = result.reports.len() as f64;
    let summary = serde_json::json!({
        "frames": result.reports.len(), "skipped_frames": result.skipped, "method": parse_method(method)?.name(),
        "voxel_m": result.odometry.voxel_m(), "num_disparities": num_disparities, "settings": recorded,
        "wall_s": result.wall_s,
        "frames_per_s": n / result.wall_s.max(1e-9), "keyframes": result.odometry.keyframes().len(),
        "loop_closures": result.odometry.loop_closures(), "map_points": result.map.len(), "metrics": result.metrics,
    });
    if let Some(dir) = &out {
        write_outputs(dir, &result, &summary)?;
    }
    let d = json_to_py(py, &summary)?.cast_into::<PyDict>()?;
    d.set_item("trajectory", poses_to_array(py, &result.trajectory))?;
    d.set_item("timestamps", vec_to_array1(py, result.timestamps.clone()))?;
    let per_frame = PyList::empty(py);
    for r in &result.reports {
        per_frame.append(report_to_py(py, r)?)?;
    }
    d.set_item("per_frame", per_frame)?;
    d.set_item("map", Py::new(py, PyPointCloud::from_cloud(result.map))?)?;
    Ok(d)
}

/// Adds this module's functions and classes.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySlam>()?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    Ok(())
}
