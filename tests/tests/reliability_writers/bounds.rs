//! Every number that sizes an allocation is bounded before use, and what it implies is checked
//! against the memory free now: `samples --crop` and `--count`, `convert --size`, the frame
//! size a sequence.json states to `infer` and `stereo`, and `stereo`'s disparity range. A
//! refusal exits 1 before anything is written, saying what was asked and what is free.

use super::*;

/// The memory free now (Linux's MemAvailable), as the commands read it.
fn free_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    line.split_whitespace()
        .nth(1)?
        .parse::<u64>()
        .ok()
        .map(|kib| kib * 1024)
}

/// A copy of the fixture's sequence under `dir` whose sequence.json states `side`x`side`
/// frames (the intrinsics scaled with it, so the size is the only thing wrong); without gt/,
/// so that no command reads a frame before sizing the run.
fn claimed_size_sequence(dir: &Path, side: usize) -> PathBuf {
    let copy = dir.join("claimed");
    std::fs::create_dir_all(&copy).unwrap();
    for folder in ["rgb", "depth"] {
        std::fs::create_dir_all(copy.join(folder)).unwrap();
        for entry in std::fs::read_dir(fixture().sequence.join(folder)).unwrap() {
            let path = entry.unwrap().path();
            std::fs::copy(&path, copy.join(folder).join(path.file_name().unwrap())).unwrap();
        }
    }
    let json = fixture().sequence.join("sequence.json");
    let mut meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
    let centre = (side as f64 - 1.0) / 2.0;
    meta["width"] = side.into();
    meta["height"] = side.into();
    meta["intrinsics"] = serde_json::json!({
        "fx": side as f64, "fy": side as f64, "cx": centre, "cy": centre
    });
    std::fs::write(copy.join("sequence.json"), meta.to_string()).unwrap();
    copy
}

/// A case that must be refused for memory: exit 1, stderr naming `asked` and the free memory,
/// no output at `out`. `needs` is what the command asks for at least; on a machine with that
/// much free the case is vacuous and passes.
fn refused_for_memory(
    name: String,
    needs: u64,
    asked: String,
    args: impl Fn(&Path) -> (Vec<String>, PathBuf) + Send + Sync + 'static,
) -> Case {
    case(name, move |dir| {
        if free_memory().is_some_and(|free| free >= needs) {
            return Ok(());
        }
        let (args, out) = args(dir);
        let output = run(&args);
        let stderr = String::from_utf8_lossy(&output.stderr);
        if code_of(&output)? != 1 {
            return Err(format!("exit {:?}: {stderr}", output.status.code()));
        }
        if !stderr.contains(&asked) || !stderr.contains("GiB are free on this machine") {
            return Err(format!("does not say {asked:?} and what is free: {stderr}"));
        }
        if out.exists() {
            return Err(format!("{} was written", out.display()));
        }
        Ok(())
    })
}

/// A case whose argument is out of its bounds: exit 1 naming the argument and the value.
fn refused_value(name: String, args: Vec<String>, says: [String; 2]) -> Case {
    case(name, move |dir| {
        let out = dir.join("out");
        let mut args = args.clone();
        args.extend(["--out".into(), path_str(&out).into()]);
        let output = run(&args);
        let stderr = String::from_utf8_lossy(&output.stderr);
        if code_of(&output)? != 1 || !says.iter().all(|s| stderr.contains(s.as_str())) {
            return Err(format!("not refused saying {says:?}: {stderr}"));
        }
        if out.exists() {
            return Err("an output was written".into());
        }
        Ok(())
    })
}

const GIB: u64 = 1 << 30;

