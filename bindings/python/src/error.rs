//! The one place where Rust errors become Python exceptions.
//!
//! Exception classes (all in the `slam_rs` module):
//!
//! | class | bases | raised for |
//! |---|---|---|
//! | `SlamError` | `Exception` | base of every slam_rs error; solver and internal failures |
//! | `InvalidInputError` | `SlamError`, `ValueError` | wrong shapes, dtypes, NaN, sizes, out-of-range settings |
//! | `DataFileError` | `SlamError`, `OSError` | files and folders that cannot be read, parsed or written |
//!
//! Each stage crate's `Error` implements [`ToPyErr`]; `.py()` on a `Result` converts it
//! ([`PyResultExt`]). The classes are created once per interpreter (multiple inheritance needs
//! `type(...)`, which `create_exception!` cannot express).

use pyo3::exceptions::{PyException, PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};

/// Which Python exception class an error maps to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `slam_rs.SlamError`: internal or numerical failure.
    Slam,
    /// `slam_rs.InvalidInputError` (also a `ValueError`).
    InvalidInput,
    /// `slam_rs.DataFileError` (also an `OSError`).
    DataFile,
}

static SLAM_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static INVALID_INPUT: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static DATA_FILE: PyOnceLock<Py<PyType>> = PyOnceLock::new();

/// Builds `type(name, bases, {"__module__": "slam_rs", "__doc__": doc})`.
fn make_class<'py>(py: Python<'py>, name: &str, bases: Bound<'py, PyTuple>, doc: &str) -> PyResult<Py<PyType>> {
    let namespace = PyDict::new(py);
    namespace.set_item("__module__", "slam_rs")?;
    namespace.set_item("__doc__", doc)?;
    let class = py.get_type::<PyType>().call1((name, bases, namespace))?;
    Ok(class.cast_into::<PyType>()?.unbind())
}

/// The exception class of `kind`, created on first use.
pub fn class(py: Python<'_>, kind: Kind) -> PyResult<&Py<PyType>> {
    let base = SLAM_ERROR.get_or_try_init(py, || {
        make_class(
            py,
            "SlamError",
            PyTuple::new(py, [py.get_type::<PyException>()])?,
            "Base class of every error raised by slam_rs.",
        )
    })?;
    match kind {
        Kind::Slam => Ok(base),
        Kind::InvalidInput => INVALID_INPUT.get_or_try_init(py, || {
            make_class(
                py,
                "InvalidInputError",
                PyTuple::new(py, [base.bind(py).clone(), py.get_type::<PyValueError>()])?,
                "Bad input: wrong shape, dtype, NaN, mismatched sizes or an out-of-range setting.",
            )
        }),
        Kind::DataFile => DATA_FILE.get_or_try_init(py, || {
            make_class(
                py,
                "DataFileError",
                PyTuple::new(py, [base.bind(py).clone(), py.get_type::<PyOSError>()])?,
                "A file or dataset folder could not be opened, parsed or written.",
            )
        }),
    }
}

/// A Python exception of `kind` with `message`.
pub fn new_err(kind: Kind, message: impl Into<String>) -> PyErr {
    let message = message.into();
    Python::attach(|py| match class(py, kind) {
        Ok(class) => PyErr::from_type(class.bind(py).clone(), message),
        Err(e) => e,
    })
}

/// `slam_rs.InvalidInputError(message)`.
pub fn invalid(message: impl Into<String>) -> PyErr {
    new_err(Kind::InvalidInput, message)
}

/// Registers the exception classes on the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    for (name, kind) in
        [("SlamError", Kind::Slam), ("InvalidInputError", Kind::InvalidInput), ("DataFileError", Kind::DataFile)]
    {
        m.add(name, class(py, kind)?.bind(py))?;
    }
    Ok(())
}

/// A Rust error that knows its Python exception class.
pub trait ToPyErr {
    /// The exception class this error belongs to.
    fn kind(&self) -> Kind;
    /// The Python exception, carrying the error's message.
    fn to_py(&self) -> PyErr
    where
        Self: std::fmt::Display,
    {
        new_err(self.kind(), self.to_string())
    }
}

impl ToPyErr for slam_camera::Error {
    fn kind(&self) -> Kind {
        use slam_camera::Error as E;
        match self {
            E::SizeMismatch { .. } | E::InvalidRig(_) => Kind::InvalidInput,
            _ => Kind::DataFile,
        }
    }
}

impl ToPyErr for slam_disparity::Error {
    fn kind(&self) -> Kind {
        use slam_disparity::Error as E;
        match self {
            E::File { .. } => Kind::DataFile,
            E::Camera(e) => e.kind(),
            _ => Kind::InvalidInput,
        }
    }
}

impl ToPyErr for slam_cloud::Error {
    fn kind(&self) -> Kind {
        use slam_cloud::Error as E;
        match self {
            E::Io { .. } | E::Format { .. } | E::UnknownFormat { .. } => Kind::DataFile,
            _ => Kind::InvalidInput,
        }
    }
}

impl ToPyErr for slam_icp::Error {
    fn kind(&self) -> Kind {
        use slam_icp::Error as E;
        match self {
            E::KdTree(_) => Kind::Slam,
            _ => Kind::InvalidInput,
        }
    }
}

impl ToPyErr for slam_map::Error {
    fn kind(&self) -> Kind {
        use slam_map::Error as E;
        match self {
            E::Io { .. } | E::ImageWrite { .. } => Kind::DataFile,
            E::Solver { .. } => Kind::Slam,
            E::Camera(e) => e.kind(),
            _ => Kind::InvalidInput,
        }
    }
}

impl ToPyErr for slam_sim::Error {
    fn kind(&self) -> Kind {
        use slam_sim::Error as E;
        match self {
            E::Io { .. } | E::ImageWrite { .. } => Kind::DataFile,
            E::Camera(e) => e.kind(),
            _ => Kind::InvalidInput,
        }
    }
}

/// `.py()` on any stage result: converts its error with [`ToPyErr`].
pub trait PyResultExt<T> {
    /// The result with its error as a Python exception.
    fn py(self) -> PyResult<T>;
}

impl<T, E: ToPyErr + std::fmt::Display> PyResultExt<T> for Result<T, E> {
    fn py(self) -> PyResult<T> {
        self.map_err(|e| e.to_py())
    }
}
