//! A trained agent's deterministic policy network, the `policy.npz` format of
//! `suspension_gym.policies.mlp`: observation normalisation, dense layers with one activation
//! between them, and the output squashed (tanh) or clipped onto the action bounds. Evaluated
//! in f64 in the order the format defines, so that episodes under an agent step in Rust
//! ([`crate::run_episodes`]) as they do under a law.

use crate::error::{Error, Result};

/// The activation between a network's layers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Activation {
    /// tanh(x).
    Tanh,
    /// max(x, 0).
    Relu,
    /// x.
    Identity,
}

impl Activation {
    /// The names the format stores (torch's module names), in the order of [`Self::parse`].
    pub const NAMES: [&'static str; 3] = ["Tanh", "ReLU", "Identity"];

    /// The activation stored as `name` (one of [`Self::NAMES`]).
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "Tanh" => Ok(Self::Tanh),
            "ReLU" => Ok(Self::Relu),
            "Identity" => Ok(Self::Identity),
            _ => Err(Error::invalid(
                "activation",
                format!("must be one of {}, got {name:?}", Self::NAMES.join(", ")),
            )),
        }
    }

    fn apply(self, x: f64) -> f64 {
        match self {
            Self::Tanh => x.tanh(),
            // NaN stays NaN, as numpy's maximum keeps it.
            Self::Relu => {
                if x < 0.0 {
                    0.0
                } else {
                    x
                }
            }
            Self::Identity => x,
        }
    }
}

/// One dense layer: `y = W x + b`.
#[derive(Clone, Debug, PartialEq)]
pub struct DenseLayer {
    /// The weights, outputs x inputs, row-major.
    pub weight: Vec<f64>,
    /// The biases, one per output.
    pub bias: Vec<f64>,
}

/// A deterministic MLP policy with its observation normalisation.
#[derive(Clone, Debug, PartialEq)]
pub struct NetworkPolicy {
    layers: Vec<DenseLayer>,
    activation: Activation,
    squash: bool,
    obs_mean: Vec<f64>,
    /// sqrt(obs_var + epsilon), per observation entry.
    obs_scale: Vec<f64>,
    clip_obs: f64,
    action_low: Vec<f64>,
    action_high: Vec<f64>,
    /// The widest layer's width (the scratch rows' length).
    width: usize,
}

/// The settings of a [`NetworkPolicy`] besides its layers.
#[derive(Clone, Debug, PartialEq)]
pub struct NetworkShaping {
    /// The activation between the layers.
    pub activation: Activation,
    /// Whether the output is tanh-squashed onto the action bounds (else clipped to them).
    pub squash: bool,
    /// The observation normalisation: `clip((obs - mean) / sqrt(var + epsilon), ±clip_obs)`.
    pub obs_mean: Vec<f64>,
    /// See `obs_mean`.
    pub obs_var: Vec<f64>,
    /// See `obs_mean` (may be infinite: no clipping).
    pub clip_obs: f64,
    /// See `obs_mean`.
    pub epsilon: f64,
    /// The action bounds, one per action entry (the environment's action space).
    pub action_low: Vec<f64>,
    /// See `action_low`.
    pub action_high: Vec<f64>,
}

