//! `evaluate_trajectory` and `disparity_metrics`: accuracy against ground truth, as dicts.

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use serde_json::Value;
use slam_disparity::DisparityImage;
use slam_map::{Alignment, EvalSettings};

use crate::arrays::{bool_image, float_image, poses_from_array};
use crate::error::{PyResultExt, invalid};

/// A JSON value as plain Python objects (dict, list, float, int, str, bool, None).
pub fn json_to_py<'py>(py: Python<'py>, value: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match value {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => b.into_pyobject(py)?.to_owned().into_any(),
        Value::Number(n) => match (n.as_u64(), n.as_i64()) {
            (Some(u), _) => u.into_pyobject(py)?.into_any(),
            (None, Some(i)) => i.into_pyobject(py)?.into_any(),
            _ => n.as_f64().unwrap_or(f64::NAN).into_pyobject(py)?.into_any(),
        },
        Value::String(s) => s.into_pyobject(py)?.into_any(),
        Value::Array(items) => {
            let list = PyList::empty(py);
            for item in items {
                list.append(json_to_py(py, item)?)?;
            }
            list.into_any()
        }
        Value::Object(map) => {
            let dict = PyDict::new(py);
            for (k, v) in map {
                dict.set_item(k, json_to_py(py, v)?)?;
            }
            dict.into_any()
        }
    })
}

fn parse_alignment(name: &str) -> PyResult<Alignment> {
    match name.to_ascii_lowercase().as_str() {
        "se3" => Ok(Alignment::Se3),
        "sim3" => Ok(Alignment::Sim3),
        "none" => Ok(Alignment::None),
        other => Err(invalid(format!("alignment: unknown '{other}', expected 'se3', 'sim3' or 'none'"))),
    }
}

/// Trajectory accuracy of `estimate` against `ground_truth` (both `(N, 4, 4)` or `(N, 3, 4)`
/// camera-to-world poses, associated by index) as a dict: `ate` (after `alignment` 'se3',
/// 'sim3' or 'none'; `translation_m` has rmse/mean/median/max), `rpe_per_frames`,
/// `rpe_per_distance`, `drift` (KITTI-style, percent and deg/m), `final_pose`, path lengths.
/// Keys and units are those of the Rust `TrajectoryMetrics` (and of `slam-rs eval --json`).
#[pyfunction]
#[pyo3(signature = (estimate, ground_truth, alignment="se3", *, rpe_step_frames=1, rpe_distance_m=1.0,
    drift_lengths_m=None, drift_step_frames=1, drift_divide_by_nominal=false))]
#[allow(clippy::too_many_arguments)]
pub fn evaluate_trajectory<'py>(
    py: Python<'py>,
    estimate: &Bound<'py, PyAny>,
    ground_truth: &Bound<'py, PyAny>,
    alignment: &str,
    rpe_step_frames: usize,
    rpe_distance_m: f64,
    drift_lengths_m: Option<Vec<f64>>,
    drift_step_frames: usize,
    drift_divide_by_nominal: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let est = poses_from_array(estimate, "estimate")?;
    let gt = poses_from_array(ground_truth, "ground_truth")?;
    let settings = EvalSettings {
        alignment: parse_alignment(alignment)?,
        rpe_step_frames,
        rpe_distance_m,
        drift_lengths_m,
        drift_step_frames,
        drift_divide_by_nominal,
    };
    let metrics = py.detach(|| slam_map::evaluate(&est, &gt, &settings)).py()?;
    let value = serde_json::to_value(&metrics)
        .map_err(|e| crate::error::new_err(crate::error::Kind::Slam, format!("metrics to dict: {e}")))?;
    json_to_py(py, &value)
}

/// Disparity error statistics of `estimate` against `ground_truth` (both `(H, W)` float
/// pixels; NaN = invalid estimate, 0 or NaN = unknown truth), optionally leaving out the pixels
/// where the bool `occlusion_mask` is True. Returns a dict of percentages 0..100 (`bad_0_5`,
/// `bad_1`, `bad_2`, `bad_4`, `bad_2_all`, `density`), `avg_abs_error_px` and `evaluated_px`.
#[pyfunction]
#[pyo3(signature = (estimate, ground_truth, occlusion_mask=None))]
pub fn disparity_metrics<'py>(
    py: Python<'py>,
    estimate: &Bound<'py, PyAny>,
    ground_truth: &Bound<'py, PyAny>,
    occlusion_mask: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let (data_px, width, height) = float_image(estimate, "estimate")?;
    let (gt, gw, gh) = float_image(ground_truth, "ground_truth")?;
    if (gw, gh) != (width, height) {
        return Err(invalid(format!("ground_truth is {gw}x{gh} but estimate is {width}x{height}")));
    }
    let mask = match occlusion_mask {
        Some(m) if !m.is_none() => {
            let (mask, mw, mh) = bool_image(m, "occlusion_mask")?;
            if (mw, mh) != (width, height) {
                return Err(invalid(format!("occlusion_mask is {mw}x{mh} but estimate is {width}x{height}")));
            }
            Some(mask)
        }
        _ => None,
    };
    let est = DisparityImage { width, height, data_px };
    let m = slam_disparity::evaluate(&est, &gt, mask.as_deref()).py()?;
    let d = PyDict::new(py);
    d.set_item("bad_0_5", m.bad_0_5)?;
    d.set_item("bad_1", m.bad_1)?;
    d.set_item("bad_2", m.bad_2)?;
    d.set_item("bad_4", m.bad_4)?;
    d.set_item("bad_2_all", m.bad_2_all)?;
    d.set_item("density", m.density)?;
    d.set_item("avg_abs_error_px", m.avg_abs_error_px)?;
    d.set_item("evaluated_px", m.evaluated_px)?;
    Ok(d)
}

/// Adds this module's functions.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(evaluate_trajectory, m)?)?;
    m.add_function(wrap_pyfunction!(disparity_metrics, m)?)?;
    Ok(())
}
