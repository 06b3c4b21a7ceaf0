//! # ecc-py — the Python bindings of ecc
//!
//! The compiled module `ecc._ecc`, re-exported by the Python package `ecc` (`python/ecc`). A
//! thin layer over ecc-core and ecc-sim: every computation is the Rust function of the same name;
//! this crate only converts arguments (numpy in, numpy out), validates them at the edge and maps
//! errors to exceptions ([`errors`], the one place where that happens). Simulations, Poincaré
//! analysis and log I/O release the GIL (`Python::detach`), so Python threads run them in
//! parallel. Nothing here panics; docstrings are these doc comments.
//!
//! | module | Python |
//! |---|---|
//! | [`params`] | `CompassParams`, `ParamSpec` |
//! | [`model`] | `CompassModel` (M, C, g, energies, kinematics, heel strike, ground reaction), `zmp` |
//! | [`control`] | `Controller` and its subclasses `Passive`, `VirtualGravity`, `EccRatio`, `EnergyTracking`, `EnergyFeedback`, `EccZmp`; `Limits` |
//! | [`sim`] | `SimConfig`, `Scenario`, `simulate`, `SimResult`, `StepEvent`, `StepSummary`, `Outcome` |
//! | [`analysis`] | `PoincareConfig`, `return_map`, `jacobian`, `fixed_point`, `spectrum`, `sweep` |
//! | [`mcap_io`] | `write_mcap`, `read_mcap`, `McapLog` |
//! | [`kneed`] | `KneedParams`, `KneedModel` (M, C, g, energies, kinematics, knee strike, heel strike), `KneeStrike`, `KneedHeelStrike`, `KneedEcc` |
//! | [`kneed_sim`] | `KneedScenario`, `KneedSimResult`, `KneedEvent`, `KneedStepSummary`, `KneedOutcome`; the kneed branches of `simulate` and `fixed_point` |
//! | [`scale`] | `cycle`, `bifurcation`, `bifurcation_chunks`, `locate_doublings`, `basin`, `mfpt`, `markov_mfpt` (and its parts `markov_plan`, `markov_rows`, `markov_estimate`), `mfpt_estimate`, `design_map` (on every core; `ecc.dask` on a cluster) |
//! | [`errors`] | `ParamError`, `StateError`, `ScenarioError`, `PoincareError`, `LogError` |
#![warn(missing_docs)]
#![deny(unsafe_code)]
#![warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod analysis;
pub mod control;
pub mod convert;
pub mod errors;
pub mod interrupt;
pub mod kneed;
pub mod kneed_sim;
pub mod mcap_io;
pub mod model;
pub mod params;
pub mod scale;
pub mod sim;

use pyo3::prelude::*;

/// Energy-based biped walking (Asano et al. 2007): compass-biped dynamics, the controllers of the
/// paper, an event-exact hybrid simulator, Poincaré analysis and MCAP logs — the compiled core of
/// the `ecc` package. Import `ecc`, not this module.
#[pymodule(gil_used = false)]
fn _ecc(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // numpy is needed by every array conversion: fail at import, not at the first call. The
    // numpy crate looks its C API up lazily and panics if that lookup fails (an interrupt pending
    // while it runs Python code): do it here, after running pending signal handlers, so that no
    // later conversion can fail that way.
    let py = m.py();
    py.import("numpy")?;
    py.check_signals()?;
    drop(numpy::PyArray1::<f64>::zeros(py, 0, false));
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    errors::register(m)?;
    m.add_function(wrap_pyfunction!(scale::py_cycle, m)?)?;
    m.add_function(wrap_pyfunction!(scale::py_bifurcation, m)?)?;
    m.add_function(wrap_pyfunction!(scale::py_locate_doublings, m)?)?;
    m.add_function(wrap_pyfunction!(scale::py_bifurcation_chunks, m)?)?;
    m.add_function(wrap_pyfunction!(scale::py_basin, m)?)?;
    m.add_function(wrap_pyfunction!(scale::py_mfpt, m)?)?;
    m.add_function(wrap_pyfunction!(scale::py_mfpt_estimate, m)?)?;
    m.add_function(wrap_pyfunction!(scale::py_markov_mfpt, m)?)?;
    m.add_function(wrap_pyfunction!(scale::py_markov_plan, m)?)?;
    m.add_function(wrap_pyfunction!(scale::py_markov_rows, m)?)?;
    m.add_function(wrap_pyfunction!(scale::py_markov_estimate, m)?)?;
    m.add_function(wrap_pyfunction!(scale::py_design_map, m)?)?;
    m.add_class::<params::PyCompassParams>()?;
    m.add_class::<params::PyParamSpec>()?;
    m.add_class::<model::PyCompassModel>()?;
    m.add_class::<model::PyHeelStrike>()?;
    m.add_class::<model::PyGroundReaction>()?;
    m.add_function(wrap_pyfunction!(model::zmp, m)?)?;
    control::register(m)?;
    sim::register(m)?;
    analysis::register(m)?;
    mcap_io::register(m)?;
    kneed::register(m)?;
    kneed_sim::register(m)?;
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests;
