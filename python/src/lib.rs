//! `lbdem._lbdem`: the compiled half of the Python package. Thin over the root package:
//! cases are parsed and validated by `lbdem::Case`, runs go through `lbdem::run`, and
//! network metrics through the `network` crate. No physics here.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::PyDict;

create_exception!(
    _lbdem,
    LbdemError,
    PyException,
    "Base of every lbdem error."
);
create_exception!(
    _lbdem,
    CaseError,
    LbdemError,
    "A case file or parameter is wrong; the message names the key and the fix."
);
create_exception!(
    _lbdem,
    SolverError,
    LbdemError,
    "A run failed (instability, output), with the step and place."
);
create_exception!(
    _lbdem,
    UnstableError,
    SolverError,
    "The state became non-finite or left the model's range; the message names the step, the place and the keys to change."
);
create_exception!(
    _lbdem,
    OutputError,
    SolverError,
    "Results could not be written."
);
create_exception!(
    _lbdem,
    OutputExistsError,
    OutputError,
    "The output directory exists (pass force=True to overwrite it)."
);
create_exception!(
    _lbdem,
    StateError,
    SolverError,
    "An exported state does not fit the case it is imported into."
);
create_exception!(
    _lbdem,
    ResumeError,
    LbdemError,
    "A run cannot be resumed: no or a broken checkpoint, a changed case or another version (force=True resumes anyway)."
);
create_exception!(
    _lbdem,
    StoppedError,
    SolverError,
    "Stopped (Ctrl-C) before the work was done."
);

fn case_err(e: impl std::fmt::Display) -> PyErr {
    CaseError::new_err(e.to_string())
}

/// The exception class of each `RunError` variant.
fn run_err(e: lbdem::RunError) -> PyErr {
    use lbdem::RunError as E;
    let msg = e.to_string();
    match e {
        E::Case(_) => CaseError::new_err(msg),
        E::Unstable { .. } => UnstableError::new_err(msg),
        E::OutputExists(_) => OutputExistsError::new_err(msg),
        E::Output { .. } => OutputError::new_err(msg),
        E::State(_) => StateError::new_err(msg),
        E::Stopped(_) => StoppedError::new_err(msg),
        E::Resume(_) => ResumeError::new_err(msg),
        E::Lbm(_) | E::Dem(_) | E::Coupling(_) | E::Threads { .. } => SolverError::new_err(msg),
    }
}

/// A parsed and validated case.
#[pyclass(module = "lbdem._lbdem", name = "Case", frozen)]
struct PyCase {
    case: lbdem::Case,
}

#[pymethods]
impl PyCase {
    /// Reads and validates a TOML case file.
    #[staticmethod]
    fn from_toml(path: std::path::PathBuf) -> PyResult<Self> {
        lbdem::Case::load(&path)
            .map(|case| Self { case })
            .map_err(case_err)
    }

    /// Parses and validates case text (TOML); `path`, if given, anchors relative file
    /// names and names the case in errors.
    #[staticmethod]
    #[pyo3(signature = (text, path=None))]
    fn from_str(text: &str, path: Option<std::path::PathBuf>) -> PyResult<Self> {
        lbdem::Case::parse(text, path.as_deref())
            .map(|case| Self { case })
            .map_err(case_err)
    }

    /// Builds a case from the JSON text of a nested dict (converted to TOML).
    #[staticmethod]
    fn from_json(json: &str) -> PyResult<Self> {
        let value: serde_json::Value = serde_json::from_str(json).map_err(case_err)?;
        let table: toml::Table = serde_json::from_value(value).map_err(case_err)?;
        lbdem::Case::from_table(&table)
            .map(|case| Self { case })
            .map_err(case_err)
    }

