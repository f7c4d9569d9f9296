//! Disparity from rectified stereo pairs by SAD block matching.
//!
//! [`Matcher`] turns a rectified pair into a [`DisparityImage`] of the left view: an incremental box-filter
//! SAD over `window_size`² windows, vectorised over disparities (AVX2 / SSE2 / NEON, with a bit-identical
//! scalar twin), rows split into bands across rayon threads, then texture, uniqueness, left-right and
//! speckle validation and subpixel refinement. [`metrics`] scores a result against ground truth and
//! [`output`] writes false-colour PNGs, PFMs and reads scaled ground truth.

pub mod disparity_image;
pub mod error;
pub mod input;
mod intensity_fit;
pub mod kernel;
pub mod matcher;
pub mod metrics;
pub mod output;
pub mod params;
pub mod prefilter;
pub mod speckle;

pub use disparity_image::DisparityImage;
pub use error::{Error, Result};
pub use input::{GrayView, StereoInput};
pub use kernel::SimdPath;
pub use matcher::Matcher;
pub use metrics::{DisparityMetrics, evaluate};
pub use output::{
    PNG16_STEPS_PER_PX, colorize, indexed_disparity_path, load_scaled_disparity, read_disparity, read_disparity_pfm,
    read_disparity_png16, read_indexed_disparity, write_disparity, write_disparity_pfm, write_disparity_png16,
};
pub use params::{MatcherParams, Prefilter, SpeckleFilter, Subpixel};
