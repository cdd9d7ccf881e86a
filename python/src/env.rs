//! The engines behind the environments: [`SingleEngine`] (one environment, its caller resets
//! it) and [`VectorEngine`] (N sub-environments stepped in one call with the GIL released,
//! results written into the caller's numpy buffers). Both hold a core engine; the core does
//! all parsing and validation.

use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadwriteArray1,
    PyReadwriteArray2,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use env_core::{
    Actor, AnyEngine, AutoresetMode, EngineBuffers, EnvConfig, EnvKind, Seeds, StepBuffers,
    TRACE_FIELDS, TRACE_WHEEL_FIELDS, new_engine, run_episodes,
};

use crate::convert::{array, kwargs, model_kind, per_wheel, read_actions, read_seeds, value_error};
use crate::facts::EnvFacts;
use crate::network::NetworkPolicy;
use crate::policy::Policy;

/// Build the engine of `model` for an environment of `kind` from its keywords.
fn build(
    model: &str,
    kind: EnvKind,
    num_envs: usize,
    entropy: u64,
    kw: Option<&Bound<'_, PyDict>>,
) -> PyResult<AnyEngine> {
    let autoreset = match kind {
        EnvKind::Single => AutoresetMode::Disabled,
        EnvKind::Vector => AutoresetMode::NextStep,
    };
    let settings = EnvConfig::from_keywords(model_kind(model)?, kind, kwargs(kw)?, autoreset)
        .map_err(value_error)?;
    // A single environment is stepped by its caller's thread; a vector env uses every core
    // unless told otherwise.
    let threads = settings.num_threads.unwrap_or_else(|| match kind {
        EnvKind::Single => 1,
        EnvKind::Vector => std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1),
    });
    new_engine(settings.config, num_envs, threads, entropy).map_err(value_error)
}

/// The trace rows of an engine as a dict of arrays (per-wheel ones of shape (T, n_dampers)).
fn trace_dict<'py>(py: Python<'py>, engine: &mut AnyEngine) -> PyResult<Bound<'py, PyDict>> {
    let rows = engine.take_trace();
    let w = engine.config().n_dampers();
    let width = TRACE_FIELDS.len() + w * TRACE_WHEEL_FIELDS.len();
    let n = rows.len() / width;
    let d = PyDict::new(py);
    for (k, name) in TRACE_FIELDS.iter().enumerate() {
        d.set_item(
            name,
            array(py, (0..n).map(|i| rows[i * width + k]).collect()),
        )?;
    }
    for (k, name) in TRACE_WHEEL_FIELDS.iter().enumerate() {
        let column: Vec<f64> = (0..n)
            .flat_map(|i| (0..w).map(move |wheel| (i, wheel)))
            .map(|(i, wheel)| {
                rows[i * width + TRACE_FIELDS.len() + wheel * TRACE_WHEEL_FIELDS.len() + k]
            })
            .collect();
        d.set_item(name, per_wheel(py, column, w)?)?;
    }
    Ok(d)
}

fn check_index(engine: &AnyEngine, index: usize) -> PyResult<()> {
    if index < engine.n_envs() {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "invalid `index`: {index} >= num_envs ({})",
            engine.n_envs()
        )))
    }
}

/// One environment: `SingleEngine(model, entropy, **env_kwargs)`.
#[pyclass(module = "suspension_gym._core")]
pub struct SingleEngine {
    engine: AnyEngine,
    buffers: EngineBuffers,
    actions: Vec<f32>,
    seeds: Vec<u64>,
}

#[pymethods]
impl SingleEngine {
    #[new]
    #[pyo3(signature = (model, entropy, **env_kwargs))]
    fn new(model: &str, entropy: u64, env_kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let engine = build(model, EnvKind::Single, 1, entropy, env_kwargs)?;
        let buffers = EngineBuffers::new(engine.config(), 1);
        Ok(Self {
            engine,
            buffers,
            actions: Vec::new(),
            seeds: Vec::new(),
        })
    }

    /// The environment's facts.
    fn facts(&self, py: Python<'_>) -> PyResult<EnvFacts> {
        EnvFacts::of(py, self.engine.config())
    }

