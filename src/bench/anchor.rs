//! The Python anchors of `../shared/anchors/` (what a user's PyTorch / numpy /
//! dtaidistance stack does), run from `dqaas bench --python PATH` on one thread in the
//! same run as our figures, so both come from the same machine and moment.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The anchor script of the chase environment in numpy.
pub const ENV_SCRIPT: &str = "ref_env.py";
/// The anchor script of DTW in dtaidistance.
pub const DTW_SCRIPT: &str = "ref_dtw.py";
/// The anchor script of the DQN update in PyTorch.
pub const UPDATE_SCRIPT: &str = "ref_update.py";
/// The anchor script of the CDS update in PyTorch.
pub const CDS_SCRIPT: &str = "ref_cds_update.py";

/// A Python interpreter and the folder of the anchor scripts.
#[derive(Clone, Debug)]
pub struct Anchors {
    python: PathBuf,
    dir: PathBuf,
}

/// The shape of one DQN update as `ref_update.py`'s `bench` takes it: `episodes` of
/// `steps` transitions, `agents`, `obs` observation values plus `actions` one-hot inputs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UpdateShape {
    /// Episodes per batch (`B`).
    pub episodes: usize,
    /// Transitions per episode (`T`).
    pub steps: usize,
    /// Learning agents.
    pub agents: usize,
    /// Observation values per agent (the input adds `actions` one-hot values).
    pub obs: usize,
    /// Actions.
    pub actions: usize,
    /// Timed repetitions.
    pub reps: usize,
}

/// One row of `ref_dtw.py`: microseconds per call.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DtwAnchor {
    /// `(n, m, d)`.
    pub shape: (usize, usize, usize),
    /// dtaidistance's C `warping_paths_fast` (full matrix).
    pub paths_c_us: f64,
    /// dtaidistance's C `distance` (no matrix kept).
    pub distance_c_us: f64,
    /// dtaidistance's pure-Python `warping_paths`.
    pub paths_py_us: f64,
}

/// One preset of `ref_cds_update.py`: milliseconds per update and per predictor
/// minibatch of 256.
#[derive(Clone, Debug, PartialEq)]
pub struct CdsAnchor {
    /// `4v8` or `2v2`.
    pub preset: String,
    /// Median milliseconds per update.
    pub update_ms: f64,
    /// Median milliseconds per predictor minibatch step.
    pub predictor_ms: f64,
}

/// Runs `ref_update.py`'s own `bench` function on the given shapes: the script without its
/// top-level `bench(...)` calls, then one call per shape.
const UPDATE_DRIVER: &str = r#"
import json, sys
path, shapes = sys.argv[1], json.loads(sys.argv[2])
sys.argv = [path, "1"]
src = "".join(l for l in open(path) if not l.startswith("bench("))
g = {"__name__": "__anchor__", "__file__": path}
exec(compile(src, path, "exec"), g)
for B, T, k, obs, A, reps in shapes:
    g["bench"](B, T, k, obs, A, reps=reps)
"#;

impl Anchors {
    /// Anchors run by `python` from the scripts in `dir`.
    pub fn new(python: impl Into<PathBuf>, dir: impl Into<PathBuf>) -> Self {
        Self {
            python: python.into(),
            dir: dir.into(),
        }
    }

    /// `Ok` when the interpreter runs and imports every module of `modules`, else why not
    /// (one line).
    pub fn check(&self, modules: &[&str]) -> Result<(), String> {
        let code = format!("import {}", modules.join(", "));
        let out = self.run(Command::new(&self.python).args(["-c", &code]))?;
        if out.status.success() {
            Ok(())
        } else {
            Err(format!(
                "{} cannot import {}: {}",
                self.python.display(),
                modules.join(", "),
                last_line(&out.stderr)
            ))
        }
    }

    /// Milliseconds per PyTorch update (1 thread) of each shape, with `ref_update.py`'s
    /// network, losses and optimiser.
    pub fn update(&self, shapes: &[UpdateShape]) -> Result<Vec<f64>, String> {
        let script = self.script(UPDATE_SCRIPT)?;
        let arg: Vec<[usize; 6]> = shapes
            .iter()
            .map(|s| [s.episodes, s.steps, s.agents, s.obs, s.actions, s.reps])
            .collect();
        let arg = serde_json::to_string(&arg).map_err(|e| e.to_string())?;
        let out = self.output(
            Command::new(&self.python)
                .args(["-c", UPDATE_DRIVER])
                .arg(&script)
                .arg(arg),
        )?;
        let ms: Vec<f64> = out
            .lines()
            .filter_map(|l| value(l, "ms_per_update"))
            .collect();
        if ms.len() == shapes.len() {
            Ok(ms)
        } else {
            Err(format!(
                "{}: expected {} `ms_per_update=` lines, got: {out}",
                script.display(),
                shapes.len()
            ))
        }
    }

