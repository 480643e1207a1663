//! One writer per output, generated: every writer (synth, export, infer, samples) meeting an
//! output another process holds, stale staging of killed writers, long legal names, a file where
//! a folder must be, closed pipes and device indices. Each case asserts the exit status, that
//! stderr names the subject, and that nothing was lost or mixed (the output is whole, the other
//! writer's or an earlier run's untouched, no staging or lock left).
//!
//! The concurrency cases are deterministic: the test process itself holds the output's lock
//! through the library (`tcod_data::formats::OutputLock`), exactly as another tcod would, while
//! the real `tcod` process runs into it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;

use tcod_e2e::{path_str, random_bundle, synth_sequence, tcod_binary};

mod bounds;
mod devices;
mod locks;
mod names;
mod pipes;
mod staging;

/// The shared inputs: a 3-frame 64x48 sequence and a random-weight bundle.
struct Fixture {
    _dir: tempfile::TempDir,
    sequence: PathBuf,
    bundle: PathBuf,
}

fn fixture() -> &'static Fixture {
    static FIXTURE: OnceLock<Fixture> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let sequence = synth_sequence(dir.path(), 3, "64x48", 5);
        let bundle = random_bundle(dir.path());
        Fixture {
            sequence,
            bundle,
            _dir: dir,
        }
    })
}

/// A writing command, by the argument list that writes `out`.
#[derive(Clone, Copy, Debug)]
enum Writer {
    Synth,
    Export,
    Infer,
    Samples,
}

const WRITERS: [Writer; 4] = [
    Writer::Synth,
    Writer::Export,
    Writer::Infer,
    Writer::Samples,
];

impl Writer {
    fn args(self, out: &Path) -> Vec<String> {
        let f = fixture();
        let out = path_str(out).to_string();
        let seq = path_str(&f.sequence).to_string();
        let list: Vec<&str> = match self {
            Writer::Synth => vec![
                "synth",
                "--out",
                &out,
                "--sequences",
                "1",
                "--frames",
                "2",
                "--size",
                "32x24",
                "--samples",
                "1",
            ],
            Writer::Export => vec!["export", "--random-init", "--out", &out],
            Writer::Infer => vec![
                "infer",
                "--input",
                &seq,
                "--model",
                path_str(&f.bundle),
                "--output",
                &out,
                "--save",
                "npy",
            ],
            Writer::Samples => vec![
                "samples",
                "--sequence",
                &seq,
                "--count",
                "2",
                "--no-augment",
                "--out",
                &out,
            ],
        };
        list.into_iter().map(str::to_string).collect()
    }

    /// A file every complete output of this writer holds.
    fn marker(self) -> &'static str {
        match self {
            Writer::Synth => "quickstart_0000/sequence.json",
            Writer::Export => "manifest.json",
            Writer::Infer => "summary.json",
            Writer::Samples => "",
        }
    }
}

/// Runs `tcod` with `args` (stdin closed) and returns its output.
fn run(args: &[String]) -> Output {
    Command::new(tcod_binary())
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("tcod starts")
}

/// The exit code, failing on a crash.
fn code_of(output: &Output) -> Result<i32, String> {
    let stderr = String::from_utf8_lossy(&output.stderr);
    if stderr.contains("panicked") {
        return Err(format!("panicked: {stderr}"));
    }
    output
        .status
        .code()
        .ok_or_else(|| format!("killed by a signal: {stderr}"))
}

/// The names in `dir`, sorted.
fn names_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// A case's check, given a fresh folder of its own.
type Check = Box<dyn Fn(&Path) -> Result<(), String> + Send + Sync>;

/// One generated case: its name and its check.
struct Case {
    name: String,
    check: Check,
}

fn case(
    name: impl Into<String>,
    check: impl Fn(&Path) -> Result<(), String> + Send + Sync + 'static,
) -> Case {
    Case {
        name: name.into(),
        check: Box::new(check),
    }
}

/// Runs the cases on two threads and fails with every one that misbehaved.
fn run_cases(cases: Vec<Case>) {
    fixture();
    tcod_e2e::run_cases(
        "writer",
        &cases,
        |case| &case.name,
        |case| {
            let dir = tempfile::tempdir().unwrap();
            (case.check)(dir.path())
        },
    );
}

#[test]
fn concurrent_writers_meet_a_held_lock() {
    run_cases(locks::cases());
}

#[test]
fn stale_staging_of_killed_writers_is_removed_by_name() {
    run_cases(staging::cases());
}

#[test]
fn long_legal_names_and_files_in_the_way() {
    run_cases(names::cases());
}

#[test]
fn closed_pipes_end_commands_quietly() {
    run_cases(pipes::cases());
}

#[test]
fn device_indices_are_checked() {
    run_cases(devices::cases());
}

#[test]
fn sizes_and_counts_are_bounded_and_checked_against_free_memory() {
    run_cases(bounds::cases());
}
