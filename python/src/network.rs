//! A trained agent's policy network (`env_core::NetworkPolicy`), read from the arrays of a
//! `policy.npz` (`suspension_gym.policies.mlp`).

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use env_core::{Activation, DenseLayer, NetworkShaping};

use crate::convert::value_error;
use crate::policy::read_rows;

/// A deterministic MLP policy with its observation normalisation (immutable).
#[pyclass(module = "suspension_gym._core", frozen)]
pub struct NetworkPolicy {
    inner: env_core::NetworkPolicy,
}

impl NetworkPolicy {
    /// The network, for the engine's episode loop (`VectorEngine.run_episodes`).
    pub(crate) fn network(&self) -> &env_core::NetworkPolicy {
        &self.inner
    }
}

/// The values of a float64 array in C order.
fn values<D: numpy::ndarray::Dimension>(array: numpy::ndarray::ArrayView<'_, f64, D>) -> Vec<f64> {
    array.iter().copied().collect()
}

#[pymethods]
impl NetworkPolicy {
    /// `NetworkPolicy(layers, activation, squash, obs_mean, obs_var, clip_obs, epsilon,
    /// action_low, action_high)`: `layers` a list of (weight (outputs, inputs), bias
    /// (outputs,)) float64 arrays, first to last; `activation` one of "Tanh", "ReLU",
    /// "Identity".
    #[new]
    #[allow(clippy::too_many_arguments)]
    fn new(
        layers: Vec<(PyReadonlyArray2<'_, f64>, PyReadonlyArray1<'_, f64>)>,
        activation: &str,
        squash: bool,
        obs_mean: PyReadonlyArray1<'_, f64>,
        obs_var: PyReadonlyArray1<'_, f64>,
        clip_obs: f64,
        epsilon: f64,
        action_low: PyReadonlyArray1<'_, f64>,
        action_high: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<Self> {
        let mut dense = Vec::with_capacity(layers.len());
        for (i, (weight, bias)) in layers.iter().enumerate() {
            if weight.shape()[0] != bias.len() {
                return Err(PyValueError::new_err(format!(
                    "invalid `layers[{i}]`: the weight must have shape (outputs, inputs) with one row per bias entry ({}), got {:?}",
                    bias.len(),
                    weight.shape()
                )));
            }
            dense.push(DenseLayer {
                weight: values(weight.as_array()),
                bias: values(bias.as_array()),
            });
        }
        let shaping = NetworkShaping {
            activation: Activation::parse(activation).map_err(value_error)?,
            squash,
            obs_mean: values(obs_mean.as_array()),
            obs_var: values(obs_var.as_array()),
            clip_obs,
            epsilon,
            action_low: values(action_low.as_array()),
            action_high: values(action_high.as_array()),
        };
        let inner = env_core::NetworkPolicy::new(dense, shaping).map_err(value_error)?;
        Ok(Self { inner })
    }

    /// Actions for one observation (obs_dim,) -> (action_dim,) or a batch (N, obs_dim) ->
    /// (N, action_dim), float32; the observations are read as float64.
    fn act<'py>(
        &self,
        py: Python<'py>,
        observation: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let mut obs: Vec<f64> = Vec::new();
        let rows = read_rows(py, observation, self.inner.obs_dim(), &mut obs)?;
        let width = self.inner.action_dim();
        let mut out = vec![0.0f32; rows.unwrap_or(1) * width];
        let inner = &self.inner;
        py.detach(|| inner.act(&obs, &mut out))
            .map_err(value_error)?;
        let result = PyArray1::from_vec(py, out);
        Ok(match rows {
            Some(n) => result.reshape([n, width])?.into_any(),
            None => result.into_any(),
        })
    }

    /// Length of an observation.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }

    /// Length of an action.
    #[getter]
    fn action_dim(&self) -> usize {
        self.inner.action_dim()
    }
}
