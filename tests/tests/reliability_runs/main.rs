//! A run folder is the record of a training, generated case by case: checkpoints damaged in
//! every file (truncations and byte flips), resumes with other inputs than the run's record,
//! `--devices` budgets, finished runs and `--force`, outputs inside inputs, recipe numbers out
//! of bounds, and the messages of bad setups. For each case: the exit status, that the message
//! names its subject, that nothing panicked, and that nothing was lost or mixed (a refused
//! command leaves every file as it was; a resumed run gives the losses of the uninterrupted
//! one).
//!
//! A few finished runs are made once per test binary (Θ twice with different seeds, Φ on the
//! first, a tiny native sequence); every case works on its own copies in a temporary folder.

use std::collections::BTreeMap;
use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Instant;

use tcod_e2e::{copy_dir, path_str, run_ok, snapshot, tcod_binary};

mod bounds;
mod checkpoints;
mod devices;
mod folders;
mod resumes;

/// The shared runs, made once.
struct Fixture {
    _dir: tempfile::TempDir,
    /// Θ, 3 steps of one sample, a checkpoint every step (rounds 2 and 3 kept).
    theta: PathBuf,
    /// Θ with another seed: other weights.
    other_theta: PathBuf,
    /// Φ on d_f of `theta`, as `theta`.
    phi: PathBuf,
    /// A native sequence of 4 frames and one of 5.
    sequence: PathBuf,
    longer_sequence: PathBuf,
}

const STEPS: usize = 3;

fn fixture() -> &'static Fixture {
    static FIXTURE: OnceLock<Fixture> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        let theta = root.join("theta");
        train_ok(root, "temporal", &[], &theta, &[]);
        let other_theta = root.join("other-theta");
        train_ok(root, "temporal", &[("seed", "1")], &other_theta, &[]);
        let phi = root.join("phi");
        train_ok(
            root,
            "spatial",
            &[],
            &phi,
            &["--temporal", path_str(&theta)],
        );
        let synth = |name: &str, frames: &str| {
            let out = root.join(name);
            run_ok(&[
                "synth",
                "--out",
                path_str(&out),
                "--sequences",
                "1",
                "--frames",
                frames,
                "--size",
                "48x32",
                "--seed",
                "5",
            ]);
            out.join("quickstart_0000")
        };
        Fixture {
            sequence: synth("synth4", "4"),
            longer_sequence: synth("synth5", "5"),
            theta,
            other_theta,
            phi,
            _dir: dir,
        }
    })
}

// ---- recipes ------------------------------------------------------------------------------------

/// The tiny recipe's keys by section, each replaceable by a dotted key in `edits` (an empty
/// value removes the key).
fn recipe_text(network: &str, edits: &[(&str, &str)]) -> String {
    let mut sections: Vec<(&str, Vec<(String, String)>)> = vec![
        (
            "",
            vec![
                ("network".into(), format!("\"{network}\"")),
                ("stage".into(), "\"pretrain\"".into()),
                ("learning_rate".into(), "1e-3".into()),
                ("batch_size".into(), "1".into()),
                ("crop".into(), "[32, 48]".into()),
                ("epochs".into(), "1".into()),
                ("steps".into(), STEPS.to_string()),
                ("checkpoint_every".into(), "1".into()),
                ("seed".into(), "0".into()),
            ],
        ),
        (
            "temporal_loss",
            vec![
                ("l1".into(), "10.0".into()),
                ("bce".into(), "0.1".into()),
                ("gradient".into(), "0.05".into()),
                ("vgg".into(), "0.0".into()),
            ],
        ),
        (
            "data",
            vec![
                ("workers".into(), "1".into()),
                ("phi_input".into(), "\"fused\"".into()),
            ],
        ),
        (
            "data.synthetic",
            vec![
                ("preset".into(), "\"quickstart\"".into()),
                ("sequences".into(), "1".into()),
                ("validation_sequences".into(), "1".into()),
                ("frames".into(), "3".into()),
                ("width".into(), "48".into()),
                ("height".into(), "32".into()),
            ],
        ),
    ];
    for (key, value) in edits {
        let (section, name) = match key.rsplit_once('.') {
            Some((section, name)) => (section, name),
            None => ("", *key),
        };
        if section == "data" && name == "synthetic" && value.is_empty() {
            sections.retain(|(s, _)| *s != "data.synthetic");
            continue;
        }
        let Some((_, keys)) = sections.iter_mut().find(|(s, _)| *s == section) else {
            panic!("no section {section} in the tiny recipe");
        };
        keys.retain(|(k, _)| k != name);
        if !value.is_empty() {
            keys.push((name.to_string(), value.to_string()));
        }
    }
    let mut text = String::new();
    for (section, keys) in sections {
        if !section.is_empty() {
            text.push_str(&format!("\n[{section}]\n"));
        }
        for (key, value) in keys {
            text.push_str(&format!("{key} = {value}\n"));
        }
    }
    text
}

/// Writes the recipe into `dir` under a name of its own.
fn write_recipe(dir: &Path, network: &str, edits: &[(&str, &str)]) -> PathBuf {
    let text = recipe_text(network, edits);
    let mut hasher = std::collections::hash_map::DefaultHasher::new();
    text.hash(&mut hasher);
    let path = dir.join(format!("{network}-{:016x}.toml", hasher.finish()));
    std::fs::write(&path, text).unwrap();
    path
}

