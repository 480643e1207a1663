//! Outputs that would replace or land in inputs, existing outputs without `--force`, and the output rule of every writer.

use super::*;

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
