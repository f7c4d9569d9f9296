//! The error type of the synthetic-scene crate.

use std::path::PathBuf;

/// Everything that can go wrong while building, rendering or writing a synthetic sequence.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A preset name that is not one of the built-in scenes.
    #[error("unknown simulation preset '{name}': valid presets are {valid}")]
    UnknownPreset {
        /// The name that was asked for.
        name: String,
        /// The valid names, comma-separated.
        valid: String,
    },
    /// An image size with a zero side.
    #[error("image size must be non-zero, got {width}x{height}: pass a width and height of at least 1 pixel")]
    ZeroImageSize {
        /// Requested width, pixels.
        width: u32,
        /// Requested height, pixels.
        height: u32,
    },
    /// A frame index past the end of the sequence.
    #[error("frame index {index} is out of range: the sequence has {len} frames (0..{len})")]
    FrameIndex {
        /// The index asked for.
        index: usize,
        /// Number of frames of the sequence.
        len: usize,
    },
    /// A simulation setting or scene that cannot be rendered (zero frames, NaN sizes, ...).
    #[error("invalid simulation setup: {0}")]
    InvalidConfig(String),
    /// A file or folder could not be created or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder involved.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// An image could not be encoded or written.
    #[error("{path}: cannot write image: {message}")]
    ImageWrite {
        /// The image file.
        path: PathBuf,
        /// The encoder's message.
        message: String,
    },
    /// An error of the camera crate (rig validation, PFM writing, frame construction).
    #[error(transparent)]
    Camera(#[from] slam_camera::Error),
}

impl Error {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io { path: path.into(), source }
    }
}

/// Result alias of the synthetic-scene crate.
pub type Result<T> = std::result::Result<T, Error>;
