//! `slam_rs.PointCloud`: the coloured point cloud with numpy arrays in and out.

use std::path::PathBuf;

use nalgebra::Point3;
use numpy::{PyArray2, PyArray3};
use pyo3::prelude::*;
use slam_cloud::{PointCloud, VoxelMode};

use crate::arrays::{
    bool_image, colors_from_array, colors_to_array, flat_to_array3, float_image, frame_image_from_array,
    points_from_array, pose_from_array, rows_to_array, u16_image, vectors_from_array,
};
use crate::datasets::PyStereoRig;
use crate::error::{PyResultExt, invalid};
use numpy::ndarray::Array1;
use numpy::{IntoPyArray, PyArray1};
use slam_cloud::from_image::{ImageToCloud, PinholeIntrinsics};
use slam_disparity::DisparityImage;

/// Reads an optional `(H, W)` bool mask of the pixels to keep and checks its size.
fn pixel_mask(mask: Option<&Bound<'_, PyAny>>, width: u32, height: u32) -> PyResult<Option<Vec<bool>>> {
    let Some(m) = mask.filter(|m| !m.is_none()) else { return Ok(None) };
    let (flags, w, h) = bool_image(m, "mask")?;
    if (w, h) != (width, height) {
        return Err(invalid(format!("mask is {w}x{h} but the image is {width}x{height}")));
    }
    Ok(Some(flags))
}

/// An `(x, y, z)` triple as Python sees it.
type Xyz = (f32, f32, f32);

/// A point cloud: positions (metres) with optional per-point colours, normals and covariances.
///
/// Build it from numpy arrays (`PointCloud(points, colors=None, normals=None)`), read it from a
/// file (`PointCloud.read(path)`), and read the arrays back with the `points`, `colors`,
/// `normals` and `covariances` properties (each access returns a new array).
#[pyclass(name = "PointCloud", module = "slam_rs")]
#[derive(Clone)]
pub struct PyPointCloud {
    /// The Rust cloud.
    pub inner: PointCloud,
}

impl PyPointCloud {
    /// Wraps a Rust cloud.
    pub fn from_cloud(inner: PointCloud) -> Self {
        Self { inner }
    }

    fn check_len(&self, what: &str, len: usize) -> PyResult<()> {
        if len != self.inner.len() {
            return Err(invalid(format!(
                "{what}: {len} rows but the cloud has {} points; pass one row per point",
                self.inner.len()
            )));
        }
        Ok(())
    }
}

#[pymethods]
impl PyPointCloud {
    /// A cloud from an `(N, 3)` float32/float64 array of positions (any memory order; converted
    /// to float32), optional `(N, 3)` colours (uint8, or float in [0, 1]) and `(N, 3)` normals.
    /// NaN or infinite positions raise `InvalidInputError`.
    #[new]
    #[pyo3(signature = (points, colors=None, normals=None))]
    fn new(
        points: &Bound<'_, PyAny>,
        colors: Option<&Bound<'_, PyAny>>,
        normals: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let mut cloud = Self::from_cloud(PointCloud::from_positions(points_from_array(points, "points")?));
        if let Some(c) = colors {
            cloud.set_colors(Some(c))?;
        }
        if let Some(n) = normals {
            cloud.set_normals(Some(n))?;
        }
        Ok(cloud)
    }

