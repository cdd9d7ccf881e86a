//! `suspension_gym._core`: thin PyO3 bindings of `env-core`.
//!
//! This layer only converts between Python objects and the core's types; every parameter is
//! parsed and validated by `env_core::config`, and every core error becomes a `ValueError`.
//! Nothing here panics on bad input.

use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

use env_core::config::{self, Kwargs, Value};
use env_core::control::Law;
use env_core::params::{ModelKind, VehicleParams};
use env_core::random::rng_from_seed;
use env_core::road::{SynthScratch, Synthesizer};

/// Core error to `ValueError`.
fn value_error(e: env_core::Error) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Convert one keyword value into a core [`Value`].
fn to_value(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Value> {
    if obj.is_none() {
        return Ok(Value::None);
    }
    if let Ok(b) = obj.cast::<PyBool>() {
        return Ok(Value::Bool(b.is_true()));
    }
    if obj.cast::<PyInt>().is_ok() || is_numpy_integer(obj) {
        return match obj.extract::<i64>() {
            Ok(i) => Ok(Value::Int(i)),
            Err(_) => Err(PyValueError::new_err(format!(
                "invalid `{name}`: integer out of range"
            ))),
        };
    }
    if obj.cast::<PyFloat>().is_ok() || is_numpy_floating(obj) {
        return Ok(Value::Float(obj.extract::<f64>()?));
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(Value::Str(s.to_str()?.to_owned()));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut entries = Vec::with_capacity(d.len());
        for (k, v) in d.iter() {
            let key: String = k.extract().map_err(|_| {
                PyValueError::new_err(format!("invalid `{name}`: keys must be strings"))
            })?;
            let value = match to_value(&key, &v)? {
                Value::Float(x) => x,
                Value::Int(i) => i as f64,
                Value::Bool(b) => f64::from(u8::from(b)),
                _ => {
                    return Err(PyValueError::new_err(format!(
                        "invalid `{name}[{key:?}]`: must be a number"
                    )));
                }
            };
            entries.push((key, value));
        }
        return Ok(Value::Map(entries));
    }
    if obj.cast::<PyList>().is_ok() || obj.cast::<PyTuple>().is_ok() || obj.hasattr("__array__")? {
        let items: Vec<Bound<'_, PyAny>> = obj.try_iter()?.collect::<PyResult<_>>()?;
        if !items.is_empty() && items.iter().all(|i| i.cast::<PyString>().is_ok()) {
            return Ok(Value::Strs(
                items.iter().map(|i| i.extract()).collect::<PyResult<_>>()?,
            ));
        }
        let mut numbers = Vec::with_capacity(items.len());
        for item in &items {
            match to_value(name, item)? {
                Value::Float(x) => numbers.push(x),
                Value::Int(i) => numbers.push(i as f64),
                _ => {
                    return Err(PyValueError::new_err(format!(
                        "invalid `{name}`: must be a sequence of numbers or of strings"
                    )));
                }
            }
        }
        return Ok(Value::Floats(numbers));
    }
    let type_name = obj.get_type().name()?.to_string();
    Err(PyValueError::new_err(format!(
        "invalid `{name}`: unsupported value of type {type_name}"
    )))
}

fn is_numpy_integer(obj: &Bound<'_, PyAny>) -> bool {
    numpy_kind(obj).is_some_and(|k| k == 'i' || k == 'u')
}

fn is_numpy_floating(obj: &Bound<'_, PyAny>) -> bool {
    numpy_kind(obj).is_some_and(|k| k == 'f')
}

/// The dtype kind of a numpy scalar (0-d), if `obj` is one.
fn numpy_kind(obj: &Bound<'_, PyAny>) -> Option<char> {
    let dtype = obj.getattr("dtype").ok()?;
    let ndim: usize = obj.getattr("ndim").ok()?.extract().ok()?;
    if ndim != 0 {
        return None;
    }
    let kind: String = dtype.getattr("kind").ok()?.extract().ok()?;
    kind.chars().next()
}

/// Convert a Python keyword dict into the core's keyword list.
fn kwargs(dict: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<(String, Value)>> {
    let mut out = Vec::new();
    if let Some(d) = dict {
        for (k, v) in d.iter() {
            let key: String = k.extract()?;
            let value = to_value(&key, &v)?;
            out.push((key, value));
        }
    }
    Ok(out)
}

fn array<'py>(py: Python<'py>, data: Vec<f64>) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_vec(py, data)
}

fn per_wheel<'py>(py: Python<'py>, data: Vec<f64>, wheels: usize) -> PyResult<Bound<'py, PyAny>> {
    let rows = data.len() / wheels.max(1);
    Ok(array(py, data).reshape([rows, wheels])?.into_any())
}