    /// The case kind.
    #[getter]
    fn kind(&self) -> &'static str {
        self.case.kind()
    }

    /// The case file's text.
    fn to_toml(&self) -> String {
        self.case.source.clone()
    }

    /// Derived parameters, as `lbdem check` prints them: a list of
    /// `(name, si_value, si_unit, lattice_value)` (None where absent).
    fn derived(&self) -> Vec<(String, Option<f64>, Option<String>, Option<f64>)> {
        self.case
            .derived()
            .entries
            .into_iter()
            .map(|e| {
                let (v, u) = match e.si {
                    Some((v, u)) => (Some(v), Some(u)),
                    None => (None, None),
                };
                (e.name, v, u, e.lattice)
            })
            .collect()
    }

    /// What `lbdem check` warns of after its rows (each with its fix).
    fn warnings(&self) -> Vec<String> {
        self.case.derived().warnings
    }

    /// Caps the run at `steps` time steps.
    fn limited(&self, steps: u64) -> PyResult<Self> {
        let mut case = self.case.clone();
        case.limit_steps(steps).map_err(case_err)?;
        Ok(Self { case })
    }
}

/// Runs `case` into `out` with the GIL released; returns the summary as JSON text.
/// Ctrl-C (KeyboardInterrupt) stops the run cleanly: the results so far are written,
/// then the interrupt is raised. `callback(steps_done, step_budget)`, if given, is
/// called from the calling thread whenever the run's progress moves (for a notebook
/// progress bar); `progress` draws the terminal bar.
#[pyfunction]
#[pyo3(signature = (case, out, threads=None, force=false, progress=true, callback=None, resume=false, jobs=1))]
fn run(
    py: Python<'_>,
    case: Option<&PyCase>,
    out: std::path::PathBuf,
    threads: Option<usize>,
    force: bool,
    progress: bool,
    callback: Option<Py<PyAny>>,
    resume: bool,
    jobs: usize,
) -> PyResult<String> {
    if jobs == 0 {
        return Err(pyo3::exceptions::PyValueError::new_err("jobs must be ≥ 1"));
    }
    let stop = Arc::new(AtomicBool::new(false));
    let watch = Arc::new(lbdem::RunProgress::default());
    let opts = lbdem::RunOptions {
        threads,
        force,
        progress,
        jobs,
        stop: stop.clone(),
        watch: Some(watch.clone()),
        ..lbdem::RunOptions::new(out)
    };
    let job = case.map(|c| c.case.clone());
    let mut shown = (u64::MAX, u64::MAX);
    let mut report = |py: Python<'_>| -> PyResult<()> {
        // Until the run has set its step budget (while it builds) there is nothing
        // to show; a phase's length is read before its position, which is clamped to
        // it, so a phase change never shows more steps done than the budget.
        let length = watch.length.load(Ordering::Acquire);
        let now = (watch.position.load(Ordering::Acquire).min(length), length);
        if let Some(cb) = &callback
            && length > 0
            && now != shown
        {
            shown = now;
            cb.call1(py, now)?;
        }
        Ok(())
    };
    let result = interruptible(py, &stop, "the run", &mut report, move || match job {
        Some(c) if !resume => lbdem::run(&c, &opts),
        c => lbdem::resume(c.as_ref(), &opts),
    })?;
    report(py)?;
    match result {
        Ok(outcome) => Ok(serde_json::Value::Object(outcome.summary).to_string()),
        Err(e) => Err(run_err(e)),
    }
}

/// Runs `job` on a worker thread while the calling thread, GIL released between
/// looks, honours Ctrl-C and calls `tick`: on an error from either, `stop` is set, the
/// job is waited for (so that it ends cleanly, e.g. with its results written) and the
/// error is returned; a panic of `what` becomes a `SolverError`.
fn interruptible<T: Send + 'static>(
    py: Python<'_>,
    stop: &AtomicBool,
    what: &str,
    tick: &mut dyn FnMut(Python<'_>) -> PyResult<()>,
    job: impl FnOnce() -> T + Send + 'static,
) -> PyResult<T> {
    let handle = std::thread::spawn(job);
    let mut interrupt: Option<PyErr> = None;
    while !handle.is_finished() {
        py.detach(|| std::thread::sleep(Duration::from_millis(20)));
        if interrupt.is_none()
            && let Err(e) = py.check_signals().and_then(|()| tick(py))
        {
            stop.store(true, Ordering::Relaxed);
            interrupt = Some(e);
        }
    }
    let result = handle
        .join()
        .map_err(|_| SolverError::new_err(format!("{what} panicked")))?;
    match interrupt {
        Some(e) => Err(e),
        None => Ok(result),
    }
}

