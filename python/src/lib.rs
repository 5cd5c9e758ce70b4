//! `ductbench._ductbench`: the duct-flight env of the `ductbench` crate for Python.
//!
//! Two classes, wrapped by the pure-Python package `ductbench` as a Gymnasium `Env` and
//! `VectorEnv`:
//!
//! * [`Duct`]: one episode at a time, addressed like one env of `ductbench train`'s batch
//!   (training stream, the default) or like `ductbench fly` (evaluation stream, asked for
//!   explicitly), with the full breakdown of each step and the scripted pilot's action;
//! * [`DuctBatch`]: the crate's [`VecEnv`] (SIMD lanes, worker threads, auto-reset), stepped
//!   with the GIL released; its observations, rewards, flags and per-env records are numpy
//!   views of the batch's own buffers (read-only, no copy per step; the Python wrapper copies
//!   them unless asked for the views).
//!
//! The typed interface of this module is `ductbench/_ductbench.pyi`: a change to a signature
//! here goes there too (`tests/test_stubs.py` compares the names).
//!
//! Every number is the core crate's: the same spec, seed and episode give the same bytes as
//! the command line.

use ductbench::env::batch::VecEnv;
use ductbench::env::{Env, EpisodeKey, Step};
use ductbench::flight::{
    catch_duct_failure, DuctFlight, Event, FlightState, StepInfo, Violation, ACT_DIM, NUM_TERMS,
    OBS_DIM, TERM_NAMES,
};
use ductbench::flight::pilot::Pilot;
use ductbench::experiment::spec::Spec;
use numpy::ndarray::{ArrayView1, ArrayView2, ShapeBuilder};
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Ending codes of [`Record::ending`], in this order: index `k` is the spelling of code `k`
/// (`trajectories.csv`'s event names; `""` while the episode runs).
const ENDINGS: [&str; 8] = [
    "",
    "collision",
    "violation:nonfinite",
    "violation:tilt",
    "violation:entrance",
    "violation:stall",
    "finish",
    "timeout",
];

/// The code of an event that ends an episode (0 for `None` and `Waypoint`).
fn ending_code(e: Event) -> u8 {
    match e {
        Event::None | Event::Waypoint => 0,
        Event::Collision => 1,
        Event::Violation(Violation::NonFinite) => 2,
        Event::Violation(Violation::Tilt) => 3,
        Event::Violation(Violation::Entrance) => 4,
        Event::Violation(Violation::Stall) => 5,
        Event::Finish => 6,
        Event::Timeout => 7,
    }
}

/// An error of the core crate as the `ValueError` carrying the message the command line
/// prints after `error: `.
fn value_error(e: ductbench::base::error::Error) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Loads `spec` with the `--set` overrides `sets`.
fn load_spec(spec: &str, sets: &[String]) -> PyResult<Spec> {
    Spec::load_with(Path::new(spec), sets).map_err(value_error)
}

/// Checks a thread count as `ductbench train --threads` does.
fn check_threads(threads: usize) -> PyResult<()> {
    if threads == 0 || threads > 256 {
        return Err(PyValueError::new_err(format!(
            "threads {threads}: allowed 1..=256"
        )));
    }
    Ok(())
}

/// Checks an episode index against the seed streams' range.
fn check_episode(field: &str, e: u64) -> PyResult<()> {
    if e >= ductbench::base::seed::MAX_EPISODES {
        return Err(PyValueError::new_err(format!(
            "{field} {e}: allowed 0..2^40 (the seed streams' episode address)"
        )));
    }
    Ok(())
}

/// One duct-flight env (Gymnasium's single-env API is in `ductbench.DuctEnv`).
#[pyclass(module = "ductbench._ductbench")]
pub struct Duct {
    spec_path: PathBuf,
    /// The effective bench spec (after the overrides).
    spec: Spec,
    env: DuctFlight,
    pilot: Pilot,
    state: Option<FlightState>,
}

/// The state's position, attitude, velocity, body rates and rotor speeds as f64 tuples.
type StateTuple = ([f64; 3], [f64; 4], [f64; 3], [f64; 3], [f64; 4]);

#[pymethods]
impl Duct {
    /// The env of bench-spec file `spec` with `--set` overrides `sets` (`section.field=value`).
    /// Raises `ValueError` with the command line's message on bad input.
    #[new]
    #[pyo3(signature = (spec, sets = Vec::new()))]
    fn new(spec: &str, sets: Vec<String>) -> PyResult<Self> {
        let s = load_spec(spec, &sets)?;
        let env = DuctFlight::new(&s.flight());
        let pilot = Pilot::new(&env);
        Ok(Duct {
            spec_path: PathBuf::from(spec),
            spec: s,
            env,
            pilot,
            state: None,
        })
    }

