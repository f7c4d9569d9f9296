//! slam-icp: see the crate README.
