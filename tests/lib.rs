//! Helpers shared by the end-to-end tests: where the `tcod` binary and `../shared` are, running
//! it, the synth → export set-up most tests start from, and reading what it writes.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `tcod` binary of this build. `cargo test --workspace` builds it because `tcod-cli` has
/// integration tests of its own; it lies next to the test executable's `deps/` folder.
/// `TCOD_BIN` overrides the location.
pub fn tcod_binary() -> PathBuf {
    if let Some(path) = std::env::var_os("TCOD_BIN") {
        return PathBuf::from(path);
    }
    let exe = std::env::current_exe().expect("the test executable has a path");
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("test executables live in target/<profile>/deps");
    let bin = profile_dir.join(format!("tcod{}", std::env::consts::EXE_SUFFIX));
    assert!(
        bin.exists(),
        "{} not found: run the tests with `cargo test --workspace` so the binary is built, or set TCOD_BIN",
        bin.display()
    );
    bin
}

/// Runs `tcod` with the given arguments and returns its output.
pub fn tcod(args: &[&str]) -> Output {
    Command::new(tcod_binary())
        .args(args)
        .output()
        .expect("the tcod binary starts")
}

/// `../shared` beside the repository, when this checkout has it.
pub fn shared_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared");
    dir.is_dir().then(|| dir.canonicalize().unwrap_or(dir))
}

/// Runs `tcod` and returns its whole output, failing the test with its messages when it does
/// not exit 0.
pub fn run_ok_output(args: &[&str]) -> Output {
    let output = tcod(args);
    assert!(
        output.status.success(),
        "tcod {args:?} failed ({}):\n{}\n{}",
        output.status,
        String::from_utf8_lossy(&output.stderr),
        String::from_utf8_lossy(&output.stdout)
    );
    output
}

/// Runs `tcod`, which must exit 0, and returns its standard output.
pub fn run_ok(args: &[&str]) -> String {
    String::from_utf8_lossy(&run_ok_output(args).stdout).into_owned()
}

/// `tcod synth` of one quickstart sequence of `frames` frames at `size` (`WxH`) from `seed`
/// under `root/syn`; returns the sequence's folder.
pub fn synth_sequence(root: &Path, frames: usize, size: &str, seed: u64) -> PathBuf {
    let out = root.join("syn");
    run_ok(&[
        "synth",
        "--out",
        path_str(&out),
        "--sequences",
        "1",
        "--frames",
        &frames.to_string(),
        "--size",
        size,
        "--seed",
        &seed.to_string(),
    ]);
    out.join("quickstart_0000")
}

/// `tcod export --random-init` into `root/bundle`: a bundle of untrained networks; returns it.
pub fn random_bundle(root: &Path) -> PathBuf {
    let bundle = root.join("bundle");
    run_ok(&["export", "--random-init", "--out", path_str(&bundle)]);
    bundle
}

/// A path as the `&str` an argument list needs (test paths are UTF-8).
pub fn path_str(path: &Path) -> &str {
    path.to_str().expect("test paths are UTF-8")
}

/// The values of a little-endian float32 `.npy` in C order (version 1 or 2 header), as tcod
/// writes depth.
pub fn read_npy_f32(path: &Path) -> Vec<f32> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(
        &bytes[..6],
        b"\x93NUMPY",
        "{}: not an npy file",
        path.display()
    );
    let (header_length, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        _ => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
    };
    let header = String::from_utf8_lossy(&bytes[start..start + header_length]);
    assert!(
        header.contains("'descr': '<f4'") && header.contains("'fortran_order': False"),
        "{}: {header}",
        path.display()
    );
    bytes[start + header_length..]
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

/// Copies the folder `from` to `to`, recursively (regular files and folders).
pub fn copy_dir(from: &Path, to: &Path) {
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

/// Runs the generated cases of a harness on two threads (each case in its own folders, so they
/// cannot meet) and fails naming every case whose `run` returned `Err`; `what` names the kind
/// of case in the printed count.
pub fn run_cases<C: Sync>(
    what: &str,
    cases: &[C],
    name: impl Fn(&C) -> &str + Sync,
    run: impl Fn(&C) -> Result<(), String> + Sync,
) {
    let start = std::time::Instant::now();
    let failures = std::sync::Mutex::new(Vec::new());
    let next = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for _ in 0..2 {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                let Some(case) = cases.get(i) else { break };
                if let Err(problem) = run(case) {
                    let entry = format!("{}: {problem}", name(case));
                    failures.lock().unwrap().push(entry);
                }
            });
        }
    });
    let failures = failures.into_inner().unwrap();
    eprintln!(
        "{} {what} cases in {:.1} s",
        cases.len(),
        start.elapsed().as_secs_f64()
    );
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

/// A hash of every file under `root`, by path, so a test can tell that nothing was changed, added
/// or lost (regular files by content, others by kind and target).
pub fn snapshot(root: &Path) -> std::collections::BTreeMap<PathBuf, u64> {
    use std::hash::{Hash, Hasher};
    let mut out = std::collections::BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(path) = stack.pop() {
        let Ok(meta) = std::fs::symlink_metadata(&path) else {
            continue;
        };
        let mut hasher = std::collections::hash_map::DefaultHasher::new();
        if meta.is_dir() {
            for entry in std::fs::read_dir(&path).unwrap() {
                stack.push(entry.unwrap().path());
            }
            "dir".hash(&mut hasher);
        } else if meta.file_type().is_symlink() {
            std::fs::read_link(&path).unwrap().hash(&mut hasher);
        } else if meta.is_file() {
            std::fs::read(&path).unwrap().hash(&mut hasher);
        } else {
            "special".hash(&mut hasher);
        }
        out.insert(path, hasher.finish());
    }
    out
}
