//! Settings of preprocessing and registration.

use crate::kernel::RobustKernel;

/// How a cloud is preprocessed once, before it is used as a source and/or a target.
#[derive(Debug, Clone, PartialEq)]
pub struct PrepareSettings {
    /// Voxel size of the downsampling, metres (`None`: keep every point).
    pub voxel_m: Option<f32>,
    /// Neighbours used for normals and covariances (`0`: compute none).
    pub neighbours_k: usize,
    /// Compute normals (needed as a target of point-to-plane and for degeneracy checks).
    pub normals: bool,
    /// Compute regularised covariances (needed by GICP, both clouds).
    pub covariances: bool,
    /// Keep the HS colour of each point (needed by colour rejection and weighting).
    pub colour: bool,
    /// Coarser pyramid levels as multiples of `voxel_m`, e.g. `[4.0, 2.0]` (empty: none).
    pub pyramid_factors: Vec<f32>,
    /// Reorder points along a Morton (Z-order) curve: faster tree queries.
    pub morton_order: bool,
    /// Build what the neighbour searches into a target read: its kd-tree and, with normals or
    /// covariances, every point's neighbour list (see [`crate::neighbourhoods`]). A cloud used
    /// only as a source goes without ([`PrepareSettings::for_source_of`]).
    pub target_search: bool,
    /// Keep each point's intensity and, on a target with normals or covariances, its intensity
    /// gradient along the surface (needed by [`RegistrationSettings::photometric_weight`]).
    pub photometric: bool,
}

impl Default for PrepareSettings {
    fn default() -> Self {
        Self {
            voxel_m: None,
            neighbours_k: 10,
            normals: true,
            covariances: true,
            colour: true,
            pyramid_factors: Vec::new(),
            morton_order: true,
            target_search: true,
            photometric: false,
        }
    }
}

impl PrepareSettings {
    /// These settings reduced to what a cloud used only as the source of `registration` must
    /// carry: a source needs normals only for normal rejection, covariances only for GICP and
    /// colours only for colour rejection or weighting (point-to-plane reads the target's
    /// normals alone), and no source needs a kd-tree or neighbour lists. For one-off
    /// registrations; a cloud that will later be a target (the odometry's frames) keeps the full
    /// settings.
    pub fn for_source_of(&self, registration: &RegistrationSettings) -> Self {
        let colour_used = registration.rejection.colour_hs || registration.colour_weight_sigma.is_some();
        Self {
            normals: self.normals && registration.rejection.normal_max_angle_rad.is_some(),
            covariances: self.covariances && registration.method == Method::Gicp,
            colour: self.colour && colour_used,
            photometric: self.photometric && registration.uses_photometric(),
            target_search: false,
            ..self.clone()
        }
    }
}

/// The error model being minimised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// Point-to-point, closed form by SVD per iteration (the original method).
    PointToPointSvd,
    /// Point-to-point, Gauss-Newton on the linearised pose.
    PointToPointGaussNewton,
    /// Point-to-plane (target normals), Gauss-Newton.
    PointToPlane,
    /// Generalised ICP, plane-to-plane with per-point covariances of both clouds.
    #[default]
    Gicp,
}

impl Method {
    /// Short name.
    pub fn name(self) -> &'static str {
        match self {
            Method::PointToPointSvd => "p2p_svd",
            Method::PointToPointGaussNewton => "p2p_gn",
            Method::PointToPlane => "plane",
            Method::Gicp => "gicp",
        }
    }

    /// Point-to-point (either solver): the metric without surface normals.
    pub fn is_point_to_point(self) -> bool {
        matches!(self, Method::PointToPointSvd | Method::PointToPointGaussNewton)
    }
}

/// Correspondence rejection stages, applied after nearest-neighbour search.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Rejection {
    /// Drop pairs whose HS colour difference exceeds the mean over all pairs (the original).
    pub colour_hs: bool,
    /// Drop this fraction (0..1) of the pairs with the largest distances (trimmed ICP).
    pub trimmed_fraction: Option<f32>,
    /// Drop pairs whose normals differ by more than this angle, radians (sign-agnostic).
    pub normal_max_angle_rad: Option<f32>,
}