    /// Starts the episode addressed by (`master`, `episode`): the training duct of env
    /// `env_index` of `ductbench train --seed master`'s batch (default), or with `eval` the
    /// evaluation duct `ductbench fly --seed master --episode episode` flies (`env_index` is
    /// then unused: the evaluation stream has one slot). Returns the observation (float32, 20).
    #[pyo3(signature = (master, episode, eval = false, env_index = 0))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        master: u64,
        episode: u64,
        eval: bool,
        env_index: u32,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        check_episode("episode", episode)?;
        if env_index >= 65535 {
            return Err(PyValueError::new_err(format!(
                "env_index {env_index}: allowed 0..65535 (a batch's env slots)"
            )));
        }
        let key = if eval {
            EpisodeKey::eval(master, episode)
        } else {
            EpisodeKey::train(master, env_index, episode)
        };
        let env = &self.env;
        let s = catch_duct_failure(&self.spec_path, || Ok(env.reset(&key))).map_err(value_error)?;
        let mut obs = [0.0f32; OBS_DIM];
        env.observe(&s, &mut obs);
        self.state = Some(s);
        Ok(PyArray1::from_slice(py, &obs))
    }

    /// One control step under `action` (float32, 4; clipped to [−1, 1], NaN read as 0).
    /// Returns `(obs, reward, terminated, truncated, terms, event, waypoints, deviation_m)`:
    /// the weighted reward terms in `TERM_NAMES` order (they sum to the reward), the step's
    /// event (`trajectories.csv`'s spelling), the waypoints passed so far and the distance to
    /// the centerline (m; NaN for a non-finite state).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f64,
        bool,
        bool,
        [f64; NUM_TERMS],
        &'static str,
        u32,
        f64,
    )> {
        let a = action.as_slice()?;
        if a.len() != ACT_DIM {
            return Err(PyValueError::new_err(format!(
                "action of {} values: allowed exactly {ACT_DIM} (one per rotor)",
                a.len()
            )));
        }
        let s = self
            .state
            .as_mut()
            .ok_or_else(|| PyRuntimeError::new_err("step before reset: call reset first"))?;
        let env = &self.env;
        let info: StepInfo = catch_duct_failure(&self.spec_path, || Ok(env.step_info_mut(s, a)))
            .map_err(value_error)?;
        let mut obs = [0.0f32; OBS_DIM];
        env.observe(s, &mut obs);
        Ok((
            PyArray1::from_slice(py, &obs),
            info.step.reward,
            info.step.terminated,
            info.step.truncated,
            info.terms,
            info.event.as_str(),
            s.waypoints_passed(),
            info.deviation_m,
        ))
    }

    /// The scripted pilot's action for the current state (float32, 4): the controller
    /// `ductbench fly --policy scripted` flies (it reads the state, not the observation).
    fn pilot_action<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let s = self
            .state
            .as_ref()
            .ok_or_else(|| PyRuntimeError::new_err("no episode: call reset first"))?;
        Ok(PyArray1::from_slice(py, &self.pilot.act(&self.env, s)))
    }

    /// The vehicle's state: position (m), attitude quaternion (w first, body → world),
    /// velocity (m/s, world frame), body rates (rad/s) and rotor speeds (rpm), as f64.
    fn vehicle(&self) -> PyResult<StateTuple> {
        let s = self
            .state
            .as_ref()
            .ok_or_else(|| PyRuntimeError::new_err("no episode: call reset first"))?;
        let d = &s.dynamics;
        Ok((
            d.p.to_array(),
            d.q.to_array(),
            d.v.to_array(),
            d.w.to_array(),
            d.rpm,
        ))
    }

    /// The current episode's `[randomize]` draw: a dict of randomization.csv's columns
    /// (`ductbench fly --training-env`), or None when it is not randomised (the section off, or
    /// an evaluation episode).
    fn episode_params<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<Option<Bound<'py, pyo3::types::PyDict>>> {
        let s = self
            .state
            .as_ref()
            .ok_or_else(|| PyRuntimeError::new_err("no episode: call reset first"))?;
        let Some(p) = self.env.episode_params(s) else {
            return Ok(None);
        };
        let out = pyo3::types::PyDict::new(py);
        let columns = ductbench::flight::randomize::EpisodeParams::columns();
        for (name, x) in columns.iter().zip(p.values()) {
            out.set_item(*name, x)?;
        }
        Ok(Some(out))
    }

    /// Control steps taken in the current episode.
    fn steps_taken(&self) -> u32 {
        self.state.as_ref().map_or(0, |s| s.steps)
    }

    /// The spec's content hash (the `spec_hash` column of the CSVs).
    #[getter]
    fn spec_hash(&self) -> String {
        self.env.spec().hash()
    }

    /// The effective spec (after the overrides) as TOML.
    #[getter]
    fn spec_toml(&self) -> String {
        toml_of(&self.spec)
    }

    /// Time limit, control steps (`env.episode_steps`).
    #[getter]
    fn episode_steps(&self) -> u32 {
        self.env.spec().env.episode_steps
    }

    /// Control step length, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.env.dt()
    }
}

