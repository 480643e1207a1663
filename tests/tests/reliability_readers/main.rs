//! Readers never drop a frame silently, generated: a native sequence whose frame files are
//! links to `/dev/zero`, dangling links, FIFOs or missing flow between frames. `tcod check`
//! must exit 1 naming the file and what is wrong with it (a special file is called that, not
//! missing), and leave the sequence as it was.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;

use tcod_e2e::{copy_dir, synth_sequence, tcod_binary};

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
    tcod_e2e::run_cases(
        "frame-file",
        &frame_files::cases(),
        |case| &case.name,
        run_case,
    );
}