    /// Start an episode (seeded, or continuing the generator); returns the first observation.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let seeds = match read_seeds(seed, &mut self.seeds)? {
            Some(b) => Seeds::Base(b),
            None if !self.seeds.is_empty() => {
                return Err(PyValueError::new_err(
                    "invalid `seed`: must be None or an integer",
                ));
            }
            None => Seeds::Continue,
        };
        self.engine
            .reset(seeds, None, &mut self.buffers.obs)
            .map_err(value_error)?;
        Ok(PyArray1::from_slice(py, &self.buffers.obs))
    }

    /// One control step: (obs, reward, terminated, truncated, episode info dict or None).
    /// Invalid actions raise ValueError and change nothing.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f64,
        bool,
        bool,
        Option<Bound<'py, PyDict>>,
    )> {
        let n_dampers = self.engine.config().n_dampers();
        read_actions(action, &[n_dampers], &mut self.actions)?;
        self.engine
            .step(&self.actions, self.buffers.step_buffers())
            .map_err(value_error)?;
        let b = &self.buffers;
        let info = if b.info_mask[0] {
            let config = self.engine.config();
            let d = PyDict::new(py);
            let values = config.info_names().into_iter().zip(&b.info);
            for ((name, value), count) in values.zip(config.info_is_count()) {
                if count {
                    d.set_item(name, *value as i64)?;
                } else {
                    d.set_item(name, *value)?;
                }
            }
            Some(d)
        } else {
            None
        };
        Ok((
            PyArray1::from_slice(py, &b.obs),
            b.reward[0],
            b.terminated[0],
            b.truncated[0],
            info,
        ))
    }

    /// The physical state vector.
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        array(py, self.engine.state(0))
    }

    /// The vehicle parameters drawn for this episode (`param_ranges`, in the order of
    /// `facts().parameter_names`).
    fn parameter_draws<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.engine.parameter_draws(0))
    }

    /// Road heights (m) at `offsets` (m) from the front wheel (positive ahead), and the
    /// distance (m) the front wheel has travelled this episode.
    fn road_around<'py>(
        &self,
        py: Python<'py>,
        offsets: Vec<f64>,
    ) -> (Bound<'py, PyArray1<f64>>, f64) {
        let (heights, travelled) = self.engine.road_around(0, &offsets);
        (array(py, heights), travelled)
    }

    /// Time (s) since this episode began, and the speed (m/s).
    fn motion(&self) -> (f64, f64) {
        self.engine.motion(0)
    }

    /// Record every physics step from now on (False to stop).
    fn set_trace(&mut self, on: bool) -> PyResult<()> {
        self.engine.set_trace(on.then_some(0)).map_err(value_error)
    }

    /// The physics-step record since the last call (see `env_core::TRACE_FIELDS`).
    fn take_trace<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        trace_dict(py, &mut self.engine)
    }

    /// The evolving state and the last observation, as bytes (for pickling).
    fn save_state<'py>(&mut self, py: Python<'py>) -> (Bound<'py, PyBytes>, Vec<f32>) {
        (
            PyBytes::new(py, &self.engine.save_state()),
            self.buffers.obs.clone(),
        )
    }

    /// Restore `save_state` output; raises ValueError (and changes nothing) on a mismatch.
    fn load_state(&mut self, state: &[u8], last_obs: Vec<f32>) -> PyResult<()> {
        if last_obs.len() != self.buffers.obs.len() {
            return Err(PyValueError::new_err("invalid `last_obs`: wrong length"));
        }
        self.engine.load_state(state).map_err(value_error)?;
        self.buffers.obs = last_obs;
        Ok(())
    }
}

/// N sub-environments: `VectorEngine(model, num_envs, entropy, **env_kwargs)`.
#[pyclass(module = "suspension_gym._core")]
pub struct VectorEngine {
    engine: AnyEngine,
    actions: Vec<f32>,
    seeds: Vec<u64>,
}

#[pymethods]
impl VectorEngine {
    #[new]
    #[pyo3(signature = (model, num_envs, entropy, **env_kwargs))]
    fn new(
        model: &str,
        num_envs: i64,
        entropy: u64,
        env_kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        if !(1..=(1i64 << 24)).contains(&num_envs) {
            return Err(PyValueError::new_err(format!(
                "invalid `num_envs`: must be between 1 and 16777216, got {num_envs}"
            )));
        }
        Ok(Self {
            engine: build(
                model,
                EnvKind::Vector,
                num_envs as usize,
                entropy,
                env_kwargs,
            )?,
            actions: Vec::new(),
            seeds: Vec::new(),
        })
    }

    /// The environment's facts.
    fn facts(&self, py: Python<'_>) -> PyResult<EnvFacts> {
        EnvFacts::of(py, self.engine.config())
    }