impl NetworkPolicy {
    /// The network of `layers` (first to last) with `shaping`. Refused, naming the entry: no
    /// layer, layers whose sizes do not chain from the observation to the actions, non-finite
    /// weights, a negative variance, `clip_obs` not positive, bounds with low > high.
    pub fn new(layers: Vec<DenseLayer>, shaping: NetworkShaping) -> Result<Self> {
        let NetworkShaping {
            activation,
            squash,
            obs_mean,
            obs_var,
            clip_obs,
            epsilon,
            action_low,
            action_high,
        } = shaping;
        if layers.is_empty() {
            return Err(Error::invalid("layers", "must hold at least one layer"));
        }
        let obs_dim = obs_mean.len();
        if obs_var.len() != obs_dim {
            return Err(Error::invalid(
                "obs_var",
                format!(
                    "must have one entry per observation entry ({obs_dim}), got {}",
                    obs_var.len()
                ),
            ));
        }
        let mut inputs = obs_dim;
        for (i, layer) in layers.iter().enumerate() {
            if layer.bias.is_empty() || layer.weight.len() != layer.bias.len() * inputs {
                return Err(Error::invalid(
                    format!("layers[{i}]"),
                    format!(
                        "must have {} inputs (weight: outputs x {inputs}, bias: outputs), got {} weights for {} biases",
                        inputs,
                        layer.weight.len(),
                        layer.bias.len()
                    ),
                ));
            }
            if layer
                .weight
                .iter()
                .chain(&layer.bias)
                .any(|v| !v.is_finite())
            {
                return Err(Error::invalid(format!("layers[{i}]"), "must be finite"));
            }
            inputs = layer.bias.len();
        }
        if action_low.len() != inputs || action_high.len() != inputs {
            return Err(Error::invalid(
                "action_low",
                format!(
                    "the bounds must have one entry per output of the last layer ({inputs}), got {} and {}",
                    action_low.len(),
                    action_high.len()
                ),
            ));
        }
        if let Some(k) = (0..inputs).find(|&k| {
            !(action_low[k].is_finite()
                && action_high[k].is_finite()
                && action_low[k] <= action_high[k])
        }) {
            return Err(Error::invalid(
                "action_low",
                format!(
                    "must be finite and at most action_high, got [{}, {}] at entry {k}",
                    action_low[k], action_high[k]
                ),
            ));
        }
        if obs_mean.iter().any(|v| !v.is_finite()) {
            return Err(Error::invalid("obs_mean", "must be finite"));
        }
        if !(epsilon >= 0.0 && epsilon.is_finite()) {
            return Err(Error::invalid(
                "epsilon",
                format!("must be finite and >= 0, got {epsilon}"),
            ));
        }
        if let Some(v) = obs_var
            .iter()
            .find(|v| !(v.is_finite() && **v >= 0.0 && **v + epsilon > 0.0))
        {
            return Err(Error::invalid(
                "obs_var",
                format!("must be finite and >= 0, with var + epsilon > 0, got {v}"),
            ));
        }
        if !(clip_obs > 0.0) {
            return Err(Error::invalid(
                "clip_obs",
                format!("must be > 0 (inf: no clipping), got {clip_obs}"),
            ));
        }
        let width = layers
            .iter()
            .map(|l| l.bias.len())
            .chain([obs_dim])
            .max()
            .unwrap_or(0);
        Ok(Self {
            obs_scale: obs_var.iter().map(|v| (v + epsilon).sqrt()).collect(),
            layers,
            activation,
            squash,
            obs_mean,
            clip_obs,
            action_low,
            action_high,
            width,
        })
    }

    /// Length of an observation row.
    pub fn obs_dim(&self) -> usize {
        self.obs_mean.len()
    }

    /// Length of an action row.
    pub fn action_dim(&self) -> usize {
        self.action_low.len()
    }

    /// The action bounds (low, high).
    pub fn action_bounds(&self) -> (&[f64], &[f64]) {
        (&self.action_low, &self.action_high)
    }

