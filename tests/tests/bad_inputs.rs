//! Bad inputs, generated: every command fed broken files (truncated, garbage, wrong types and
//! shapes, special files, absurd headers), absurd arguments and aliased or conflicting outputs.
//! For each case: the exit status, that stderr names the culprit (file or argument), that no
//! input file changed, and that nothing panicked.
//!
//! One tiny synthetic sequence and one random-weight bundle are made once per test binary; every
//! case works on its own copy in a temporary folder.

use std::collections::BTreeMap;
use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Instant;

use tcod_e2e::tcod_binary;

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

fn run_ok(args: &[&str]) {
    let output = std::process::Command::new(tcod_binary())
        .args(args)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "tcod {args:?}: {}",
        String::from_utf8_lossy(&output.stderr)
    );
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

/// A hash of every file under `root` (regular files by content, others by kind and target).
fn snapshot(root: &Path) -> BTreeMap<PathBuf, u64> {
    let mut out = BTreeMap::new();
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
    let start = Instant::now();
    let count = cases.len();
    let fixture = fixture();
    let failures = std::sync::Mutex::new(Vec::new());
    let next = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for _ in 0..2 {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                let Some(case) = cases.get(i) else { break };
                if let Err(problem) = run_case(case, fixture) {
                    failures
                        .lock()
                        .unwrap()
                        .push(format!("{}: {problem}", case.name));
                }
            });
        }
    });
    let failures = failures.into_inner().unwrap();
    eprintln!(
        "{count} bad-input cases in {:.1} s",
        start.elapsed().as_secs_f64()
    );
    assert!(
        failures.is_empty(),
        "{} of {count} cases failed:\n{}",
        failures.len(),
        failures.join("\n")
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

// ---- the cases ----------------------------------------------------------------------------------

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

#[test]
fn broken_sequence_files() {
    let mut cases = Vec::new();
    for (command, args) in sequence_commands() {
        for (how, breaker) in file_breakers() {
            cases.push(case(
                format!("{command}: sequence.json {how}"),
                &args,
                1,
                "sequence.json",
                move |d| breaker(&d.seq.join("sequence.json")),
            ));
            cases.push(case(
                format!("{command}: depth frame 2 {how}"),
                &args,
                1,
                "000002.npy",
                move |d| breaker(&d.depth(2)),
            ));
        }
        for (how, breaker) in file_breakers().into_iter().take(5) {
            cases.push(case(
                format!("{command}: rgb frame 1 {how}"),
                &args,
                1,
                "rgb/000001.png",
                move |d| breaker(&d.file("rgb", 1, "png")),
            ));
        }
    }
    // Files only some commands read.
    for (command, args) in sequence_commands() {
        if command == "infer" {
            continue;
        }
        for (how, breaker) in file_breakers().into_iter().take(4) {
            cases.push(case(
                format!("{command}: gt frame 3 {how}"),
                &args,
                1,
                "gt/000003.npy",
                move |d| breaker(&d.file("gt", 3, "npy")),
            ));
        }
    }
    for (how, breaker) in file_breakers().into_iter().take(5) {
        cases.push(case(
            format!("check: flow frame 0 {how}"),
            &["check", "{seq}"],
            1,
            "flow/000000.flo",
            move |d| breaker(&d.file("flow", 0, "flo")),
        ));
        cases.push(case(
            format!("check: dynamic mask frame 2 {how}"),
            &["check", "{seq}"],
            1,
            "dynamic/000002.png",
            move |d| breaker(&d.file("dynamic", 2, "png")),
        ));
    }
    run_cases(cases);
}

#[test]
fn wrong_contents() {
    let infer = [
        "infer",
        "--input",
        "{seq}",
        "--model",
        "{bundle}",
        "--output",
        "{dir}/out",
    ];
    let mut cases = Vec::new();
    type Edit = fn(&mut serde_json::Value);
    let json_edits: Vec<(&str, Edit, &str)> = vec![
        ("width 0", |v| v["width"] = 0.into(), "empty"),
        (
            "width 10^12",
            |v| v["width"] = 1_000_000_000_000u64.into(),
            "1000000000000x24",
        ),
        (
            "negative height",
            |v| v["height"] = (-5).into(),
            "sequence.json",
        ),
        (
            "no frames",
            |v| v["frames"] = serde_json::json!([]),
            "no frames",
        ),
        (
            "duplicate names",
            |v| v["frames"][1]["name"] = v["frames"][0]["name"].clone(),
            "duplicate",
        ),
        (
            "name with ../",
            |v| v["frames"][1]["name"] = "../x".into(),
            "frame 1",
        ),
        (
            "NaN in a pose",
            |v| v["frames"][2]["world_to_camera"][3] = "NaN".into(),
            "sequence.json",
        ),
        (
            "singular pose",
            |v| v["frames"][2]["world_to_camera"] = serde_json::json!(vec![0.0; 16]),
            "frame 2",
        ),
        (
            "fx negative",
            |v| v["intrinsics"]["fx"] = (-100.0).into(),
            "sequence.json",
        ),
        (
            "fx of 1e308",
            |v| v["intrinsics"]["fx"] = 1e308.into(),
            "field of view",
        ),
        (
            "principal point far outside",
            |v| v["intrinsics"]["cx"] = 1e6.into(),
            "principal point",
        ),
        (
            "wrong format",
            |v| v["format"] = "tcod-sequence/9".into(),
            "tcod-sequence/9",
        ),
        (
            "size differs from the files",
            |v| v["width"] = (WIDTH as u64 + 2).into(),
            "000000",
        ),
    ];
    for (command, args) in sequence_commands() {
        for (how, edit, culprit) in &json_edits {
            let edit = *edit;
            cases.push(case(
                format!("{command}: sequence.json {how}"),
                &args,
                1,
                culprit,
                move |d| edit_json(&d.seq.join("sequence.json"), edit),
            ));
        }
    }
    type Frame = fn() -> Vec<u8>;
    let depth_contents: Vec<(&str, Frame, &str)> = vec![
        (
            "int32 npy",
            || {
                npy(
                    "<i4",
                    &format!("{HEIGHT}, {WIDTH}"),
                    &[0; 4 * WIDTH * HEIGHT],
                )
            },
            "000002.npy",
        ),
        (
            "3-d npy",
            || {
                npy(
                    "<f4",
                    &format!("1, {HEIGHT}, {WIDTH}"),
                    &[0; 4 * WIDTH * HEIGHT],
                )
            },
            "000002.npy",
        ),
        ("wrong size", || npy("<f4", "4, 4", &[0; 64]), "000002.npy"),
        (
            "shape of 10^10",
            || npy("<f4", "100000, 100000", &[0; 64]),
            "000002.npy",
        ),
        (
            "fortran order",
            || {
                let mut b = f32_frame(1.0);
                let at = b.windows(5).position(|w| w == b"False").unwrap();
                b[at..at + 5].copy_from_slice(b"True ");
                b
            },
            "000002.npy",
        ),
        (
            "big-endian f8 header lies",
            || npy(">f8", &format!("{HEIGHT}, {WIDTH}"), &[0; 8]),
            "000002.npy",
        ),
    ];
    for (command, args) in sequence_commands() {
        for (how, frame, culprit) in &depth_contents {
            let frame = *frame;
            cases.push(case(
                format!("{command}: depth {how}"),
                &args,
                1,
                culprit,
                move |d| write(&d.depth(2), &frame()),
            ));
        }
    }
    // Depth values: NaN, infinity, negative and zero mean "no depth" and fuse fine; a depth of
    // 3e38 m cannot be fused into finite depth and is refused, naming the frame.
    for (value, code, culprit) in [
        (f32::NAN, 0, ""),
        (f32::INFINITY, 0, ""),
        (-2.0, 0, ""),
        (0.0, 0, ""),
        (3e38, 1, "000002"),
    ] {
        cases.push(case(
            format!("infer: depth frame 2 all {value}"),
            &infer,
            code,
            culprit,
            move |d| write(&d.depth(2), &f32_frame(value)),
        ));
    }
    // An RGB frame that is a JPEG under a .png name is named as what it is.
    cases.push(case(
        "infer: rgb is a grey image of the wrong size",
        &infer,
        1,
        "rgb/000001.png",
        |d| {
            let image = tcod_geometry::Image::<f32>::from_fn(8, 8, 3, |_, _, _| 0.5);
            tcod_data::formats::rgb::write_rgb(d.file("rgb", 1, "png"), &image).unwrap();
        },
    ));
    cases.push(case(
        "check: a JPEG saved as .png depth",
        &["check", "{seq}"],
        1,
        "JPEG",
        |d| {
            let image =
                tcod_geometry::Image::<f32>::from_fn(WIDTH, HEIGHT, 3, |x, _, _| x as f32 / 40.0);
            let jpeg = d.root.join("x.jpg");
            tcod_data::formats::rgb::write_rgb(&jpeg, &image).unwrap();
            // A sequence with png16 depth: replace frame 0's .npy by a .png holding a JPEG.
            for folder in ["depth", "gt"] {
                for i in 0..FRAMES {
                    let npy_path = d.file(folder, i, "npy");
                    let depth = tcod_data::read_depth(&npy_path).unwrap();
                    std::fs::remove_file(&npy_path).unwrap();
                    tcod_data::write_depth(d.file(folder, i, "png"), &depth).unwrap();
                }
            }
            std::fs::copy(&jpeg, d.file("depth", 1, "png")).unwrap();
            std::fs::remove_file(jpeg).unwrap();
        },
    ));
    run_cases(cases);
}

#[test]
fn broken_models() {
    let infer: Vec<&str> = vec![
        "infer",
        "--input",
        "{seq}",
        "--model",
        "{bundle}",
        "--output",
        "{dir}/out",
    ];
    let forward: Vec<&str> = vec![
        "model",
        "forward",
        "--net",
        "temporal",
        "--weights",
        "{bundle}/temporal.safetensors",
        "--input",
        "{dir}/inputs.safetensors",
        "--output",
        "{dir}/alpha.safetensors",
    ];
    let export: Vec<&str> = vec![
        "export",
        "--temporal",
        "{bundle}/temporal.safetensors",
        "--spatial",
        "{bundle}/spatial.safetensors",
        "--out",
        "{dir}/exported",
    ];
    let with_inputs = |d: &CaseDirs| forward_inputs(&d.root.join("inputs.safetensors"), 8, 8, 0.5);
    let mut cases = Vec::new();
    for (how, breaker) in file_breakers() {
        cases.push(case(
            format!("infer: manifest.json {how}"),
            &infer,
            1,
            "manifest.json",
            move |d| breaker(&d.bundle.join("manifest.json")),
        ));
        for (command, args) in [
            ("infer", &infer),
            ("forward", &forward),
            ("export", &export),
        ] {
            cases.push(case(
                format!("{command}: temporal.safetensors {how}"),
                args,
                1,
                "temporal.safetensors",
                move |d| {
                    with_inputs(d);
                    breaker(&d.bundle.join("temporal.safetensors"))
                },
            ));
        }
    }
    type Weights = fn(&Path);
    let weight_edits: Vec<(&str, Weights, &str)> = vec![
        (
            "a NaN weight",
            |p| poison_weights(p, f32::NAN),
            "non-finite",
        ),
        (
            "an infinite weight",
            |p| poison_weights(p, f32::INFINITY),
            "non-finite",
        ),
        (
            "an int32 tensor",
            |p| {
                edit_header(p, |h| {
                    let key = first_tensor(h);
                    h[&key]["dtype"] = "I32".into();
                })
            },
            "non-float",
        ),
        (
            "a state_dict wrapper",
            |p| {
                edit_header(p, |h| {
                    let keys: Vec<String> =
                        h.keys().filter(|k| *k != "__metadata__").cloned().collect();
                    for key in keys {
                        let value = h.remove(&key).unwrap();
                        h.insert(format!("state_dict.{key}"), value);
                    }
                })
            },
            "state_dict",
        ),
        (
            "a wrong shape",
            |p| {
                edit_header(p, |h| {
                    let key = first_weight(h);
                    let shape: Vec<u64> = h[&key]["shape"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|v| v.as_u64().unwrap())
                        .collect();
                    let total: u64 = shape.iter().product();
                    h[&key]["shape"] = serde_json::json!([total]);
                })
            },
            "shape",
        ),
        (
            "a header length of 2^63",
            |p| {
                let mut bytes = std::fs::read(p).unwrap();
                bytes[..8].copy_from_slice(&(1u64 << 63).to_le_bytes());
                write(p, &bytes);
            },
            "header length",
        ),
        (
            "a missing tensor",
            |p| {
                edit_header(p, |h| {
                    let key = first_weight(h);
                    let value = h.remove(&key).unwrap();
                    h.insert(format!("{key}_renamed"), value);
                })
            },
            "missing",
        ),
        (
            "the other network's weights",
            |p| {
                let spatial = p.with_file_name("spatial.safetensors");
                std::fs::copy(spatial, p).unwrap();
            },
            "temporal.safetensors",
        ),
    ];
    for (command, args) in [
        ("infer", &infer),
        ("forward", &forward),
        ("export", &export),
    ] {
        for (how, edit, culprit) in &weight_edits {
            let edit = *edit;
            cases.push(case(
                format!("{command}: temporal weights with {how}"),
                args,
                1,
                culprit,
                move |d| {
                    with_inputs(d);
                    edit(&d.bundle.join("temporal.safetensors"))
                },
            ));
        }
    }
    cases.push(case(
        "infer: manifest names a file outside the bundle",
        &infer,
        1,
        "manifest.json",
        |d| {
            edit_json(&d.bundle.join("manifest.json"), |v| {
                v["temporal"]["file"] = "../temporal.safetensors".into()
            })
        },
    ));
    cases.push(case(
        "export --half: a weight beyond f16",
        &[
            "export",
            "--half",
            "--temporal",
            "{bundle}/temporal.safetensors",
            "--spatial",
            "{bundle}/spatial.safetensors",
            "--out",
            "{dir}/half",
        ],
        1,
        "f16",
        |d| poison_weights(&d.bundle.join("temporal.safetensors"), 1e6),
    ));
    for (how, make) in [
        (
            "garbage",
            (|p: &Path| write(p, b"not a tensor file at all")) as fn(&Path),
        ),
        ("no obv_depth", |p| {
            edit_header(p, |h| {
                h.remove("obv_depth");
            })
        }),
        ("a 3-d tensor", |p| {
            edit_header(p, |h| {
                h["obv_depth"]["shape"] = serde_json::json!([1, 8, 8])
            })
        }),
        ("mismatched sizes", |p| {
            edit_header(p, |h| {
                h["obv_rgb"]["shape"] = serde_json::json!([1, 3, 4, 16])
            })
        }),
        ("a FIFO", replace_with_fifo),
    ] {
        cases.push(case(
            format!("forward: inputs with {how}"),
            &forward,
            1,
            "inputs.safetensors",
            move |d| {
                with_inputs(d);
                make(&d.root.join("inputs.safetensors"))
            },
        ));
    }
    run_cases(cases);
}

#[test]
fn absurd_arguments() {
    let mut cases = Vec::new();
    let numeric: Vec<(Vec<&str>, &str)> = vec![
        (
            vec![
                "eval",
                "--sequence",
                "{seq}",
                "--epi-row",
                "1",
                "--epi-out",
                "{dir}/epi.png",
                "--epi-rows-per-frame",
                "100000000",
            ],
            "--epi-rows-per-frame",
        ),
        (
            vec![
                "eval",
                "--sequence",
                "{seq}",
                "--epi-row",
                "1",
                "--epi-out",
                "{dir}/epi.png",
                "--epi-rows-per-frame",
                "0",
            ],
            "--epi-rows-per-frame",
        ),
        (
            vec![
                "eval",
                "--sequence",
                "{seq}",
                "--epi-row",
                "100000",
                "--epi-out",
                "{dir}/epi.png",
            ],
            "--epi-row",
        ),
        (
            vec!["eval", "--sequence", "{seq}", "--max-depth", "nan"],
            "--max-depth",
        ),
        (
            vec!["eval", "--sequence", "{seq}", "--max-depth=-1"],
            "--max-depth",
        ),
        (
            vec!["eval", "--sequence", "{seq}", "--max-depth", "inf"],
            "--max-depth",
        ),
        (vec!["check", "{seq}", "--max-error", "nan"], "--max-error"),
        (vec!["check", "{seq}", "--max-error=-0.1"], "--max-error"),
        (vec!["check", "{seq}", "--max-error", "inf"], "--max-error"),
        (
            vec!["check", "{seq}", "--min-overlap", "2"],
            "--min-overlap",
        ),
        (
            vec!["check", "{seq}", "--min-overlap", "nan"],
            "--min-overlap",
        ),
        (vec!["check", "{seq}", "--max-gap", "0"], "--max-gap"),
        (vec!["check", "{seq}", "--max-pairs", "0"], "--max-pairs"),
        (
            vec!["synth", "--out", "{dir}/s", "--frames", "0"],
            "--frames",
        ),
        (
            vec!["synth", "--out", "{dir}/s", "--samples", "0"],
            "--samples",
        ),
        (
            vec![
                "samples",
                "--sequence",
                "{seq}",
                "--count",
                "0",
                "--out",
                "{dir}/x",
            ],
            "--count",
        ),
        (
            vec![
                "samples",
                "--sequence",
                "{seq}",
                "--count",
                "1000000000000",
                "--out",
                "{dir}/x",
            ],
            "--count",
        ),
    ];
    for (args, culprit) in numeric {
        cases.push(case(args.join(" "), &args, 1, culprit, |_| {}));
    }
    // Values clap itself refuses (not numbers, out of range) are usage errors: exit 2.
    let usage: Vec<(Vec<&str>, &str)> = vec![
        (
            vec![
                "model",
                "summary",
                "--net",
                "temporal",
                "--size",
                "4294967296x4294967296",
            ],
            "--size",
        ),
        (
            vec!["model", "summary", "--net", "spatial", "--size", "0x0"],
            "--size",
        ),
        (
            vec![
                "model",
                "summary",
                "--net",
                "spatial",
                "--size",
                "1x99999999",
            ],
            "--size",
        ),
        (
            vec!["synth", "--out", "{dir}/s", "--size", "100000x100000"],
            "--size",
        ),
        (vec!["synth", "--out", "{dir}/s", "--size", "4x4"], "--size"),
        (vec!["synth", "--out", "{dir}/s", "--frames=-3"], "--frames"),
        (vec!["check", "{seq}", "--max-gap", "1e99"], "--max-gap"),
        (
            vec!["eval", "--sequence", "{seq}", "--epi-rows-per-frame=-1"],
            "--epi-rows-per-frame",
        ),
        (
            vec![
                "samples",
                "--sequence",
                "{seq}",
                "--crop",
                "0x9",
                "--out",
                "{dir}/x",
            ],
            "--crop",
        ),
    ];
    for (args, culprit) in usage {
        cases.push(case(args.join(" "), &args, 2, culprit, |_| {}));
    }
    // Fusion settings files.
    let infer_with_config = [
        "infer",
        "--input",
        "{seq}",
        "--model",
        "{bundle}",
        "--output",
        "{dir}/out",
        "--config",
        "{dir}/fusion.toml",
    ];
    let export_with_config = [
        "export",
        "--random-init",
        "--out",
        "{dir}/b2",
        "--config",
        "{dir}/fusion.toml",
    ];
    type Toml = fn(&Path);
    let tomls: Vec<(&str, Toml, &str)> = vec![
        ("garbage", |p| write(p, b"\x00\xff= = =["), "fusion.toml"),
        (
            "an unknown key",
            |p| write(p, b"no_such_setting = 3\n"),
            "no_such_setting",
        ),
        (
            "a negative value",
            |p| write(p, b"max_confidence = -1.0\n"),
            "max_confidence",
        ),
        (
            "a wrong type",
            |p| write(p, b"no_global_pc = \"yes\"\n"),
            "no_global_pc",
        ),
        (
            "/dev/zero",
            |p| std::os::unix::fs::symlink("/dev/zero", p).unwrap(),
            "fusion.toml",
        ),
        (
            "a FIFO",
            |p| {
                write(p, b"");
                replace_with_fifo(p)
            },
            "fusion.toml",
        ),
        (
            "a directory",
            |p| std::fs::create_dir(p).unwrap(),
            "fusion.toml",
        ),
    ];
    for (command, args) in [
        ("infer", &infer_with_config[..]),
        ("export", &export_with_config[..]),
    ] {
        for (how, make, culprit) in &tomls {
            let make = *make;
            cases.push(case(
                format!("{command}: --config {how}"),
                args,
                1,
                culprit,
                move |d| make(&d.root.join("fusion.toml")),
            ));
        }
    }
    run_cases(cases);
}

#[test]
fn outputs_never_replace_inputs() {
    let infer_to = |output: &'static str| -> Vec<&'static str> {
        vec![
            "infer", "--input", "{seq}", "--model", "{bundle}", "--output", output,
        ]
    };
    let mut cases = vec![
        case(
            "infer --output = the input",
            &infer_to("{seq}"),
            1,
            "--output",
            |_| {},
        ),
        case(
            "infer --output inside the input",
            &infer_to("{seq}/depth"),
            1,
            "--output",
            |_| {},
        ),
        case(
            "infer --output = the bundle",
            &infer_to("{bundle}"),
            1,
            "--output",
            |_| {},
        ),
        case(
            "infer --output holds the input",
            &infer_to("{dir}"),
            1,
            "--output",
            |_| {},
        ),
        case(
            "infer --output exists",
            &infer_to("{dir}/old"),
            1,
            "--force",
            |d| {
                std::fs::create_dir(d.root.join("old")).unwrap();
                write(&d.root.join("old/summary.json"), b"{}");
            },
        ),
        case(
            "infer --output under a file",
            &infer_to("{dir}/file/out"),
            1,
            "file",
            |d| {
                write(&d.root.join("file"), b"x");
            },
        ),
        case(
            "infer fails on frame 3: an earlier run stays whole",
            &[
                "infer",
                "--input",
                "{seq}",
                "--model",
                "{bundle}",
                "--output",
                "{dir}/old",
                "--force",
            ],
            1,
            "000003.npy",
            |d| {
                std::fs::create_dir(d.root.join("old")).unwrap();
                write(&d.root.join("old/summary.json"), b"{}");
                truncate(&d.depth(3), 0.5);
            },
        ),
        case(
            "export --out exists",
            &["export", "--random-init", "--out", "{bundle}"],
            1,
            "--force",
            |_| {},
        ),
        case(
            "export --out is a file",
            &["export", "--random-init", "--out", "{dir}/f"],
            1,
            "--out",
            |d| {
                write(&d.root.join("f"), b"x");
            },
        ),
        case(
            "export --out = its --temporal",
            &[
                "export",
                "--temporal",
                "{bundle}/temporal.safetensors",
                "--spatial",
                "{bundle}/spatial.safetensors",
                "--out",
                "{bundle}",
                "--force",
            ],
            1,
            "--out",
            |_| {},
        ),
        case(
            "import-release --out exists",
            &[
                "model",
                "import-release",
                "--temporal",
                "{dir}/t.pt",
                "--spatial",
                "{dir}/s.pt",
                "--out",
                "{bundle}",
            ],
            1,
            "--force",
            |_| {},
        ),
        case(
            "synth --out exists",
            &[
                "synth",
                "--out",
                "{dir}/seqs",
                "--frames",
                "2",
                "--size",
                "16x16",
            ],
            1,
            "--force",
            |d| {
                std::fs::create_dir(d.root.join("seqs")).unwrap();
                write(&d.root.join("seqs/keep.txt"), b"mine");
            },
        ),
        case(
            "samples --out = the sequence",
            &[
                "samples",
                "--sequence",
                "{seq}",
                "--count",
                "1",
                "--out",
                "{seq}",
            ],
            1,
            "--out",
            |_| {},
        ),
        case(
            "samples --out exists",
            &[
                "samples",
                "--sequence",
                "{seq}",
                "--count",
                "1",
                "--out",
                "{dir}/s",
            ],
            1,
            "--force",
            |d| {
                std::fs::create_dir(d.root.join("s")).unwrap();
                write(&d.root.join("s/keep.txt"), b"mine");
            },
        ),
        case(
            "eval --json-out into a missing folder",
            &[
                "eval",
                "--sequence",
                "{seq}",
                "--json-out",
                "{dir}/no/such/r.json",
            ],
            1,
            "--json-out",
            |_| {},
        ),
        case(
            "eval --json-out over a sequence file",
            &[
                "eval",
                "--sequence",
                "{seq}",
                "--json-out",
                "{seq}/sequence.json",
            ],
            1,
            "--json-out",
            |_| {},
        ),
        case(
            "eval --epi-out over a frame",
            &[
                "eval",
                "--sequence",
                "{seq}",
                "--epi-row",
                "2",
                "--epi-out",
                "{seq}/rgb/000000.png",
            ],
            1,
            "--epi-out",
            |_| {},
        ),
        case(
            "model forward --output over its input",
            &[
                "model",
                "forward",
                "--net",
                "temporal",
                "--weights",
                "{bundle}/temporal.safetensors",
                "--input",
                "{dir}/in.safetensors",
                "--output",
                "{dir}/in.safetensors",
            ],
            1,
            "--output",
            |d| forward_inputs(&d.root.join("in.safetensors"), 8, 8, 0.5),
        ),
    ];
    // Tiny frames run or are refused the same way everywhere: through the nets by edge padding.
    for (height, width) in [(1usize, 1usize), (2, 3), (1, 40)] {
        cases.push(case(
            format!("forward on {height}x{width} inputs"),
            &[
                "model",
                "forward",
                "--net",
                "temporal",
                "--weights",
                "{bundle}/temporal.safetensors",
                "--input",
                "{dir}/in.safetensors",
                "--output",
                "{dir}/alpha.safetensors",
            ],
            0,
            "wrote",
            move |d| forward_inputs(&d.root.join("in.safetensors"), height, width, 0.5),
        ));
    }
    run_cases(cases);
}

/// Runs tcod with stdin closed; (exit status, stdout, stderr).
fn tcod_output(args: &[&str]) -> (Option<i32>, String, String) {
    let output = std::process::Command::new(tcod_binary())
        .args(args)
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    (
        output.status.code(),
        String::from_utf8_lossy(&output.stdout).into_owned(),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

fn scale_depth(path: &Path, factor: f32) {
    let depth = tcod_data::read_depth(path).unwrap();
    tcod_data::write_depth(path, &depth.map(|d| d * factor)).unwrap();
}

/// Silently wrong data that still reads: `tcod check` names wrong units, a wrong focal length
/// and the one frame at another scale; `tcod eval` names a frame it could not score.
#[test]
fn wrong_units_intrinsics_and_unscorable_frames_are_named() {
    let fixture = fixture();
    let copy = |dir: &Path| {
        let seq = dir.join("seq");
        copy_dir(&fixture.sequence, &seq);
        seq
    };
    let dir = tempfile::tempdir().unwrap();

    // Every input frame in millimetres against metres of ground truth.
    let seq = copy(&dir.path().join("mm"));
    for i in 0..FRAMES {
        scale_depth(&seq.join(format!("depth/{i:06}.npy")), 1000.0);
    }
    let (code, stdout, _) = tcod_output(&["check", seq.to_str().unwrap()]);
    assert_eq!(code, Some(3), "{stdout}");
    assert!(stdout.contains("millimetres"), "{stdout}");

    // One frame of four in millimetres: that frame is named, the others are not.
    let seq = copy(&dir.path().join("one"));
    scale_depth(&seq.join("depth/000002.npy"), 1000.0);
    let (code, stdout, _) = tcod_output(&["check", seq.to_str().unwrap()]);
    assert_eq!(code, Some(3), "{stdout}");
    let warning = stdout
        .lines()
        .find(|l| l.contains("another scale"))
        .unwrap_or_else(|| panic!("no outlier warning: {stdout}"));
    assert!(
        warning.contains("000002") && !warning.contains("000001"),
        "{warning}"
    );

    // fx, fy stored twice too large.
    let seq = copy(&dir.path().join("focal"));
    edit_json(&seq.join("sequence.json"), |v| {
        for key in ["fx", "fy"] {
            v["intrinsics"][key] = (v["intrinsics"][key].as_f64().unwrap() * 2.0).into();
        }
    });
    let (code, stdout, _) = tcod_output(&["check", seq.to_str().unwrap()]);
    assert_eq!(code, Some(3), "{stdout}");
    assert!(stdout.contains("focal length looks half"), "{stdout}");

    // A prediction frame that is all NaN is reported as skipped, not silently dropped.
    let seq = copy(&dir.path().join("eval"));
    let pred = dir.path().join("pred");
    copy_dir(&seq.join("depth"), &pred);
    write(&pred.join("000001.npy"), &f32_frame(f32::NAN));
    let (code, stdout, stderr) = tcod_output(&[
        "eval",
        "--sequence",
        seq.to_str().unwrap(),
        "--pred",
        pred.to_str().unwrap(),
        "--format",
        "json",
    ]);
    assert_eq!(code, Some(0), "{stderr}");
    assert!(
        stderr.contains("000001") && stderr.contains("left out"),
        "{stderr}"
    );
    let report: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(report["scored_frames"], 3, "{report}");
    let fraction = report["scored_pixel_fraction"].as_f64().unwrap();
    assert!(
        (0.5..0.76).contains(&fraction),
        "one frame of four unscored: {fraction}"
    );
}

/// Frames as small as one pixel: `check` and `infer` both refuse frames under two pixels a side
/// (the fusion's minimum) and fuse 3x2 into finite depth; `eval` never panics on them.
#[test]
fn tiny_frames_run_or_are_refused_cleanly() {
    let fixture = fixture();
    let dir = tempfile::tempdir().unwrap();
    for (width, height) in [(1usize, 1usize), (3, 2), (1, 17)] {
        let seq = dir.path().join(format!("seq{width}x{height}"));
        let k = tcod_geometry::Intrinsics::new(2.0, 2.0, 0.0, 0.0).unwrap();
        let mut writer =
            tcod_data::SequenceWriter::create(&seq, width, height, k, tcod_data::DepthFormat::Npy)
                .unwrap();
        let depth = tcod_geometry::Image::from_fn(width, height, 1, |_, _, _| 2.0f32);
        let rgb = tcod_geometry::Image::from_fn(width, height, 3, |x, _, c| (x + c) as f32 / 9.0);
        for i in 0..3 {
            let pose = tcod_geometry::Pose::from_row_major(&[
                1.0,
                0.0,
                0.0,
                0.01 * i as f64,
                0.0,
                1.0,
                0.0,
                0.0,
                0.0,
                0.0,
                1.0,
                0.0,
                0.0,
                0.0,
                0.0,
                1.0,
            ])
            .unwrap();
            writer
                .write_frame(tcod_data::FrameData {
                    name: &format!("{i:06}"),
                    pose,
                    rgb: &rgb,
                    depth: &depth,
                    gt: Some(&depth),
                    flow: None,
                    dynamic: None,
                })
                .unwrap();
        }
        writer.finish().unwrap();
        let out = dir.path().join(format!("out{width}x{height}"));
        let seq_arg = seq.to_str().unwrap();
        let runs: Vec<Vec<&str>> = vec![
            vec!["check", seq_arg],
            vec![
                "infer",
                "--input",
                seq_arg,
                "--model",
                fixture.bundle.to_str().unwrap(),
                "--output",
                out.to_str().unwrap(),
                "--save",
                "npy",
            ],
            vec!["eval", "--sequence", seq_arg],
        ];
        for args in runs {
            let (code, stdout, stderr) = tcod_output(&args);
            assert!(
                !stderr.contains("panicked") && matches!(code, Some(0) | Some(1) | Some(3)),
                "{width}x{height} {args:?}: {code:?} {stderr}"
            );
            if code == Some(1) {
                assert!(
                    stderr.contains(seq_arg),
                    "{width}x{height} {args:?}: {stderr}"
                );
            }
            // The fusion needs two pixels per side; check and infer agree on it.
            let fusable = width >= 2 && height >= 2;
            if args[0] != "eval" {
                assert_eq!(
                    code == Some(1),
                    !fusable,
                    "{width}x{height} {args:?}: {stderr}"
                );
            }
            if !fusable && code == Some(1) && args[0] != "eval" {
                assert!(stderr.contains("too small"), "{stderr}");
            }
            if args[0] == "infer" && fusable {
                assert_eq!(code, Some(0), "{width}x{height}: {stderr}{stdout}");
                let fused = tcod_data::read_depth(out.join("depth/000002.npy")).unwrap();
                assert_eq!(fused.size(), (width, height));
                assert!(fused.data().iter().all(|d| d.is_finite()));
            }
        }
    }
}
