//! `slam_rs.register` and its `Registration` result: ICP between two clouds.

use nalgebra::Isometry3;
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use slam_cloud::PointCloud;
use slam_icp::{Method, PrepareSettings, Registration, RegistrationSettings, Rejection, RobustKernel};

use crate::arrays::{flat_to_array2, points_from_array, pose_from_array, pose_to_array, vec_to_array1};
use crate::cloud::PyPointCloud;
use crate::error::{PyResultExt, invalid};

/// A cloud argument: a `PointCloud` (borrowed, not copied) or an `(N, 3)` array.
enum CloudArg<'py> {
    Borrowed(PyRef<'py, PyPointCloud>),
    Owned(PointCloud),
}

impl CloudArg<'_> {
    fn get(&self) -> &PointCloud {
        match self {
            Self::Borrowed(c) => &c.inner,
            Self::Owned(c) => c,
        }
    }
}

fn cloud_arg<'py>(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<CloudArg<'py>> {
    if let Ok(c) = obj.cast::<PyPointCloud>() {
        return Ok(CloudArg::Borrowed(c.borrow()));
    }
    Ok(CloudArg::Owned(PointCloud::from_positions(points_from_array(obj, what)?)))
}

/// Parses a method name as the CLI does.
pub fn parse_method(name: &str) -> PyResult<Method> {
    match name.to_ascii_lowercase().as_str() {
        "gicp" => Ok(Method::Gicp),
        "plane" | "point_to_plane" => Ok(Method::PointToPlane),
        "point" | "point_to_point" => Ok(Method::PointToPointGaussNewton),
        "svd" => Ok(Method::PointToPointSvd),
        other => Err(invalid(format!("method: unknown '{other}', expected 'gicp', 'plane', 'point' or 'svd'"))),
    }
}

fn parse_kernel(name: Option<&str>, scale: f64) -> PyResult<RobustKernel> {
    match name.map(str::to_ascii_lowercase).as_deref() {
        None | Some("none") => Ok(RobustKernel::None),
        Some("huber") => Ok(RobustKernel::Huber(scale)),
        Some("cauchy") => Ok(RobustKernel::Cauchy(scale)),
        Some("geman_mcclure") | Some("gm") => Ok(RobustKernel::GemanMcClure(scale)),
        Some("tukey") => Ok(RobustKernel::Tukey(scale)),
        Some(other) => Err(invalid(format!(
            "kernel: unknown '{other}', expected None, 'huber', 'cauchy', 'geman_mcclure' or 'tukey'"
        ))),
    }
}

/// The result of `slam_rs.register`. Check `converged`, `degenerate` and `low_fitness` (or
/// `is_reliable`) before trusting `transform`.
#[pyclass(name = "Registration", module = "slam_rs", frozen)]
pub struct PyRegistration {
    inner: Registration,
    source_points_used: usize,
    target_points_used: usize,
}

#[pymethods]
impl PyRegistration {
    /// `T_target_source`: the `(4, 4)` float64 pose of the source frame in the target frame.
    #[getter]
    fn transform<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        pose_to_array(py, &self.inner.T_target_source)
    }

    /// Inlier pairs / sampled source points (last iteration), 0..1.
    #[getter]
    fn fitness(&self) -> f64 {
        self.inner.fitness
    }

    /// RMS distance of the inlier pairs, metres.
    #[getter]
    fn rmse(&self) -> f64 {
        self.inner.rmse_m
    }

    /// Number of inlier pairs (last iteration).
    #[getter]
    fn inlier_count(&self) -> usize {
        self.inner.inlier_count
    }

    /// Iterations run (all pyramid levels).
    #[getter]
    fn iterations(&self) -> usize {
        self.inner.iterations
    }

    /// Whether the update fell below the thresholds before the iteration cap.
    #[getter]
    fn converged(&self) -> bool {
        self.inner.converged
    }

    /// `(6, 6)` float64 information `J^T W J` at the solution (rotation first, target frame).
    #[getter]
    fn information<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let m = &self.inner.information;
        let flat: Vec<f64> = (0..6).flat_map(|r| (0..6).map(move |c| m[(r, c)])).collect();
        flat_to_array2(py, flat, 6, 6)
    }

    /// Ascending eigenvalues of the scaled information used for the degeneracy test, `(6,)`.
    #[getter]
    fn eigenvalues<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vec_to_array1(py, self.inner.eigenvalues.iter().copied().collect())
    }

    /// Smallest / largest eigenvalue.
    #[getter]
    fn condition_ratio(&self) -> f64 {
        self.inner.condition_ratio
    }

    /// Some direction is (nearly) unconstrained: the pose is unreliable along it.
    #[getter]
    fn degenerate(&self) -> bool {
        self.inner.degenerate
    }

    /// `fitness` is below the `min_fitness` setting.
    #[getter]
    fn low_fitness(&self) -> bool {
        self.inner.low_fitness
    }

    /// Converged, not degenerate and fitness fine.
    #[getter]
    fn is_reliable(&self) -> bool {
        self.inner.is_reliable()
    }

    /// Source points after preprocessing (voxel grid).
    #[getter]
    fn source_points_used(&self) -> usize {
        self.source_points_used
    }

    /// Target points after preprocessing (voxel grid).
    #[getter]
    fn target_points_used(&self) -> usize {
        self.target_points_used
    }

    fn __repr__(&self) -> String {
        format!(
            "Registration(fitness={:.4}, rmse={:.5}, iterations={}, converged={}, degenerate={})",
            self.inner.fitness, self.inner.rmse_m, self.inner.iterations, self.inner.converged, self.inner.degenerate
        )
    }
}

