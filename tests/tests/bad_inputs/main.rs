//! Bad inputs, generated: every command fed broken files (truncated, garbage, wrong types and
//! shapes, special files, absurd headers), absurd arguments and aliased or conflicting outputs.
//! For each case: the exit status, that stderr names the culprit (file or argument), that no
//! input file changed, and that nothing panicked.
//!
//! One tiny synthetic sequence and one random-weight bundle are made once per test binary; every
//! case works on its own copy in a temporary folder.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use tcod_e2e::{copy_dir, run_ok, snapshot, tcod_binary};

mod arguments;
mod models;
mod outputs;
mod sequence_files;
mod silent_data;

/// The shared inputs: a 4-frame 32x24 sequence (npy depth, gt, flow, dynamic) and a bundle.
struct Fixture {
    _dir: tempfile::TempDir,
    sequence: PathBuf,
    bundle: PathBuf,
}

const FRAMES: usize = 4;
const WIDTH: usize = 32;
const HEIGHT: usize = 24;

fn fixture() -> &'static Fixture {
    static FIXTURE: OnceLock<Fixture> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let synth = dir.path().join("synth");
        let size = format!("{WIDTH}x{HEIGHT}");
        let frames = FRAMES.to_string();
        let out = synth.to_str().unwrap();
        run_ok(&[
            "synth",
            "--out",
            out,
            "--sequences",
            "1",
            "--frames",
            &frames,
            "--size",
            &size,
            "--seed",
            "3",
            "--samples",
            "1",
        ]);
        let bundle = dir.path().join("bundle");
        run_ok(&["export", "--random-init", "--out", bundle.to_str().unwrap()]);
        Fixture {
            sequence: synth.join("quickstart_0000"),
            bundle,
            _dir: dir,
        }
    })
}

/// One bad input: the command line (`{seq}`, `{bundle}`, `{dir}` are replaced by the case's
/// copies and folder), the exit status it must give and a text stderr must hold.
struct Case {
    name: String,
    args: Vec<String>,
    code: i32,
    culprit: String,
    /// Changes the case's copies before the run.
    setup: Box<dyn Fn(&CaseDirs) + Send + Sync>,
}

/// A case's own folder with its copies of the fixture.
struct CaseDirs {
    root: PathBuf,
    seq: PathBuf,
    bundle: PathBuf,
}

impl CaseDirs {
    fn depth(&self, frame: usize) -> PathBuf {
        self.seq.join(format!("depth/{frame:06}.npy"))
    }
    fn file(&self, folder: &str, frame: usize, extension: &str) -> PathBuf {
        self.seq.join(format!("{folder}/{frame:06}.{extension}"))
    }
}

fn case(
    name: impl Into<String>,
    args: &[&str],
    code: i32,
    culprit: &str,
    setup: impl Fn(&CaseDirs) + Send + Sync + 'static,
) -> Case {
    Case {
        name: name.into(),
        args: args.iter().map(|a| a.to_string()).collect(),
        code,
        culprit: culprit.to_string(),
        setup: Box::new(setup),
    }
}

/// Runs the cases (on two threads) and fails with every case that misbehaved.
fn run_cases(cases: Vec<Case>) {
    let fixture = fixture();
    tcod_e2e::run_cases(
        "bad-input",
        &cases,
        |case| &case.name,
        |case| run_case(case, fixture),
    );
}

fn run_case(case: &Case, fixture: &Fixture) -> Result<(), String> {
    let dir = tempfile::tempdir().unwrap();
    let dirs = CaseDirs {
        root: dir.path().to_path_buf(),
        seq: dir.path().join("seq"),
        bundle: dir.path().join("bundle"),
    };
    copy_dir(&fixture.sequence, &dirs.seq);
    copy_dir(&fixture.bundle, &dirs.bundle);
    (case.setup)(&dirs);
    let before = snapshot(&dirs.root);
    let args: Vec<String> = case
        .args
        .iter()
        .map(|a| {
            a.replace("{seq}", dirs.seq.to_str().unwrap())
                .replace("{bundle}", dirs.bundle.to_str().unwrap())
                .replace("{dir}", dirs.root.to_str().unwrap())
        })
        .collect();
    let output = std::process::Command::new(tcod_binary())
        .args(&args)
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    let code = output.status.code();
    if stderr.contains("panicked") || matches!(code, Some(101) | Some(134) | None) {
        return Err(format!("crashed ({code:?}): {stderr}"));
    }
    if code != Some(case.code) {
        return Err(format!(
            "exit {code:?}, expected {}; stderr: {stderr}",
            case.code
        ));
    }
    let culprit = case
        .culprit
        .replace("{seq}", dirs.seq.to_str().unwrap())
        .replace("{dir}", dirs.root.to_str().unwrap());
    if !stderr.contains(&culprit) {
        return Err(format!("stderr does not name `{culprit}`: {stderr}"));
    }
    // Inputs unchanged: every file that was there is still there with the same bytes (new
    // files may appear only for a run that succeeded).
    let after = snapshot(&dirs.root);
    for (path, hash) in &before {
        if after.get(path) != Some(hash) {
            return Err(format!("{} changed or vanished", path.display()));
        }
    }
    if code != Some(0) {
        if let Some(new) = after.keys().find(|p| !before.contains_key(*p)) {
            return Err(format!("a failed run left {}", new.display()));
        }
    }
    Ok(())
}

// ---- building bad files -------------------------------------------------------------------------

