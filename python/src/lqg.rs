//! The linear model with the road as input and the sensors as outputs, on which the clipped
//! LQG's Kalman filter is designed (with scipy, in Python).

use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{matrix, model_kind, params_from, value_error};

/// The sensor model of a vehicle (see env_core::control::lqg::SensorModel): a dict with
/// `a`, `b`, `g`, `c`, `d`, `h`, `e` (numpy arrays) and `sensor_names`, where
/// dx/dt = A x + B u + G r, sensors y = C x + D u + H r, static equilibrium x_eq = E r.
#[pyfunction]
#[pyo3(signature = (model, params=None))]
pub fn sensor_model<'py>(
    py: Python<'py>,
    model: &str,
    params: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let kind = model_kind(model)?;
    let params = params_from(kind, None, params)?;
    let m = env_core::sensor_model_of(&params).map_err(value_error)?;
    let d = PyDict::new(py);
    for (name, value) in [
        ("a", &m.a),
        ("b", &m.b),
        ("g", &m.g),
        ("c", &m.c),
        ("d", &m.d),
        ("h", &m.h),
        ("e", &m.e),
    ] {
        d.set_item(name, matrix(py, value)?)?;
    }
    d.set_item("sensor_names", env_core::sensor_names(kind))?;
    Ok(d)
}
