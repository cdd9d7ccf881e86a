//! The linear model with the road as input and the sensors as outputs, on which the clipped
//! LQG's Kalman filter is designed, and the filter's design.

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

/// The clipped LQG's filter gain L (states x sensors; env_core::control::design::kalman_gain,
/// the same number on every CPU): the sensors `sensors` (indices into `sensor_names`; the
/// other columns are zero) with standard deviations `sensor_sigma`, each tyre's road velocity
/// white noise of `intensity` (m^2/s) entering through -E, sampled every `control_dt` s.
#[pyfunction]
#[pyo3(signature = (model, sensors, sensor_sigma, intensity, control_dt, params=None))]
pub fn kalman_gain<'py>(
    py: Python<'py>,
    model: &str,
    sensors: Vec<usize>,
    sensor_sigma: Vec<f64>,
    intensity: f64,
    control_dt: f64,
    params: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let kind = model_kind(model)?;
    let params = params_from(kind, None, params)?;
    let m = env_core::sensor_model_of(&params).map_err(value_error)?;
    let names = m.c.nrows();
    if let Some(bad) = sensors.iter().find(|&&i| i >= names) {
        return Err(value_error(env_core::Error::invalid(
            "sensors",
            format!("must be indices below {names}, got {bad}"),
        )));
    }
    let c = m.c.select_rows(sensors.iter());
    let gain =
        env_core::design::kalman_gain(&m.a, &c, &(-&m.e), intensity, &sensor_sigma, control_dt)
            .map_err(value_error)?;
    let mut full = env_core::nalgebra::DMatrix::zeros(m.a.nrows(), names);
    for (column, &sensor) in sensors.iter().enumerate() {
        full.set_column(sensor, &gain.column(column));
    }
    matrix(py, &full)
}