    /// Actions (f32, as the environment takes them) for observation rows `obs` (rows x
    /// obs_dim) into `out` (rows x action_dim). Per row, in f64:
    /// `x = clip((obs - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)`, then each layer
    /// `x = W x + b` with the activation after every layer but the last, then
    /// `low + (tanh(x) + 1) / 2 * (high - low)` if squashed, and clipped to [low, high].
    /// The rows may be f32 (the environments' observations) or f64; each entry is read as f64.
    pub fn act<T: Copy + Into<f64>>(&self, obs: &[T], out: &mut [f32]) -> Result<()> {
        let (dim, actions) = (self.obs_dim(), self.action_dim());
        let rows = obs.len() / dim.max(1);
        if dim == 0 || obs.len() != rows * dim || out.len() != rows * actions {
            return Err(Error::invalid(
                "observation",
                format!("rows must have {dim} entries, one row of {actions} actions each"),
            ));
        }
        let mut x = vec![0.0f64; self.width];
        let mut y = vec![0.0f64; self.width];
        for (row, action) in obs.chunks_exact(dim).zip(out.chunks_exact_mut(actions)) {
            for (k, &o) in row.iter().enumerate() {
                x[k] = ((o.into() - self.obs_mean[k]) / self.obs_scale[k])
                    .clamp(-self.clip_obs, self.clip_obs);
            }
            let mut inputs = dim;
            for (i, layer) in self.layers.iter().enumerate() {
                let last = i + 1 == self.layers.len();
                for (j, (weights, bias)) in layer
                    .weight
                    .chunks_exact(inputs)
                    .zip(&layer.bias)
                    .enumerate()
                {
                    let sum: f64 = weights.iter().zip(&x[..inputs]).map(|(w, v)| w * v).sum();
                    let value = sum + bias;
                    y[j] = if last {
                        value
                    } else {
                        self.activation.apply(value)
                    };
                }
                inputs = layer.bias.len();
                std::mem::swap(&mut x, &mut y);
            }
            for (k, a) in action.iter_mut().enumerate() {
                let (low, high) = (self.action_low[k], self.action_high[k]);
                let value = if self.squash {
                    low + (x[k].tanh() + 1.0) * 0.5 * (high - low)
                } else {
                    x[k]
                };
                *a = value.clamp(low, high) as f32;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shaping(obs_dim: usize, actions: usize, squash: bool) -> NetworkShaping {
        NetworkShaping {
            activation: Activation::Tanh,
            squash,
            obs_mean: vec![0.5; obs_dim],
            obs_var: vec![4.0; obs_dim],
            clip_obs: 10.0,
            epsilon: 0.0,
            action_low: vec![-1.0; actions],
            action_high: vec![1.0; actions],
        }
    }

    #[test]
    fn a_network_computes_the_formats_formula() {
        let layers = vec![
            DenseLayer {
                weight: vec![1.0, -2.0, 0.5, 0.25],
                bias: vec![0.1, -0.1],
            },
            DenseLayer {
                weight: vec![0.3, -0.7],
                bias: vec![0.05],
            },
        ];
        let net = NetworkPolicy::new(layers, shaping(2, 1, true)).unwrap();
        let obs = [2.5f32, -1.5, 0.5, 0.5];
        let mut out = [0.0f32; 2];
        net.act(&obs, &mut out).unwrap();
        for (row, &got) in obs.chunks(2).zip(&out) {
            let x: Vec<f64> = row.iter().map(|&o| (f64::from(o) - 0.5) / 2.0).collect();
            let h = [
                (1.0 * x[0] - 2.0 * x[1] + 0.1).tanh(),
                (0.5 * x[0] + 0.25 * x[1] - 0.1).tanh(),
            ];
            let z = 0.3 * h[0] - 0.7 * h[1] + 0.05;
            let expected = (-1.0 + (z.tanh() + 1.0) * 0.5 * 2.0) as f32;
            assert_eq!(got, expected);
        }
    }

    #[test]
    fn observations_are_clipped_and_unsquashed_outputs_clamped() {
        let layers = vec![DenseLayer {
            weight: vec![1.0],
            bias: vec![0.0],
        }];
        let mut s = shaping(1, 1, false);
        s.clip_obs = 3.0;
        s.action_low = vec![-2.0];
        s.action_high = vec![5.0];
        let net = NetworkPolicy::new(layers, s).unwrap();
        let mut out = [0.0f32; 3];
        net.act(&[100.0, -100.0, 1.5], &mut out).unwrap();
        assert_eq!(out, [3.0, -2.0, 0.5]);
    }

    #[test]
    fn invalid_networks_and_rows_are_refused_naming_the_entry() {
        let good = || {
            vec![DenseLayer {
                weight: vec![1.0, 1.0],
                bias: vec![0.0],
            }]
        };
        let name = |r: Result<NetworkPolicy>| r.unwrap_err().name;
        assert_eq!(
            name(NetworkPolicy::new(vec![], shaping(2, 1, true))),
            "layers"
        );
        assert_eq!(
            name(NetworkPolicy::new(good(), shaping(3, 1, true))),
            "layers[0]"
        );
        assert_eq!(
            name(NetworkPolicy::new(good(), shaping(2, 2, true))),
            "action_low"
        );
        let mut s = shaping(2, 1, true);
        s.obs_var[1] = -1.0;
        assert_eq!(name(NetworkPolicy::new(good(), s)), "obs_var");
        let mut s = shaping(2, 1, true);
        s.clip_obs = 0.0;
        assert_eq!(name(NetworkPolicy::new(good(), s)), "clip_obs");
        let mut s = shaping(2, 1, true);
        s.action_low[0] = 2.0;
        assert_eq!(name(NetworkPolicy::new(good(), s)), "action_low");
        let nan = vec![DenseLayer {
            weight: vec![1.0, f64::NAN],
            bias: vec![0.0],
        }];
        assert_eq!(
            name(NetworkPolicy::new(nan, shaping(2, 1, true))),
            "layers[0]"
        );
        assert_eq!(Activation::parse("Gelu").unwrap_err().name, "activation");
        let net = NetworkPolicy::new(good(), shaping(2, 1, true)).unwrap();
        let mut out = [0.0f32; 1];
        assert_eq!(
            net.act(&[1.0, 2.0, 3.0], &mut out).unwrap_err().name,
            "observation"
        );
    }
}