pub fn cases() -> Vec<Case> {
    let seq = || path_str(&fixture().sequence).to_string();
    let mut cases = Vec::new();
    // One sample and the six contact-sheet samples, 64 bytes a pixel each.
    for (side, gib) in [(65_536, 1792), (40_000, 660), (30_000, 370)] {
        cases.push(refused_for_memory(
            format!("samples --crop {side}x{side}"),
            gib * GIB,
            format!("--crop {side}x{side}"),
            move |dir| {
                let out = dir.join("out");
                let args = ["samples", "--sequence", &seq(), "--crop"]
                    .into_iter()
                    .map(str::to_string)
                    .chain([
                        format!("{side}x{side}"),
                        "--out".into(),
                        path_str(&out).into(),
                    ])
                    .collect();
                (args, out)
            },
        ));
    }
    // Twelve float planes a pixel: 192 GiB at the largest size.
    for (size, gib) in [("65536x65536", 190), ("65536x40000", 115)] {
        cases.push(refused_for_memory(
            format!("convert --size {size}"),
            gib * GIB,
            format!("--size {size}"),
            move |dir| {
                let out = dir.join("out");
                let args = ["convert", "--from", "scannet", "--input", path_str(dir)]
                    .into_iter()
                    .map(str::to_string)
                    .chain(["--size".into(), size.into(), "--out".into()])
                    .chain([path_str(&out).to_string()])
                    .collect();
                (args, out)
            },
        ));
    }
    // Fusion's 272 float planes a pixel.
    for (side, gib) in [(65_536, 4000), (20_000, 400)] {
        cases.push(refused_for_memory(
            format!("infer of a sequence.json stating {side}x{side}"),
            gib * GIB,
            format!("fusing the {side}x{side} frames"),
            move |dir| {
                let sequence = claimed_size_sequence(dir, side);
                let out = dir.join("out");
                let mut args = Writer::Infer.args(&out);
                let input = args.iter().position(|a| a == "--input").unwrap() + 1;
                args[input] = path_str(&sequence).into();
                (args, out)
            },
        ));
    }
    // The matcher's cost volume: three bytes a pixel and disparity.
    for (extra, range, gib) in [
        (vec![], "0 ≤ d < 64 (8 paths", 800),
        (
            vec!["--max-disparity", "1024"],
            "0 ≤ d < 1024 (8 paths",
            12_000,
        ),
        (
            vec!["--max-disparity", "4", "--paths", "4"],
            "0 ≤ d < 4 (4 paths",
            115,
        ),
    ] {
        cases.push(refused_for_memory(
            format!("stereo of 65536x65536 sequences {extra:?}"),
            gib * GIB,
            format!("matching 65536x65536 pairs over {range}"),
            move |dir| {
                let sequence = claimed_size_sequence(dir, 65_536);
                let out = dir.join("out");
                let side = path_str(&sequence).to_string();
                let args = ["stereo", "--left", &side, "--right", &side]
                    .into_iter()
                    .chain(["--baseline", "0.1", "--out", path_str(&out)])
                    .chain(extra.iter().copied())
                    .map(str::to_string)
                    .collect();
                (args, out)
            },
        ));
    }
    for count in ["0", "100001", "18446744073709551615"] {
        cases.push(refused_value(
            format!("samples --count {count}"),
            ["samples", "--sequence", &seq(), "--count", count]
                .map(str::to_string)
                .to_vec(),
            [format!("--count {count}"), "between 1 and 100000".into()],
        ));
    }
    for range in ["0", "1025", "100000"] {
        let sequence = seq();
        cases.push(refused_value(
            format!("stereo --max-disparity {range}"),
            ["stereo", "--left", &sequence, "--right", &sequence]
                .into_iter()
                .chain(["--baseline", "0.1", "--max-disparity", range])
                .map(str::to_string)
                .collect(),
            ["max".into(), range.into()],
        ));
    }
    // What fits is accepted: the bounds refuse only what they must.
    cases.push(case("samples --crop 32x24 fits", |dir| {
        let out = dir.join("out");
        let sequence = path_str(&fixture().sequence).to_string();
        let args: Vec<String> = ["samples", "--sequence", &sequence, "--count", "2"]
            .into_iter()
            .chain(["--crop", "32x24", "--out", path_str(&out)])
            .map(str::to_string)
            .collect();
        let output = run(&args);
        if code_of(&output)? != 0 || !out.join("1/meta.json").is_file() {
            return Err(String::from_utf8_lossy(&output.stderr).into_owned());
        }
        Ok(())
    }));
    cases
}
