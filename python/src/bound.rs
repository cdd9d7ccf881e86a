//! The clairvoyant episode behind `suspension_gym.benchmark.bound`: one episode of an environment
//! configuration and a seed, its return as a function of the whole action sequence and the exact
//! gradient of the return by the discrete adjoint of the engine's step (env-core's
//! `env::adjoint`). The heavy calls release the GIL.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use env_core::{AutoresetMode, EnvConfig, EnvKind};

use crate::convert::{array, kwargs, model_kind, value_error};

/// One episode of `model` configured by `env_kwargs` (the single environment's keywords) after
/// `reset(seed=seed)`: `ClairvoyantEpisode(model, seed, **env_kwargs)`.
#[pyclass(module = "suspension_gym._core")]
pub struct ClairvoyantEpisode {
    episode: env_core::ClairvoyantEpisode,
    actions: Vec<f64>,
}

impl ClairvoyantEpisode {
    /// Copy `actions` (any shape holding steps x dampers float64 values) into `self.actions`.
    fn read(&mut self, actions: &Bound<'_, PyAny>) -> PyResult<()> {
        let (steps, dampers) = (self.episode.steps(), self.episode.n_dampers());
        let count = format!("steps x dampers = {steps} x {dampers}");
        read_f64(
            actions,
            "actions",
            steps * dampers,
            &count,
            &mut self.actions,
        )
    }
}

#[pymethods]
impl ClairvoyantEpisode {
    #[new]
    #[pyo3(signature = (model, seed, **env_kwargs))]
    fn new(
        py: Python<'_>,
        model: &str,
        seed: u64,
        env_kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let settings = EnvConfig::from_keywords(
            model_kind(model)?,
            EnvKind::Single,
            kwargs(env_kwargs)?,
            AutoresetMode::Disabled,
        )
        .map_err(value_error)?;
        let episode = py
            .detach(|| env_core::ClairvoyantEpisode::new(settings.config, seed))
            .map_err(value_error)?;
        Ok(Self {
            episode,
            actions: Vec::new(),
        })
    }

    /// Control steps of the episode.
    #[getter]
    fn steps(&self) -> usize {
        self.episode.steps()
    }

    /// Dampers (actions per control step).
    #[getter]
    fn n_dampers(&self) -> usize {
        self.episode.n_dampers()
    }

    /// (low, high): the action bounds of every step and damper, shape (steps, dampers).
    fn bounds<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>)> {
        let (low, high) = self.episode.bounds();
        let shape = [self.episode.steps(), self.episode.n_dampers()];
        Ok((
            PyArray1::from_vec(py, low).reshape(shape)?,
            PyArray1::from_vec(py, high).reshape(shape)?,
        ))
    }

    /// The episode's return under `actions` (steps x dampers, the environment's action units).
    fn episode_return(&mut self, py: Python<'_>, actions: &Bound<'_, PyAny>) -> PyResult<f64> {
        self.read(actions)?;
        let Self { episode, actions } = self;
        let result = py
            .detach(|| episode.forward(actions))
            .map_err(value_error)?;
        Ok(result.episode_return)
    }

    /// The reward of every control step under `actions` (fewer if the state became
    /// non-finite, which ends the episode).
    fn rewards<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.read(actions)?;
        let Self { episode, actions } = self;
        let result = py
            .detach(|| episode.forward(actions))
            .map_err(value_error)?;
        Ok(array(py, result.rewards))
    }

    /// (return, gradient of the return by the actions, shape (steps, dampers)).
    fn return_and_gradient<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<(f64, Bound<'py, PyArray2<f64>>)> {
        self.read(actions)?;
        let Self { episode, actions } = self;
        let mut gradient = vec![0.0; actions.len()];
        let result = py
            .detach(|| episode.return_and_gradient(actions, &mut gradient))
            .map_err(value_error)?;
        let shape = [episode.steps(), episode.n_dampers()];
        Ok((
            result.episode_return,
            PyArray1::from_vec(py, gradient).reshape(shape)?,
        ))
    }
}

/// One episode of `model` configured by `env_kwargs` after `reset(seed=seed)`, under a
/// receding-horizon controller that sees the configuration's road preview
/// (`preview_distance`, `preview_spacing`, `preview_noise`) and plans `horizon` control steps:
/// `PreviewMpc(model, seed, horizon, wheelbase_memory=True, **env_kwargs)` (env-core's
/// `env::receding`; `wheelbase_memory`: whether the rear's road between the axles is known).
#[pyclass(module = "suspension_gym._core")]
pub struct PreviewMpc {
    mpc: env_core::PreviewMpc,
    actions: Vec<f64>,
}

