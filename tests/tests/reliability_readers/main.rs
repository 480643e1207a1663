//! Readers never drop a frame silently, generated: a native sequence whose frame files are
//! links to `/dev/zero`, dangling links, FIFOs or missing flow between frames. `tcod check`
//! must exit 1 naming the file and what is wrong with it (a special file is called that, not
//! missing), and leave the sequence as it was.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;

use tcod_e2e::{synth_sequence, tcod_binary};

mod colmap_convert;
mod frame_files;
mod literal_paths;
mod prediction_formats;

/// A 3-frame 64x48 sequence with depth, gt and flow, made once.
fn sequence() -> &'static Path {
    static FIXTURE: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &FIXTURE
        .get_or_init(|| {
            let dir = tempfile::tempdir().unwrap();
            let sequence = synth_sequence(dir.path(), 3, "64x48", 9);
            (dir, sequence)
        })
        .1
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// One case: what it does to the copy, the file stderr must name and the words it must say.
struct Case {
    name: String,
    break_it: Box<dyn Fn(&Path) -> PathBuf + Send + Sync>,
    says: &'static str,
}

fn run_case(case: &Case) -> Result<(), String> {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    copy_dir(sequence(), &seq);
    let culprit = (case.break_it)(&seq);
    let output = Command::new(tcod_binary())
        .args(["check", seq.to_str().unwrap()])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    if stderr.contains("panicked") || output.status.code() != Some(1) {
        return Err(format!("exit {:?}: {stderr}", output.status.code()));
    }
    let name = culprit.file_name().unwrap().to_string_lossy();
    if !stderr.contains(name.as_ref()) || !stderr.contains(case.says) {
        return Err(format!("does not name {name} as {:?}: {stderr}", case.says));
    }
    if std::fs::symlink_metadata(&culprit).is_err() && case.says != "missing" {
        return Err("the culprit was removed".into());
    }
    Ok(())
}

#[test]
fn broken_frame_files_are_errors_naming_the_file() {
    let cases = frame_files::cases();
    let count = cases.len();
    let failures: Vec<String> = cases
        .iter()
        .filter_map(|case| run_case(case).err().map(|e| format!("{}: {e}", case.name)))
        .collect();
    assert!(
        failures.is_empty(),
        "{} of {count} cases failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
    eprintln!("{count} cases passed");
}