/// Settings of one registration.
#[derive(Debug, Clone, PartialEq)]
pub struct RegistrationSettings {
    /// Error model.
    pub method: Method,
    /// Pairs farther apart than this are rejected, metres (use [`crate::AdaptiveThreshold`]
    /// to set it from recent registrations); `f64::INFINITY` disables the distance check.
    pub max_correspondence_m: f64,
    /// Robust kernel on the residual norm.
    pub kernel: RobustKernel,
    /// When positive, `kernel`'s scale in each iteration is this multiple of the RMS distance
    /// of that iteration's pairs (those within `max_correspondence_m`) instead of the scale it
    /// was given, so that the kernel follows the noise of the clouds at hand; `kernel` still
    /// chooses the shape, and `RobustKernel::None` stays plain least squares. `0`: the given
    /// scale, in metres.
    pub kernel_spread: f64,
    /// When positive, a term that holds the source origin's position near the one
    /// `initial_guess` (a motion prediction) gives it, each axis weighted by this fraction of
    /// the mean per-axis translation information of that iteration's pairs about that origin
    /// (see [`crate::prior`]), so that it counts along directions the pairs leave loose and
    /// little elsewhere. The Gauss-Newton methods only (point-to-point SVD ignores it); the
    /// returned information matrix stays the pairs' alone. `0`: off.
    pub prior_translation_weight: f64,
    /// The same for the rotation about the source origin, a fraction of the pairs' mean
    /// per-axis rotation information about it. `0`: off.
    pub prior_rotation_weight: f64,
    /// Use every k-th source point (uniform sampling; 1 = all).
    pub sampling_stride: usize,
    /// Maximum iterations per pyramid level.
    pub max_iterations: usize,
    /// Converged when the rotation update is below this, radians ...
    pub rotation_eps_rad: f64,
    /// ... and the translation update is below this, metres.
    pub translation_eps_m: f64,
    /// Rejection stages.
    pub rejection: Rejection,
    /// Weight pairs by `exp(-(d_hs / sigma)^2 / 2)` of their HS difference (`None`: off).
    pub colour_weight_sigma: Option<f32>,
    /// Approximate nearest neighbour (own leaf only) after the first iterations.
    pub approximate_nn: bool,
    /// Use the pyramid levels of the prepared clouds, coarse to fine.
    pub use_pyramid: bool,
    /// Flag `degenerate` when min/max eigenvalue of the scaled information is below this.
    pub degenerate_ratio: f64,
    /// Flag `low_fitness` when the inlier ratio is below this.
    pub min_fitness: f64,
    /// Anderson acceleration of the point-to-point methods over this many past iterations
    /// (`0`: off; at most [`crate::anderson::MAX_DEPTH`]): an extrapolated pose is kept only
    /// when it does not raise the nearest-neighbour energy. Point-to-plane and GICP ignore
    /// it: their Gauss-Newton steps converge in a few iterations, and it added some.
    pub anderson_depth: usize,
    /// Weight of the photometric term of point-to-plane and GICP (see [`crate::photometric`]):
    /// squared intensity residuals (intensity 0..1) count this many times a squared metre of
    /// the geometric residual (`0`: off).
    pub photometric_weight: f64,
    /// Huber threshold of the photometric term's intensity residuals, as a multiple of their
    /// spread in each iteration (`1.2533 x` their mean absolute value over the matched pairs,
    /// the standard deviation were they Gaussian); `0`: plain least squares.
    pub photometric_huber: f64,
}

impl Default for RegistrationSettings {
    fn default() -> Self {
        Self {
            method: Method::Gicp,
            max_correspondence_m: 1.0,
            kernel: RobustKernel::None,
            kernel_spread: 0.0,
            prior_translation_weight: 0.0,
            prior_rotation_weight: 0.0,
            sampling_stride: 1,
            max_iterations: 30,
            rotation_eps_rad: 1e-5,
            translation_eps_m: 1e-5,
            rejection: Rejection::default(),
            colour_weight_sigma: None,
            approximate_nn: false,
            use_pyramid: false,
            degenerate_ratio: 1e-3,
            min_fitness: 0.3,
            anderson_depth: 3,
            photometric_weight: 0.0,
            photometric_huber: 0.75,
        }
    }
}

impl RegistrationSettings {
    /// The original method: point-to-point by SVD with HSI colour rejection, every
    /// `sampling_stride`-th source point, no distance gate, plain iteration.
    pub fn original(sampling_stride: usize) -> Self {
        Self {
            method: Method::PointToPointSvd,
            max_correspondence_m: f64::INFINITY,
            sampling_stride,
            max_iterations: 50,
            rejection: Rejection { colour_hs: true, ..Rejection::default() },
            anderson_depth: 0,
            ..Self::default()
        }
    }

    /// Whether these settings have a photometric term (a weight and a metric with surfaces).
    pub fn uses_photometric(&self) -> bool {
        self.photometric_weight > 0.0 && !self.method.is_point_to_point()
    }

    /// These settings with another method.
    pub fn with_method(mut self, method: Method) -> Self {
        self.method = method;
        self
    }
}