    /// Number of sub-environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.engine.n_envs()
    }

    /// Worker threads.
    #[getter]
    fn num_threads(&self) -> usize {
        self.engine.num_threads()
    }

    /// Physical state vector of sub-environment `index`.
    fn state<'py>(&self, py: Python<'py>, index: usize) -> PyResult<Bound<'py, PyArray1<f64>>> {
        check_index(&self.engine, index)?;
        Ok(array(py, self.engine.state(index)))
    }

    /// The vehicle parameters drawn for every sub-environment's episode (`param_ranges`),
    /// N x len(`facts().parameter_names`) (NaN for a sub-environment not reset yet).
    fn parameter_draws<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let n = self.engine.n_envs();
        let width = self.engine.config().param_ranges.info_names().len();
        let mut values = vec![f64::NAN; n * width];
        for i in 0..n {
            let draws = self.engine.parameter_draws(i);
            if draws.len() == width {
                values[i * width..(i + 1) * width].copy_from_slice(draws);
            }
        }
        numpy::ndarray::Array2::from_shape_vec((n, width), values)
            .expect("n x width values")
            .into_pyarray(py)
    }

    /// Time (s) since sub-environment `index`'s episode began, and its speed (m/s).
    fn motion(&self, index: usize) -> PyResult<(f64, f64)> {
        check_index(&self.engine, index)?;
        Ok(self.engine.motion(index))
    }

    /// Road heights (m) of sub-environment `index` at `offsets` (m) from its front wheel
    /// (positive ahead), and the distance (m) its front wheel has travelled this episode.
    fn road_around<'py>(
        &self,
        py: Python<'py>,
        index: usize,
        offsets: Vec<f64>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, f64)> {
        check_index(&self.engine, index)?;
        let (heights, travelled) = self.engine.road_around(index, &offsets);
        Ok((array(py, heights), travelled))
    }

    /// Reset the sub-environments selected by `mask` (all if None), writing their first
    /// observations into the rows of `obs` (N x obs_dim float32).
    #[pyo3(signature = (obs, seed=None, mask=None))]
    fn reset(
        &mut self,
        py: Python<'_>,
        mut obs: PyReadwriteArray2<'_, f32>,
        seed: Option<&Bound<'_, PyAny>>,
        mask: Option<PyReadonlyArray1<'_, bool>>,
    ) -> PyResult<()> {
        let base = read_seeds(seed, &mut self.seeds)?;
        let seeds = match base {
            Some(b) => Seeds::Base(b),
            None if !self.seeds.is_empty() => Seeds::PerEnv(&self.seeds),
            None => Seeds::Continue,
        };
        let mask =
            match &mask {
                Some(m) => Some(m.as_slice().map_err(|_| {
                    PyValueError::new_err("invalid `reset_mask`: must be contiguous")
                })?),
                None => None,
            };
        let obs = obs
            .as_slice_mut()
            .map_err(|_| PyValueError::new_err("invalid `obs`: must be a contiguous buffer"))?;
        let engine = &mut self.engine;
        py.detach(|| engine.reset(seeds, mask, obs))
            .map_err(value_error)
    }

    /// Step all sub-environments: `actions` (N x n_dampers) in, results written into the
    /// preallocated buffers. Invalid actions raise ValueError and change nothing.
    #[allow(clippy::too_many_arguments)]
    fn step(
        &mut self,
        py: Python<'_>,
        actions: &Bound<'_, PyAny>,
        mut obs: PyReadwriteArray2<'_, f32>,
        mut reward: PyReadwriteArray1<'_, f64>,
        mut terminated: PyReadwriteArray1<'_, bool>,
        mut truncated: PyReadwriteArray1<'_, bool>,
        mut info: PyReadwriteArray2<'_, f64>,
        mut info_mask: PyReadwriteArray1<'_, bool>,
        mut final_obs: PyReadwriteArray2<'_, f32>,
    ) -> PyResult<()> {
        let shape = [self.engine.n_envs(), self.engine.config().n_dampers()];
        read_actions(actions, &shape, &mut self.actions)?;
        let contiguous = |name: &str| {
            PyValueError::new_err(format!("invalid `{name}`: must be a contiguous buffer"))
        };
        let buffers = StepBuffers {
            obs: obs.as_slice_mut().map_err(|_| contiguous("obs"))?,
            reward: reward.as_slice_mut().map_err(|_| contiguous("reward"))?,
            terminated: terminated
                .as_slice_mut()
                .map_err(|_| contiguous("terminated"))?,
            truncated: truncated
                .as_slice_mut()
                .map_err(|_| contiguous("truncated"))?,
            info: info.as_slice_mut().map_err(|_| contiguous("info"))?,
            info_mask: info_mask
                .as_slice_mut()
                .map_err(|_| contiguous("info_mask"))?,
            final_obs: final_obs
                .as_slice_mut()
                .map_err(|_| contiguous("final_obs"))?,
        };
        let (engine, actions) = (&mut self.engine, &self.actions);
        py.detach(|| engine.step(actions, buffers))
            .map_err(value_error)
    }

    /// Step every sub-environment, just reset to the observations `obs` (N x obs_dim float32,
    /// the last step's on return), until each has ended one episode, `policy` acting in Rust at
    /// every step (`env_core::run_episodes`): a `Policy` (a law), or a `NetworkPolicy` (a
    /// trained agent), which with `law` and `scale` corrects that law's commands (a residual
    /// agent: clip(law + scale * network, -1, 1)). Returns the episodes' returns (N), their
    /// values (N x len(info_names)), the actions stepped (N x steps x n_dampers float32, NaN
    /// after a row's end; None unless `record_actions`) and the last step's terminated and
    /// truncated flags (N each).
    #[pyo3(signature = (policy, obs, record_actions=false, law=None, scale=None))]
    #[allow(clippy::type_complexity, clippy::too_many_arguments)]
    fn run_episodes<'py>(
        &mut self,
        py: Python<'py>,
        policy: &Bound<'py, PyAny>,
        mut obs: PyReadwriteArray2<'_, f32>,
        record_actions: bool,
        law: Option<PyRefMut<'_, Policy>>,
        scale: Option<f64>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray2<f64>>,
        Option<Bound<'py, PyArray3<f32>>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
    )> {
        let obs = obs
            .as_slice_mut()
            .map_err(|_| PyValueError::new_err("invalid `obs`: must be a contiguous buffer"))?;
        let network = policy.cast::<NetworkPolicy>().ok().map(|n| n.get());
        let own_law = policy.cast::<Policy>().ok();
        // Checked before any borrow: `law` may be `policy` itself.
        if (network.is_none() && (law.is_some() || scale.is_some()))
            || (law.is_some() != scale.is_some())
        {
            return Err(PyValueError::new_err(
                "invalid `law`: `law` and `scale` go together, with a NetworkPolicy as `policy` (a residual agent)",
            ));
        }
        let mut own_law = own_law.map(|p| p.try_borrow_mut()).transpose()?;
        let mut law = law;
        let actor = match (own_law.as_mut(), network) {
            (Some(p), _) => Actor::Law(p.observation_policy()),
            (None, Some(network)) => match (law.as_mut(), scale) {
                (Some(law), Some(scale)) => Actor::Residual {
                    law: law.observation_policy(),
                    network: network.network(),
                    scale,
                },
                _ => Actor::Network(network.network()),
            },
            (None, None) => {
                return Err(PyValueError::new_err(format!(
                    "invalid `policy`: must be a suspension_gym._core.Policy or NetworkPolicy, got {}",
                    policy.get_type().name()?
                )));
            }
        };
        let engine = &mut self.engine;
        let record = py
            .detach(|| run_episodes(engine.as_mut(), actor, obs, record_actions))
            .map_err(value_error)?;
        let n = self.engine.n_envs();
        let width = self.engine.config().info_names().len();
        let dampers = self.engine.config().n_dampers();
        let infos = numpy::ndarray::Array2::from_shape_vec((n, width), record.infos)
            .expect("n x width values")
            .into_pyarray(py);
        let actions = record_actions.then(|| {
            numpy::ndarray::Array3::from_shape_vec((n, record.steps, dampers), record.actions)
                .expect("n x steps x dampers actions")
                .into_pyarray(py)
        });
        Ok((
            array(py, record.returns),
            infos,
            actions,
            record.terminated.into_pyarray(py),
            record.truncated.into_pyarray(py),
        ))
    }

    /// Record sub-environment `index` at every physics step from now on (None to stop).
    #[pyo3(signature = (index=None))]
    fn set_trace(&mut self, index: Option<usize>) -> PyResult<()> {
        self.engine.set_trace(index).map_err(value_error)
    }

    /// The physics-step record since the last call (see `env_core::TRACE_FIELDS`).
    fn take_trace<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        trace_dict(py, &mut self.engine)
    }

    /// The evolving state of every sub-environment, as bytes (for pickling).
    fn save_state<'py>(&mut self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.engine.save_state())
    }

    /// Restore `save_state` bytes; raises ValueError (and changes nothing) on a mismatch.
    fn load_state(&mut self, state: &[u8]) -> PyResult<()> {
        self.engine.load_state(state).map_err(value_error)
    }
}
