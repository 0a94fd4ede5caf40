//! `elast._elast`, the compiled half of the `elast` Python package: the
//! simulated envs ([`env::SimEnv`]), trained agents ([`agent::Agent`]) and
//! datasets recorded from any env ([`dataset`]). The Python half
//! (`python/elast/`) builds Gymnasium envs, the collector and the
//! evaluator on these; the Rust API underneath is unchanged.

mod agent;
mod dataset;
mod env;
mod error;
mod images;
mod train;

use pyo3::prelude::*;

#[pymodule]
fn _elast(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", elast_sim::VERSION)?;
    m.add("ElastError", m.py().get_type::<error::ElastError>())?;
    m.add(
        "ENV_NAMES",
        elast_sim::ENV_NAMES
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>(),
    )?;
    m.add("EXTERNAL_PREFIX", elast_sim::world::EXTERNAL_PREFIX)?;
    m.add_class::<env::SimEnv>()?;
    m.add_class::<agent::Agent>()?;
    m.add_function(wrap_pyfunction!(dataset::episode_actions, m)?)?;
    m.add_function(wrap_pyfunction!(dataset::write_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(dataset::read_dataset_meta, m)?)?;
    m.add_function(wrap_pyfunction!(train::train, m)?)?;
    Ok(())
}
