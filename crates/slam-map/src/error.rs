//! The error type of the mapping crate.

use std::path::PathBuf;

/// Everything that can go wrong while evaluating trajectories, optimising pose graphs,
/// building maps or writing exports.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Two sequences that must pair up element by element have different lengths.
    #[error(
        "{what}: length mismatch, estimate has {estimate} poses but ground truth has {ground_truth}; pass equally long, frame-associated trajectories"
    )]
    LengthMismatch {
        /// Which computation.
        what: &'static str,
        /// Number of estimated poses.
        estimate: usize,
        /// Number of ground-truth poses.
        ground_truth: usize,
    },
    /// Too few poses (or points, nodes) for the requested computation.
    #[error("{what}: needs at least {needed} poses, got {got}")]
    TooFewPoses {
        /// Which computation.
        what: &'static str,
        /// The minimum required.
        needed: usize,
        /// What was given.
        got: usize,
    },
    /// An input value is NaN or infinite.
    #[error("{what}: non-finite value at index {index}; remove or repair that entry")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// Index of the offending element.
        index: usize,
    },
    /// The input is geometrically degenerate for the computation (e.g. zero spread).
    #[error("{what}: degenerate input: {message}")]
    Degenerate {
        /// Which computation.
        what: &'static str,
        /// What is degenerate and what to do.
        message: String,
    },
    /// A settings field has a value outside its valid range.
    #[error("invalid setting {name}: {message}")]
    InvalidSetting {
        /// The field name.
        name: &'static str,
        /// The valid range and the value given.
        message: String,
    },
    /// An index refers to a node, frame or element that does not exist.
    #[error("{what}: index {index} out of range (have {len})")]
    IndexOutOfRange {
        /// Which container.
        what: &'static str,
        /// The index given.
        index: usize,
        /// The container length.
        len: usize,
    },
    /// A numerical solver failed (singular system, no convergence).
    #[error("{what}: solver failed: {message}")]
    Solver {
        /// Which solver.
        what: &'static str,
        /// Why, and what to try.
        message: String,
    },
    /// Work handed to a thread of its own could not be started or did not finish.
    #[error("{what}: background work failed: {message}")]
    Background {
        /// Which work.
        what: &'static str,
        /// Why.
        message: String,
    },
    /// A file could not be created or written.
    #[error("{path}: {source}")]
    Io {
        /// The file involved.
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
    /// Reading camera data (an odometry trajectory file) failed.
    #[error(transparent)]
    Camera(#[from] slam_camera::Error),
    /// The disparity stage failed on a frame.
    #[error("disparity: {0}")]
    Disparity(#[from] slam_disparity::Error),
    /// The cloud stage failed on a frame.
    #[error("point cloud: {0}")]
    Cloud(#[from] slam_cloud::Error),
    /// The registration stage failed (bad input, not a failed convergence: that is a flag).
    #[error("registration: {0}")]
    Registration(#[from] slam_icp::Error),
}

impl Error {
    /// An invalid-setting error.
    pub fn setting(name: &'static str, message: impl Into<String>) -> Self {
        Self::InvalidSetting { name, message: message.into() }
    }

    /// A degenerate-input error.
    pub fn degenerate(what: &'static str, message: impl Into<String>) -> Self {
        Self::Degenerate { what, message: message.into() }
    }

    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io { path: path.into(), source }
    }
}

/// Result alias of the mapping crate.
pub type Result<T> = std::result::Result<T, Error>;
