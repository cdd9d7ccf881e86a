//! The linear active-suspension model the clipped LQR is designed on, and its design.

use env_core::design;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{matrix, model_kind, params_from, value_error};

/// The linear active-suspension model for LQR design: (A, B, C, D, output_names) with
/// dx/dt = A x + B u and cost outputs y = C x + D u (see env_core::control::lqr).
#[pyfunction]
#[pyo3(signature = (model, params=None, travel_limit=0.1))]
pub fn linear_model<'py>(
    py: Python<'py>,
    model: &str,
    params: Option<&Bound<'py, PyAny>>,
    travel_limit: f64,
) -> PyResult<(
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Vec<String>,
)> {
    let kind = model_kind(model)?;
    let params = params_from(kind, None, params)?;
    let (a, b, c, d) = env_core::linear_model_of(&params, travel_limit).map_err(value_error)?;
    Ok((
        matrix(py, &a)?,
        matrix(py, &b)?,
        matrix(py, &c)?,
        matrix(py, &d)?,
        env_core::output_names(kind),
    ))
}

/// The clipped (preview) LQR's design (env_core::control::design, the same number on every
/// CPU): a dict with `gain` K, `p` (the Riccati solution), `r` (the force's cost) and
/// `preview_gain` G (dampers x tracks * preview_samples; empty without samples), for the cost
/// outputs' weights `output_weights` (in env_core::output_names order). `lags` (m behind the
/// front axle) and `tracks` are the wheels', `speed` in m/s, `preview_spacing` in m.
#[pyfunction]
#[pyo3(signature = (model, output_weights, force_weight, params=None, travel_limit=0.1, speed=1.0, preview_spacing=0.25, preview_samples=0, lags=None, tracks=None))]
#[allow(clippy::too_many_arguments)]
pub fn lqr_design<'py>(
    py: Python<'py>,
    model: &str,
    output_weights: Vec<f64>,
    force_weight: f64,
    params: Option<&Bound<'py, PyAny>>,
    travel_limit: f64,
    speed: f64,
    preview_spacing: f64,
    preview_samples: usize,
    lags: Option<Vec<f64>>,
    tracks: Option<Vec<usize>>,
) -> PyResult<Bound<'py, PyDict>> {
    let kind = model_kind(model)?;
    let params = params_from(kind, None, params)?;
    let (a, b, c, d) = env_core::linear_model_of(&params, travel_limit).map_err(value_error)?;
    let design =
        design::lqr_design(&a, &b, &c, &d, &output_weights, force_weight).map_err(value_error)?;
    let wheels = b.ncols();
    let lags = lags.unwrap_or_else(|| vec![0.0; wheels]);
    let tracks = tracks.unwrap_or_else(|| vec![0; wheels]);
    let road_input = -env_core::sensor_model_of(&params).map_err(value_error)?.e;
    let preview = design::preview_gain(
        &a,
        &b,
        &design,
        &road_input,
        &lags,
        &tracks,
        speed,
        preview_spacing,
        preview_samples,
    )
    .map_err(value_error)?;
    let out = PyDict::new(py);
    out.set_item("gain", matrix(py, &design.gain)?)?;
    out.set_item("p", matrix(py, &design.riccati)?)?;
    out.set_item("r", matrix(py, &design.force_cost)?)?;
    out.set_item("preview_gain", matrix(py, &preview)?)?;
    Ok(out)
}
