//! The baseline policies: a control law of the registry applied to observation rows, and the
//! clipped LQG with its per-row filter state.

use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use env_core::{ClippedLqg, ClippedPreviewLqr, ObservationPolicy, PolicyLaw, PolicySetup, Value};

use crate::convert::{array, model_kind, params_from, to_value, value_error};

/// A control law applied to observation rows (the baseline policies).
#[pyclass(module = "suspension_gym._core")]
pub struct Policy {
    inner: ObservationPolicy,
    out: Vec<f32>,
    obs: Vec<f32>,
}

impl Policy {
    /// The law, for the engine's episode loop (`VectorEngine.run_episodes`).
    pub(crate) fn observation_policy(&mut self) -> &mut ObservationPolicy {
        &mut self.inner
    }
}

/// A dict of names to numbers (or None) as core name/value pairs.
fn number_map(name: &str, value: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<(String, f64)>> {
    match value.map(|p| to_value(name, p)).transpose()? {
        None | Some(Value::None) => Ok(Vec::new()),
        Some(Value::Map(m)) => Ok(m),
        Some(_) => Err(PyValueError::new_err(format!(
            "invalid `{name}`: must be a dict of names to numbers"
        ))),
    }
}

/// The entry `name` of an environment's facts (`Policy`'s `facts`).
fn fact<'py, T: pyo3::conversion::FromPyObjectOwned<'py>>(
    facts: &Bound<'py, PyDict>,
    name: &str,
) -> PyResult<T> {
    let value = facts.get_item(name)?.ok_or_else(|| {
        PyValueError::new_err(format!(
            "invalid `facts`: has no {name:?}; pass the environment's facts (suspension_gym.baselines.env_facts)"
        ))
    })?;
    value.extract::<T>().map_err(|e| {
        let e: PyErr = e.into();
        PyValueError::new_err(format!("invalid `facts[{name:?}]`: {e}"))
    })
}

/// The values of `observation` as an array of `T` (float32 or float64) with `dim` columns, into
/// `into`: (rows or None for a single row).
pub(crate) fn read_rows<T: numpy::Element + Copy>(
    py: Python<'_>,
    observation: &Bound<'_, PyAny>,
    dim: usize,
    into: &mut Vec<T>,
) -> PyResult<Option<usize>> {
    let numpy = PyModule::import(py, "numpy")?;
    let dtype = if std::mem::size_of::<T>() == 8 {
        "float64"
    } else {
        "float32"
    };
    let array = numpy
        .call_method1("asarray", (observation, dtype))
        .map_err(|e| {
            PyValueError::new_err(format!(
                "invalid `observation`: must be an array of numbers ({e})"
            ))
        })?;
    let array = array
        .cast::<PyArrayDyn<T>>()
        .map_err(|_| PyValueError::new_err("invalid `observation`: must be an array of numbers"))?;
    let shape = array.shape().to_vec();
    let rows = match shape.as_slice() {
        [d] if *d == dim => None,
        [n, d] if *d == dim => Some(*n),
        _ => {
            return Err(PyValueError::new_err(format!(
                "invalid `observation`: must have shape ({dim},) or (N, {dim}), got {shape:?}"
            )));
        }
    };
    let view = array.readonly();
    into.clear();
    match view.as_slice() {
        Ok(slice) => into.extend_from_slice(slice),
        Err(_) => into.extend(view.as_array().iter().copied()),
    }
    Ok(rows)
}

/// `episode_start` (None, a bool, or one bool per row) as one flag per row.
fn read_flags(flags: Option<&Bound<'_, PyAny>>, rows: usize) -> PyResult<Option<Vec<bool>>> {
    let Some(flags) = flags.filter(|f| !f.is_none()) else {
        return Ok(None);
    };
    let py = flags.py();
    let numpy = PyModule::import(py, "numpy")?;
    let array = numpy
        .call_method1("asarray", (flags, "bool"))
        .and_then(|a| a.call_method1("reshape", (-1,)))
        .map_err(|e| {
            PyValueError::new_err(format!(
                "invalid `episode_start`: must be booleans, one per observation row ({e})"
            ))
        })?;
    let values: Vec<bool> = array.extract()?;
    Ok(Some(if values.len() == 1 && rows != 1 {
        vec![values[0]; rows]
    } else {
        values
    }))
}

#[pymethods]
impl Policy {
    /// `Policy(controller, facts, controller_params=None, lqr_gain=None, filter_gain=None,
    /// gains=None, preview_gain=None)`: `facts` is the environment's facts as a dict
    /// (`baselines.env_facts`).
    #[new]
    #[pyo3(signature = (controller, facts, controller_params=None, lqr_gain=None, filter_gain=None, gains=None, preview_gain=None))]
    fn new(
        controller: &str,
        facts: &Bound<'_, PyDict>,
        controller_params: Option<&Bound<'_, PyAny>>,
        lqr_gain: Option<Vec<f64>>,
        filter_gain: Option<Vec<f64>>,
        gains: Option<&Bound<'_, PyAny>>,
        preview_gain: Option<Vec<f64>>,
    ) -> PyResult<Self> {
        let model: String = fact(facts, "model")?;
        let params: Option<Bound<'_, PyAny>> = fact(facts, "params")?;
        let observation_names: Vec<String> = fact(facts, "observation_names")?;
        let normalize_actions: bool = fact(facts, "normalize_actions")?;
        let control_dt: f64 = fact(facts, "control_dt")?;
        let physics_dt: f64 = fact(facts, "physics_dt")?;
        let damper_name: String = fact(facts, "damper_model")?;
        let compression_ratio: f64 = fact(facts, "compression_ratio")?;
        let mr_force_scale: Option<f64> = fact(facts, "mr_force_scale")?;
        let observation_delay: usize = fact(facts, "observation_delay")?;
        let damper = env_core::damper_model(
            &damper_name,
            (damper_name == "asymmetric").then_some(compression_ratio),
            mr_force_scale,
        )
        .map_err(value_error)?;
        let model = model_kind(&model)?;
        let params = params_from(model, None, params.as_ref())?;
        let law_params = number_map("controller_params", controller_params)?;
        let gains = number_map("gains", gains)?;
        if preview_gain.is_some() && controller != "clipped_preview_lqr" {
            return Err(PyValueError::new_err(format!(
                "invalid `preview_gain`: applies to controller=\"clipped_preview_lqr\" only, not {controller:?}"
            )));
        }
        let law = if controller == "clipped_preview_lqr" {
            if !law_params.is_empty() {
                return Err(PyValueError::new_err(
                    "invalid `controller_params`: clipped_preview_lqr takes its design through lqr_gain and preview_gain",
                ));
            }
            let (Some(gain), Some(preview)) = (lqr_gain, preview_gain) else {
                return Err(PyValueError::new_err(
                    "invalid `preview_gain`: clipped_preview_lqr needs lqr_gain and preview_gain (suspension_gym.baselines.preview_lqr_design designs them)",
                ));
            };
            PolicyLaw::PreviewLqr(
                ClippedPreviewLqr::new(gain, preview, model.n_wheels(), model.state_len())
                    .map_err(value_error)?,
            )
        } else if controller == "clipped_lqg" {
            if !law_params.is_empty() {
                return Err(PyValueError::new_err(
                    "invalid `controller_params`: clipped_lqg takes its design through lqr_gain and filter_gain",
                ));
            }
            let (Some(gain), Some(filter)) = (lqr_gain, filter_gain) else {
                return Err(PyValueError::new_err(
                    "invalid `filter_gain`: clipped_lqg needs lqr_gain and filter_gain (suspension_gym.baselines.lqg_design designs them)",
                ));
            };
            PolicyLaw::Lqg(
                ClippedLqg::new(gain, filter, model.n_wheels(), model.state_len())
                    .map_err(value_error)?,
            )
        } else {
            if filter_gain.is_some() {
                return Err(PyValueError::new_err(format!(
                    "invalid `filter_gain`: applies to controller=\"clipped_lqg\" only, not {controller:?}"
                )));
            }
            PolicyLaw::Controller(
                env_core::controller_of(controller, &law_params, lqr_gain, model)
                    .map_err(value_error)?,
            )
        };
        let inner = ObservationPolicy::with_setup(
            law,
            &PolicySetup {
                params: &params,
                observation_names: &observation_names,
                normalize_actions,
                gains: &gains,
                control_dt,
                physics_dt,
                damper,
                observation_delay,
            },
        )
        .map_err(value_error)?;
        Ok(Self {
            inner,
            out: Vec::new(),
            obs: Vec::new(),
        })
    }

    /// Actions for one observation (obs_dim,) -> (n_dampers,) or a batch (N, obs_dim) ->
    /// (N, n_dampers), float32. `episode_start` (one flag per row, or one for all) restarts
    /// the flagged rows' episodes (the LQG's filter); a stateful policy also restarts every
    /// row when the number of rows changes.
    #[pyo3(signature = (observation, episode_start=None))]
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        observation: &Bound<'py, PyAny>,
        episode_start: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let dim = self.inner.obs_dim();
        let rows = read_rows(py, observation, dim, &mut self.obs)?;
        let flags = read_flags(episode_start, rows.unwrap_or(1))?;
        let w = self.inner.n_dampers();
        self.out.clear();
        self.out.resize(rows.unwrap_or(1) * w, 0.0);
        let (inner, obs, out) = (&mut self.inner, &self.obs, &mut self.out);
        py.detach(|| inner.act_episodes(obs, flags.as_deref(), out))
            .map_err(value_error)?;
        let result = PyArray1::from_slice(py, &self.out);
        Ok(match rows {
            Some(n) => result.reshape([n, w])?.into_any(),
            None => result.into_any(),
        })
    }

    /// Whether the policy keeps a state between calls (the clipped LQG's estimates).
    #[getter]
    fn is_stateful(&self) -> bool {
        self.inner.is_stateful()
    }

    /// The LQG's estimates, (rows, state length) float64: per row the deviation of the state
    /// from the static equilibrium on the road under the tyres; None for a policy without
    /// state.
    fn estimates<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        let s = self.inner.state_len();
        self.inner
            .estimates()
            .map(|e| {
                let rows = e.len() / s;
                Ok(array(py, e).reshape([rows, s])?.into_any())
            })
            .transpose()
    }

    /// Continue from `estimates` ((rows, state length), e.g. from `estimates()`).
    fn set_estimates(&mut self, estimates: Vec<Vec<f64>>) -> PyResult<()> {
        let s = self.inner.state_len();
        if estimates.iter().any(|row| row.len() != s) {
            return Err(PyValueError::new_err(format!(
                "invalid `state`: must have shape (N, {s})"
            )));
        }
        self.inner
            .set_estimates(&estimates.concat())
            .map_err(value_error)
    }

    /// Forget every row's state: the next call starts every episode afresh.
    fn reset(&mut self) {
        self.inner.reset()
    }
}