/// Run a closed-loop simulation; see `suspension_gym.simulate` for the keywords.
#[pyfunction]
#[pyo3(signature = (**kw))]
fn simulate<'py>(py: Python<'py>, kw: Option<&Bound<'py, PyDict>>) -> PyResult<Bound<'py, PyDict>> {
    let config = config::simulation(kwargs(kw)?).map_err(value_error)?;
    let half = config.params.model == ModelKind::Half;
    let result = py
        .detach(|| env_core::simulate::simulate(&config))
        .map_err(value_error)?;
    let w = result.n_wheels;
    let out = PyDict::new(py);
    out.set_item("t", array(py, result.t))?;
    out.set_item("heave", array(py, result.heave))?;
    out.set_item("heave_acc", array(py, result.heave_acc))?;
    if half {
        out.set_item("pitch", array(py, result.pitch))?;
        out.set_item("pitch_acc", array(py, result.pitch_acc))?;
    }
    out.set_item("wheel_acc", per_wheel(py, result.wheel_acc, w)?)?;
    out.set_item("body_acc", per_wheel(py, result.body_acc, w)?)?;
    out.set_item("deflection", per_wheel(py, result.deflection, w)?)?;
    out.set_item("stroke_velocity", per_wheel(py, result.stroke_velocity, w)?)?;
    out.set_item("damping", per_wheel(py, result.damping, w)?)?;
    out.set_item("damper_force", per_wheel(py, result.damper_force, w)?)?;
    out.set_item("tire_force", per_wheel(py, result.tire_force, w)?)?;
    out.set_item("road", per_wheel(py, result.road, w)?)?;
    out.set_item(
        "transmissibility_freq",
        array(py, result.transmissibility_freq),
    )?;
    out.set_item(
        "transmissibility",
        per_wheel(py, result.transmissibility, w)?,
    )?;
    let metrics = PyDict::new(py);
    for (name, value) in result.metrics {
        metrics.set_item(name, value)?;
    }
    out.set_item("metrics", metrics)?;
    Ok(out)
}

/// ISO 8608 road heights (m); keywords as `suspension_gym.roads.iso8608`.
#[pyfunction]
#[pyo3(signature = (**kw))]
fn iso8608_profile<'py>(
    py: Python<'py>,
    kw: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let mut kw = Kwargs::new(kwargs(kw)?);
    let build = |kw: &mut Kwargs| -> env_core::Result<(Synthesizer, u64)> {
        let psd = config::iso_psd(kw, "C")?;
        let length = kw.f64_or("length", 250.0)?;
        let dx = kw.f64_or("dx", config::DEFAULT_ROAD_DX)?;
        env_core::error::require_positive("length", length)?;
        env_core::error::require_positive("dx", dx)?;
        let seed = kw.i64("seed")?.unwrap_or(0);
        let samples = (length / dx).round();
        if !(samples <= (1u64 << 28) as f64) {
            return Err(env_core::Error::invalid(
                "length",
                format!("too many samples: {samples}"),
            ));
        }
        Ok((
            Synthesizer::new(psd, samples as usize, dx).map_err(|e| rename(e, "road_dx", "dx"))?,
            seed as u64,
        ))
    };
    let (synth, seed) = build(&mut kw).map_err(value_error)?;
    kw.finish("roads.iso8608()").map_err(value_error)?;
    let heights = py.detach(|| {
        let mut out = Vec::new();
        synth.generate(
            &mut rng_from_seed(seed),
            &mut SynthScratch::default(),
            &mut out,
        );
        out
    });
    Ok(array(py, heights))
}

fn rename(mut e: env_core::Error, from: &str, to: &str) -> env_core::Error {
    if e.name == from {
        e.name = to.to_string();
    }
    e
}

/// Geometric-mean Gd(n0) of an ISO 8608 road class (m^3).
#[pyfunction]
fn class_gd_n0(road_class: &str) -> PyResult<f64> {
    env_core::road::Iso8608::class_gd_n0(road_class).map_err(value_error)
}

/// Names of the per-damper control laws.
#[pyfunction]
fn law_names() -> Vec<&'static str> {
    Law::NAMES.to_vec()
}

/// Documentation of a law: dict with name, equations, summary, parameters, signals.
#[pyfunction]
fn law_info<'py>(py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyDict>> {
    let info = Law::info(name).map_err(value_error)?;
    let d = PyDict::new(py);
    d.set_item("name", info.name)?;
    d.set_item("equations", info.equations)?;
    d.set_item("summary", info.summary)?;
    let params = PyDict::new(py);
    for (k, v) in info.parameters {
        params.set_item(k, v)?;
    }
    d.set_item("parameters", params)?;
    d.set_item("signals", info.signals)?;
    Ok(d)
}

/// The parameters of a preset (or the model's default preset) as a dict, with overrides.
#[pyfunction]
#[pyo3(signature = (model, preset=None, params=None))]
fn vehicle_params<'py>(
    py: Python<'py>,
    model: &str,
    preset: Option<&str>,
    params: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let model = ModelKind::parse(model).map_err(value_error)?;
    let overrides = match params {
        None => Vec::new(),
        Some(p) => match to_value("params", p)? {
            Value::Map(m) => m,
            Value::None => Vec::new(),
            _ => {
                return Err(PyValueError::new_err(
                    "invalid `params`: must be a dict of names to numbers",
                ));
            }
        },
    };
    let p = VehicleParams::preset(preset.unwrap_or(model.default_preset()), model)
        .and_then(|p| p.with_overrides(&overrides))
        .map_err(value_error)?;
    let d = PyDict::new(py);
    for name in p.names() {
        d.set_item(&name, p.get(&name).map_err(value_error)?)?;
    }
    Ok(d)
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(iso8608_profile, m)?)?;
    m.add_function(wrap_pyfunction!(class_gd_n0, m)?)?;
    m.add_function(wrap_pyfunction!(law_names, m)?)?;
    m.add_function(wrap_pyfunction!(law_info, m)?)?;
    m.add_function(wrap_pyfunction!(vehicle_params, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
