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
        let expected = self.episode.steps() * self.episode.n_dampers();
        let numpy = PyModule::import(actions.py(), "numpy")?;
        let as_array = numpy
            .call_method1("ascontiguousarray", (actions, "float64"))
            .map_err(|e| {
                PyValueError::new_err(format!(
                    "invalid `actions`: must be an array of real numbers ({e})"
                ))
            })?;
        let array = as_array.cast::<numpy::PyArrayDyn<f64>>()?;
        if array.len() != expected {
            return Err(PyValueError::new_err(format!(
                "invalid `actions`: must hold steps x dampers = {} x {} values, got shape {:?}",
                self.episode.steps(),
                self.episode.n_dampers(),
                array.shape()
            )));
        }
        let view = array.readonly();
        self.actions.clear();
        self.actions.extend_from_slice(view.as_slice()?);
        Ok(())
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
