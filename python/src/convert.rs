//! Conversions between Python objects and the core's types, and the core's errors as Python
//! exceptions. Nothing here validates what the core validates.

use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

use env_core::{ModelKind, Value, VehicleParams};

/// Core error to a Python exception: `ValueError`, or for an unexpected keyword
/// `suspension_gym.errors.UnexpectedKeywordError` (both a `TypeError` and a `ValueError`, as
/// clients that retry without a keyword on `TypeError` expect).
pub fn value_error(e: env_core::Error) -> PyErr {
    let message = e.to_string();
    match e.kind {
        env_core::ErrorKind::Invalid => PyValueError::new_err(message),
        env_core::ErrorKind::UnexpectedKeyword => Python::attach(|py| {
            let class = py
                .import("suspension_gym.errors")
                .and_then(|m| m.getattr("UnexpectedKeywordError"));
            match class.and_then(|c| c.call1((message.clone(),))) {
                Ok(instance) => PyErr::from_value(instance),
                Err(_) => pyo3::exceptions::PyTypeError::new_err(message),
            }
        }),
    }
}

/// Convert one keyword value into a core [`Value`].
pub fn to_value(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Value> {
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
            let values = match to_value(&key, &v)? {
                Value::Float(x) => vec![x],
                Value::Int(i) => vec![i as f64],
                Value::Bool(b) => vec![f64::from(u8::from(b))],
                Value::Floats(values) => values,
                _ => {
                    return Err(PyValueError::new_err(format!(
                        "invalid `{name}[{key:?}]`: must be a number or a sequence of numbers"
                    )));
                }
            };
            entries.push((key, values));
        }
        // Numbers only: a dict of numbers; with any sequence, a dict of sequences (the
        // keyword that takes it says what it allows).
        if entries.iter().all(|(_, v)| v.len() == 1) {
            return Ok(Value::Map(
                entries.into_iter().map(|(k, v)| (k, v[0])).collect(),
            ));
        }
        return Ok(Value::MapOfFloats(entries));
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
pub fn kwargs(dict: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<(String, Value)>> {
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

/// A float64 numpy array of `data`.
pub fn array<'py>(py: Python<'py>, data: Vec<f64>) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_vec(py, data)
}

/// A matrix as a float64 array of its shape.
pub fn matrix<'py>(
    py: Python<'py>,
    m: &env_core::nalgebra::DMatrix<f64>,
) -> PyResult<Bound<'py, PyAny>> {
    let (rows, columns) = m.shape();
    // nalgebra stores column-major; numpy's default is row-major.
    let row_major: Vec<f64> = (0..rows)
        .flat_map(|i| (0..columns).map(move |j| m[(i, j)]))
        .collect();
    Ok(array(py, row_major).reshape([rows, columns])?.into_any())
}

/// `data` (rows of `wheels` values) as a (rows, wheels) float64 array.
pub fn per_wheel<'py>(
    py: Python<'py>,
    data: Vec<f64>,
    wheels: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let rows = data.len() / wheels.max(1);
    Ok(array(py, data).reshape([rows, wheels])?.into_any())
}

/// A model name as a [`ModelKind`].
pub fn model_kind(model: &str) -> PyResult<ModelKind> {
    ModelKind::parse(model).map_err(value_error)
}

/// Read an action array of `rows` x `cols` values (any real dtype, any layout) as f32,
/// saturating finite values beyond the f32 range.
pub fn read_actions(
    action: &Bound<'_, PyAny>,
    shape: &[usize],
    out: &mut Vec<f32>,
) -> PyResult<()> {
    let expected: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let expected = format!(
        "({})",
        expected.join(", ") + if shape.len() == 1 { "," } else { "" }
    );
    let shape_error = |got: &[usize]| {
        PyValueError::new_err(format!(
            "invalid `action`: must have shape {expected}, got shape {got:?}"
        ))
    };
    out.clear();
    if let Ok(a) = action.cast::<PyArrayDyn<f32>>() {
        if a.shape() != shape {
            return Err(shape_error(a.shape()));
        }
        let view = a.readonly();
        match view.as_slice() {
            Ok(slice) => out.extend_from_slice(slice),
            Err(_) => out.extend(view.as_array().iter().copied()),
        }
        return Ok(());
    }
    // Anything else: let numpy convert it (lists, other dtypes, scalars, array-likes), but only
    // from integers, reals and objects holding them: not from booleans, complex numbers or
    // strings, which would convert silently or meaninglessly.
    let numpy = PyModule::import(action.py(), "numpy")?;
    let as_array = numpy.call_method1("asarray", (action,)).map_err(|e| {
        PyValueError::new_err(format!(
            "invalid `action`: must be an array of real numbers ({e})"
        ))
    })?;
    let dtype = as_array.getattr("dtype")?;
    let kind: String = dtype.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "i" | "u" | "f" | "O") {
        return Err(PyValueError::new_err(format!(
            "invalid `action`: must be an array of real numbers, got dtype {}",
            dtype.str()?
        )));
    }
    let converted = as_array.call_method1("astype", ("float64",)).map_err(|e| {
        PyValueError::new_err(format!(
            "invalid `action`: must be an array of real numbers ({e})"
        ))
    })?;
    let a = converted
        .cast::<PyArrayDyn<f64>>()
        .map_err(|_| PyValueError::new_err("invalid `action`: must be an array of real numbers"))?;
    if a.shape() != shape {
        return Err(shape_error(a.shape()));
    }
    let view = a.readonly();
    let to_f32 = |x: f64| {
        if x.is_finite() {
            x.clamp(f32::MIN as f64, f32::MAX as f64) as f32
        } else {
            x as f32
        }
    };
    out.extend(view.as_array().iter().map(|x| to_f32(*x)));
    Ok(())
}

/// Seeds from Python: None, an int (sub-env i gets seed + i) or one int per sub-env.
pub fn read_seeds(
    seed: Option<&Bound<'_, PyAny>>,
    storage: &mut Vec<u64>,
) -> PyResult<Option<u64>> {
    storage.clear();
    let Some(seed) = seed.filter(|s| !s.is_none()) else {
        return Ok(None);
    };
    let bad = || {
        PyValueError::new_err(
            "invalid `seed`: must be None, a non-negative integer or a list of them",
        )
    };
    if seed.cast::<PyBool>().is_ok() {
        return Err(bad());
    }
    if let Ok(v) = seed.extract::<u64>() {
        return Ok(Some(v));
    }
    if seed.cast::<PyList>().is_ok()
        || seed.cast::<PyTuple>().is_ok()
        || seed.hasattr("__array__")?
    {
        for item in seed.try_iter()? {
            let item = item?;
            if item.is_none() {
                return Err(PyValueError::new_err(
                    "invalid `seed`: a list of seeds must not contain None",
                ));
            }
            storage.push(item.extract::<u64>().map_err(|_| bad())?);
        }
        return Ok(None);
    }
    Err(bad())
}

/// Vehicle parameters of `preset` (default: the model's) with the overrides of a `params` dict.
pub fn params_from(
    model: ModelKind,
    preset: Option<&str>,
    params: Option<&Bound<'_, PyAny>>,
) -> PyResult<VehicleParams> {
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
    VehicleParams::preset(preset.unwrap_or(model.default_preset()), model)
        .and_then(|p| p.with_overrides(&overrides))
        .map_err(value_error)
}
