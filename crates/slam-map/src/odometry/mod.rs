//! Stereo odometry: each [`StereoFrame`] goes through disparity -> cloud -> registration
//! against a local map of recent keyframes -> pose, with a constant-velocity prediction,
//! failure handling, keyframes, loop closure and a keyframe pose graph.
//!
//! The world frame is the first camera's frame. A frame whose registration fails (too few
//! inliers, degenerate geometry, no convergence) keeps its predicted pose, is flagged in its
//! [`FrameReport`] and never becomes a keyframe, so it cannot corrupt the map.

mod keyframes;
mod motion_prior;
mod settings;
mod stereo_noise;

use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Matrix6};
use serde::Serialize;
use slam_camera::{StereoFrame, StereoRig};
use slam_cloud::{PointCloud, VoxelMode, occupied_voxel_count, uniform_sample, voxel_downsample_on_grid};
use slam_disparity::{DisparityImage, Matcher, MatcherParams, SpeckleFilter};
use slam_icp::{Method, PrepareSettings, PreparedCloud, Registration, RegistrationSettings, RobustKernel, Workspace};

pub use keyframes::Keyframe;
pub use motion_prior::MotionPrior;
pub use settings::{OdometrySettings, RecordedSettings};
pub use stereo_noise::StereoNoise;

use crate::error::{Error, Result};
use crate::pose_graph::{PoseGraph, PoseGraphSettings};
use crate::voxel_map::{ExportFilter, VoxelMap, VoxelMapSettings};

/// Frames with fewer registration points than this keep their predicted pose.
const MIN_FRAME_POINTS: usize = 30;

/// Wall time of each stage for one frame, milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StageTimings {
    /// Block matching (when it was computed ahead by
    /// [`StereoOdometry::process_with_lookahead`], the time it took on its own thread, not part
    /// of `total_ms`).
    pub disparity_ms: f64,
    /// Back-projection and downsampling (when computed ahead, their time on that thread).
    pub cloud_ms: f64,
    /// Preparing the frame cloud and registering it.
    pub registration_ms: f64,
    /// Of `registration_ms`: waiting for the local map prepared in the background since the
    /// last keyframe (see [`OdometrySettings::background_local_map`]).
    pub local_map_wait_ms: f64,
    /// Keyframe insertion, loop closure and the local-map rebuild (only its merge when the
    /// map is prepared in the background).
    pub map_ms: f64,
    /// The whole frame.
    pub total_ms: f64,
}

/// What happened to one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct FrameFlags {
    /// The registration was not trusted: the predicted pose was kept.
    pub registration_failed: bool,
    /// The geometry left some direction unconstrained (a wall, a corridor).
    pub degenerate: bool,
    /// Too few inliers.
    pub low_fitness: bool,
    /// The registration stopped at its iteration cap before its steps fell below the
    /// convergence thresholds; its pose is still used unless another check failed.
    pub not_converged: bool,
    /// The frame became a keyframe.
    pub keyframe: bool,
    /// A loop closure was accepted at this frame and the pose graph optimised.
    pub loop_closure: bool,
    /// The prediction came from an external motion prior (wheel odometry, an IMU), not from
    /// the constant-velocity model (see [`StereoOdometry::process_with_prior`]).
    pub motion_prior: bool,
}

/// The outcome of one frame.
#[allow(non_snake_case)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FrameReport {
    /// Index of the frame in its source.
    pub index: usize,
    /// Capture time, seconds.
    pub timestamp_s: f64,
    /// Estimated camera-to-world pose (before any later loop closure).
    pub T_world_camera: Isometry3<f64>,
    /// Points back-projected from the disparity.
    pub points: usize,
    /// Points registered after downsampling.
    pub registration_points: usize,
    /// Inlier ratio of the registration (1 for the first frame).
    pub fitness: f64,
    /// RMS inlier distance, metres.
    pub rmse_m: f64,
    /// Registration iterations.
    pub iterations: usize,
    /// Smallest / largest eigenvalue of the registration's scaled information (0 when no
    /// registration ran): near 0 means some direction is unconstrained.
    pub condition_ratio: f64,
    /// Flags.
    pub flags: FrameFlags,
    /// Stage timings.
    pub timings: StageTimings,
}

/// A loop closure that was accepted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LoopClosure {
    /// Keyframe index of the older keyframe.
    pub from_keyframe: usize,
    /// Keyframe index of the newer keyframe.
    pub to_keyframe: usize,
    /// Fitness of the verifying registration.
    pub fitness: f64,
    /// RMSE of the verifying registration, metres.
    pub rmse_m: f64,
    /// How far the newer keyframe moved when the graph was optimised, metres.
    pub correction_m: f64,
}

/// The stereo odometry and mapping pipeline. Feed frames in order with [`StereoOdometry::process`].
#[derive(Debug)]
pub struct StereoOdometry {
    rig: StereoRig,
    settings: OdometrySettings,
    matcher: Matcher,
    disparity: DisparityImage,
    workspace: Workspace,
    voxel_m: Option<f32>,
    max_depth_m: Option<f32>,
    pixel_step: u32,
    keyframes: Vec<Keyframe>,
    /// Local map in the world frame, prepared as a registration target.
    target: Option<PreparedCloud>,
    /// The local map's merged cloud, kept to build [`Self::coarse_target`] on demand.
    target_cloud: PointCloud,
    /// The local map with coarser pyramid levels (4 and 2 voxels), built when a frame has no
    /// measured velocity to start from; dropped when the local map changes.
    coarse_target: Option<PreparedCloud>,
    /// The next local map, being prepared on a thread of its own while the next frame's
    /// disparity and cloud are computed; it replaces `target` before that frame registers.
    pending_target: Option<std::thread::JoinHandle<Result<(PreparedCloud, PointCloud)>>>,
    /// How long the current frame waited for `pending_target`.
    local_map_wait: Duration,
    /// How long the current frame's disparity took (on its own thread when computed ahead).
    disparity_time: Duration,
    /// How long its clouds took on their own thread, when they were computed ahead.
    cloud_time: Option<Duration>,
    /// Per processed frame: its keyframe and `T_keyframe_frame`.
    frames: Vec<(usize, Isometry3<f64>, f64)>,
    last_pose: Isometry3<f64>,
    velocity: Isometry3<f64>,
    /// The motion between the two frames before those (`velocity` one frame earlier).
    previous_velocity: Isometry3<f64>,
    /// Estimated world pose of the camera for the frame being processed, chosen when the
    /// previous frame came in: its registration cloud is keyed on the world's voxels through it
    /// ([`CloudStage::registration_cloud`]).
    frame_grid: Isometry3<f64>,
    /// The same for the frame after it: the constant-velocity pose two frames past the last
    /// processed one, known before this frame registers, so that the next frame's clouds are
    /// the same whether they are computed ahead or in line.
    next_grid: Isometry3<f64>,
    /// Frames registered in a row (0 after a failure): the velocity is measured from 2 on.
    tracked_frames: usize,
    graph: PoseGraph,
    loops: Vec<LoopClosure>,
    /// The last frame's back-projected cloud (camera frame, before downsampling).
    last_cloud: PointCloud,
    /// The next frame's disparity, computed while this frame registered
    /// ([`StereoOdometry::process_with_lookahead`]).
    ahead: Option<AheadDisparity>,
    /// The matcher of those disparities (the frame matcher's settings) and a spare buffer.
    ahead_matcher: Option<Matcher>,
    spare_disparity: Option<DisparityImage>,
}

/// A frame's disparity and clouds computed ahead of its turn, and what they were computed with.
#[derive(Debug)]
struct AheadDisparity {
    index: usize,
    timestamp_s: f64,
    params: MatcherParams,
    /// The disparity, its offset already added by the cloud stage.
    disparity: DisparityImage,
    elapsed: Duration,
    clouds: AheadClouds,
}

impl AheadDisparity {
    /// Whether this is `frame`'s disparity under the matcher settings `params` and its clouds
    /// under the cloud stage `stage`.
    fn is_for(&self, frame: &StereoFrame, params: &MatcherParams, stage: Option<&CloudStage>) -> bool {
        self.index == frame.index
            && self.timestamp_s.to_bits() == frame.timestamp_s.to_bits()
            && self.params == *params
            && (self.disparity.width, self.disparity.height) == (frame.width(), frame.height())
            && stage == Some(&self.clouds.stage)
    }
}

/// Clouds computed ahead, and the stage that made them.
#[derive(Debug)]
struct AheadClouds {
    stage: CloudStage,
    cloud: PointCloud,
    down: PointCloud,
    elapsed: Duration,
}

/// What was computed ahead for the frame being processed.
#[derive(Debug)]
struct Precomputed {
    disparity: Duration,
    clouds: AheadClouds,
}

/// The cloud stage of a settled odometry (its sizes resolved by the first frame), as plain
/// values: a frame's disparity to its back-projected cloud and its registration cloud, the
/// same on any thread.
#[derive(Debug, Clone, Copy, PartialEq)]
struct CloudStage {
    rig: StereoRig,
    disparity_offset_px: f32,
    min_depth_m: f32,
    far_depth_m: f32,
    pixel_step: u32,
    voxel_m: f32,
    point_to_point: bool,
    depth_taper: f32,
    max_depth_m: f32,
}

impl CloudStage {
    /// Back-projects `disparity` (adding the offset to it first) into a coloured camera-frame
    /// cloud.
    fn back_project(&self, disparity: &mut DisparityImage, frame: &StereoFrame) -> Result<PointCloud> {
        if self.disparity_offset_px != 0.0 {
            // NaN (invalid) stays NaN.
            disparity.data_px.iter_mut().for_each(|d| *d += self.disparity_offset_px);
        }
        let opts = slam_cloud::DisparityToCloud {
            min_depth_m: self.min_depth_m,
            max_depth_m: self.far_depth_m,
            pixel_step: self.pixel_step,
            ..slam_cloud::DisparityToCloud::default()
        };
        let mut cloud = slam_cloud::from_disparity(disparity, &self.rig, Some(&frame.left), &opts)?;
        cloud.pixels = None;
        Ok(cloud)
    }

    /// The registration cloud of a back-projected cloud: voxel centroids (or, for the
    /// point-to-point metrics, a uniform sample as large), thinned in the soft depth band.
    /// The voxels are the world's, through `T_world_camera`, an estimate of the frame's pose:
    /// the local map is downsampled on the same grid, so a frame's centroids and the map's
    /// sample the same patches of a surface. On a grid of the camera's own, every centroid
    /// would sit offset from the map's by the camera's motion modulo a voxel, nearly the same
    /// offset for every pair along a plane, and the photometric term's linear intensity model,
    /// extrapolated over it, would bias the pose.
    #[allow(non_snake_case)]
    fn registration_cloud(
        &self,
        cloud: &PointCloud,
        frame_index: usize,
        T_world_camera: &Isometry3<f64>,
    ) -> Result<PointCloud> {
        if cloud.is_empty() {
            return Ok(PointCloud::default());
        }
        let mut down = if self.point_to_point {
            // As many points as there are occupied voxels, sampled uniformly.
            match occupied_voxel_count(&cloud.positions, self.voxel_m)? {
                0 => PointCloud::default(),
                voxels => uniform_sample(cloud, cloud.len().div_ceil(voxels))?,
            }
        } else {
            let grid: Isometry3<f32> = nalgebra::convert(*T_world_camera);
            voxel_downsample_on_grid(cloud, self.voxel_m, VoxelMode::Centroid, &grid)?
        };
        self.taper_far_points(&mut down, frame_index)?;
        Ok(down)
    }

