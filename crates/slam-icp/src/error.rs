//! The one error type of the registration crate.

use thiserror::Error;

/// Everything that can go wrong while preparing clouds or registering them.
///
/// Failing to converge is *not* an error: it is reported by [`crate::Registration::converged`].
#[derive(Debug, Error, Clone, PartialEq)]
pub enum Error {
    /// The cloud has no points at all.
    #[error("{what}: the point cloud is empty; pass a cloud with points")]
    EmptyCloud {
        /// Which cloud (e.g. "source", "target").
        what: &'static str,
    },
    /// The cloud has points, but too few for the requested operation.
    #[error("{what}: needs at least {needed} points, found {found}; use a finer voxel or a denser cloud")]
    TooFewPoints {
        /// Which cloud or stage.
        what: &'static str,
        /// Minimum number of points required.
        needed: usize,
        /// Number of points available.
        found: usize,
    },
    /// No finite point remained (all positions are NaN or infinite).
    #[error("{what}: all {count} positions are NaN or infinite; filter invalid measurements upstream")]
    NonFinite {
        /// Which cloud.
        what: &'static str,
        /// Number of points in the input.
        count: usize,
    },
    /// All points coincide, so no geometry can be registered.
    #[error("{what}: all points coincide (zero extent); registration needs spatial structure")]
    CoincidentPoints {
        /// Which cloud.
        what: &'static str,
    },
    /// An optional attribute array does not have one entry per position.
    #[error("{what}: attribute '{attribute}' has {found} entries but the cloud has {expected} positions")]
    AttributeLength {
        /// Which cloud.
        what: &'static str,
        /// Attribute name ("colors", "normals", "covariances").
        attribute: &'static str,
        /// Number of positions.
        expected: usize,
        /// Number of attribute entries.
        found: usize,
    },
    /// The chosen method or rejection stage needs an attribute the prepared cloud lacks.
    #[error("{what}: attribute '{attribute}' is required by {needed_by}; enable it in PrepareSettings")]
    MissingAttribute {
        /// Which cloud.
        what: &'static str,
        /// Missing attribute name.
        attribute: &'static str,
        /// Method or stage that needs it.
        needed_by: &'static str,
    },
    /// A settings value is out of range.
    #[error("invalid settings: {0}")]
    InvalidSettings(String),
    /// The kd-tree could not be built.
    #[error("kd-tree construction failed: {0}")]
    KdTree(String),
    /// An error from the point-cloud crate (voxel grid, normals).
    #[error("point-cloud stage failed: {0}")]
    Cloud(String),
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, Error>;
