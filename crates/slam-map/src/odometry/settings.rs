//! Settings of the stereo odometry pipeline.

use serde::Serialize;
use slam_disparity::{MatcherParams, Subpixel};
use slam_icp::{Method, RobustKernel};

/// Everything [`super::StereoOdometry`] can be tuned by. `Default` suits both indoor scenes
/// (1-8 m) and driving (KITTI): sizes in metres that depend on the scene are derived from the
/// median depth of the first frame unless set explicitly.
#[derive(Debug, Clone, PartialEq)]
pub struct OdometrySettings {
    /// Block matching of each pair.
    pub matcher: MatcherParams,
    /// Nearest depth turned into points, metres.
    pub min_depth_m: f32,
    /// Farthest depth turned into points, metres (stereo depth error grows with depth squared);
    /// `None`: the depth of a 15 px disparity, `fx * baseline / 15`, where a 0.25 px matching
    /// error is a 1.7% depth error.
    pub max_depth_m: Option<f32>,
    /// Width of the soft depth limit, as a fraction of `max_depth_m`: registration points
    /// between `(1 - t)` and `(1 + t)` times the limit are kept with a probability falling
    /// linearly from 1 to 0, so that a surface lying at the limit is not cut into a boundary
    /// that moves with the camera (the noisy depths a hard cut selects pull the registration
    /// towards zero motion). `0`: a hard cut.
    pub depth_taper: f32,
    /// Voxel of the registration clouds, metres; `None`: median depth / 60 of the first frame.
    pub voxel_m: Option<f32>,
    /// Back-project every k-th row and column only; `0`: chosen from the first frame so that a
    /// voxel at the median depth still spans about 4 sampled pixels (1..=4).
    pub pixel_step: u32,
    /// Added to every matched disparity before back-projection, pixels: a rig's disparity
    /// offset (Middlebury's `doffs`, the principal-point difference of the two cameras) or a
    /// matcher's measured bias. `z = fx * b / (d + offset)`.
    pub disparity_offset_px: f64,
    /// Disparity noise of the stereo matcher, pixels (1 sigma): GICP covariances grow along
    /// each viewing ray by the depth error it causes, `z^2 / (fx * b) * sigma`; 0 keeps plain
    /// plane covariances. GICP only.
    pub disparity_sigma_px: f64,
    /// Error metric of the frame-to-map registration.
    pub method: Method,
    /// Robust kernel of the frame-to-map registration, its scale in registration voxels (the
    /// voxel is scene-dependent, so a scale in metres could not suit rooms and roads alike),
    /// used as given when `kernel_spread` is 0.
    pub kernel: RobustKernel,
    /// When positive, the kernel's scale in each iteration is this multiple of the RMS distance
    /// of that iteration's pairs instead (`slam_icp::RegistrationSettings::kernel_spread`): the
    /// kernel then follows the noise of the scene (stereo depths at 2 m or at 15 m) rather than
    /// its voxel. `0`: `kernel`'s own scale.
    pub kernel_spread: f64,
    /// Weight of the constant-velocity prediction of the camera's position in a frame's
    /// registration, a fraction of the pairs' mean translation information per axis
    /// (`slam_icp::RegistrationSettings::prior_translation_weight`): it holds the directions
    /// the scene leaves loose, such as a sideways step traded against a rotation about a far
    /// wall, to the motion model, like the inertia of a vehicle or a carried rig. Applied only
    /// to a motion measured over the same frame interval: not while the velocity is unmeasured
    /// (the start, after a failure), not across a dropped frame, and not to an external motion
    /// prior, whose own errors (a slipping wheel) it would hold on to. `0`: the prediction is
    /// only the registration's starting point.
    pub prediction_translation_weight: f64,
    /// The same for the predicted orientation (`slam_icp::RegistrationSettings::
    /// prior_rotation_weight`). `0` (the default): turns are left to the scene, which measures
    /// them best, and a platform changes its heading faster than its speed.
    pub prediction_rotation_weight: f64,
    /// Weight of the photometric term of the frame-to-map registration (GICP and point-to-plane;
    /// see `slam_icp::photometric`): the intensity of the frame's points against the local map's
    /// intensity gradients along its surfaces, which holds the motion along textured walls and
    /// floors that the geometry leaves loose. `0`: geometry only.
    pub photometric_weight: f64,
    /// Huber threshold of the photometric term, a multiple of the intensity residuals' spread.
    pub photometric_huber: f64,
    /// Maximum Gauss-Newton/SVD iterations per registration.
    pub max_iterations: usize,
    /// Keyframes whose clouds form the local map the frames register against.
    pub local_map_keyframes: usize,
    /// A new keyframe after this much translation since the last one, metres; `None`: 8 voxels.
    pub keyframe_translation_m: Option<f64>,
    /// ... or this much rotation, degrees.
    pub keyframe_rotation_deg: f64,
    /// ... or when the frame overlaps the local map this little: fewer than this fraction of
    /// its registration points found a correspondence there (the registration's fitness), as
    /// when turning towards unseen space. `0`: the motion thresholds only.
    pub keyframe_min_overlap: f64,
    /// Registrations with a lower inlier ratio are failures (the prediction is kept).
    pub min_fitness: f64,
    /// Registrations whose information is this ill-conditioned are degenerate.
    pub degenerate_ratio: f64,
    /// Look for loop closures between keyframes and optimise the pose graph.
    pub loop_closure: bool,
    /// Keyframes closer than this are loop candidates, metres; `None`: 25 voxels.
    pub loop_radius_m: Option<f64>,
    /// Candidates must be at least this many keyframes older than the current one.
    pub loop_min_keyframe_gap: usize,
    /// Loop candidates need a fitness at least this high to be accepted.
    pub loop_min_fitness: f64,
    /// Loop candidates need an RMSE at most this many voxels.
    pub loop_max_rmse_voxels: f64,
    /// A verified loop may move the current keyframe from where the odometry put it by at most
    /// this fraction of the path travelled since the candidate keyframe (or 4 voxels, when
    /// more): a larger correction is a look-alike place (a symmetric room), not drift.
    pub loop_max_drift: f64,
    /// Voxel of the global map, metres; `None`: the registration voxel.
    pub map_voxel_m: Option<f32>,
    /// Prepare each new local map (downsampling, covariances, kd-tree) on a thread of its own,
    /// while the next frame's disparity and cloud are computed; it is waited for before that
    /// frame registers, so results are the same either way. `false`: in line (as it always is
    /// when the odometry runs inside a rayon pool, whose thread budget a thread of its own
    /// would escape).
    pub background_local_map: bool,
}