/// The spec as TOML (what `ductbench train` writes into a run folder's spec.toml).
fn toml_of(spec: &Spec) -> String {
    toml::to_string(spec).unwrap_or_default()
}

/// What the batch records per env and step beside its own buffers (viewed from numpy with
/// strides; `repr(C)` fixes the offsets).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
struct Record {
    /// Weighted reward terms of the step (`TERM_NAMES` order).
    terms: [f64; NUM_TERMS],
    /// Distance to the centerline after the step, m.
    deviation_m: f64,
    /// Waypoints passed (at the episode's end for an env that ended this step).
    waypoints: u32,
    /// [`ENDINGS`] code of the step (0: the episode goes on).
    ending: u8,
    /// The episode ended this step (terminated or truncated): the env was auto-reset and its
    /// final observation is in `final_obs`.
    ended: bool,
}

/// A batch of duct-flight envs (the Gymnasium vector API is in `ductbench.DuctVectorEnv`).
#[pyclass(module = "ductbench._ductbench")]
pub struct DuctBatch {
    // Declared before `env`, so dropped first: it borrows `env`.
    venv: VecEnv<'static, DuctFlight>,
    records: Vec<Record>,
    actions: Vec<f32>,
    env: Arc<DuctFlight>,
    spec_path: PathBuf,
    /// A step failed part-way (a duct that could not be drawn): the states are mixed; only
    /// `reset` clears it.
    broken: bool,
}

impl DuctBatch {
    fn check(&self) -> PyResult<()> {
        if self.broken {
            return Err(PyRuntimeError::new_err(
                "a step of this batch failed part-way: call reset before stepping again",
            ));
        }
        Ok(())
    }
}

#[pymethods]
impl DuctBatch {
    /// `num_envs` envs of bench-spec `spec` (with `--set` overrides `sets`) under master seed
    /// `master`, env `i` on its training episode 0 (`ductbench train --seed master`'s batch),
    /// stepped on `threads` threads (the results do not depend on it).
    #[new]
    #[pyo3(signature = (spec, sets = Vec::new(), num_envs = 1, master = 0, threads = 2))]
    fn new(
        py: Python<'_>,
        spec: &str,
        sets: Vec<String>,
        num_envs: usize,
        master: u64,
        threads: usize,
    ) -> PyResult<Self> {
        if num_envs == 0 || num_envs >= 65536 {
            return Err(PyValueError::new_err(format!(
                "num_envs {num_envs}: allowed 1..=65535"
            )));
        }
        check_threads(threads)?;
        let s = load_spec(spec, &sets)?;
        let env = Arc::new(DuctFlight::new(&s.flight()));
        // SAFETY: `env` is kept in the same struct and never replaced; `venv`, declared before
        // it, is dropped before it, so the reference never outlives the allocation (an `Arc`'s
        // contents do not move when the struct does).
        let env_ref: &'static DuctFlight = unsafe { &*Arc::as_ptr(&env) };
        let path = PathBuf::from(spec);
        let venv = py
            .detach(|| {
                catch_duct_failure(&path, || {
                    Ok(VecEnv::new(env_ref, num_envs, master, threads))
                })
            })
            .map_err(value_error)?;
        Ok(DuctBatch {
            venv,
            records: vec![Record::default(); num_envs],
            actions: vec![0.0; num_envs * ACT_DIM],
            env,
            spec_path: path,
            broken: false,
        })
    }