fn write(path: &Path, bytes: &[u8]) {
    std::fs::write(path, bytes).unwrap();
}

fn truncate(path: &Path, fraction: f64) {
    let bytes = std::fs::read(path).unwrap();
    let keep = ((bytes.len() as f64) * fraction) as usize;
    write(path, &bytes[..keep]);
}

fn replace_with_fifo(path: &Path) {
    std::fs::remove_file(path).unwrap();
    let status = std::process::Command::new("mkfifo")
        .arg(path)
        .status()
        .unwrap();
    assert!(status.success());
}

fn replace_with_dir(path: &Path) {
    std::fs::remove_file(path).unwrap();
    std::fs::create_dir(path).unwrap();
}

fn replace_with_link(path: &Path, target: &str) {
    std::fs::remove_file(path).unwrap();
    std::os::unix::fs::symlink(target, path).unwrap();
}

/// A NumPy file with the given header dictionary and data.
fn npy(descr: &str, shape: &str, data: &[u8]) -> Vec<u8> {
    let mut header =
        format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': ({shape}), }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(data);
    out
}

fn f32_frame(value: f32) -> Vec<u8> {
    npy(
        "<f4",
        &format!("{HEIGHT}, {WIDTH}"),
        &value.to_le_bytes().repeat(WIDTH * HEIGHT),
    )
}

/// The JSON header and the data of a safetensors file.
fn read_safetensors(path: &Path) -> (serde_json::Map<String, serde_json::Value>, Vec<u8>) {
    let bytes = std::fs::read(path).unwrap();
    let length = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header = serde_json::from_slice(&bytes[8..8 + length]).unwrap();
    (header, bytes[8 + length..].to_vec())
}

fn write_safetensors(
    path: &Path,
    header: &serde_json::Map<String, serde_json::Value>,
    data: &[u8],
) {
    let text = serde_json::to_string(header).unwrap();
    let mut bytes = (text.len() as u64).to_le_bytes().to_vec();
    bytes.extend_from_slice(text.as_bytes());
    bytes.extend_from_slice(data);
    write(path, &bytes);
}

/// The first tensor entry of a safetensors header (not `__metadata__`).
fn first_tensor(header: &serde_json::Map<String, serde_json::Value>) -> String {
    header
        .keys()
        .find(|k| *k != "__metadata__")
        .unwrap()
        .clone()
}

/// The first convolution kernel (a tensor of rank 4) of a safetensors header.
fn first_weight(header: &serde_json::Map<String, serde_json::Value>) -> String {
    header
        .iter()
        .find(|(_, v)| v["shape"].as_array().is_some_and(|s| s.len() == 4))
        .unwrap()
        .0
        .clone()
}

/// Sets the first value of the first tensor to `value`.
fn poison_weights(path: &Path, value: f32) {
    let (header, mut data) = read_safetensors(path);
    let key = first_tensor(&header);
    let start = header[&key]["data_offsets"][0].as_u64().unwrap() as usize;
    data[start..start + 4].copy_from_slice(&value.to_le_bytes());
    write_safetensors(path, &header, &data);
}

fn edit_header(path: &Path, edit: impl Fn(&mut serde_json::Map<String, serde_json::Value>)) {
    let (mut header, data) = read_safetensors(path);
    edit(&mut header);
    write_safetensors(path, &header, &data);
}

fn edit_json(path: &Path, edit: impl Fn(&mut serde_json::Value)) {
    let mut value: serde_json::Value =
        serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    edit(&mut value);
    write(path, serde_json::to_string(&value).unwrap().as_bytes());
}

/// Forward-pass input tensors (temporal) of the given size, all values `value`.
fn forward_inputs(path: &Path, height: usize, width: usize, value: f32) {
    let mut header = serde_json::Map::new();
    let mut data = Vec::new();
    for (name, channels) in [
        ("obv_depth", 1),
        ("obv_rgb", 3),
        ("prior_depth", 1),
        ("prior_rgb", 3),
    ] {
        let count = channels * height * width;
        let start = data.len();
        data.extend(value.to_le_bytes().repeat(count));
        header.insert(
            name.to_string(),
            serde_json::json!({"dtype": "F32", "shape": [1, channels, height, width],
                               "data_offsets": [start, data.len()]}),
        );
    }
    write_safetensors(path, &header, &data);
}

/// One way to break a file: its name and the change.
type Breaker = (&'static str, fn(&Path));

/// Ways to break one file (the error must name the file).
fn file_breakers() -> Vec<Breaker> {
    vec![
        ("empty", |p| write(p, b"")),
        ("cut to 10%", |p| truncate(p, 0.1)),
        ("cut to 90%", |p| truncate(p, 0.9)),
        ("garbage", |p| write(p, &[0x5a; 300])),
        ("a FIFO", replace_with_fifo),
        ("a directory", replace_with_dir),
        ("/dev/zero", |p| replace_with_link(p, "/dev/zero")),
        ("missing", |p| std::fs::remove_file(p).unwrap()),
    ]
}

/// Commands that read a whole sequence, with `{seq}` for it.
fn sequence_commands() -> Vec<(&'static str, Vec<&'static str>)> {
    vec![
        ("check", vec!["check", "{seq}"]),
        (
            "infer",
            vec![
                "infer",
                "--input",
                "{seq}",
                "--model",
                "{bundle}",
                "--output",
                "{dir}/out",
            ],
        ),
        ("eval", vec!["eval", "--sequence", "{seq}"]),
    ]
}