    /// Every row `ref_dtw.py` prints (85 x 85 x 4, 150 x 150 x 6, 300 and 1000 steps).
    pub fn dtw(&self) -> Result<Vec<DtwAnchor>, String> {
        let script = self.script(DTW_SCRIPT)?;
        let out = self.output(Command::new(&self.python).arg(&script))?;
        let rows: Vec<DtwAnchor> = out
            .lines()
            .filter_map(|l| {
                let int = |k| value(l, k).map(|v| v as usize);
                Some(DtwAnchor {
                    shape: (int("n")?, int("m")?, int("d")?),
                    paths_c_us: value(l, "warping_paths_c_us")?,
                    distance_c_us: value(l, "distance_c_us")?,
                    paths_py_us: value(l, "warping_paths_py_us")?,
                })
            })
            .collect();
        if rows.is_empty() {
            return Err(format!("{}: no DTW rows in: {out}", script.display()));
        }
        Ok(rows)
    }

    /// numpy chase steps per second (`ref_env.py`).
    pub fn env(&self) -> Result<f64, String> {
        let script = self.script(ENV_SCRIPT)?;
        let out = self.output(Command::new(&self.python).arg(&script))?;
        out.lines()
            .find_map(|l| value(l, "python_numpy_env_steps_per_s"))
            .ok_or_else(|| format!("{}: no steps/s in: {out}", script.display()))
    }

    /// `ref_cds_update.py` on the 4v8 and 2v2 presets, 1 thread, without waiting for a
    /// quiet machine.
    pub fn cds(&self, reps: usize) -> Result<Vec<CdsAnchor>, String> {
        let script = self.script(CDS_SCRIPT)?;
        let reps = reps.to_string();
        let out = self.output(Command::new(&self.python).arg(&script).args([
            "--presets",
            "4v8",
            "2v2",
            "--threads",
            "1",
            "--no-wait",
            "--reps",
            &reps,
        ]))?;
        let mut rows: Vec<CdsAnchor> = Vec::new();
        for line in out.lines().filter(|l| l.starts_with('{')) {
            let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
                continue;
            };
            let (Some(what), Some(preset), Some(ms)) = (
                v["what"].as_str(),
                v["preset"].as_str(),
                v["median_ms"].as_f64(),
            ) else {
                continue;
            };
            let i = match rows.iter().position(|r| r.preset == preset) {
                Some(i) => i,
                None => {
                    rows.push(CdsAnchor {
                        preset: preset.into(),
                        update_ms: f64::NAN,
                        predictor_ms: f64::NAN,
                    });
                    rows.len() - 1
                }
            };
            match what {
                "update" => rows[i].update_ms = ms,
                "predictor_step_256" => rows[i].predictor_ms = ms,
                _ => {}
            }
        }
        if rows.is_empty() {
            return Err(format!("{}: no JSON rows in: {out}", script.display()));
        }
        Ok(rows)
    }

    /// The path of the anchor script `name`, or an error naming the path when it is missing.
    pub fn script(&self, name: &str) -> Result<PathBuf, String> {
        let path = self.dir.join(name);
        if path.is_file() {
            Ok(path)
        } else {
            Err(format!("no anchor script {}", path.display()))
        }
    }

    /// `cmd` run on one thread, or why the interpreter could not be started.
    fn run(&self, cmd: &mut Command) -> Result<std::process::Output, String> {
        for var in ["OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"] {
            cmd.env(var, "1");
        }
        cmd.output()
            .map_err(|e| format!("cannot run {}: {e}", self.python.display()))
    }

    /// Standard output of `cmd` run on one thread, or its error.
    fn output(&self, cmd: &mut Command) -> Result<String, String> {
        let out = self.run(cmd)?;
        if out.status.success() {
            Ok(String::from_utf8_lossy(&out.stdout).into_owned())
        } else {
            Err(last_line(&out.stderr))
        }
    }
}

/// The last line of a process's standard error (a Python traceback's message).
fn last_line(stderr: &[u8]) -> String {
    let err = String::from_utf8_lossy(stderr);
    err.lines().last().unwrap_or("failed").to_string()
}

/// The number after `key=` in a line of `key=value` fields.
fn value(line: &str, key: &str) -> Option<f64> {
    line.split_whitespace()
        .find_map(|f| f.strip_prefix(key)?.strip_prefix('='))
        .and_then(|v| v.parse().ok())
}

/// The default anchor folder: `../shared/anchors` beside the repository.
pub fn default_dir() -> &'static Path {
    Path::new("../shared/anchors")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_key_value_fields() {
        let l = "B=32 T=150 agents=2 threads=1 ms_per_update=24.61 agent_steps_per_s=1";
        assert_eq!(value(l, "ms_per_update"), Some(24.61));
        assert_eq!(value(l, "T"), Some(150.0));
        assert_eq!(value(l, "missing"), None);
    }

    #[test]
    fn a_missing_interpreter_is_a_note_not_a_panic() {
        let a = Anchors::new("/nonexistent/python", default_dir());
        assert!(a.check(&["torch"]).is_err());
    }
}