/// Network metrics of one contact snapshot (docs/network.md), as a dict of floats.
#[pyfunction]
#[pyo3(signature = (i, j, normal_force=None, tangential_force=None, bonded=None, nodes=None, force_threshold=0.0, strong_factor=1.0))]
fn network_metrics<'py>(
    py: Python<'py>,
    i: PyReadonlyArray1<'py, u64>,
    j: PyReadonlyArray1<'py, u64>,
    normal_force: Option<PyReadonlyArray1<'py, f64>>,
    tangential_force: Option<PyReadonlyArray1<'py, f64>>,
    bonded: Option<PyReadonlyArray1<'py, bool>>,
    nodes: Option<PyReadonlyArray1<'py, u64>>,
    force_threshold: f64,
    strong_factor: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let (i, j) = (i.as_slice()?, j.as_slice()?);
    if i.len() != j.len() {
        return Err(CaseError::new_err(format!(
            "i and j must have the same length ({} and {})",
            i.len(),
            j.len()
        )));
    }
    let n = i.len();
    let fetch = |a: &Option<PyReadonlyArray1<'py, f64>>, name: &str| -> PyResult<Vec<f64>> {
        match a {
            None => Ok(vec![1.0; n]),
            Some(a) => {
                let s = a.as_slice()?;
                if s.len() != n {
                    return Err(CaseError::new_err(format!("{name} must have {n} values")));
                }
                Ok(s.to_vec())
            }
        }
    };
    let fnorm = fetch(&normal_force, "normal_force")?;
    let ftan = match &tangential_force {
        None => vec![0.0; n],
        Some(_) => fetch(&tangential_force, "tangential_force")?,
    };
    let bond: Vec<bool> = match &bonded {
        None => vec![false; n],
        Some(b) => b.as_slice()?.to_vec(),
    };
    if bond.len() != n {
        return Err(CaseError::new_err(format!("bonded must have {n} values")));
    }
    let contacts: Vec<network::Contact> = (0..n)
        .map(|k| network::Contact {
            i: i[k],
            j: j[k],
            normal_force: fnorm[k],
            tangential_force: ftan[k],
            bonded: bond[k],
        })
        .collect();
    let node_ids: Option<Vec<u64>> = match &nodes {
        None => None,
        Some(a) => Some(a.as_slice()?.to_vec()),
    };
    let options = network::NetworkOptions {
        force_threshold,
        strong_factor,
    };
    let m = py.detach(|| network::metrics(node_ids.as_deref(), &contacts, &options));
    let d = PyDict::new(py);
    for (k, v) in m.scalars() {
        d.set_item(k, v)?;
    }
    Ok(d)
}

/// The degree of every node of a contact list, in the order of `nodes` (or of first
/// appearance when absent) — a small helper for tests and plots.
#[pyfunction]
fn degrees<'py>(
    py: Python<'py>,
    i: PyReadonlyArray1<'py, u64>,
    j: PyReadonlyArray1<'py, u64>,
) -> PyResult<(Bound<'py, PyArray1<u64>>, Bound<'py, PyArray1<u64>>)> {
    let (i, j) = (i.as_slice()?, j.as_slice()?);
    let mut ids: Vec<u64> = i.iter().chain(j).copied().collect();
    ids.sort_unstable();
    ids.dedup();
    let mut deg = vec![0u64; ids.len()];
    let mut seen = std::collections::HashSet::new();
    for (&a, &b) in i.iter().zip(j) {
        if a == b || !seen.insert((a.min(b), a.max(b))) {
            continue;
        }
        deg[ids.binary_search(&a).unwrap()] += 1;
        deg[ids.binary_search(&b).unwrap()] += 1;
    }
    Ok((PyArray1::from_vec(py, ids), PyArray1::from_vec(py, deg)))
}