    /// Thins the registration points in the soft band around the depth limit: a point at depth
    /// `z` stays with probability `((1 + t) L - z) / (2 t L)`, drawn from a hash of the frame
    /// and point index (deterministic). A hard cut at a noisy depth keeps the points whose noise
    /// happens to bring them nearer, a bias of about a noise sigma that moves with the camera; a
    /// linear ramp of width `2 t L` shrinks it to about `sigma^2 / (t L)`.
    fn taper_far_points(&self, down: &mut PointCloud, frame_index: usize) -> Result<()> {
        let t = self.depth_taper;
        if t <= 0.0 {
            // Back-projection already cut at the limit.
            return Ok(());
        }
        let limit = self.max_depth_m;
        let (near, far) = (limit * (1.0 - t), limit * (1.0 + t));
        let keep: Vec<bool> = down
            .positions
            .iter()
            .enumerate()
            .map(|(i, p)| p.z <= near || (p.z < far && unit_hash(frame_index, i) < (far - p.z) / (far - near)))
            .collect();
        Ok(down.retain_mask(&keep)?)
    }
}

/// Relative change of the frame interval below which constant velocity keeps the measured
/// motion as it is (time stamp jitter, not a change of rate).
const RATE_TOLERANCE: f64 = 0.25;

/// Longest stretch of the measured motion over a longer interval (a gap of more frames is
/// bridged by that many steps' motion, no more).
const MAX_INTERVAL_RATIO: f64 = 4.0;

/// A uniform number in [0, 1) from a frame and point index (splitmix64).
fn unit_hash(frame_index: usize, i: usize) -> f32 {
    let mut z = ((frame_index as u64) << 32 ^ i as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 40) as f32 / (1u64 << 24) as f32
}

/// `settings` for preparing `cloud`: a cloud that carries its own normals and covariances (the
/// stereo noise model's) keeps them instead of estimating plane covariances.
fn keeping_geometry(cloud: &PointCloud, mut settings: PrepareSettings) -> PrepareSettings {
    if cloud.covariances.is_some() && cloud.normals.is_some() {
        settings.covariances = false;
        settings.normals = true;
    }
    settings
}

/// A robust kernel whose scale is given in voxels, with the scale in metres.
fn kernel_in_metres(kernel: RobustKernel, voxel_m: f64) -> RobustKernel {
    kernel.scale().map_or(kernel, |c| kernel.with_scale(c * voxel_m))
}

/// Reorders a rotation-first 6x6 information into the pose graph's translation-first order.
fn translation_first(info: &Matrix6<f64>) -> Matrix6<f64> {
    let mut out = Matrix6::zeros();
    for r in 0..6 {
        for c in 0..6 {
            out[((r + 3) % 6, (c + 3) % 6)] = info[(r, c)];
        }
    }
    out
}

/// Information of a relative-pose measurement `T_target_source` from its registration:
/// the registration's left-perturbation information (target frame, rotation first, unit
/// weights) moved to the pose graph's right perturbation and scaled by the residual variance.
fn edge_information(reg: &Registration, floor_m: f64) -> Matrix6<f64> {
    let ad = crate::se3::adjoint(&reg.T_target_source);
    let sigma2 = reg.rmse_m.max(floor_m).powi(2);
    let info = ad.transpose() * translation_first(&reg.information) * ad / sigma2;
    // Symmetrise against rounding; fall back to a weak isotropic prior when degenerate.
    let info = (info + info.transpose()) * 0.5;
    if info.iter().all(|v| v.is_finite()) { info } else { Matrix6::identity() }
}

