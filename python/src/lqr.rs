//! The linear active-suspension model the clipped LQR is designed on (with scipy, in Python).

use numpy::PyArrayMethods;
use pyo3::prelude::*;

use crate::convert::{array, model_kind, params_from, value_error};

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
    let to_numpy = |m| to_numpy(py, m);
    let (a, b, c, d) = env_core::linear_model_of(&params, travel_limit).map_err(value_error)?;
    Ok((
        to_numpy(a)?,
        to_numpy(b)?,
        to_numpy(c)?,
        to_numpy(d)?,
        env_core::output_names(kind),
    ))
}

/// The road's input matrix E (state length x wheels) of the design model: with x_dev the
/// deviation from the static equilibrium on the road under the tyres,
/// dx_dev/dt = A x_dev + B u + E dr/dt (see env_core::control::lqr::road_input).
#[pyfunction]
#[pyo3(signature = (model, params=None))]
pub fn road_input<'py>(
    py: Python<'py>,
    model: &str,
    params: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let kind = model_kind(model)?;
    let params = params_from(kind, None, params)?;
    to_numpy(py, env_core::road_input_of(&params).map_err(value_error)?)
}

/// A matrix as a numpy array of its shape.
fn to_numpy(py: Python<'_>, m: env_core::nalgebra::DMatrix<f64>) -> PyResult<Bound<'_, PyAny>> {
    let (r, c) = m.shape();
    let row_major: Vec<f64> = (0..r)
        .flat_map(|i| (0..c).map(move |j| (i, j)))
        .map(|(i, j)| m[(i, j)])
        .collect();
    Ok(array(py, row_major).reshape([r, c])?.into_any())
}
