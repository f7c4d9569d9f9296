//! The error type of the acquisition crate.

use std::path::PathBuf;

/// Everything that can go wrong while reading calibration, images, sequences or trajectories.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file or folder could not be opened or read.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder involved.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A text file has a malformed line.
    #[error("{path}:{line}: {message}")]
    Parse {
        /// The file being parsed.
        path: PathBuf,
        /// 1-based line number (0 when the problem is not tied to one line).
        line: usize,
        /// What is wrong and what was expected.
        message: String,
    },
    /// An image could not be decoded.
    #[error("{path}: cannot decode image: {source}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// The decoder's error.
        #[source]
        source: image::ImageError,
    },
    /// An image could not be encoded or written.
    #[error("{path}: cannot write image: {message}")]
    ImageWrite {
        /// The image file.
        path: PathBuf,
        /// The encoder's message.
        message: String,
    },
    /// A dataset folder does not have the expected layout.
    #[error("{path}: {message}")]
    Layout {
        /// The folder or file involved.
        path: PathBuf,
        /// What was missing and what layouts are understood.
        message: String,
    },
    /// The left and right images (or an image and its ground truth) differ in size.
    #[error("{what}: size mismatch, {left_w}x{left_h} vs {right_w}x{right_h}")]
    SizeMismatch {
        /// Which pair of images.
        what: String,
        /// Width of the first image.
        left_w: u32,
        /// Height of the first image.
        left_h: u32,
        /// Width of the second image.
        right_w: u32,
        /// Height of the second image.
        right_h: u32,
    },
    /// A calibration is physically meaningless (non-positive focal length or baseline, ...).
    #[error("invalid stereo rig: {0}")]
    InvalidRig(String),
    /// A ROS 2 bag (MCAP) message could not be read, decoded or paired.
    #[error("{path}: topic '{topic}', message {index}: {message}")]
    Bag {
        /// The bag file or folder.
        path: PathBuf,
        /// The topic involved (empty when the problem concerns the whole file).
        topic: String,
        /// 0-based index of the message within its topic (0 when not tied to one message).
        index: usize,
        /// What is wrong and what to do about it.
        message: String,
    },
    /// The background reader of a [`crate::Prefetched`] source could not be started.
    #[error("{source_description}: cannot start the frame reader thread: {source}")]
    ReaderThread {
        /// The source that was to be read ahead.
        source_description: String,
        /// Why the thread could not be spawned.
        #[source]
        source: std::io::Error,
    },
}

impl Error {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io { path: path.into(), source }
    }

    /// A parse error at `line` (1-based) of `path`.
    pub fn parse(path: impl Into<PathBuf>, line: usize, message: impl Into<String>) -> Self {
        Self::Parse { path: path.into(), line, message: message.into() }
    }

    /// A layout error for the folder or file `path`.
    pub fn layout(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Self::Layout { path: path.into(), message: message.into() }
    }
}

/// Result alias of the acquisition crate.
pub type Result<T> = std::result::Result<T, Error>;