/// `values` (any array of real numbers) as float64s, `expected` of them (`count` says how
/// many in the error), into `out`; a ValueError naming `name` otherwise.
fn read_f64(
    values: &Bound<'_, PyAny>,
    name: &str,
    expected: usize,
    count: &str,
    out: &mut Vec<f64>,
) -> PyResult<()> {
    let numpy = PyModule::import(values.py(), "numpy")?;
    let as_array = numpy
        .call_method1("ascontiguousarray", (values, "float64"))
        .map_err(|e| {
            PyValueError::new_err(format!(
                "invalid `{name}`: must be an array of real numbers ({e})"
            ))
        })?;
    let array = as_array.cast::<numpy::PyArrayDyn<f64>>()?;
    if array.len() != expected {
        return Err(PyValueError::new_err(format!(
            "invalid `{name}`: must hold {count} values, got shape {:?}",
            array.shape()
        )));
    }
    out.clear();
    out.extend_from_slice(array.readonly().as_slice()?);
    Ok(())
}

#[pymethods]
impl PreviewMpc {
    #[new]
    #[pyo3(signature = (model, seed, horizon, wheelbase_memory=true, **env_kwargs))]
    fn new(
        py: Python<'_>,
        model: &str,
        seed: i64,
        horizon: i64,
        wheelbase_memory: bool,
        env_kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let seed = u64::try_from(seed).map_err(|_| {
            PyValueError::new_err(format!("invalid `seed`: must be >= 0, got {seed}"))
        })?;
        let horizon = usize::try_from(horizon).map_err(|_| {
            PyValueError::new_err(format!(
                "invalid `horizon`: must be at least 1 control step, got {horizon}"
            ))
        })?;
        let settings = EnvConfig::from_keywords(
            model_kind(model)?,
            EnvKind::Single,
            kwargs(env_kwargs)?,
            AutoresetMode::Disabled,
        )
        .map_err(value_error)?;
        let mpc = py
            .detach(|| env_core::PreviewMpc::new(settings.config, seed, horizon, wheelbase_memory))
            .map_err(value_error)?;
        Ok(Self {
            mpc,
            actions: Vec::new(),
        })
    }

    /// Control steps of the episode.
    #[getter]
    fn steps(&self) -> usize {
        self.mpc.steps()
    }

    /// Control steps applied so far.
    #[getter]
    fn step(&self) -> usize {
        self.mpc.step()
    }

    /// Dampers (actions per control step).
    #[getter]
    fn n_dampers(&self) -> usize {
        self.mpc.n_dampers()
    }

    /// Control steps of the current window.
    #[getter]
    fn window_steps(&self) -> usize {
        self.mpc.window_steps()
    }

    /// (low, high): the bounds of one step's actions, one per damper.
    fn action_bounds<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>) {
        let (low, high) = self.mpc.action_bounds();
        (PyArray1::from_vec(py, low), PyArray1::from_vec(py, high))
    }

    /// (the window's return, its gradient by `actions`, shape (window_steps, dampers)).
    fn window_return_and_gradient<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<(f64, Bound<'py, PyArray2<f64>>)> {
        let shape = [self.mpc.window_steps(), self.mpc.n_dampers()];
        let count = format!("window_steps x dampers = {} x {}", shape[0], shape[1]);
        read_f64(
            actions,
            "actions",
            shape[0] * shape[1],
            &count,
            &mut self.actions,
        )?;
        let Self { mpc, actions } = self;
        let mut gradient = vec![0.0; actions.len()];
        let value = py
            .detach(|| mpc.window_return_and_gradient(actions, &mut gradient))
            .map_err(value_error)?;
        Ok((value, PyArray1::from_vec(py, gradient).reshape(shape)?))
    }

    /// Apply `action` (one per damper) for one control step; its reward.
    fn advance(&mut self, action: &Bound<'_, PyAny>) -> PyResult<f64> {
        let dampers = self.mpc.n_dampers();
        read_f64(
            action,
            "action",
            dampers,
            &dampers.to_string(),
            &mut self.actions,
        )?;
        self.mpc.advance(&self.actions).map_err(value_error)
    }

    /// Whether the plant's state became non-finite (the episode ended, as the environment's).
    #[getter]
    fn terminated(&self) -> bool {
        self.mpc.result().terminated
    }

    /// The return of the steps applied so far.
    #[getter]
    fn episode_return(&self) -> f64 {
        self.mpc.result().episode_return
    }

    /// The reward of every step applied so far.
    fn rewards<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        array(py, self.mpc.result().rewards.clone())
    }
}