impl Default for OdometrySettings {
    fn default() -> Self {
        Self {
            // Subpixel positions from the intensities: less depth noise (see `Subpixel::Intensity`).
            matcher: MatcherParams { subpixel: Subpixel::Intensity, ..MatcherParams::default() },
            min_depth_m: 0.3,
            max_depth_m: None,
            depth_taper: 0.0,
            voxel_m: None,
            pixel_step: 0,
            disparity_offset_px: 0.0,
            disparity_sigma_px: 0.0,
            method: Method::Gicp,
            kernel: RobustKernel::Huber(0.5),
            kernel_spread: 0.6,
            prediction_translation_weight: 0.1,
            prediction_rotation_weight: 0.0,
            photometric_weight: 100.0,
            photometric_huber: 0.75,
            max_iterations: 30,
            local_map_keyframes: 5,
            keyframe_translation_m: None,
            keyframe_rotation_deg: 10.0,
            keyframe_min_overlap: 0.0,
            min_fitness: 0.3,
            degenerate_ratio: 1e-3,
            loop_closure: true,
            loop_radius_m: None,
            loop_min_keyframe_gap: 8,
            loop_min_fitness: 0.6,
            loop_max_rmse_voxels: 0.6,
            loop_max_drift: 0.05,
            map_voxel_m: None,
            background_local_map: true,
        }
    }
}

/// The settings that change what the registration sees, as a run records them with its results
/// (`report.json`'s `settings`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RecordedSettings {
    /// Error metric (short name).
    pub method: &'static str,
    /// Robust kernel scale in registration voxels (`0`: plain least squares).
    pub kernel_voxels: f64,
    /// [`OdometrySettings::kernel_spread`] (`0`: the scale is `kernel_voxels`).
    pub kernel_spread: f64,
    /// [`OdometrySettings::prediction_translation_weight`].
    pub prediction_translation_weight: f64,
    /// [`OdometrySettings::prediction_rotation_weight`].
    pub prediction_rotation_weight: f64,
    /// [`OdometrySettings::photometric_weight`].
    pub photometric: f64,
    /// [`OdometrySettings::photometric_huber`].
    pub photometric_huber: f64,
    /// [`OdometrySettings::disparity_offset_px`].
    pub disparity_offset_px: f64,
    /// [`OdometrySettings::disparity_sigma_px`].
    pub disparity_sigma_px: f64,
    /// [`OdometrySettings::depth_taper`].
    pub depth_taper: f32,
    /// [`OdometrySettings::keyframe_min_overlap`].
    pub keyframe_overlap: f64,
    /// [`OdometrySettings::loop_closure`].
    pub loop_closure: bool,
    /// The matcher's subpixel fit ([`slam_disparity::Subpixel::name`]).
    pub subpixel: &'static str,
}

impl OdometrySettings {
    /// What a run records of these settings.
    pub fn recorded(&self) -> RecordedSettings {
        RecordedSettings {
            method: self.method.name(),
            kernel_voxels: self.kernel.scale().unwrap_or(0.0),
            kernel_spread: self.kernel_spread,
            prediction_translation_weight: self.prediction_translation_weight,
            prediction_rotation_weight: self.prediction_rotation_weight,
            photometric: self.photometric_weight,
            photometric_huber: self.photometric_huber,
            disparity_offset_px: self.disparity_offset_px,
            disparity_sigma_px: self.disparity_sigma_px,
            depth_taper: self.depth_taper,
            keyframe_overlap: self.keyframe_min_overlap,
            loop_closure: self.loop_closure,
            subpixel: self.matcher.subpixel.name(),
        }
    }
}