    /// Restarts every env: env `i` on training episode `episodes[i]` (default 0) of master
    /// seed `master`. The views stay valid (the buffers are reused).
    #[pyo3(signature = (master, episodes = None))]
    fn reset(&mut self, py: Python<'_>, master: u64, episodes: Option<Vec<u64>>) -> PyResult<()> {
        let n = self.venv.len();
        let episodes = episodes.unwrap_or_else(|| vec![0; n]);
        if episodes.len() != n {
            return Err(PyValueError::new_err(format!(
                "episodes of length {}: allowed exactly num_envs = {n}",
                episodes.len()
            )));
        }
        for &e in &episodes {
            check_episode("episode", e)?;
        }
        let (venv, path) = (&mut self.venv, &self.spec_path);
        py.detach(|| {
            catch_duct_failure(path, || {
                venv.reset_all(master, &episodes);
                Ok(())
            })
        })
        .map_err(value_error)?;
        self.records.fill(Record::default());
        self.broken = false;
        Ok(())
    }

    /// The episode counter of each env (the training episode each one is flying).
    fn episodes(&self) -> Vec<u64> {
        self.venv.episodes().to_vec()
    }

    /// The master seed the batch draws under.
    #[getter]
    fn master(&self) -> u64 {
        self.venv.master()
    }

    /// Number of envs.
    #[getter]
    fn num_envs(&self) -> usize {
        self.venv.len()
    }

    /// Sets the thread count (1..=256; the results do not depend on it).
    fn set_threads(&mut self, threads: usize) -> PyResult<()> {
        check_threads(threads)?;
        self.venv.set_threads(threads);
        Ok(())
    }

    /// Steps every env with `actions` (float32, `[num_envs, 4]`, C-contiguous), auto-resetting
    /// the envs whose episode ended, with the GIL released. The results are in the views.
    fn step(&mut self, py: Python<'_>, actions: PyReadonlyArray2<'_, f32>) -> PyResult<()> {
        self.check()?;
        let n = self.venv.len();
        let shape = actions.shape();
        if shape != [n, ACT_DIM] {
            return Err(PyValueError::new_err(format!(
                "actions of shape {shape:?}: allowed ({n}, {ACT_DIM}) (num_envs × rotors)"
            )));
        }
        // Copied in (64 KiB at 4096 envs), so no Python thread can change them mid-step.
        self.actions.copy_from_slice(actions.as_slice()?);
        let env: &DuctFlight = &self.env;
        let (venv, records, acts, path) = (
            &mut self.venv,
            &mut self.records,
            &self.actions,
            &self.spec_path,
        );
        let r = py.detach(|| {
            catch_duct_failure(path, || {
                venv.step_with(acts, records, &|s, a, out, rec| {
                    let mut info = [StepInfo::default(); 4];
                    let m = s.len();
                    env.step_many_info(s, a, out, &mut info[..m]);
                    for k in 0..m {
                        let i = &info[k];
                        rec[k] = Record {
                            terms: i.terms,
                            deviation_m: i.deviation_m,
                            waypoints: s[k].waypoints_passed(),
                            ending: ending_code(i.event),
                            ended: i.step.terminated || i.step.truncated,
                        };
                    }
                });
                Ok(())
            })
        });
        if let Err(e) = r {
            self.broken = true;
            return Err(value_error(e));
        }
        Ok(())
    }

