//! Python bindings of slam-rs: the `slam_rs` extension module, built by maturin
//! (`bindings/python/pyproject.toml`).
//!
//! One file per area; every Rust error becomes a Python exception in [`error`], every numpy
//! conversion lives in [`arrays`]. Heavy work runs with the GIL released (`Python::detach`).

pub mod arrays;
pub mod cloud;
pub mod datasets;
pub mod disparity;
pub mod error;
pub mod metrics;
pub mod registration;
pub mod sim;
pub mod slam;

use pyo3::prelude::*;

/// The native `slam_rs` module (re-exported by the `slam_rs` Python package).
#[pymodule]
fn slam_rs(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    error::register(m)?;
    disparity::register(m)?;
    cloud::register(m)?;
    registration::register_module(m)?;
    datasets::register(m)?;
    metrics::register(m)?;
    sim::register(m)?;
    slam::register(m)?;
    Ok(())
}
