//! The exception hierarchy: `GraspTestbedError` and one subclass per kind of Rust error. The
//! message is the Rust error's full chain (`{e:#}`), so Python shows what the CLI prints.

use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;

use grasp_testbed::experiment::ScenarioError as RsScenarioError;

create_exception!(
    grasp_testbed,
    GraspTestbedError,
    PyException,
    "Base class of every error raised by grasp_testbed; the message is the Rust library's."
);
create_exception!(
    grasp_testbed,
    ScenarioError,
    GraspTestbedError,
    "A scenario file or override is invalid. Attributes: `file`, `key` (dotted), `line` (or None), `reason`."
);
create_exception!(
    grasp_testbed,
    SetupError,
    GraspTestbedError,
    "A scenario's objects or scene could not be built (mesh, MuJoCo compilation)."
);
create_exception!(
    grasp_testbed,
    SimulationError,
    GraspTestbedError,
    "MuJoCo raised a warning or the state became non-finite while stepping."
);
create_exception!(grasp_testbed, RenderError, GraspTestbedError, "A camera is unknown or unusable.");
create_exception!(
    grasp_testbed,
    EstimateError,
    GraspTestbedError,
    "The estimator cannot estimate from its input (empty or mis-sized mask, bad camera, ...)."
);
create_exception!(grasp_testbed, BopError, GraspTestbedError, "A BOP file could not be read or written.");
create_exception!(grasp_testbed, RunError, GraspTestbedError, "A run could not be set up or its results written.");

pub fn register(py: Python<'_>, m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("GraspTestbedError", py.get_type::<GraspTestbedError>())?;
    m.add("ScenarioError", py.get_type::<ScenarioError>())?;
    m.add("SetupError", py.get_type::<SetupError>())?;
    m.add("SimulationError", py.get_type::<SimulationError>())?;
    m.add("RenderError", py.get_type::<RenderError>())?;
    m.add("EstimateError", py.get_type::<EstimateError>())?;
    m.add("BopError", py.get_type::<BopError>())?;
    m.add("RunError", py.get_type::<RunError>())?;
    Ok(())
}

/// A `ScenarioError` with the file, key and line as attributes.
pub fn scenario_error(e: &RsScenarioError) -> PyErr {
    let err = ScenarioError::new_err(format!("{e:#}"));
    Python::attach(|py| {
        let value = err.value(py);
        let _ = value.setattr("file", e.file.display().to_string());
        let _ = value.setattr("key", e.key.clone());
        let _ = value.setattr("line", e.line);
        let _ = value.setattr("reason", e.message.clone());
    });
    err
}

/// Any error displayed with its whole chain, as the CLI prints it.
pub fn chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut out = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        let text = s.to_string();
        if !out.contains(&text) {
            out.push_str(": ");
            out.push_str(&text);
        }
        source = s.source();
    }
    out
}

/// `map_err` helper: `.map_err(|e| err::<SetupError>(&e))`, the message being the error chain.
pub fn err<E: pyo3::type_object::PyTypeInfo>(e: &(dyn std::error::Error + 'static)) -> PyErr {
    PyErr::new::<E, _>(chain(e))
}

/// An error of kind `E` with a plain message.
pub fn msg<E: pyo3::type_object::PyTypeInfo>(m: impl Into<String>) -> PyErr {
    PyErr::new::<E, _>(m.into())
}
