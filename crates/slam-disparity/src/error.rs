//! The error type of the disparity crate.

use std::path::PathBuf;

/// Everything that can go wrong while configuring a matcher, matching a pair or evaluating a result.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A matcher parameter is out of its allowed range.
    #[error("invalid matcher parameter `{name}` = {value}: {expected}")]
    InvalidParameter {
        /// The parameter's field name in `MatcherParams`.
        name: &'static str,
        /// The rejected value, formatted.
        value: String,
        /// What range or form is accepted.
        expected: &'static str,
    },
    /// Two images (or an image and a ground truth / mask) that must have equal sizes do not.
    #[error("{what}: size mismatch, {left_w}x{left_h} vs {right_w}x{right_h}; pass images of equal size")]
    SizeMismatch {
        /// Which pair of images.
        what: &'static str,
        /// Width of the first image.
        left_w: u32,
        /// Height of the first image.
        left_h: u32,
        /// Width of the second image.
        right_w: u32,
        /// Height of the second image.
        right_h: u32,
    },
    /// An image has zero width or height.
    #[error("{what} image is empty ({width}x{height}); pass a non-empty image")]
    EmptyImage {
        /// Which image.
        what: &'static str,
        /// Its width.
        width: u32,
        /// Its height.
        height: u32,
    },
    /// A `GrayView` does not describe its slice (stride smaller than width, or slice too short).
    #[error("grey view {width}x{height} with stride {stride} needs {needed} bytes but the slice has {len}")]
    BadView {
        /// View width.
        width: u32,
        /// View height.
        height: u32,
        /// Row stride in bytes.
        stride: usize,
        /// Bytes the view needs.
        needed: usize,
        /// Bytes the slice holds.
        len: usize,
    },
    /// The disparity range or the window does not fit the image.
    #[error(
        "{what}: image is {width}x{height} but window {window_size} with disparities \
         [{min_disparity}, {max_disparity}] leaves no column or row to match; shrink them or pass larger images"
    )]
    RangeTooWide {
        /// Which limit was hit.
        what: &'static str,
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
        /// Window side in pixels.
        window_size: u32,
        /// Smallest disparity searched.
        min_disparity: i32,
        /// Largest disparity searched.
        max_disparity: i32,
    },
    /// A slice passed to the metrics has the wrong length.
    #[error("{what} has {len} values but the disparity image has {expected} pixels")]
    LengthMismatch {
        /// Which slice.
        what: &'static str,
        /// Its length.
        len: usize,
        /// The pixel count expected.
        expected: usize,
    },
    /// A ground-truth or image file could not be read or decoded.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// An error of the camera crate (PFM writing).
    #[error(transparent)]
    Camera(#[from] slam_camera::Error),
}

/// Result with this crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