/// Aligns `source` onto `target`; returns a `Registration` whose `transform` is `T_target_source`.
///
/// `source`, `target`: `PointCloud`s or `(N, 3)` float arrays. `init`: initial `(4, 4)` guess
/// (identity by default). `method`: 'gicp', 'plane' (point-to-plane), 'point' (Gauss-Newton
/// point-to-point) or 'svd' (closed-form point-to-point, the original method). `voxel`: voxel
/// size of the downsampling, metres (None: every point). `max_correspondence`: metres, default
/// 5 voxels (1 m without `voxel`). `hsi`: reject pairs by hue/saturation difference (needs
/// colours). `pyramid`: coarse-to-fine at 4x, 2x, 1x the voxel. `kernel` ('huber', 'cauchy',
/// 'geman_mcclure', 'tukey') with `kernel_scale` metres. `anderson`: Anderson acceleration depth
/// of 'point' and 'svd' (0: plain iteration). `photometric`: weight of the photometric term of
/// 'plane' and 'gicp' (needs colours; 0: geometry only). Defaults equal the `slam-rs register`
/// CLI's, so both give the same transform on the same files. The GIL is released throughout.
#[pyfunction]
#[pyo3(signature = (source, target, init=None, *, method="gicp", voxel=None, max_correspondence=None, hsi=false,
    max_iterations=50, pyramid=false, neighbours=10, kernel=None, kernel_scale=1.0, sampling_stride=1,
    min_fitness=0.3, anderson=3, photometric=0.0))]
#[allow(clippy::too_many_arguments)]
pub fn register<'py>(
    py: Python<'py>,
    source: &Bound<'py, PyAny>,
    target: &Bound<'py, PyAny>,
    init: Option<&Bound<'py, PyAny>>,
    method: &str,
    voxel: Option<f32>,
    max_correspondence: Option<f64>,
    hsi: bool,
    max_iterations: usize,
    pyramid: bool,
    neighbours: usize,
    kernel: Option<&str>,
    kernel_scale: f64,
    sampling_stride: usize,
    min_fitness: f64,
    anderson: usize,
    photometric: f64,
) -> PyResult<PyRegistration> {
    let method = parse_method(method)?;
    let init: Isometry3<f64> = match init {
        Some(t) if !t.is_none() => pose_from_array(t, "init")?,
        _ => Isometry3::identity(),
    };
    let source = cloud_arg(source, "source")?;
    let target = cloud_arg(target, "target")?;
    if hsi && (source.get().colors.is_none() || target.get().colors.is_none()) {
        return Err(invalid("hsi=True needs colours on both clouds; pass PointClouds with colors"));
    }
    if photometric > 0.0 && (source.get().colors.is_none() || target.get().colors.is_none()) {
        return Err(invalid("photometric > 0 needs colours on both clouds; pass PointClouds with colors"));
    }
    let prepare = PrepareSettings {
        voxel_m: voxel,
        neighbours_k: neighbours,
        normals: matches!(method, Method::PointToPlane) || pyramid,
        covariances: matches!(method, Method::Gicp),
        colour: hsi,
        photometric: photometric > 0.0,
        pyramid_factors: if pyramid { vec![4.0, 2.0] } else { Vec::new() },
        ..PrepareSettings::default()
    };
    let settings = RegistrationSettings {
        method,
        max_correspondence_m: max_correspondence.unwrap_or(voxel.map_or(1.0, |v| 5.0 * f64::from(v))),
        max_iterations,
        kernel: parse_kernel(kernel, kernel_scale)?,
        sampling_stride,
        rejection: Rejection { colour_hs: hsi, ..Rejection::default() },
        use_pyramid: pyramid,
        min_fitness,
        anderson_depth: anderson,
        photometric_weight: photometric,
        ..RegistrationSettings::default()
    };
    let (s, t) = (source.get(), target.get());
    let out = py.detach(|| -> slam_icp::Result<PyRegistration> {
        let (ps, pt) = slam_icp::prepare_pair(s, t, &prepare, &settings)?;
        let inner = slam_icp::register(&ps, &pt, &init, &settings)?;
        Ok(PyRegistration { inner, source_points_used: ps.len(), target_points_used: pt.len() })
    });
    out.py()
}

/// Adds this module's functions and classes.
pub fn register_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyRegistration>()?;
    m.add_function(wrap_pyfunction!(register, m)?)?;
    Ok(())
}