/// `v` (3 per row) as an `(n, 3)` array.
fn rows3<'py>(py: Python<'py>, v: &[lbdem::dem::math::Vec3]) -> PyResult<Bound<'py, PyAny>> {
    let flat: Vec<f64> = v.iter().flat_map(|x| [x.x, x.y, x.z]).collect();
    Ok(PyArray1::from_vec(py, flat)
        .reshape([v.len(), 3])?
        .into_any())
}

fn column<'py, T: numpy::Element>(py: Python<'py>, v: Vec<T>) -> Bound<'py, PyAny> {
    PyArray1::from_vec(py, v).into_any()
}

/// An exported simulation state (opaque): what a checkpoint holds.
#[pyclass(module = "lbdem._lbdem", name = "State", frozen)]
struct PyState {
    state: lbdem::State,
}

/// A case built and ready to step: `lbdem.Simulation` wraps it.
#[pyclass(module = "lbdem._lbdem", name = "Simulation")]
struct PySimulation {
    sim: lbdem::Simulation,
}

#[pymethods]
impl PySimulation {
    /// Builds the state `lbdem run` starts from (a packing is generated here), with
    /// the GIL released; Ctrl-C (KeyboardInterrupt) abandons a packing's generation.
    #[new]
    #[pyo3(signature = (case, threads=None))]
    fn new(py: Python<'_>, case: &PyCase, threads: Option<usize>) -> PyResult<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let (job, flag) = (case.case.clone(), stop.clone());
        let sim = interruptible(
            py,
            &stop,
            "building the simulation",
            &mut |_| Ok(()),
            move || lbdem::Simulation::new_until(&job, threads, &flag),
        )?
        .map_err(run_err)?;
        Ok(Self { sim })
    }

