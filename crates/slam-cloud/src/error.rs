//! The one error type of the cloud stage.

use std::path::{Path, PathBuf};

/// Everything that can go wrong while building, filtering, reading or writing a cloud.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An operation that needs points got none.
    #[error("{what}: the cloud is empty; check the input (all points invalid or filtered out?)")]
    EmptyCloud {
        /// The operation that needed points.
        what: String,
    },
    /// An attribute has a different number of entries than the cloud has points.
    #[error(
        "attribute '{what}' has {found} entries but the cloud has {expected} points; attributes need one entry per point"
    )]
    AttributeLength {
        /// Attribute name (colors, normals, covariances, pixels, ...).
        what: String,
        /// Number of points.
        expected: usize,
        /// Number of entries found.
        found: usize,
    },
    /// Two inputs disagree in size (image vs rig, depth vs colour, mask vs image).
    #[error("{what}: size {found_w}x{found_h} does not match the expected {expected_w}x{expected_h}")]
    SizeMismatch {
        /// What was compared.
        what: String,
        /// Expected width.
        expected_w: u32,
        /// Expected height.
        expected_h: u32,
        /// Found width.
        found_w: u32,
        /// Found height.
        found_h: u32,
    },
    /// A parameter is out of its valid range.
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),
    /// Reading or writing a file failed at the operating-system level.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A file's content does not follow its format. `line` is 1-based, 0 when not applicable
    /// (binary bodies, whole-file problems).
    #[error("{}{}: {message}", path.display(), if *line > 0 { format!(":{line}") } else { String::new() })]
    Format {
        /// The file.
        path: PathBuf,
        /// 1-based line of a text file, 0 when not applicable.
        line: usize,
        /// What is wrong and what to do.
        message: String,
    },
    /// The file extension names no format this crate reads or writes.
    #[error("{}: unknown point cloud format (expected .ply, .pcd or .xyz)", path.display())]
    UnknownFormat {
        /// The file.
        path: PathBuf,
    },
}

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io { path: path.to_path_buf(), source }
    }

    /// A format error at `line` (1-based, 0 = not applicable) of `path`.
    pub fn format(path: &Path, line: usize, message: impl Into<String>) -> Self {
        Self::Format { path: path.to_path_buf(), line, message: message.into() }
    }

    /// An invalid-parameter error.
    pub fn invalid(message: impl Into<String>) -> Self {
        Self::InvalidParameter(message.into())
    }
}

/// Result of the cloud stage.
pub type Result<T> = std::result::Result<T, Error>;
