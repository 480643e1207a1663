//! Helpers shared by the end-to-end tests: where the `tcod` binary and `../shared` are.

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