    /// Back-projects a `(H, W)` float disparity (pixels, NaN/<=0 invalid) with `rig` into the
    /// left camera frame (x right, y down, z forward, metres). `colors`: the left image
    /// (`(H, W)` or `(H, W, 3)` uint8). Points outside `[min_depth, max_depth]` metres are
    /// dropped; `stride` keeps every k-th valid pixel, `pixel_step` visits every k-th row and
    /// column, `mask` (`(H, W)` bool) selects pixels. `pixels` then holds `v * W + u`.
    #[staticmethod]
    #[pyo3(signature = (disparity, rig, colors=None, *, min_depth=0.0, max_depth=f32::INFINITY, stride=1,
        pixel_step=1, mask=None))]
    #[allow(clippy::too_many_arguments)]
    fn from_disparity(
        py: Python<'_>,
        disparity: &Bound<'_, PyAny>,
        rig: PyRef<'_, PyStereoRig>,
        colors: Option<&Bound<'_, PyAny>>,
        min_depth: f32,
        max_depth: f32,
        stride: usize,
        pixel_step: u32,
        mask: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let (data_px, width, height) = float_image(disparity, "disparity")?;
        let colour = colors.filter(|c| !c.is_none()).map(|c| frame_image_from_array(c, "colors")).transpose()?;
        let mask = pixel_mask(mask, width, height)?;
        let rig = rig.inner;
        let disparity = DisparityImage { width, height, data_px };
        let cloud = py.detach(|| {
            let opts = ImageToCloud {
                min_depth_m: min_depth,
                max_depth_m: max_depth,
                stride,
                pixel_step,
                mask: mask.as_deref(),
            };
            slam_cloud::from_image::from_disparity(&disparity, &rig, colour.as_ref(), &opts)
        });
        Ok(Self::from_cloud(cloud.py()?))
    }

    /// Back-projects a `(H, W)` uint16 depth image (`depth_scale` units per metre, e.g. 5000 for
    /// TUM, 1000 for many sensors; 0 = missing) with pinhole `intrinsics` `(fx, fy, cx, cy)`
    /// pixels (`fy` may be negative). `colors`: `(H, W, 3)` (or grey `(H, W)`) uint8. Other
    /// options as in `from_disparity`.
    #[staticmethod]
    #[pyo3(signature = (depth, intrinsics, depth_scale, colors=None, *, min_depth=0.0, max_depth=f32::INFINITY,
        stride=1, pixel_step=1, mask=None))]
    #[allow(clippy::too_many_arguments)]
    fn from_depth(
        py: Python<'_>,
        depth: &Bound<'_, PyAny>,
        intrinsics: (f64, f64, f64, f64),
        depth_scale: f32,
        colors: Option<&Bound<'_, PyAny>>,
        min_depth: f32,
        max_depth: f32,
        stride: usize,
        pixel_step: u32,
        mask: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let (raw, width, height) = u16_image(depth, "depth")?;
        let depth = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(width, height, raw)
            .ok_or_else(|| invalid("depth: pixel buffer does not match its shape"))?;
        let colour = colors
            .filter(|c| !c.is_none())
            .map(|c| frame_image_from_array(c, "colors").map(|f| f.to_rgb().into_owned()))
            .transpose()?;
        let mask = pixel_mask(mask, width, height)?;
        let (fx, fy, cx, cy) = intrinsics;
        let k = PinholeIntrinsics { fx, fy, cx, cy };
        let cloud = py.detach(|| {
            let opts = ImageToCloud {
                min_depth_m: min_depth,
                max_depth_m: max_depth,
                stride,
                pixel_step,
                mask: mask.as_deref(),
            };
            slam_cloud::from_image::from_depth(&depth, depth_scale, &k, colour.as_ref(), &opts)
        });
        Ok(Self::from_cloud(cloud.py()?))
    }

    /// Source pixel `v * width + u` of each point (clouds built from images), `(N,)` uint32,
    /// or None.
    #[getter]
    fn pixels<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<u32>>> {
        self.inner.pixels.as_ref().map(|p| Array1::from_vec(p.clone()).into_pyarray(py))
    }

    /// Reads a PLY file (ASCII or binary; other formats as the Rust reader learns them).
    #[staticmethod]
    fn read(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let cloud = py.detach(|| slam_cloud::io::read_cloud(&path)).py()?;
        Ok(Self::from_cloud(cloud))
    }

    /// Writes the cloud; the format follows the extension (`.ply`: binary little-endian).
    fn write(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let cloud = &self.inner;
        py.detach(|| slam_cloud::io::write_cloud(&path, cloud)).py()
    }

    /// Positions, `(N, 3)` float32, metres (a new array).
    #[getter]
    fn points<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        rows_to_array(py, self.inner.positions.iter().map(|p| [p.x, p.y, p.z]))
    }

    /// Replaces the positions (same number of points when the cloud has attributes).
    #[setter]
    fn set_points(&mut self, points: &Bound<'_, PyAny>) -> PyResult<()> {
        let positions = points_from_array(points, "points")?;
        let has_attributes =
            self.inner.colors.is_some() || self.inner.normals.is_some() || self.inner.covariances.is_some();
        if has_attributes {
            self.check_len("points", positions.len())?;
        }
        self.inner.positions = positions;
        self.inner.pixels = None;
        Ok(())
    }

    /// Colours, `(N, 3)` uint8, or None.
    #[getter]
    fn colors<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray2<u8>>> {
        self.inner.colors.as_ref().map(|c| colors_to_array(py, c))
    }

    /// Sets (uint8, or float in [0, 1]) or clears (None) the colours.
    #[setter]
    fn set_colors(&mut self, colors: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        self.inner.colors = match colors {
            Some(c) => {
                let c = colors_from_array(c, "colors")?;
                self.check_len("colors", c.len())?;
                Some(c)
            }
            None => None,
        };
        Ok(())
    }

    /// Unit normals, `(N, 3)` float32, or None.
    #[getter]
    fn normals<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray2<f32>>> {
        self.inner.normals.as_ref().map(|n| rows_to_array(py, n.iter().map(|v| [v.x, v.y, v.z])))
    }

    /// Sets or clears (None) the normals.
    #[setter]
    fn set_normals(&mut self, normals: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        self.inner.normals = match normals {
            Some(n) => {
                let n = vectors_from_array(n, "normals")?;
                self.check_len("normals", n.len())?;
                Some(n)
            }
            None => None,
        };
        Ok(())
    }

    /// Per-point covariances, `(N, 3, 3)` float32 (metres squared), or None.
    #[getter]
    fn covariances<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray3<f32>>> {
        self.inner.covariances.as_ref().map(|covs| {
            let mut flat = Vec::with_capacity(9 * covs.len());
            for c in covs {
                flat.extend((0..3).flat_map(|r| (0..3).map(move |k| c[(r, k)])));
            }
            flat_to_array3(py, flat, [covs.len(), 3, 3])
        })
    }

    /// Whether the cloud has colours.
    #[getter]
    fn has_colors(&self) -> bool {
        self.inner.colors.is_some()
    }

    /// Whether the cloud has normals.
    #[getter]
    fn has_normals(&self) -> bool {
        self.inner.normals.is_some()
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "PointCloud({} points{}{}{})",
            self.inner.len(),
            if self.inner.colors.is_some() { ", colors" } else { "" },
            if self.inner.normals.is_some() { ", normals" } else { "" },
            if self.inner.covariances.is_some() { ", covariances" } else { "" }
        )
    }

    /// A deep copy.
    fn copy(&self) -> Self {
        self.clone()
    }

    fn __copy__(&self) -> Self {
        self.clone()
    }

    /// Applies a rigid `(4, 4)` (or `(3, 4)`) transform in place to positions, normals and
    /// covariances.
    fn transform(&mut self, py: Python<'_>, transform: &Bound<'_, PyAny>) -> PyResult<()> {
        let t = pose_from_array(transform, "transform")?;
        let cloud = &mut self.inner;
        py.detach(|| cloud.transform(&t));
        Ok(())
    }

    /// A transformed copy (see `transform`).
    fn transformed(&self, py: Python<'_>, transform: &Bound<'_, PyAny>) -> PyResult<Self> {
        let t = pose_from_array(transform, "transform")?;
        let cloud = &self.inner;
        Ok(Self::from_cloud(py.detach(|| cloud.transformed(&t))))
    }

    /// One point per occupied cube of edge `voxel` metres: the voxel's mean (`mode="centroid"`)
    /// or its first point (`mode="first"`). Returns a new cloud.
    #[pyo3(signature = (voxel, mode="centroid"))]
    fn voxel_down(&self, py: Python<'_>, voxel: f32, mode: &str) -> PyResult<Self> {
        let mode = match mode {
            "centroid" => VoxelMode::Centroid,
            "first" => VoxelMode::First,
            other => return Err(invalid(format!("mode: unknown '{other}', expected 'centroid' or 'first'"))),
        };
        let cloud = &self.inner;
        Ok(Self::from_cloud(py.detach(|| slam_cloud::voxel_downsample(cloud, voxel, mode)).py()?))
    }

    /// A copy without outliers. Statistical test by default: points whose mean distance to their
    /// `k` nearest neighbours exceeds the global mean by `std_ratio` standard deviations are
    /// dropped. With `radius` (metres): points with fewer than `min_neighbours` others within
    /// `radius` are dropped.
    #[pyo3(signature = (*, k=20, std_ratio=2.0, radius=None, min_neighbours=2))]
    fn remove_outliers(
        &self,
        py: Python<'_>,
        k: usize,
        std_ratio: f32,
        radius: Option<f32>,
        min_neighbours: usize,
    ) -> PyResult<Self> {
        let cloud = &self.inner;
        let out = py.detach(|| match radius {
            Some(r) => slam_cloud::outliers::remove_radius_outliers(cloud, r, min_neighbours),
            None => slam_cloud::outliers::remove_statistical_outliers(cloud, k, std_ratio),
        });
        Ok(Self::from_cloud(out.py()?))
    }

    /// Estimates unit normals in place from the `k` nearest neighbours (PCA), flipped towards
    /// `viewpoint` (the sensor origin by default).
    #[pyo3(signature = (k=10, viewpoint=(0.0, 0.0, 0.0)))]
    fn estimate_normals(&mut self, py: Python<'_>, k: usize, viewpoint: (f32, f32, f32)) -> PyResult<()> {
        let cloud = &mut self.inner;
        let vp = Point3::new(viewpoint.0, viewpoint.1, viewpoint.2);
        py.detach(|| slam_cloud::estimate_normals(cloud, k, vp)).py()
    }

    /// Estimates per-point covariances in place from the `k` nearest neighbours.
    #[pyo3(signature = (k=10))]
    fn estimate_covariances(&mut self, py: Python<'_>, k: usize) -> PyResult<()> {
        let cloud = &mut self.inner;
        py.detach(|| slam_cloud::estimate_covariances(cloud, k)).py()
    }

    /// Axis-aligned bounds as `(min_xyz, max_xyz)` tuples, or None for an empty cloud.
    fn bounds(&self) -> Option<(Xyz, Xyz)> {
        self.inner.aabb().map(|b| ((b.min.x, b.min.y, b.min.z), (b.max.x, b.max.y, b.max.z)))
    }
}

/// Adds this module's classes.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyPointCloud>()
}