    /// Read-only numpy views of the batch's buffers, valid while the batch lives and
    /// overwritten by each step and reset: `obs` (float32 `[N, 20]`), `final_obs` (float32
    /// `[N, 20]`, the observation at the end of the episode of an env that ended this step),
    /// `reward` (float64 `[N]`), `terminated`, `truncated`, `ended` (bool `[N]`), `terms`
    /// (float64 `[N, 9]`), `deviation_m` (float64 `[N]`), `waypoints` (uint32 `[N]`) and
    /// `ending` (uint8 `[N]`, an index into `ENDINGS`), as a dict.
    fn views<'py>(slf: Bound<'py, Self>) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        let py = slf.py();
        let d = pyo3::types::PyDict::new(py);
        let this = slf.borrow();
        let n = this.venv.len();
        let owner = || slf.clone().into_any();
        // SAFETY (every view below): the buffers belong to `slf`'s batch and record vectors,
        // which are never reallocated (their lengths are fixed at construction, `reset` and
        // `step` write in place); each view holds `slf` as its base object, so the memory
        // outlives it. The views are made read-only.
        let fix = |a: Bound<'py, PyAny>| -> PyResult<Bound<'py, PyAny>> {
            a.call_method1("setflags", (false,))?;
            Ok(a)
        };
        let obs = ArrayView2::from_shape((n, OBS_DIM), this.venv.obs()).expect("N × obs_dim");
        let fobs =
            ArrayView2::from_shape((n, OBS_DIM), this.venv.final_obs()).expect("N × obs_dim");
        unsafe {
            d.set_item(
                "obs",
                fix(PyArray2::borrow_from_array(&obs, owner()).into_any())?,
            )?;
            d.set_item(
                "final_obs",
                fix(PyArray2::borrow_from_array(&fobs, owner()).into_any())?,
            )?;
        }
        let steps: &[Step] = this.venv.steps();
        let st = std::mem::size_of::<Step>();
        let base = steps.as_ptr() as *const u8;
        let rec = this.records.as_ptr() as *const u8;
        let rs = std::mem::size_of::<Record>();
        unsafe {
            let reward = ArrayView1::from_shape_ptr(
                (n,).strides((st / 8,)),
                base.add(std::mem::offset_of!(Step, reward)) as *const f64,
            );
            let term = ArrayView1::from_shape_ptr(
                (n,).strides((st,)),
                base.add(std::mem::offset_of!(Step, terminated)) as *const bool,
            );
            let trunc = ArrayView1::from_shape_ptr(
                (n,).strides((st,)),
                base.add(std::mem::offset_of!(Step, truncated)) as *const bool,
            );
            let terms = ArrayView2::from_shape_ptr(
                (n, NUM_TERMS).strides((rs / 8, 1)),
                rec.add(std::mem::offset_of!(Record, terms)) as *const f64,
            );
            let dev = ArrayView1::from_shape_ptr(
                (n,).strides((rs / 8,)),
                rec.add(std::mem::offset_of!(Record, deviation_m)) as *const f64,
            );
            let wp = ArrayView1::from_shape_ptr(
                (n,).strides((rs / 4,)),
                rec.add(std::mem::offset_of!(Record, waypoints)) as *const u32,
            );
            let ending = ArrayView1::from_shape_ptr(
                (n,).strides((rs,)),
                rec.add(std::mem::offset_of!(Record, ending)),
            );
            let ended = ArrayView1::from_shape_ptr(
                (n,).strides((rs,)),
                rec.add(std::mem::offset_of!(Record, ended)) as *const bool,
            );
            d.set_item(
                "reward",
                fix(PyArray1::borrow_from_array(&reward, owner()).into_any())?,
            )?;
            d.set_item(
                "terminated",
                fix(PyArray1::borrow_from_array(&term, owner()).into_any())?,
            )?;
            d.set_item(
                "truncated",
                fix(PyArray1::borrow_from_array(&trunc, owner()).into_any())?,
            )?;
            d.set_item(
                "terms",
                fix(PyArray2::borrow_from_array(&terms, owner()).into_any())?,
            )?;
            d.set_item(
                "deviation_m",
                fix(PyArray1::borrow_from_array(&dev, owner()).into_any())?,
            )?;
            d.set_item(
                "waypoints",
                fix(PyArray1::borrow_from_array(&wp, owner()).into_any())?,
            )?;
            d.set_item(
                "ending",
                fix(PyArray1::borrow_from_array(&ending, owner()).into_any())?,
            )?;
            d.set_item(
                "ended",
                fix(PyArray1::borrow_from_array(&ended, owner()).into_any())?,
            )?;
        }
        Ok(d)
    }

    /// The spec's content hash.
    #[getter]
    fn spec_hash(&self) -> String {
        self.env.spec().hash()
    }

    /// Time limit, control steps (`env.episode_steps`).
    #[getter]
    fn episode_steps(&self) -> u32 {
        self.env.spec().env.episode_steps
    }
}

/// The module: the two classes and the constants the Python package builds on.
#[pymodule]
fn _ductbench(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // A duct that cannot be drawn unwinds to `catch_duct_failure`: no panic message for it.
    ductbench::flight::quiet_duct_failures();
    m.add_class::<Duct>()?;
    m.add_class::<DuctBatch>()?;
    m.add("OBS_DIM", OBS_DIM)?;
    m.add("ACT_DIM", ACT_DIM)?;
    m.add("TERM_NAMES", TERM_NAMES.to_vec())?;
    m.add("ENDINGS", ENDINGS.to_vec())?;
    m.add("CRATE_VERSION", ductbench::base::io::CRATE_VERSION)?;
    Ok(())
}
