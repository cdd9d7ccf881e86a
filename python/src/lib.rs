//! `suspension_gym._core`: thin PyO3 bindings of `env-core`.
//!
//! This file only registers; one file per concern: `convert` (Python <-> core values, errors),
//! `bound` (the clairvoyant episode of the benchmark's bound), `facts` (an environment's facts, the
//! observation layout, the model shapes, the law registry, the keyword tables, the vehicle
//! parameters), `env` (the single and the vector engine), `policy` (the baseline policies), `network` (a trained agent's network),
//! `simulate`, `roads`, `lqr`, `lqg`. Every parameter is parsed and validated by the core; every
//! core error becomes a `ValueError` (an unknown keyword a
//! `suspension_gym.errors.UnexpectedKeywordError`, also a `TypeError`). Nothing here panics on bad
//! input.

mod bound;
mod convert;
mod env;
mod facts;
mod lqg;
mod lqr;
mod network;
mod policy;
mod roads;
mod simulate;

use pyo3::prelude::*;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<env::SingleEngine>()?;
    m.add_class::<env::VectorEngine>()?;
    m.add_class::<facts::EnvFacts>()?;
    m.add_class::<facts::ObservationLayout>()?;
    m.add_class::<policy::Policy>()?;
    m.add_class::<network::NetworkPolicy>()?;
    m.add_class::<bound::ClairvoyantEpisode>()?;
    m.add_class::<bound::PreviewMpc>()?;
    m.add_function(wrap_pyfunction!(simulate::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(simulate::transmissibility, m)?)?;
    m.add_function(wrap_pyfunction!(roads::iso8608_profile, m)?)?;
    m.add_function(wrap_pyfunction!(roads::class_gd_n0, m)?)?;
    m.add_function(wrap_pyfunction!(lqr::linear_model, m)?)?;
    m.add_function(wrap_pyfunction!(lqg::sensor_model, m)?)?;
    m.add_function(wrap_pyfunction!(lqr::lqr_design, m)?)?;
    m.add_function(wrap_pyfunction!(lqg::kalman_gain, m)?)?;
    m.add_function(wrap_pyfunction!(facts::default_reward_weights, m)?)?;
    m.add_function(wrap_pyfunction!(facts::vehicle_params, m)?)?;
    m.add_function(wrap_pyfunction!(facts::model_shapes, m)?)?;
    m.add_function(wrap_pyfunction!(facts::law_registry, m)?)?;
    m.add_function(wrap_pyfunction!(facts::env_keywords, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
