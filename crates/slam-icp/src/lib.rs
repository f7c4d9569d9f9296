//! Point-cloud registration: point-to-point (closed-form SVD with HSI colour rejection, the
//! original method; or Gauss-Newton), point-to-plane and GICP, with robust kernels,
//! rejection stages, coarse-to-fine pyramids, degeneracy flags and deterministic parallelism.
//!
//! Prepare each cloud once ([`PreparedCloud::new`]) and call [`register()`]; or use
//! [`register_clouds`] for a one-off.

pub mod adaptive;
pub mod anderson;
pub mod covariance;
pub mod degeneracy;
pub mod error;
pub mod hsi;
pub mod kdtree;
pub mod kernel;
pub mod linearise;
pub mod neighbourhoods;
pub mod photometric;
pub mod prepare;
pub mod prior;
pub mod register;
#[cfg(target_arch = "x86_64")]
mod regularise_avx512;
pub mod settings;
pub mod svd;

pub use adaptive::AdaptiveThreshold;
pub use error::{Error, Result};
pub use kdtree::KdTree3;
pub use kernel::RobustKernel;
pub use prepare::{Level, PreparedCloud};
pub use register::{Registration, Workspace, prepare_pair, register, register_clouds, register_with_workspace};
pub use settings::{Method, PrepareSettings, RegistrationSettings, Rejection};
