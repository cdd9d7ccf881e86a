//! The linear active-suspension model the clipped LQR is designed on (with scipy, in Python).

use pyo3::prelude::*;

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
