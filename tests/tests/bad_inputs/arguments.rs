//! Absurd arguments for every command: sizes, counts, ranges and devices out of bounds, and conflicting options.

use super::*;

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