    /// Advances `n` steps with the GIL released, on a worker thread, while the calling
    /// thread looks for Ctrl-C every 20 ms: a KeyboardInterrupt stops the steps before
    /// the next one and leaves the state at the last whole step.
    #[pyo3(signature = (n=1))]
    fn step(&mut self, py: Python<'_>, n: u64) -> PyResult<()> {
        let stop = AtomicBool::new(false);
        let sim = &mut self.sim;
        let (result, interrupt) = std::thread::scope(|s| {
            let (tx, mut rx) = std::sync::mpsc::channel();
            let stop = &stop;
            s.spawn(move || {
                let _ = tx.send(sim.step_until(n, stop));
            });
            let mut interrupt: Option<PyErr> = None;
            loop {
                let (got, back) =
                    py.detach(move || (rx.recv_timeout(Duration::from_millis(20)), rx));
                rx = back;
                match got {
                    Ok(result) => return (result, interrupt),
                    Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                        if interrupt.is_none()
                            && let Err(e) = py.check_signals()
                        {
                            stop.store(true, Ordering::Relaxed);
                            interrupt = Some(e);
                        }
                    }
                    Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                        return (
                            Err(lbdem::RunError::State(
                                "the stepping thread panicked".into(),
                            )),
                            interrupt,
                        );
                    }
                }
            }
        });
        match interrupt {
            Some(e) => Err(e),
            None => result.map(|_| ()).map_err(run_err),
        }
    }

    /// The case kind.
    #[getter]
    fn kind(&self) -> &'static str {
        self.sim.kind()
    }

    /// The state a checkpoint holds (populations, particles, contact history, …).
    fn export_state(&self) -> PyState {
        PyState {
            state: self.sim.export_state(),
        }
    }

    /// Restores a state exported from a simulation of the same case; the next steps
    /// continue bit for bit.
    fn import_state(&mut self, state: &PyState) -> PyResult<()> {
        self.sim.import_state(&state.state).map_err(run_err)
    }

    /// Steps done.
    #[getter]
    fn steps(&self) -> u64 {
        self.sim.steps()
    }

    /// Simulated time (s).
    #[getter]
    fn time(&self) -> f64 {
        self.sim.time()
    }

    /// Lattice units `{"dx_m", "dt_s", "density_kg_m3"}`; None for the DEM-only kinds.
    fn units<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(u) = self.sim.units() else {
            return Ok(None);
        };
        let d = PyDict::new(py);
        d.set_item("dx_m", u.dx)?;
        d.set_item("dt_s", u.dt)?;
        d.set_item("density_kg_m3", u.rho)?;
        Ok(Some(d))
    }

    /// The particles (SI): id (N,) uint64, position, velocity, angular_velocity,
    /// force, torque (N, 3) float64, radius, mass (N,) float64, fixed (N,) bool, and
    /// hydrodynamic_force, hydrodynamic_torque (N, 3) for particles in fluid. None for
    /// the fluid-only kinds.
    fn particles<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(p) = self.sim.particles() else {
            return Ok(None);
        };
        let d = PyDict::new(py);
        d.set_item("id", column(py, p.id.clone()))?;
        d.set_item("position", rows3(py, &p.position)?)?;
        d.set_item("velocity", rows3(py, &p.velocity)?)?;
        d.set_item("angular_velocity", rows3(py, &p.angular_velocity)?)?;
        d.set_item("radius", column(py, p.radius.clone()))?;
        d.set_item("mass", column(py, p.mass.clone()))?;
        d.set_item("force", rows3(py, &p.force)?)?;
        d.set_item("torque", rows3(py, &p.torque)?)?;
        d.set_item("fixed", column(py, p.fixed.clone()))?;
        if let Some((f, t)) = self.sim.hydrodynamic() {
            d.set_item("hydrodynamic_force", rows3(py, f)?)?;
            d.set_item("hydrodynamic_torque", rows3(py, t)?)?;
        }
        Ok(Some(d))
    }

    /// Mass (kg) of the particles that left through an outlet hole so far (0 without
    /// particles).
    #[getter]
    fn produced_mass(&self) -> f64 {
        self.sim
            .dem()
            .map_or(0.0, |d| d.removed.iter().map(|r| r.mass).sum())
    }

    /// Ids (uint64) of the grains the last step's coupling let go of over the hole, too
    /// fast for the lattice (`outlet.fast_grains`); empty for other kinds.
    fn released<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        column(py, self.sim.released().to_vec())
    }

    /// The produced-grain log (particles that left through a hole): id (uint64),
    /// time_s, mass_kg, radius_m (n,) and position, velocity (n, 3) where they crossed.
    fn produced<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let empty = Vec::new();
        let r = self.sim.dem().map_or(&empty, |d| &d.removed);
        let d = PyDict::new(py);
        d.set_item("id", column(py, r.iter().map(|x| x.id).collect::<Vec<_>>()))?;
        let f = |g: fn(&lbdem::dem::RemovalRecord) -> f64| {
            column(py, r.iter().map(g).collect::<Vec<f64>>())
        };
        d.set_item("time_s", f(|x| x.time))?;
        d.set_item("mass_kg", f(|x| x.mass))?;
        d.set_item("radius_m", f(|x| x.radius))?;
        let pos: Vec<_> = r.iter().map(|x| x.position).collect();
        let vel: Vec<_> = r.iter().map(|x| x.velocity).collect();
        d.set_item("position", rows3(py, &pos)?)?;
        d.set_item("velocity", rows3(py, &vel)?)?;
        Ok(d)
    }

    /// Force-carrying contacts and intact bonds: i, j (particle ids, uint64),
    /// normal_force, tangential_force (magnitudes, N), bonded (bool).
    fn contacts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = self.sim.contacts();
        let d = PyDict::new(py);
        d.set_item("i", column(py, c.iter().map(|x| x.i).collect::<Vec<_>>()))?;
        d.set_item("j", column(py, c.iter().map(|x| x.j).collect::<Vec<_>>()))?;
        let nf: Vec<f64> = c.iter().map(|x| x.normal_force).collect();
        let tf: Vec<f64> = c.iter().map(|x| x.tangential_force).collect();
        d.set_item("normal_force", column(py, nf))?;
        d.set_item("tangential_force", column(py, tf))?;
        d.set_item(
            "bonded",
            column(py, c.iter().map(|x| x.bonded).collect::<Vec<_>>()),
        )?;
        Ok(d)
    }

    /// Every bond made: i, j (uint64), intact (bool), and rest_length (m),
    /// normal_stiffness, shear_stiffness (N/m), max_tension, max_shear, normal_force (N).
    fn bonds<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let b = self.sim.bonds();
        let d = PyDict::new(py);
        d.set_item("i", column(py, b.iter().map(|x| x.i).collect::<Vec<_>>()))?;
        d.set_item("j", column(py, b.iter().map(|x| x.j).collect::<Vec<_>>()))?;
        d.set_item(
            "intact",
            column(py, b.iter().map(|x| x.intact).collect::<Vec<_>>()),
        )?;
        let f = |g: fn(&lbdem::dem::Bond) -> f64| column(py, b.iter().map(g).collect::<Vec<f64>>());
        d.set_item("rest_length", f(|x| x.rest_length))?;
        d.set_item("normal_stiffness", f(|x| x.kn))?;
        d.set_item("shear_stiffness", f(|x| x.ks))?;
        d.set_item("max_tension", f(|x| x.max_tension))?;
        d.set_item("max_shear", f(|x| x.max_shear))?;
        d.set_item("normal_force", f(|x| x.normal_force))?;
        Ok(d)
    }

    /// The fluid (SI): velocity (nx, ny, nz, 3), density, solid_fraction
    /// (nx, ny, nz) float64, solid (nx, ny, nz) uint8; None for the DEM-only kinds.
    fn fluid<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let sim = &self.sim;
        let Some(f) = py.detach(|| sim.fluid()) else {
            return Ok(None);
        };
        let [nx, ny, nz] = f.dims;
        let d = PyDict::new(py);
        d.set_item(
            "velocity",
            PyArray1::from_vec(py, f.velocity).reshape([nx, ny, nz, 3])?,
        )?;
        d.set_item(
            "density",
            PyArray1::from_vec(py, f.density).reshape([nx, ny, nz])?,
        )?;
        d.set_item(
            "solid",
            PyArray1::from_vec(py, f.solid).reshape([nx, ny, nz])?,
        )?;
        d.set_item(
            "solid_fraction",
            PyArray1::from_vec(py, f.solid_fraction).reshape([nx, ny, nz])?,
        )?;
        Ok(Some(d))
    }
}

/// The package version.
#[pyfunction]
fn version() -> &'static str {
    env!("CARGO_PKG_VERSION")
}

#[pymodule]
fn _lbdem(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyCase>()?;
    m.add_class::<PySimulation>()?;
    m.add_class::<PyState>()?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(network_metrics, m)?)?;
    m.add_function(wrap_pyfunction!(degrees, m)?)?;
    m.add_function(wrap_pyfunction!(version, m)?)?;
    let py = m.py();
    m.add("LbdemError", py.get_type::<LbdemError>())?;
    m.add("CaseError", py.get_type::<CaseError>())?;
    m.add("SolverError", py.get_type::<SolverError>())?;
    m.add("UnstableError", py.get_type::<UnstableError>())?;
    m.add("OutputError", py.get_type::<OutputError>())?;
    m.add("OutputExistsError", py.get_type::<OutputExistsError>())?;
    m.add("StateError", py.get_type::<StateError>())?;
    m.add("StoppedError", py.get_type::<StoppedError>())?;
    m.add("ResumeError", py.get_type::<ResumeError>())?;
    m.add("KINDS", lbdem::case::kinds())?;
    Ok(())
}