impl StereoOdometry {
    /// A pipeline for frames of `rig`.
    pub fn new(rig: StereoRig, settings: OdometrySettings) -> Result<Self> {
        rig.validate().map_err(|e| Error::InvalidSetting { name: "rig", message: e.to_string() })?;
        let matcher = Matcher::new(settings.matcher)?;
        let voxel_m = settings.voxel_m;
        let max_depth_m = settings.max_depth_m;
        if let Some(v) = voxel_m
            && !(v.is_finite() && v > 0.0)
        {
            return Err(Error::InvalidSetting {
                name: "voxel_m",
                message: format!("{v} must be a positive size in metres"),
            });
        }
        let t = settings.depth_taper;
        if !(0.0..1.0).contains(&t) {
            return Err(Error::InvalidSetting {
                name: "depth_taper",
                message: format!("{t} must be a fraction of the depth limit in [0, 1)"),
            });
        }
        for (name, v) in [
            ("photometric_weight", settings.photometric_weight),
            ("photometric_huber", settings.photometric_huber),
            ("kernel_spread", settings.kernel_spread),
            ("prediction_translation_weight", settings.prediction_translation_weight),
            ("prediction_rotation_weight", settings.prediction_rotation_weight),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::InvalidSetting { name, message: format!("{v} must be finite and >= 0") });
            }
        }
        let overlap = settings.keyframe_min_overlap;
        if !(0.0..=1.0).contains(&overlap) {
            return Err(Error::InvalidSetting {
                name: "keyframe_min_overlap",
                message: format!("{overlap} must be a fraction of the frame's points in [0, 1]"),
            });
        }
        Ok(Self {
            rig,
            settings,
            matcher,
            disparity: DisparityImage::new_invalid(0, 0),
            workspace: Workspace::new(),
            voxel_m,
            max_depth_m,
            pixel_step: 1,
            keyframes: Vec::new(),
            target: None,
            target_cloud: PointCloud::default(),
            coarse_target: None,
            pending_target: None,
            local_map_wait: Duration::ZERO,
            disparity_time: Duration::ZERO,
            cloud_time: None,
            frames: Vec::new(),
            last_pose: Isometry3::identity(),
            velocity: Isometry3::identity(),
            previous_velocity: Isometry3::identity(),
            frame_grid: Isometry3::identity(),
            next_grid: Isometry3::identity(),
            tracked_frames: 0,
            graph: PoseGraph::new(),
            loops: Vec::new(),
            last_cloud: PointCloud::default(),
            ahead: None,
            ahead_matcher: None,
            spare_disparity: None,
        })
    }

    /// The rig frames are expected from.
    pub fn rig(&self) -> &StereoRig {
        &self.rig
    }

    /// The settings.
    pub fn settings(&self) -> &OdometrySettings {
        &self.settings
    }

    /// The registration voxel in use (known after the first frame), metres.
    pub fn voxel_m(&self) -> Option<f32> {
        self.voxel_m
    }

    /// Keyframes so far, with their current (optimised) poses.
    pub fn keyframes(&self) -> &[Keyframe] {
        &self.keyframes
    }

    /// Accepted loop closures.
    pub fn loop_closures(&self) -> &[LoopClosure] {
        &self.loops
    }

    /// The disparity of the last frame: after the first frame only on the grid of every
    /// `pixel_step`-th row and column the cloud samples (NaN elsewhere), see
    /// [`MatcherParams::output_step`].
    pub fn last_disparity(&self) -> &DisparityImage {
        &self.disparity
    }

    /// The last frame's cloud as back-projected (camera frame, depth-limited, coloured, before
    /// the registration voxel): what the odometry registered, for exporting or comparing.
    pub fn last_cloud(&self) -> &PointCloud {
        &self.last_cloud
    }

    /// Camera-to-world pose of every processed frame, with loop-closure corrections applied.
    pub fn trajectory(&self) -> Vec<Isometry3<f64>> {
        self.frames
            .iter()
            .map(|(kf, t_kf_frame, _)| match self.keyframes.get(*kf) {
                Some(k) => k.T_world_keyframe * t_kf_frame,
                None => *t_kf_frame,
            })
            .collect()
    }

    /// Capture times of every processed frame, seconds.
    pub fn timestamps(&self) -> Vec<f64> {
        self.frames.iter().map(|f| f.2).collect()
    }

    /// The depth limit: as set, or (until the first frame resolves it) a loose 3 px disparity.
    fn max_depth_m(&self) -> f32 {
        self.max_depth_m.unwrap_or((self.rig.focal_baseline() / 3.0) as f32)
    }

    /// The farthest depth back-projected: the limit plus its soft band.
    fn far_depth_m(&self) -> f32 {
        self.max_depth_m() * (1.0 + self.settings.depth_taper)
    }

    /// The cloud stage with the sizes known so far (the voxel is 0 until the first frame
    /// resolves it; [`Self::settled_cloud_stage`] is the one to run).
    fn cloud_stage(&self) -> CloudStage {
        CloudStage {
            rig: self.rig,
            disparity_offset_px: self.settings.disparity_offset_px as f32,
            min_depth_m: self.settings.min_depth_m,
            far_depth_m: self.far_depth_m(),
            pixel_step: self.pixel_step,
            voxel_m: self.voxel_m.unwrap_or(0.0),
            point_to_point: self.point_to_point(),
            depth_taper: self.settings.depth_taper,
            max_depth_m: self.max_depth_m(),
        }
    }

    /// The cloud stage once the first frame has resolved the voxel and the depth limit.
    fn settled_cloud_stage(&self) -> Option<CloudStage> {
        (self.voxel_m.is_some() && self.max_depth_m.is_some()).then(|| self.cloud_stage())
    }

    /// Resolves the scene-dependent sizes from the first frame's cloud: the depth limit
    /// `max(fx * b / 15, 1.5 * median depth)` (a 15 px disparity has a 1.7% depth error at
    /// 0.25 px matching noise; near scenes keep their background) and the voxel.
    fn resolve_scene_sizes(&mut self, cloud: &mut PointCloud) -> Result<f32> {
        let median = keyframes::median_depth(cloud);
        if self.max_depth_m.is_none() {
            let limit = ((self.rig.focal_baseline() / 15.0) as f32).max(1.5 * median.unwrap_or(0.0));
            self.max_depth_m = Some(limit);
            let limit = self.far_depth_m();
            let keep: Vec<usize> = (0..cloud.len()).filter(|&i| cloud.positions[i].z <= limit).collect();
            if keep.len() < cloud.len() {
                *cloud = cloud.select(&keep)?;
            }
        }
        let voxel = self.voxel_m.unwrap_or_else(|| keyframes::voxel_from_depth(cloud));
        self.voxel_m = Some(voxel);
        // Visit every k-th row and column when a pixel at the median depth is much smaller
        // than a voxel: 4 pixels per voxel edge at that depth are plenty for a centroid.
        if self.settings.pixel_step == 0 {
            let footprint = median.unwrap_or(1.0) / self.rig.fx as f32;
            self.pixel_step = ((voxel / (4.0 * footprint)).floor() as u32).clamp(1, 4);
        } else {
            self.pixel_step = self.settings.pixel_step;
        }
        // The cloud samples every k-th row and column: the matcher need not decide the others.
        // Speckle regions are then counted on that grid, so their size limit shrinks by k^2.
        if self.pixel_step > 1 && self.settings.matcher.output_step == 1 {
            let step = self.pixel_step;
            let speckle = self
                .settings
                .matcher
                .speckle
                .map(|s| SpeckleFilter { max_size: (s.max_size / (step * step)).max(1), ..s });
            let params = MatcherParams { output_step: step, speckle, ..self.settings.matcher };
            self.matcher = Matcher::new(params).map(|m| m.with_path(self.matcher.path()))?;
        }
        Ok(voxel)
    }

    /// The stereo noise model, when the registration uses it.
    fn stereo_noise(&self, voxel_m: f32) -> Option<StereoNoise> {
        (matches!(self.settings.method, Method::Gicp) && self.settings.disparity_sigma_px > 0.0).then(|| StereoNoise {
            focal_baseline: self.rig.focal_baseline(),
            disparity_sigma_px: self.settings.disparity_sigma_px,
            plane_sigma_m: f64::from(voxel_m),
        })
    }

    /// Prepares a downsampled frame cloud for registration; with the stereo noise model the
    /// cloud gets its normals and covariances (kept for the local map).
    /// `coarse` adds the pyramid levels of a coarse-to-fine start.
    fn prepare_frame(&self, mut down: PointCloud, voxel_m: f32, coarse: bool) -> Result<(PointCloud, PreparedCloud)> {
        let mut settings = if coarse { self.pyramid_settings(voxel_m) } else { self.prepare_settings(voxel_m) };
        if self.point_to_point() && !coarse {
            // Already sampled; a voxel pass would put the points back on the grid's lattice.
            settings.voxel_m = None;
        }
        if let Some(noise) = self.stereo_noise(voxel_m) {
            noise.annotate(&mut down, settings.neighbours_k)?;
        }
        // A frame is a source; the few that become keyframes get their trees then.
        settings.target_search = false;
        let prepared = PreparedCloud::new(&down, &keeping_geometry(&down, settings))?;
        Ok((down, prepared))
    }

    /// [`Self::prepare_settings`] with coarser levels at 4 and 2 voxels.
    fn pyramid_settings(&self, voxel_m: f32) -> PrepareSettings {
        PrepareSettings { pyramid_factors: vec![4.0, 2.0], ..self.prepare_settings(voxel_m) }
    }

    /// Builds the local map with its coarse levels, on first use after each local-map change.
    fn ensure_coarse_target(&mut self, voxel_m: f32) -> Result<()> {
        if self.coarse_target.is_none() {
            let settings = keeping_geometry(&self.target_cloud, self.pyramid_settings(voxel_m));
            self.coarse_target = Some(PreparedCloud::named(&self.target_cloud, &settings, "local map")?);
        }
        Ok(())
    }

    /// Whether the frame-to-map metric is point-to-point. Its frames are sampled uniformly, as
    /// in the original method, instead of by voxel centroids: centroids of walls parallel to the
    /// voxel grid form a lattice, which point-to-point matches best unmoved (the synthetic
    /// rooms' frames then registered as standing still).
    fn point_to_point(&self) -> bool {
        self.settings.method.is_point_to_point()
    }

    /// Whether the frame-to-map registration has a photometric term (its metric has surfaces).
    fn photometric(&self) -> bool {
        self.settings.photometric_weight > 0.0 && !self.settings.method.is_point_to_point()
    }

    fn prepare_settings(&self, voxel_m: f32) -> PrepareSettings {
        PrepareSettings {
            voxel_m: Some(voxel_m),
            neighbours_k: 10,
            normals: matches!(self.settings.method, Method::PointToPlane),
            covariances: matches!(self.settings.method, Method::Gicp),
            colour: false,
            pyramid_factors: Vec::new(),
            morton_order: true,
            target_search: true,
            photometric: self.photometric(),
        }
    }

    fn registration_settings(&self, voxel_m: f32) -> RegistrationSettings {
        RegistrationSettings {
            method: self.settings.method,
            kernel: kernel_in_metres(self.settings.kernel, f64::from(voxel_m)),
            kernel_spread: self.settings.kernel_spread,
            max_iterations: self.settings.max_iterations,
            rotation_eps_rad: 1e-4,
            translation_eps_m: 1e-2 * f64::from(voxel_m),
            max_correspondence_m: 3.0 * f64::from(voxel_m),
            min_fitness: self.settings.min_fitness,
            degenerate_ratio: self.settings.degenerate_ratio,
            // Point-to-point ignores it (RegistrationSettings::uses_photometric).
            photometric_weight: self.settings.photometric_weight,
            photometric_huber: self.settings.photometric_huber,
            ..RegistrationSettings::default()
        }
    }

    /// Processes the next frame of the sequence, predicted by constant velocity.
    pub fn process(&mut self, frame: &StereoFrame) -> Result<FrameReport> {
        self.process_with_prior(frame, None)
    }

    /// Processes the next frame with an external motion prior: `motion_prior` is the camera's
    /// motion since the previous processed frame, `T_previous_current` (wheel odometry or an
    /// IMU, expressed in the camera frame). It replaces the constant-velocity prediction, so a
    /// registration that fails keeps the prior's pose, and the coarse-to-fine start after a
    /// failure is skipped. `None` is [`StereoOdometry::process`]. A non-finite prior is an error.
    pub fn process_with_prior(
        &mut self,
        frame: &StereoFrame,
        motion_prior: Option<&Isometry3<f64>>,
    ) -> Result<FrameReport> {
        self.process_with_lookahead(frame, motion_prior, None)
    }

    /// [`StereoOdometry::process_with_prior`] that also computes the disparity and the clouds of
    /// `next`, the frame that will be processed after this one, on a thread of its own while
    /// this frame registers. When `next` then comes in, they are taken from there (computed with
    /// the same matcher settings and cloud stage, so results are the same as without the
    /// look-ahead; a frame that is not the announced one is matched as usual). Its
    /// `disparity_ms` and `cloud_ms` are then the times they took on that thread, overlapped
    /// with the previous frame. The first frame is never ahead: it settles the sizes. Inside a
    /// rayon pool (a caller limiting its threads) `next` is ignored.
    pub fn process_with_lookahead(
        &mut self,
        frame: &StereoFrame,
        motion_prior: Option<&Isometry3<f64>>,
        next: Option<&StereoFrame>,
    ) -> Result<FrameReport> {
        let start = Instant::now();
        self.check_frame(frame, motion_prior)?;
        self.advance_grids();
        let params = *self.matcher.params();
        let stage = self.settled_cloud_stage();
        let precomputed = match self.ahead.take() {
            Some(mut ahead) if ahead.is_for(frame, &params, stage.as_ref()) => {
                std::mem::swap(&mut self.disparity, &mut ahead.disparity);
                self.spare_disparity = Some(ahead.disparity);
                Some(Precomputed { disparity: ahead.elapsed, clouds: ahead.clouds })
            }
            stale => {
                self.spare_disparity = stale.map(|a| a.disparity).or(self.spare_disparity.take());
                self.matcher.compute_into(&frame.left, &frame.right, &mut self.disparity)?;
                None
            }
        };
        // Only once the first frame has settled the matcher's settings (its pixel step) and the
        // cloud stage's sizes; and not inside a caller's rayon pool, whose thread budget a thread
        // of its own would escape (as for the local map).
        let in_pool = rayon::current_thread_index().is_some();
        let next = next.filter(|n| !in_pool && (n.width(), n.height()) == (self.rig.width, self.rig.height));
        let (Some(next), Some(stage)) = (next, stage) else {
            return self.process_disparity(frame, motion_prior, start, precomputed);
        };
        let mut matcher = match self.ahead_matcher.take() {
            Some(m) if *m.params() == params => m,
            _ => Matcher::new(params)?.with_path(self.matcher.path()),
        };
        let mut buffer = self.spare_disparity.take().unwrap_or_else(|| DisparityImage::new_invalid(0, 0));
        let grid = self.next_grid;
        std::thread::scope(|scope| {
            let job = scope.spawn(move || {
                let t = Instant::now();
                let matched = matcher.compute_into(&next.left, &next.right, &mut buffer);
                let elapsed = t.elapsed();
                let t = Instant::now();
                let clouds = matched.map_err(Error::from).and_then(|()| {
                    let cloud = stage.back_project(&mut buffer, next)?;
                    let down = stage.registration_cloud(&cloud, next.index, &grid)?;
                    Ok(AheadClouds { stage, cloud, down, elapsed: t.elapsed() })
                });
                (matcher, buffer, elapsed, clouds)
            });
            let report = self.process_disparity(frame, motion_prior, start, precomputed);
            // A failed (or panicked) look-ahead leaves nothing ahead: that frame is matched again
            // in its turn, which reports its error there.
            if let Ok((matcher, disparity, elapsed, clouds)) = job.join() {
                self.ahead_matcher = Some(matcher);
                match clouds {
                    Ok(clouds) => {
                        let (index, timestamp_s) = (next.index, next.timestamp_s);
                        self.ahead = Some(AheadDisparity { index, timestamp_s, params, disparity, elapsed, clouds });
                    }
                    Err(_) => self.spare_disparity = Some(disparity),
                }
            }
            report
        })
    }

    /// Processes the next frame with a disparity computed elsewhere instead of matching the
    /// pair: a stereo camera's own matcher, another algorithm, or a simulator's exact
    /// disparities (which separates the matcher's error from the rest of the pipeline).
    /// `disparity` holds the left view's disparity of every pixel of `frame`, in pixels; a
    /// value that is not finite and positive counts as invalid. The left image still colours
    /// the points, and `motion_prior` is as for [`StereoOdometry::process_with_prior`]. A
    /// disparity whose size differs from the frame's is an error.
    pub fn process_with_disparity(
        &mut self,
        frame: &StereoFrame,
        disparity: &DisparityImage,
        motion_prior: Option<&Isometry3<f64>>,
    ) -> Result<FrameReport> {
        let start = Instant::now();
        self.check_frame(frame, motion_prior)?;
        self.advance_grids();
        let pixels = frame.width() as usize * frame.height() as usize;
        if (disparity.width, disparity.height) != (frame.width(), frame.height()) || disparity.data_px.len() != pixels {
            return Err(Error::InvalidSetting {
                name: "disparity",
                message: format!(
                    "frame {}: the disparity is {}x{} with {} values but the frame is {}x{}",
                    frame.index,
                    disparity.width,
                    disparity.height,
                    disparity.data_px.len(),
                    frame.width(),
                    frame.height()
                ),
            });
        }
        // A disparity matched ahead (process_with_lookahead) belongs to the matcher's frame.
        if let Some(ahead) = self.ahead.take() {
            self.spare_disparity = Some(ahead.disparity);
        }
        self.disparity.width = disparity.width;
        self.disparity.height = disparity.height;
        self.disparity.data_px.clear();
        self.disparity.data_px.extend(
            disparity.data_px.iter().map(|&d| if d.is_finite() && d > 0.0 { d } else { DisparityImage::INVALID }),
        );
        self.process_disparity(frame, motion_prior, start, None)
    }

    /// Moves on to the next frame's grid pose (`frame_grid`, `next_grid`), as a frame comes in.
    fn advance_grids(&mut self) {
        self.frame_grid = self.next_grid;
        self.next_grid = self.last_pose * self.velocity * self.velocity;
    }

    /// The constant-velocity motion from the last frame to a frame at `timestamp_s`: the mean of
    /// the last two measured motions when they span equal intervals (within [`RATE_TOLERANCE`]),
    /// so that one frame's error does not set the next one's prediction, else the last one;
    /// stretched over the new interval when that differs from the last by more than
    /// [`RATE_TOLERANCE`] (a dropped or skipped frame, a camera whose rate changed), at most
    /// [`MAX_INTERVAL_RATIO`] times; time stamp jitter within the tolerance keeps the motion as
    /// measured. With it, whether the motion was kept as measured (not stretched).
    fn constant_velocity_step(&self, timestamp_s: f64) -> (Isometry3<f64>, bool) {
        let steady = |a: f64, b: f64| ((a / b) - 1.0).abs() <= RATE_TOLERANCE;
        let (velocity, ratio) = match self.frames.as_slice() {
            [.., (_, _, first), (_, _, before), (_, _, last)]
                if self.tracked_frames >= 3 && steady(before - first, last - before) =>
            {
                let mean = (crate::se3::log(&self.velocity) + crate::se3::log(&self.previous_velocity)) * 0.5;
                (crate::se3::exp(&mean), Some((timestamp_s - last) / (last - before)))
            }
            [.., (_, _, before), (_, _, last)] => (self.velocity, Some((timestamp_s - last) / (last - before))),
            _ => (self.velocity, None),
        };
        match ratio {
            Some(r) if r.is_finite() && r >= 0.0 && (r - 1.0).abs() > RATE_TOLERANCE => {
                (crate::se3::exp(&(crate::se3::log(&velocity) * r.min(MAX_INTERVAL_RATIO))), false)
            }
            _ => (velocity, true),
        }
    }

    /// Checks a frame's size and prior before it is processed.
    fn check_frame(&self, frame: &StereoFrame, motion_prior: Option<&Isometry3<f64>>) -> Result<()> {
        if let Some(prior) = motion_prior
            && !prior.to_homogeneous().iter().all(|v| v.is_finite())
        {
            return Err(Error::InvalidSetting {
                name: "motion_prior",
                message: format!("frame {}: the motion prior has non-finite entries", frame.index),
            });
        }
        if (frame.width(), frame.height()) != (self.rig.width, self.rig.height) {
            return Err(Error::InvalidSetting {
                name: "frame",
                message: format!(
                    "frame {} is {}x{} but the rig is {}x{}",
                    frame.index,
                    frame.width(),
                    frame.height(),
                    self.rig.width,
                    self.rig.height
                ),
            });
        }
        Ok(())
    }

    /// The rest of [`StereoOdometry::process_with_prior`] once `self.disparity` holds the
    /// frame's disparity (`precomputed`: how long it took when it was computed ahead).
    fn process_disparity(
        &mut self,
        frame: &StereoFrame,
        motion_prior: Option<&Isometry3<f64>>,
        start: Instant,
        precomputed: Option<Precomputed>,
    ) -> Result<FrameReport> {
        let t_disparity = start.elapsed();
        self.disparity_time = precomputed.as_ref().map_or(t_disparity, |p| p.disparity);
        self.local_map_wait = Duration::ZERO;
        let ahead_clouds = precomputed.map(|p| p.clouds);
        // Clouds computed ahead were checked against the settled stage (`AheadDisparity::is_for`).
        let (cloud, down, voxel_m) = match ahead_clouds {
            Some(ahead) => {
                self.cloud_time = Some(ahead.elapsed);
                (ahead.cloud, ahead.down, ahead.stage.voxel_m)
            }
            None => {
                self.cloud_time = None;
                let mut cloud = self.cloud_stage().back_project(&mut self.disparity, frame)?;
                let voxel_m = match (self.voxel_m, self.max_depth_m) {
                    (Some(v), Some(_)) => v,
                    _ => self.resolve_scene_sizes(&mut cloud)?,
                };
                let down = self.cloud_stage().registration_cloud(&cloud, frame.index, &self.frame_grid)?;
                (cloud, down, voxel_m)
            }
        };
        // The predicted motion since the previous frame: the prior when given (the first frame
        // has no previous one), else constant velocity.
        let prior = motion_prior.filter(|_| !self.frames.is_empty());
        // Only a motion measured over the same interval is weighed in as a prediction (below): a
        // stretched one, or an external prior with errors of its own (a slipping wheel), only
        // starts the search.
        let (step, weighable) = match prior {
            Some(p) => (*p, false),
            None => self.constant_velocity_step(frame.timestamp_s),
        };
        let prediction = self.last_pose * step;
        let mut flags = FrameFlags { motion_prior: prior.is_some(), ..FrameFlags::default() };
        let t_cloud = start.elapsed();
        let registration_points = down.len();
        if registration_points < MIN_FRAME_POINTS {
            // Nothing to register (a blank wall, a covered lens): keep the prediction.
            flags.registration_failed = true;
            return Ok(self.finish_frame(
                frame,
                prediction,
                cloud,
                registration_points,
                (0.0, 0.0, 0, 0.0),
                flags,
                start,
                (t_disparity, t_cloud, t_cloud),
            ));
        }
        // No measured velocity (the start, after a failure): the prediction may be several voxels
        // off, and a robust kernel narrows the basin (large residuals stop pulling), so the frame
        // first converges coarse to fine (4, 2, 1 voxels) without the kernel, then refines.
        let coarse_start = self.tracked_frames < 2 && prior.is_none();
        self.install_pending_target()?;
        if coarse_start && self.target.is_some() {
            self.ensure_coarse_target(voxel_m)?;
        }
        let (down, source) = self.prepare_frame(down, voxel_m, coarse_start)?;
        let mut condition_ratio = 0.0;
        let (pose, fitness, rmse_m, iterations, registration) = match &self.target {
            None => (Isometry3::identity(), 1.0, 0.0, 0, None),
            Some(target) => {
                // The prediction also weighs in once it rests on a measured motion.
                let (prior_translation_weight, prior_rotation_weight) = if weighable && !coarse_start {
                    (self.settings.prediction_translation_weight, self.settings.prediction_rotation_weight)
                } else {
                    (0.0, 0.0)
                };
                let settings = RegistrationSettings {
                    prior_translation_weight,
                    prior_rotation_weight,
                    ..self.registration_settings(voxel_m)
                };
                let start = match (coarse_start, &self.coarse_target) {
                    (true, Some(coarse_target)) => {
                        let plain =
                            RegistrationSettings { kernel: RobustKernel::None, use_pyramid: true, ..settings.clone() };
                        slam_icp::register_with_workspace(
                            &source,
                            coarse_target,
                            &prediction,
                            &plain,
                            &mut self.workspace,
                        )?
                        .T_target_source
                    }
                    _ => prediction,
                };
                let reg = slam_icp::register_with_workspace(&source, target, &start, &settings, &mut self.workspace)?;
                flags.degenerate = reg.degenerate;
                condition_ratio = reg.condition_ratio;
                flags.low_fitness = reg.low_fitness;
                flags.not_converged = !reg.converged;
                let plausible = (prediction.inverse() * reg.T_target_source).translation.vector.norm()
                    < 10.0 * f64::from(voxel_m) + 2.0 * step.translation.vector.norm();
                if reg.degenerate || reg.low_fitness || !plausible {
                    flags.registration_failed = true;
                    (prediction, reg.fitness, reg.rmse_m, reg.iterations, None)
                } else {
                    (reg.T_target_source, reg.fitness, reg.rmse_m, reg.iterations, Some(reg))
                }
            }
        };
        let t_registration = start.elapsed();
        let make_keyframe = match self.keyframes.last() {
            None => true,
            Some(kf) => {
                let delta = kf.T_world_keyframe.inverse() * pose;
                let move_m = self.settings.keyframe_translation_m.unwrap_or(8.0 * f64::from(voxel_m));
                !flags.registration_failed
                    && (delta.translation.vector.norm() > move_m
                        || delta.rotation.angle().to_degrees() > self.settings.keyframe_rotation_deg
                        || fitness < self.settings.keyframe_min_overlap)
            }
        };
        if make_keyframe {
            flags.keyframe = true;
            flags.loop_closure = self.add_keyframe(frame.index, pose, down, source, registration.as_ref(), voxel_m)?;
        }
        Ok(self.finish_frame(
            frame,
            pose,
            cloud,
            registration_points,
            (fitness, rmse_m, iterations, condition_ratio),
            flags,
            start,
            (t_disparity, t_cloud, t_registration),
        ))
    }

    /// Updates the motion model and the trajectory with the frame's pose and builds its report.
    #[allow(clippy::too_many_arguments)]
    fn finish_frame(
        &mut self,
        frame: &StereoFrame,
        pose: Isometry3<f64>,
        cloud: PointCloud,
        registration_points: usize,
        (fitness, rmse_m, iterations, condition_ratio): (f64, f64, usize, f64),
        flags: FrameFlags,
        start: Instant,
        (t_disparity, t_cloud, t_registration): (Duration, Duration, Duration),
    ) -> FrameReport {
        self.previous_velocity = self.velocity;
        self.velocity = if self.frames.is_empty() { Isometry3::identity() } else { self.last_pose.inverse() * pose };
        self.tracked_frames = if flags.registration_failed { 0 } else { self.tracked_frames + 1 };
        self.last_pose = pose;
        if flags.loop_closure
            && let Some(kf) = self.keyframes.last()
        {
            // The graph moved the newest keyframe (this frame): carry the pose along.
            self.last_pose = kf.T_world_keyframe;
        }
        if self.keyframes.is_empty() {
            // No keyframe yet (the first frames had no points): anchor the trajectory here.
            self.frames.push((usize::MAX, self.last_pose, frame.timestamp_s));
        } else {
            let kf_index = self.keyframes.len() - 1;
            let t_kf_frame = self.keyframes[kf_index].T_world_keyframe.inverse() * self.last_pose;
            self.frames.push((kf_index, t_kf_frame, frame.timestamp_s));
        }
        let points = cloud.len();
        self.last_cloud = cloud;
        let total = start.elapsed();
        let ms = |d: Duration| d.as_secs_f64() * 1e3;
        FrameReport {
            index: frame.index,
            timestamp_s: frame.timestamp_s,
            T_world_camera: self.last_pose,
            points,
            registration_points,
            fitness,
            rmse_m,
            iterations,
            condition_ratio,
            flags,
            timings: StageTimings {
                disparity_ms: ms(self.disparity_time),
                cloud_ms: ms(self.cloud_time.unwrap_or(t_cloud.saturating_sub(t_disparity))),
                registration_ms: ms(t_registration.saturating_sub(t_cloud)),
                local_map_wait_ms: ms(self.local_map_wait),
                map_ms: ms(total.saturating_sub(t_registration)),
                total_ms: ms(total),
            },
        }
    }

    /// Adds a keyframe, rebuilds the local map and looks for a loop closure (returned: whether
    /// one was accepted).
    fn add_keyframe(
        &mut self,
        frame_index: usize,
        pose: Isometry3<f64>,
        cloud: PointCloud,
        mut prepared: PreparedCloud,
        registration: Option<&Registration>,
        voxel_m: f32,
    ) -> Result<bool> {
        // A keyframe is the target of loop-closure checks.
        prepared.build_trees()?;
        let node = self.graph.add_node(pose);
        if let (Some(reg), Some(prev)) = (registration, self.keyframes.last()) {
            let t_prev_cur = prev.T_world_keyframe.inverse() * pose;
            // The registration constrained T_world_cur; express it on the relative pose.
            let info = edge_information(reg, f64::from(voxel_m) * 0.05);
            let prev_node = self.keyframes.len() - 1;
            self.graph.add_edge(prev_node, node, t_prev_cur, info)?;
        } else if let Some(prev) = self.keyframes.last() {
            let t_prev_cur = prev.T_world_keyframe.inverse() * pose;
            self.graph.add_edge(self.keyframes.len() - 1, node, t_prev_cur, Matrix6::identity())?;
        }
        self.keyframes.push(Keyframe { frame_index, T_world_keyframe: pose, cloud, prepared });
        let closed = if self.settings.loop_closure { self.try_loop_closure(voxel_m)? } else { false };
        self.rebuild_local_map(voxel_m)?;
        Ok(closed)
    }

    fn rebuild_local_map(&mut self, voxel_m: f32) -> Result<()> {
        let first = self.keyframes.len().saturating_sub(self.settings.local_map_keyframes.max(1));
        let local = &self.keyframes[first..];
        let total: usize = local.iter().map(|kf| kf.cloud.len()).sum();
        let mut merged = PointCloud::default();
        merged.positions.reserve(total);
        // Keyframe covariances (stereo noise along each keyframe's rays) move with the points.
        let with_geometry = local.iter().all(|kf| kf.cloud.covariances.is_some() && kf.cloud.normals.is_some());
        if with_geometry {
            merged.normals = Some(Vec::with_capacity(total));
            merged.covariances = Some(Vec::with_capacity(total));
        }
        // Colours only for the photometric term (its intensity gradients).
        if self.photometric() && local.iter().all(|kf| kf.cloud.colors.is_some()) {
            merged.colors = Some(local.iter().flat_map(|kf| kf.cloud.colors.iter().flatten().copied()).collect());
        }
        for kf in local {
            // Positions (and geometry; colours were gathered above when the photometric term
            // reads them): copying whole clouds just to move them would double the work.
            let t: Isometry3<f32> = nalgebra::convert(kf.T_world_keyframe);
            merged.positions.extend(kf.cloud.positions.iter().map(|p| t * p));
            if let (Some(dst_n), Some(dst_c), Some(src_n), Some(src_c)) =
                (merged.normals.as_mut(), merged.covariances.as_mut(), &kf.cloud.normals, &kf.cloud.covariances)
            {
                let r = t.rotation.to_rotation_matrix().into_inner();
                dst_n.extend(src_n.iter().map(|n| r * n));
                dst_c.extend(src_c.iter().map(|c| r * c * r.transpose()));
            }
        }
        let settings = keeping_geometry(&merged, self.prepare_settings(voxel_m));
        let job = move || -> Result<(PreparedCloud, PointCloud)> {
            Ok((PreparedCloud::named(&merged, &settings, "local map")?, merged))
        };
        // Called from inside a rayon pool (a caller limiting its threads), a thread of its own
        // would run the preparation on the global pool instead: keep it in line there.
        if !self.settings.background_local_map || rayon::current_thread_index().is_some() {
            let (target, cloud) = job()?;
            self.set_target(target, cloud);
            return Ok(());
        }
        // A superseded job (none is pending here: every registration installs it) would
        // simply finish unread.
        let handle = std::thread::Builder::new().name("local map".into()).spawn(job).map_err(|e| {
            Error::Background { what: "local map", message: format!("cannot start its preparation thread: {e}") }
        })?;
        self.pending_target = Some(handle);
        Ok(())
    }

    /// Waits for a local map being prepared in the background and makes it the target.
    fn install_pending_target(&mut self) -> Result<()> {
        if let Some(handle) = self.pending_target.take() {
            let start = Instant::now();
            let (target, cloud) = handle.join().map_err(|_| Error::Background {
                what: "local map",
                message: "its preparation thread panicked".into(),
            })??;
            self.set_target(target, cloud);
            self.local_map_wait = start.elapsed();
        }
        Ok(())
    }

    /// Makes a prepared local map (and its merged cloud) the registration target.
    fn set_target(&mut self, target: PreparedCloud, cloud: PointCloud) {
        self.target = Some(target);
        self.target_cloud = cloud;
        self.coarse_target = None;
    }

    /// Verifies the nearest old keyframes (up to three) as loop candidates and, when one is
    /// accepted, adds the edge and optimises the graph.
    fn try_loop_closure(&mut self, voxel_m: f32) -> Result<bool> {
        let current = self.keyframes.len() - 1;
        let radius = self.settings.loop_radius_m.unwrap_or(25.0 * f64::from(voxel_m));
        let candidates =
            keyframes::nearest_candidates(&self.keyframes, current, self.settings.loop_min_keyframe_gap, radius, 3);
        for candidate in candidates {
            if let Some(reg) = self.verify_loop(candidate, current, radius, voxel_m)? {
                self.close_loop(candidate, current, &reg, voxel_m)?;
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// Registers keyframe `current` onto `candidate` (a coarse pass with a wide gate, then a
    /// tight one to measure the fit); the registration when it passes every check.
    fn verify_loop(
        &mut self,
        candidate: usize,
        current: usize,
        radius: f64,
        voxel_m: f32,
    ) -> Result<Option<Registration>> {
        let (old, cur) = (&self.keyframes[candidate], &self.keyframes[current]);
        let guess = old.T_world_keyframe.inverse() * cur.T_world_keyframe;
        let mut settings = self.registration_settings(voxel_m);
        settings.max_correspondence_m = (radius * 0.5).max(3.0 * f64::from(voxel_m));
        settings.max_iterations = 50;
        // Verification measures the fit: plain least squares, so that a kernel cannot make a
        // wrong place look good by ignoring what does not match.
        settings.kernel = RobustKernel::None;
        settings.photometric_weight = 0.0;
        let coarse =
            slam_icp::register_with_workspace(&cur.prepared, &old.prepared, &guess, &settings, &mut self.workspace)?;
        settings.max_correspondence_m = 2.0 * f64::from(voxel_m);
        let reg = slam_icp::register_with_workspace(
            &cur.prepared,
            &old.prepared,
            &coarse.T_target_source,
            &settings,
            &mut self.workspace,
        )?;
        // How far the fit moves the current keyframe from where the odometry put it, against
        // the drift the path since the candidate could have gathered.
        let moved_m = (guess.inverse() * reg.T_target_source).translation.vector.norm();
        let path_m: f64 = self.keyframes[candidate..=current]
            .windows(2)
            .map(|pair| {
                (pair[1].T_world_keyframe.translation.vector - pair[0].T_world_keyframe.translation.vector).norm()
            })
            .sum();
        let max_moved_m = (self.settings.loop_max_drift * path_m).max(4.0 * f64::from(voxel_m));
        let accepted = reg.converged
            && !reg.degenerate
            && reg.fitness >= self.settings.loop_min_fitness
            && reg.rmse_m <= self.settings.loop_max_rmse_voxels * f64::from(voxel_m)
            && moved_m <= max_moved_m;
        Ok(accepted.then_some(reg))
    }

    /// Adds the verified loop edge, optimises the pose graph and moves the keyframes.
    fn close_loop(&mut self, candidate: usize, current: usize, reg: &Registration, voxel_m: f32) -> Result<()> {
        let before = self.keyframes[current].T_world_keyframe;
        let info = edge_information(reg, f64::from(voxel_m) * 0.05);
        self.graph.add_edge(candidate, current, reg.T_target_source, info)?;
        self.graph.optimize(&PoseGraphSettings { huber_delta: Some(3.0), ..PoseGraphSettings::default() })?;
        for (kf, node) in self.keyframes.iter_mut().zip(self.graph.nodes()) {
            kf.T_world_keyframe = *node;
        }
        let correction_m = (before.inverse() * self.keyframes[current].T_world_keyframe).translation.vector.norm();
        self.loops.push(LoopClosure {
            from_keyframe: candidate,
            to_keyframe: current,
            fitness: reg.fitness,
            rmse_m: reg.rmse_m,
            correction_m,
        });
        Ok(())
    }

    /// The global map: every keyframe cloud at its optimised pose, merged in a voxel map;
    /// voxels seen by a single keyframe survive only with enough occupied neighbours.
    pub fn build_map(&self, filter: &ExportFilter) -> Result<(VoxelMap, PointCloud)> {
        let voxel = self.settings.map_voxel_m.or(self.voxel_m).unwrap_or(0.1);
        let mut map =
            VoxelMap::new(VoxelMapSettings { voxel_m: voxel, max_points_per_voxel: 1, merge_distance_m: voxel })?;
        // Keyframe clouds reach into the soft band beyond the depth limit (for registration);
        // the map keeps what lies within it.
        let limit = self.max_depth_m();
        for kf in &self.keyframes {
            if self.settings.depth_taper > 0.0 {
                let keep: Vec<bool> = kf.cloud.positions.iter().map(|p| p.z <= limit).collect();
                let mut within = kf.cloud.clone();
                within.retain_mask(&keep)?;
                map.insert(&within, &kf.T_world_keyframe);
            } else {
                map.insert(&kf.cloud, &kf.T_world_keyframe);
            }
        }
        let cloud = map.to_point_cloud(filter);
        Ok((map, cloud))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};
    use slam_sim::{Preset, SimConfig};

    /// Runs the first `frames` frames of a preset (`seed` picks the scene) at 320x240.
    fn odometry_on(preset: Preset, seed: u64, frames: usize) -> StereoOdometry {
        let config = SimConfig { width: 320, height: 240, seed, ..SimConfig::default() };
        let seq = preset.sequence(&config).unwrap();
        let settings = OdometrySettings { loop_closure: false, ..OdometrySettings::default() };
        let mut odo = StereoOdometry::new(*seq.rig(), settings).unwrap();
        for i in 0..frames {
            odo.process(&seq.frame(i).unwrap().into_stereo_frame().unwrap()).unwrap();
        }
        odo
    }

    #[test]
    fn background_local_map_gives_the_same_trajectory() {
        // The circle turns 4 deg per frame: a keyframe (and a new local map) every few frames.
        let config = SimConfig { width: 320, height: 240, seed: 7, ..SimConfig::default() };
        let seq = Preset::Circle.sequence(&config).unwrap();
        let run = |background: bool| {
            let settings = OdometrySettings {
                loop_closure: false,
                background_local_map: background,
                ..OdometrySettings::default()
            };
            let mut odo = StereoOdometry::new(*seq.rig(), settings).unwrap();
            for i in 0..12 {
                odo.process(&seq.frame(i).unwrap().into_stereo_frame().unwrap()).unwrap();
            }
            (odo.trajectory(), odo.keyframes().len())
        };
        let (in_line, keyframes) = run(false);
        let (background, keyframes_bg) = run(true);
        assert!(keyframes >= 3, "only {keyframes} keyframes: the test needs local-map changes");
        assert_eq!(keyframes, keyframes_bg);
        // Inside a caller's pool the map is prepared in line (same results, same pool).
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let (in_pool, _) = pool.install(|| run(true));
        for ((a, b), c) in in_line.iter().zip(&background).zip(&in_pool) {
            assert_eq!(a.to_homogeneous(), b.to_homogeneous());
            assert_eq!(a.to_homogeneous(), c.to_homogeneous());
        }
    }

    #[test]
    fn lookahead_disparities_give_the_same_trajectory() {
        let config = SimConfig { width: 320, height: 240, seed: 3, ..SimConfig::default() };
        let seq = Preset::Lateral.sequence(&config).unwrap();
        let frames: Vec<StereoFrame> = (0..8).map(|i| seq.frame(i).unwrap().into_stereo_frame().unwrap()).collect();
        // Frame 6 is announced after frame 5 but never processed: frame 7 must be matched anew.
        let order = [0, 1, 2, 3, 4, 5, 7];
        let announced = |k: usize| match order[k] {
            5 => frames.get(6),
            _ => order.get(k + 1).map(|&j| &frames[j]),
        };
        let settings = OdometrySettings { loop_closure: false, ..OdometrySettings::default() };
        let mut plain = StereoOdometry::new(*seq.rig(), settings.clone()).unwrap();
        let mut ahead = StereoOdometry::new(*seq.rig(), settings).unwrap();
        let mut used = Vec::new();
        for (k, &i) in order.iter().enumerate() {
            let (params, stage) = (*ahead.matcher.params(), ahead.settled_cloud_stage());
            if ahead.ahead.as_ref().is_some_and(|a| a.is_for(&frames[i], &params, stage.as_ref())) {
                used.push(i);
            }
            plain.process(&frames[i]).unwrap();
            ahead.process_with_lookahead(&frames[i], None, announced(k)).unwrap();
            // Bit for bit (NaN marks invalid pixels, and NaN != NaN).
            let bits = |o: &StereoOdometry| o.last_disparity().data_px.iter().map(|d| d.to_bits()).collect::<Vec<_>>();
            assert!(bits(&plain) == bits(&ahead), "frame {i}: the disparities differ");
            assert_eq!(plain.last_cloud().positions, ahead.last_cloud().positions, "frame {i}");
        }
        // The first frame settles the matcher (its pixel step): from frame 2 on each announced
        // frame's disparity comes from ahead, except frame 7's.
        assert_eq!(used, vec![2, 3, 4, 5]);
        for (a, b) in plain.trajectory().iter().zip(&ahead.trajectory()) {
            assert_eq!(a.to_homogeneous(), b.to_homogeneous());
        }
    }

    /// Worst translation error (metres) over the first `frames` frames of a preset at 320x240
    /// when the odometry is fed the renderer's exact disparities (plus `shift_px`) instead of
    /// matched ones.
    fn exact_disparity_error(preset: Preset, frames: usize, shift_px: f32, settings: OdometrySettings) -> f64 {
        exact_disparity_errors(preset, (320, 240), frames, shift_px, settings).0
    }

    /// The worst and the RMS translation error (metres) over the first `frames` frames of a
    /// preset rendered at `size` when the odometry is fed the renderer's exact disparities
    /// (plus `shift_px`).
    fn exact_disparity_errors(
        preset: Preset,
        (width, height): (u32, u32),
        frames: usize,
        shift_px: f32,
        settings: OdometrySettings,
    ) -> (f64, f64) {
        let config = SimConfig { width, height, seed: 42, ..SimConfig::default() };
        let seq = preset.sequence(&config).unwrap();
        let mut odo = StereoOdometry::new(*seq.rig(), settings).unwrap();
        let first_inv = seq.poses()[0].inverse();
        let (mut worst, mut sum_sq): (f64, f64) = (0.0, 0.0);
        for i in 0..frames {
            let sim = seq.frame(i).unwrap();
            let truth: Vec<f32> = sim.disparity_px.iter().map(|d| d + shift_px).collect();
            let frame = sim.into_stereo_frame().unwrap();
            let truth = DisparityImage { width: frame.width(), height: frame.height(), data_px: truth };
            let report = odo.process_with_disparity(&frame, &truth, None).unwrap();
            let error = (first_inv * seq.poses()[i]).inverse() * report.T_world_camera;
            worst = worst.max(error.translation.vector.norm());
            sum_sq += error.translation.vector.norm_squared();
        }
        (worst, (sum_sq / frames.max(1) as f64).sqrt())
    }

    #[test]
    fn point_to_point_tracks_the_lateral_room_instead_of_standing_still() {
        // Voxel centroids of the room's grid-parallel walls made point-to-point register every
        // frame as standing still (100 % drift); uniformly sampled frames must track (about
        // 10 % here at 320x240; 4-6 % drift at 640x480).
        let config = SimConfig { width: 320, height: 240, seed: 42, ..SimConfig::default() };
        let seq = Preset::Lateral.sequence(&config).unwrap();
        for method in [Method::PointToPointSvd, Method::PointToPointGaussNewton] {
            let settings = OdometrySettings { loop_closure: false, method, ..OdometrySettings::default() };
            let mut odo = StereoOdometry::new(*seq.rig(), settings).unwrap();
            let frames = 24;
            let mut last = Isometry3::identity();
            for i in 0..frames {
                last = odo.process(&seq.frame(i).unwrap().into_stereo_frame().unwrap()).unwrap().T_world_camera;
            }
            let truth = seq.poses()[0].inverse() * seq.poses()[frames - 1];
            let path = truth.translation.vector.norm();
            let error = (truth.inverse() * last).translation.vector.norm();
            eprintln!("{method:?}: {:.1} mm after {:.0} mm", error * 1e3, path * 1e3);
            assert!(path > 0.5 && error < 0.2 * path, "{method:?}: {error} m off after {path} m");
        }
    }

    /// Runs the lateral room at 320x240 over `frames`, with the motion prior `prior(a, b)`
    /// between consecutive processed frames `a` and `b` (`None`: constant velocity); returns the
    /// final pose error, metres, and the path, metres.
    fn lateral_with_prior(
        frames: &[usize],
        prior: impl Fn(usize, usize) -> Option<Isometry3<f64>>,
    ) -> (f64, f64, Vec<FrameFlags>) {
        let config = SimConfig { width: 320, height: 240, seed: 42, ..SimConfig::default() };
        let seq = Preset::Lateral.sequence(&config).unwrap();
        let settings = OdometrySettings { loop_closure: false, ..OdometrySettings::default() };
        let mut odo = StereoOdometry::new(*seq.rig(), settings).unwrap();
        let mut last = Isometry3::identity();
        let mut flags = Vec::new();
        let mut previous: Option<usize> = None;
        for &i in frames {
            let frame = seq.frame(i).unwrap().into_stereo_frame().unwrap();
            let motion = previous.and_then(|a| prior(a, i));
            let report = odo.process_with_prior(&frame, motion.as_ref()).unwrap();
            last = report.T_world_camera;
            flags.push(report.flags);
            previous = Some(i);
        }
        let (first, end) = (frames[0], frames[frames.len() - 1]);
        let truth = seq.poses()[first].inverse() * seq.poses()[end];
        ((truth.inverse() * last).translation.vector.norm(), truth.translation.vector.norm(), flags)
    }

    #[test]
    fn a_motion_prior_carries_the_odometry_across_a_gap_constant_velocity_cannot() {
        // Frames 0-5, then 30-35: a 64 cm jump (about 13 voxels) that constant velocity predicts
        // as 2.7 cm. With the true motion as the prior the jump is tracked; with a slipping
        // wheel (15 % too long, 0.5 deg of extra yaw per step) the registration corrects it.
        let frames: Vec<usize> = (0..6).chain(30..36).collect();
        let config = SimConfig { width: 320, height: 240, seed: 42, ..SimConfig::default() };
        let seq = Preset::Lateral.sequence(&config).unwrap();
        let poses = seq.poses().to_vec();
        let truth = |a: usize, b: usize| poses[a].inverse() * poses[b];
        let (blind, path, _) = lateral_with_prior(&frames, |_, _| None);
        let (exact, _, flags) = lateral_with_prior(&frames, |a, b| Some(truth(a, b)));
        let slip = |a: usize, b: usize| {
            let t = truth(a, b);
            let yaw = UnitQuaternion::from_euler_angles(0.0, 0.5f64.to_radians(), 0.0);
            Isometry3::from_parts((t.translation.vector * 1.15).into(), yaw * t.rotation)
        };
        let (slipping, _, _) = lateral_with_prior(&frames, |a, b| Some(slip(a, b)));
        // The slipping odometry alone (dead reckoning).
        let reckoned = frames.windows(2).fold(Isometry3::identity(), |pose, w| pose * slip(w[0], w[1]));
        let reckoned_error =
            (truth(frames[0], frames[frames.len() - 1]).inverse() * reckoned).translation.vector.norm();
        eprintln!(
            "after {:.0} mm: constant velocity {:.1} mm, exact prior {:.1} mm, slipping prior {:.1} mm \
             (the slipping odometry alone: {:.1} mm)",
            path * 1e3,
            blind * 1e3,
            exact * 1e3,
            slipping * 1e3,
            reckoned_error * 1e3
        );
        assert!(!flags[0].motion_prior && flags[1..].iter().all(|f| f.motion_prior), "{flags:?}");
        assert!(exact < 0.02, "exact prior: {exact} m off after {path} m");
        assert!(
            slipping < 0.04 && slipping < 0.25 * reckoned_error,
            "slipping prior: {slipping} m, alone {reckoned_error} m"
        );
        assert!(blind > 0.15, "constant velocity crossed the gap ({blind} m off): the test shows nothing");
    }

    #[test]
    fn a_dropped_frame_is_predicted_over_its_interval() {
        // Frame 5 of the lateral room never arrives: frame 6 comes two intervals after frame 4,
        // so constant velocity must predict two steps (and frame 7 one step again, from a
        // motion measured over two intervals). Exact disparities and geometry only, so that
        // the prediction is what decides: predicted one step, frame 6 landed a step short and
        // frame 7's correction was rejected as a jump (a failed registration, 0.1 m ATE).
        let config = SimConfig { width: 320, height: 240, seed: 42, frames: Some(8), ..SimConfig::default() };
        let seq = Preset::Lateral.sequence(&config).unwrap();
        let settings = OdometrySettings { loop_closure: false, photometric_weight: 0.0, ..OdometrySettings::default() };
        let mut odo = StereoOdometry::new(*seq.rig(), settings).unwrap();
        let first_inv = seq.poses()[0].inverse();
        let mut worst: f64 = 0.0;
        for i in (0..8).filter(|&i| i != 5) {
            let sim = seq.frame(i).unwrap();
            let (w, h) = (sim.width(), sim.height());
            let exact = DisparityImage { width: w, height: h, data_px: sim.disparity_px.clone() };
            let report = odo.process_with_disparity(&sim.into_stereo_frame().unwrap(), &exact, None).unwrap();
            assert!(!report.flags.registration_failed, "frame {i} failed");
            let error = (first_inv * seq.poses()[i]).inverse() * report.T_world_camera;
            worst = worst.max(error.translation.vector.norm());
        }
        eprintln!("worst error with frame 5 dropped: {:.2} mm", worst * 1e3);
        assert!(worst < 0.002, "{:.2} mm off", worst * 1e3);
    }

    #[test]
    fn a_registration_stopped_at_its_iteration_cap_is_flagged() {
        // One iteration cannot meet the convergence thresholds from a constant-velocity start:
        // every registered frame says so, and the pose is still used (nothing failed).
        let config = SimConfig { width: 320, height: 240, seed: 42, ..SimConfig::default() };
        let seq = Preset::Lateral.sequence(&config).unwrap();
        for (max_iterations, capped) in [(1, true), (30, false)] {
            let settings = OdometrySettings { loop_closure: false, max_iterations, ..OdometrySettings::default() };
            let mut odo = StereoOdometry::new(*seq.rig(), settings).unwrap();
            let flags: Vec<FrameFlags> = (0..6)
                .map(|i| odo.process(&seq.frame(i).unwrap().into_stereo_frame().unwrap()).unwrap().flags)
                .collect();
            assert!(!flags[0].not_converged, "the first frame has nothing to register to");
            assert!(flags[1..].iter().all(|f| f.not_converged == capped && !f.registration_failed), "{flags:?}");
        }
    }

    #[test]
    fn low_overlap_with_the_local_map_starts_a_keyframe() {
        // The 2 m lateral run in eight frames of 29 cm (about 5 voxels): by motion alone a
        // keyframe every 8 voxels; with an overlap threshold no frame can meet (1.0) every
        // frame is one.
        let config = SimConfig { width: 320, height: 240, seed: 3, frames: Some(8), ..SimConfig::default() };
        let seq = Preset::Lateral.sequence(&config).unwrap();
        let keyframes = |overlap: f64| {
            let settings =
                OdometrySettings { loop_closure: false, keyframe_min_overlap: overlap, ..OdometrySettings::default() };
            let mut odo = StereoOdometry::new(*seq.rig(), settings).unwrap();
            let reports: Vec<FrameReport> =
                (0..8).map(|i| odo.process(&seq.frame(i).unwrap().into_stereo_frame().unwrap()).unwrap()).collect();
            (reports.iter().filter(|r| r.flags.keyframe).count(), reports.iter().map(|r| r.fitness).fold(1.0, f64::min))
        };
        let (by_motion, lowest_fitness) = keyframes(0.0);
        let (by_overlap, _) = keyframes(1.0);
        assert!(lowest_fitness < 1.0);
        assert_eq!(by_overlap, 8, "every frame overlaps the map by less than 100 %");
        assert!(by_motion < by_overlap, "motion alone: {by_motion} keyframes");
        let invalid = OdometrySettings { keyframe_min_overlap: 1.5, ..OdometrySettings::default() };
        let err = StereoOdometry::new(*seq.rig(), invalid).unwrap_err();
        assert!(err.to_string().contains("keyframe_min_overlap"), "{err}");
    }

    #[test]
    fn a_non_finite_motion_prior_is_an_error() {
        let config = SimConfig { width: 160, height: 120, seed: 1, ..SimConfig::default() };
        let seq = Preset::Lateral.sequence(&config).unwrap();
        let mut odo = StereoOdometry::new(*seq.rig(), OdometrySettings::default()).unwrap();
        let frame = seq.frame(0).unwrap().into_stereo_frame().unwrap();
        let bad = Isometry3::from_parts(Vector3::new(f64::NAN, 0.0, 0.0).into(), UnitQuaternion::identity());
        let err = odo.process_with_prior(&frame, Some(&bad)).unwrap_err();
        assert!(err.to_string().contains("motion prior"), "{err}");
    }

    #[test]
    fn exact_disparities_give_millimetre_poses() {
        // With the renderer's exact disparities the cloud, voxel, GICP and local-map stages
        // alone must track the lateral and frontal runs to a few millimetres (matched
        // disparities give about 10 mm here): what is left is the matcher's share.
        let settings = OdometrySettings { loop_closure: false, ..OdometrySettings::default() };
        for preset in [Preset::Lateral, Preset::Frontal] {
            let worst = exact_disparity_error(preset, 12, 0.0, settings.clone());
            eprintln!("{preset:?} with exact disparities: worst {:.2} mm", worst * 1e3);
            assert!(worst < 0.004, "{preset:?}: {:.2} mm off with exact disparities", worst * 1e3);
        }
    }

    #[test]
    fn frames_keyed_on_the_world_grid_halve_the_exact_disparity_error() {
        // With exact disparities what is left is the registration's own error, mostly the
        // photometric term's: a frame downsampled on a grid of its own had its centroids offset
        // from the map's by the camera's motion modulo a voxel, the same offset for every pair
        // along a wall, and the linear intensity model extrapolated over it biased each pose
        // (RMS over 24 frames at 640x480: lateral 2.28 mm, frontal 1.62 mm). On the world's
        // grid, through the predicted pose, the same runs give 1.15 and 0.95 mm.
        let settings = OdometrySettings { loop_closure: false, ..OdometrySettings::default() };
        for preset in [Preset::Lateral, Preset::Frontal] {
            let (worst, rms) = exact_disparity_errors(preset, (640, 480), 24, 0.0, settings.clone());
            eprintln!(
                "{preset:?} with exact disparities at 640x480: RMS {:.2} mm, worst {:.2} mm",
                rms * 1e3,
                worst * 1e3
            );
            assert!(rms < 0.0014, "{preset:?}: RMS {:.2} mm with exact disparities", rms * 1e3);
        }
    }

    /// RMS error of the frame-to-frame translations of `frames` of `seq` run with `settings`.
    fn frame_step_rms(seq: &slam_sim::Sequence, frames: &[StereoFrame], settings: OdometrySettings) -> f64 {
        let mut odo = StereoOdometry::new(*seq.rig(), settings).unwrap();
        let poses: Vec<_> = frames.iter().map(|f| odo.process(f).unwrap().T_world_camera).collect();
        let sum_sq: f64 = (1..poses.len())
            .map(|i| {
                let truth = seq.poses()[i - 1].inverse() * seq.poses()[i];
                let step = poses[i - 1].inverse() * poses[i];
                (truth.inverse() * step).translation.vector.norm_squared()
            })
            .sum();
        (sum_sq / (poses.len() - 1) as f64).sqrt()
    }

    /// Free and default-weighted RMS frame-to-frame errors on `seq`'s first 24 frames.
    fn free_and_weighed_step_errors(seq: &slam_sim::Sequence) -> (f64, f64) {
        let frames: Vec<_> = (0..24).map(|i| seq.frame(i).unwrap().into_stereo_frame().unwrap()).collect();
        let weighed = OdometrySettings { loop_closure: false, ..OdometrySettings::default() };
        let free = OdometrySettings { prediction_translation_weight: 0.0, ..weighed.clone() };
        (frame_step_rms(seq, &frames, free), frame_step_rms(seq, &frames, weighed))
    }

    #[test]
    fn a_weighed_prediction_steadies_the_frames_of_a_steady_motion() {
        // The frontal room at 320x240 moves at constant velocity; each frame's pose scatters
        // around it, mostly by a sideways step traded against a yaw about the far wall. With
        // the predicted position weighed in (the default), the frame-to-frame motion errs less.
        let config = SimConfig { width: 320, height: 240, seed: 42, frames: Some(24), ..SimConfig::default() };
        let seq = Preset::Frontal.sequence(&config).unwrap();
        let (free, weighed) = free_and_weighed_step_errors(&seq);
        eprintln!("RMS frame-to-frame error: {:.2} mm free, {:.2} mm weighed", free * 1e3, weighed * 1e3);
        assert!(weighed < 0.8 * free, "{:.2} mm weighed against {:.2} mm", weighed * 1e3, free * 1e3);
    }

    #[test]
    fn a_weighed_prediction_follows_a_platform_that_speeds_up_and_slows_down() {
        // The same room, the camera starting from rest, reaching twice its mean speed halfway
        // and stopping again (1 m in steps of 0 to 87 mm, changing by up to 12 mm from frame to
        // frame): a prediction that held on to the last speed would lag behind; weighed by the
        // pairs' information it still steadies the frames (3.73 -> 2.22 mm when written).
        let config = SimConfig { width: 320, height: 240, seed: 42, frames: Some(24), ..SimConfig::default() };
        let frontal = Preset::Frontal.sequence(&config).unwrap();
        let poses: Vec<_> = (0..24)
            .map(|i| {
                let s = f64::from(i) / 23.0;
                let travelled = s - (2.0 * std::f64::consts::PI * s).sin() / (2.0 * std::f64::consts::PI);
                Isometry3::translation(0.0, 0.0, travelled)
            })
            .collect();
        let seq = slam_sim::Sequence::new(
            "stop-and-go",
            *frontal.rig(),
            frontal.scene().clone(),
            &poses,
            frontal.settings().clone(),
        )
        .unwrap();
        let (free, weighed) = free_and_weighed_step_errors(&seq);
        eprintln!("stop and go, RMS frame-to-frame error: {:.2} mm free, {:.2} mm weighed", free * 1e3, weighed * 1e3);
        assert!(weighed < 0.8 * free, "{:.2} mm weighed against {:.2} mm", weighed * 1e3, free * 1e3);
    }

    #[test]
    fn a_disparity_given_from_outside_takes_the_matchers_place() {
        // The matcher's own disparities handed in from outside give the same trajectory as
        // matching inside, also after a look-ahead was announced for another frame.
        let config = SimConfig { width: 320, height: 240, seed: 42, ..SimConfig::default() };
        let seq = Preset::Lateral.sequence(&config).unwrap();
        let settings = OdometrySettings { loop_closure: false, ..OdometrySettings::default() };
        let mut inside = StereoOdometry::new(*seq.rig(), settings.clone()).unwrap();
        let mut outside = StereoOdometry::new(*seq.rig(), settings).unwrap();
        let frames: Vec<StereoFrame> = (0..8).map(|i| seq.frame(i).unwrap().into_stereo_frame().unwrap()).collect();
        for (i, frame) in frames.iter().enumerate() {
            let a = inside.process(frame).unwrap();
            let mut matched = DisparityImage::new_invalid(0, 0);
            outside.matcher.compute_into(&frame.left, &frame.right, &mut matched).unwrap();
            let b = if i == 3 {
                // Announce frame 5: the disparity matched ahead for it is dropped unused.
                outside.process_with_lookahead(frame, None, frames.get(5)).unwrap()
            } else {
                outside.process_with_disparity(frame, &matched, None).unwrap()
            };
            let d = a.T_world_camera.inverse() * b.T_world_camera;
            assert!(d.translation.vector.norm() < 1e-9 && d.rotation.angle() < 1e-9, "frame {i}: {d}");
        }
    }

    #[test]
    fn a_disparity_of_another_size_is_an_error() {
        let config = SimConfig { width: 320, height: 240, seed: 42, ..SimConfig::default() };
        let seq = Preset::Lateral.sequence(&config).unwrap();
        let mut odo = StereoOdometry::new(*seq.rig(), OdometrySettings::default()).unwrap();
        let frame = seq.frame(0).unwrap().into_stereo_frame().unwrap();
        for wrong in
            [DisparityImage::new_invalid(160, 120), DisparityImage { width: 320, height: 240, data_px: vec![1.0; 7] }]
        {
            let err = odo.process_with_disparity(&frame, &wrong, None).unwrap_err();
            assert!(matches!(err, Error::InvalidSetting { name: "disparity", .. }), "{err}");
            assert!(err.to_string().contains("320x240"), "{err}");
        }
        // Nothing was processed: the frame still goes through, and negative or infinite values
        // count as invalid rather than as points behind the camera.
        let mut disparity = DisparityImage { width: 320, height: 240, data_px: seq.frame(0).unwrap().disparity_px };
        disparity.data_px.iter_mut().take(320 * 40).for_each(|d| *d = -3.0);
        disparity.data_px.iter_mut().skip(320 * 40).take(320 * 40).for_each(|d| *d = f32::INFINITY);
        let report = odo.process_with_disparity(&frame, &disparity, None).unwrap();
        assert_eq!(report.index, 0);
        assert!(odo.last_cloud().positions.iter().all(|p| p.z > 0.0 && p.z.is_finite()));
        assert_eq!(odo.trajectory().len(), 1);
    }

    #[test]
    fn a_disparity_offset_scales_the_motion_as_depth_does() {
        // Exact disparities shifted by -0.5 px: every depth grows by fx*b/(d-0.5) - fx*b/d, so
        // the forward motion is overestimated ... unless `disparity_offset_px` adds the 0.5 back.
        let base = OdometrySettings { loop_closure: false, ..OdometrySettings::default() };
        let shifted = exact_disparity_error(Preset::Frontal, 10, -0.5, base.clone());
        let corrected =
            exact_disparity_error(Preset::Frontal, 10, -0.5, OdometrySettings { disparity_offset_px: 0.5, ..base });
        eprintln!("shifted {:.2} mm, corrected {:.2} mm", shifted * 1e3, corrected * 1e3);
        assert!(corrected < 0.004, "corrected: {:.2} mm", corrected * 1e3);
        assert!(shifted > 3.0 * corrected, "shifted {:.2} mm vs corrected {:.2} mm", shifted * 1e3, corrected * 1e3);
    }

    #[test]
    fn loop_verification_accepts_the_same_place_and_rejects_a_look_alike() {
        // Circle frames 0 and 90 share a pose: keyframe 0 of one run against the first keyframe
        // of a run started at the same pose in the same scene must verify ...
        let mut same = odometry_on(Preset::Circle, 42, 1);
        let voxel = same.voxel_m().unwrap();
        let other_scene = odometry_on(Preset::Circle, 7, 1);
        let twin = odometry_on(Preset::Circle, 42, 1);
        let mut twin_kf = twin.keyframes.into_iter().next().unwrap();
        // Pretend the twin was reached after a lap with 5 cm / 2 deg of drift.
        let drift = Isometry3::new(nalgebra::Vector3::new(0.05, 0.0, -0.03), nalgebra::Vector3::new(0.0, 0.035, 0.0));
        twin_kf.T_world_keyframe = drift;
        same.keyframes.push(twin_kf);
        let radius = 25.0 * f64::from(voxel);
        let reg = same.verify_loop(0, 1, radius, voxel).unwrap().expect("the same place verifies");
        assert!(reg.T_target_source.translation.vector.norm() < 0.02, "{}", reg.T_target_source);
        // ... while a similar-looking room of another seed (same layout rules and textures
        // style, other furniture and colours) at the same nominal pose must not.
        let mut look_alike = other_scene.keyframes.into_iter().next().unwrap();
        look_alike.T_world_keyframe = drift;
        same.keyframes[1] = look_alike;
        assert!(same.verify_loop(0, 1, radius, voxel).unwrap().is_none(), "a different room was accepted as a loop");
    }

    #[test]
    fn a_loop_correction_larger_than_the_path_could_have_drifted_is_rejected() {
        // The same place, but the odometry put the twin 40 cm away after a path of about as
        // much: the fit would have to move it by all of that, far more than 5 % drift.
        let mut same = odometry_on(Preset::Circle, 42, 1);
        let voxel = same.voxel_m().unwrap();
        let mut twin_kf = odometry_on(Preset::Circle, 42, 1).keyframes.into_iter().next().unwrap();
        twin_kf.T_world_keyframe = Isometry3::translation(0.4, 0.0, 0.0);
        same.keyframes.push(twin_kf);
        let radius = 25.0 * f64::from(voxel);
        assert!(
            same.verify_loop(0, 1, radius, voxel).unwrap().is_none(),
            "a 40 cm correction after 40 cm was accepted"
        );
        // Allowed to correct any amount, the same registration verifies: the gate is what rejected it.
        same.settings.loop_max_drift = 10.0;
        let reg = same.verify_loop(0, 1, radius, voxel).unwrap().expect("the same place verifies without the gate");
        assert!(reg.T_target_source.translation.vector.norm() < 0.02, "{}", reg.T_target_source);
    }

    #[test]
    fn the_photometric_term_gets_a_coloured_local_map_and_checks_its_settings() {
        let seq = Preset::Lateral.sequence(&SimConfig { width: 320, height: 240, ..SimConfig::default() }).unwrap();
        let rig = *seq.rig();
        // With and without the stereo noise model, whose covariances the local map keeps.
        for (weight, disparity_sigma_px) in [(100.0, 0.0), (0.0, 0.0), (100.0, 0.1)] {
            let settings = OdometrySettings {
                photometric_weight: weight,
                disparity_sigma_px,
                background_local_map: false,
                ..OdometrySettings::default()
            };
            let mut odo = StereoOdometry::new(rig, settings).unwrap();
            for i in 0..3 {
                odo.process(&seq.frame(i).unwrap().into_stereo_frame().unwrap()).unwrap();
            }
            let target = odo.target.as_ref().unwrap().finest();
            let case = format!("weight {weight}, disparity sigma {disparity_sigma_px}");
            assert_eq!(target.intensity_gradients.is_some(), weight > 0.0, "{case}");
            assert_eq!(odo.target_cloud.colors.is_some(), weight > 0.0, "{case}");
            assert_eq!(odo.target_cloud.covariances.is_some(), disparity_sigma_px > 0.0, "{case}");
        }
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            let weight = OdometrySettings { photometric_weight: bad, ..OdometrySettings::default() };
            let huber = OdometrySettings { photometric_huber: bad, ..OdometrySettings::default() };
            let spread = OdometrySettings { kernel_spread: bad, ..OdometrySettings::default() };
            assert!(matches!(
                StereoOdometry::new(rig, weight),
                Err(Error::InvalidSetting { name: "photometric_weight", .. })
            ));
            assert!(matches!(
                StereoOdometry::new(rig, spread),
                Err(Error::InvalidSetting { name: "kernel_spread", .. })
            ));
            assert!(matches!(
                StereoOdometry::new(rig, huber),
                Err(Error::InvalidSetting { name: "photometric_huber", .. })
            ));
        }
    }

    #[test]
    fn the_soft_depth_limit_thins_linearly_across_its_band() {
        use nalgebra::Point3;
        let rig =
            *Preset::Frontal.sequence(&SimConfig { width: 320, height: 240, ..SimConfig::default() }).unwrap().rig();
        let settings = OdometrySettings { max_depth_m: Some(4.0), depth_taper: 0.25, ..OdometrySettings::default() };
        let odo = StereoOdometry::new(rig, settings).unwrap();
        // 200k points at depths spread evenly over 2..6 m; the band is 3..5 m.
        let n = 200_000;
        let cloud = PointCloud::from_positions(
            (0..n).map(|i| Point3::new(0.0, 0.0, 2.0 + 4.0 * (i as f32 + 0.5) / n as f32)).collect(),
        );
        let mut thinned = cloud.clone();
        odo.cloud_stage().taper_far_points(&mut thinned, 7).unwrap();
        let count = |c: &PointCloud, lo: f32, hi: f32| c.positions.iter().filter(|p| p.z >= lo && p.z < hi).count();
        assert_eq!(count(&thinned, 2.0, 3.0), count(&cloud, 2.0, 3.0), "points nearer than the band are all kept");
        assert_eq!(count(&thinned, 5.0, 7.0), 0, "points beyond the band are all dropped");
        // Kept fraction of each 0.25 m slice of the band: the ramp's value at its middle.
        for k in 0..8 {
            let (lo, hi) = (3.0 + 0.25 * k as f32, 3.25 + 0.25 * k as f32);
            let kept = count(&thinned, lo, hi) as f64 / count(&cloud, lo, hi) as f64;
            let expected = f64::from((5.0 - 0.5 * (lo + hi)) / 2.0);
            assert!((kept - expected).abs() < 0.02, "slice {lo}..{hi} m: kept {kept:.3}, expected {expected:.3}");
        }
        // Deterministic per frame, different between frames.
        let mut again = cloud.clone();
        odo.cloud_stage().taper_far_points(&mut again, 7).unwrap();
        assert_eq!(again, thinned);
        let mut other = cloud.clone();
        odo.cloud_stage().taper_far_points(&mut other, 8).unwrap();
        assert_ne!(other, thinned);
        // A taper of 1 or more (or negative, or NaN) is refused.
        for bad in [1.0, -0.1, f32::NAN] {
            let settings = OdometrySettings { depth_taper: bad, ..OdometrySettings::default() };
            assert!(matches!(
                StereoOdometry::new(rig, settings),
                Err(Error::InvalidSetting { name: "depth_taper", .. })
            ));
        }
    }

    #[test]
    fn the_circle_starts_from_rest_without_losing_track() {
        // The circle turns 4 deg and moves 10.5 cm (2 voxels) per frame while the first frames
        // still lack a measured velocity; the coarse-to-fine start must keep every step within
        // 4 cm (measured: 6-29 mm; from a single-level start steps 2 and 3 were 46 mm and 0.5 m off).
        let frames = 8;
        let config = SimConfig { width: 320, height: 240, ..SimConfig::default() };
        let seq = Preset::Circle.sequence(&config).unwrap();
        let settings = OdometrySettings { loop_closure: false, ..OdometrySettings::default() };
        let mut odo = StereoOdometry::new(*seq.rig(), settings).unwrap();
        for i in 0..frames {
            odo.process(&seq.frame(i).unwrap().into_stereo_frame().unwrap()).unwrap();
        }
        let est = odo.trajectory();
        let gt = seq.poses();
        for i in 1..frames {
            let step_gt = gt[i - 1].inverse() * gt[i];
            let step_est = est[i - 1].inverse() * est[i];
            let error = (step_gt.inverse() * step_est).translation.vector.norm();
            eprintln!("circle step {i}: {:.1} mm off", error * 1e3);
            assert!(error < 0.04, "step {i} is {:.1} mm off", error * 1e3);
        }
    }
}
