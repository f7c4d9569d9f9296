//! slam-sim: see the crate README.
