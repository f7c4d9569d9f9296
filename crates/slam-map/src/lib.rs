//! slam-map: see the crate README.