fn train_ok(dir: &Path, network: &str, edits: &[(&str, &str)], out: &Path, extra: &[&str]) {
    let recipe = write_recipe(dir, network, edits);
    let mut args = vec![
        "train",
        network,
        "--config",
        path_str(&recipe),
        "--out",
        path_str(out),
    ];
    args.extend_from_slice(extra);
    run_ok(&args);
}

// ---- running and judging ------------------------------------------------------------------------

/// What a command did.
struct Outcome {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

impl Outcome {
    fn text(&self) -> String {
        format!(
            "exit {:?}\nstderr: {}\nstdout: {}",
            self.code,
            self.stderr,
            self.stdout
                .lines()
                .rev()
                .take(4)
                .collect::<Vec<_>>()
                .join(" | ")
        )
    }
}

fn tcod(args: &[&str]) -> Outcome {
    let output = std::process::Command::new(tcod_binary())
        .args(args)
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    Outcome {
        code: output.status.code(),
        stdout: String::from_utf8_lossy(&output.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&output.stderr).into_owned(),
    }
}

/// `tcod train NETWORK --config RECIPE --out OUT EXTRA…`.
fn train(network: &str, recipe: &Path, out: &Path, extra: &[&str]) -> Outcome {
    let mut args = vec![
        "train",
        network,
        "--config",
        path_str(recipe),
        "--out",
        path_str(out),
    ];
    args.extend_from_slice(extra);
    tcod(&args)
}

/// The exit status is `code`, nothing panicked, and stderr (or, for a success, stdout and
/// stderr) holds every one of `subjects`.
fn expect(outcome: &Outcome, code: i32, subjects: &[&str]) -> Result<(), String> {
    if outcome.stderr.contains("panicked") || matches!(outcome.code, Some(101) | Some(134) | None) {
        return Err(format!("crashed: {}", outcome.text()));
    }
    if outcome.code != Some(code) {
        return Err(format!("expected exit {code}: {}", outcome.text()));
    }
    let said = if code == 0 {
        format!("{}{}", outcome.stdout, outcome.stderr)
    } else {
        outcome.stderr.clone()
    };
    for subject in subjects {
        if !said.contains(subject) {
            return Err(format!("does not name `{subject}`: {}", outcome.text()));
        }
    }
    Ok(())
}

/// Every file of `before` is still there with the same bytes, and no file was added.
fn unchanged(before: &BTreeMap<PathBuf, u64>, root: &Path) -> Result<(), String> {
    let after = snapshot(root);
    for (path, hash) in before {
        if after.get(path) != Some(hash) {
            return Err(format!("{} changed or vanished", path.display()));
        }
    }
    if let Some(new) = after.keys().find(|p| !before.contains_key(*p)) {
        return Err(format!("a refused command left {}", new.display()));
    }
    Ok(())
}

/// The `(step, loss)` of every step line of a run's log.
fn losses(run: &Path) -> Vec<(u64, f64)> {
    std::fs::read_to_string(run.join("log.jsonl"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v.get("loss").is_some())
        .map(|v| {
            (
                v["step"].as_u64().unwrap_or(0),
                v["loss"].as_f64().unwrap_or(f64::NAN),
            )
        })
        .collect()
}

/// The log of `run` holds steps 1..=`steps` once each, with finite losses equal to `expected`'s
/// where given.
fn log_matches(run: &Path, steps: usize, expected: Option<&Path>) -> Result<(), String> {
    let got = losses(run);
    let numbers: Vec<u64> = got.iter().map(|(s, _)| *s).collect();
    if numbers != (1..=steps as u64).collect::<Vec<_>>() {
        return Err(format!("log steps {numbers:?}, expected 1..={steps}"));
    }
    if let Some((step, loss)) = got.iter().find(|(_, l)| !l.is_finite()) {
        return Err(format!("step {step} logged loss {loss}"));
    }
    if let Some(expected) = expected {
        for ((step, a), (_, b)) in got.iter().zip(losses(expected)) {
            if (a - b).abs() > 1e-6 * b.abs().max(1.0) {
                return Err(format!(
                    "step {step}: loss {a}, the uninterrupted run's {b}"
                ));
            }
        }
    }
    Ok(())
}

/// A copy of a finished run in `dir` as a run interrupted after its last checkpoint: without
/// final/.
fn interrupted_copy(run: &Path, dir: &Path, name: &str) -> PathBuf {
    let copy = dir.join(name);
    copy_dir(run, &copy);
    std::fs::remove_dir_all(copy.join("final")).unwrap();
    copy
}

/// What a case does in its own folder: `Err` says what went wrong.
type CaseRun = Box<dyn Fn(&Path) -> Result<(), String> + Send + Sync>;

/// One case: a name and what it does.
struct Case {
    name: String,
    run: CaseRun,
}

fn case(
    name: impl Into<String>,
    run: impl Fn(&Path) -> Result<(), String> + Send + Sync + 'static,
) -> Case {
    Case {
        name: name.into(),
        run: Box::new(run),
    }
}

/// Runs the cases on two threads and fails with every case that misbehaved.
fn run_cases(cases: Vec<Case>) {
    fixture();
    tcod_e2e::run_cases(
        "run-folder",
        &cases,
        |case| &case.name,
        |case| {
            let dir = tempfile::tempdir().unwrap();
            (case.run)(dir.path())
        },
    );
}
