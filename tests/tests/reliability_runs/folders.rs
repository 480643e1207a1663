//! Finished runs and `--force`, outputs inside inputs, run folders that are not folders, and a
//! closed stdout: a finished run is neither trained again nor resumed without `--force`,
//! `--force` replaces the whole run (no step of the old log stays), an output inside an input
//! is refused naming the input, and `| head -1` ends quietly.

use super::*;

#[test]
fn finished_runs_and_outputs_inside_inputs() {
    let mut cases = vec![
        case("a finished run trained again", |dir| {
            let run = dir.join("run");
            copy_dir(&fixture().theta, &run);
            let before = snapshot(dir);
            let outcome = train("temporal", &run.join("config.toml"), &run, &[]);
            expect(&outcome, 1, &["finished run", "--force"])?;
            unchanged(&before, dir)
        }),
        case("a finished run resumed", |dir| {
            let run = dir.join("run");
            copy_dir(&fixture().theta, &run);
            let before = snapshot(dir);
            let outcome = train("temporal", &run.join("config.toml"), &run, &["--resume"]);
            expect(&outcome, 1, &["is finished", "final/temporal.safetensors"])?;
            unchanged(&before, dir)
        }),
        case(
            "a finished run with a damaged last checkpoint resumed",
            |dir| {
                let run = dir.join("run");
                copy_dir(&fixture().theta, &run);
                let model = run.join(format!("checkpoints/model-{STEPS}.bpk"));
                let bytes = std::fs::read(&model).unwrap();
                std::fs::write(&model, &bytes[..bytes.len() / 2]).unwrap();
                let before = snapshot(dir);
                let outcome = train("temporal", &run.join("config.toml"), &run, &["--resume"]);
                expect(&outcome, 1, &["is finished"])?;
                unchanged(&before, dir)
            },
        ),
        case("final weights without checkpoints", |dir| {
            let run = dir.join("run");
            copy_dir(&fixture().theta, &run);
            std::fs::remove_dir_all(run.join("checkpoints")).unwrap();
            let before = snapshot(dir);
            let outcome = train("temporal", &run.join("config.toml"), &run, &[]);
            expect(&outcome, 1, &["--force"])?;
            unchanged(&before, dir)
        }),
        case("checkpoints without --resume", |dir| {
            let run = interrupted_copy(&fixture().theta, dir, "run");
            let before = snapshot(dir);
            let outcome = train("temporal", &run.join("config.toml"), &run, &[]);
            expect(&outcome, 1, &["already holds checkpoints", "--resume"])?;
            unchanged(&before, dir)
        }),
        case("--force and --resume together", |dir| {
            let run = dir.join("run");
            copy_dir(&fixture().theta, &run);
            let before = snapshot(dir);
            let outcome = train(
                "temporal",
                &run.join("config.toml"),
                &run,
                &["--force", "--resume"],
            );
            expect(&outcome, 2, &["--force"])?;
            unchanged(&before, dir)
        }),
        case("--force replaces a finished run whole", |dir| {
            let run = dir.join("run");
            copy_dir(&fixture().theta, &run);
            let recipe = write_recipe(dir, "temporal", &[]);
            let outcome = train("temporal", &recipe, &run, &["--force", "--steps", "2"]);
            expect(&outcome, 0, &["2 steps", "weights:"])?;
            log_matches(&run, 2, Some(&fixture().theta))?;
            let stale = run.join(format!("checkpoints/model-{STEPS}.bpk"));
            if stale.exists() {
                return Err(format!("{} of the old run is still there", stale.display()));
            }
            Ok(())
        }),
        case("--force on a garbled run folder", |dir| {
            let run = interrupted_copy(&fixture().theta, dir, "run");
            std::fs::write(run.join("config.toml"), [0xff, 0xfe, 0x00]).unwrap();
            let recipe = write_recipe(dir, "temporal", &[("steps", "1")]);
            let outcome = train("temporal", &recipe, &run, &["--force"]);
            expect(&outcome, 0, &["1 steps"])?;
            log_matches(&run, 1, Some(&fixture().theta))
        }),
        case("--out is a file", |dir| {
            let recipe = write_recipe(dir, "temporal", &[]);
            let out = dir.join("run");
            std::fs::write(&out, "a file").unwrap();
            let before = snapshot(dir);
            let outcome = train("temporal", &recipe, &out, &[]);
            expect(&outcome, 1, &["not a folder", path_str(&out)])?;
            unchanged(&before, dir)
        }),
        case("checkpoints is a file", |dir| {
            let recipe = write_recipe(dir, "temporal", &[]);
            let out = dir.join("run");
            std::fs::create_dir(&out).unwrap();
            std::fs::write(out.join("checkpoints"), "a file").unwrap();
            let before = snapshot(dir);
            let outcome = train("temporal", &recipe, &out, &[]);
            expect(&outcome, 1, &["checkpoints", "not a folder"])?;
            unchanged(&before, dir)
        }),
    ];
    // Outputs inside (or around) an input: refused naming the input, the input untouched.
    type Placement = (&'static str, fn(&Path) -> PathBuf);
    let placements: Vec<Placement> = vec![
        ("the input itself", |input| input.to_path_buf()),
        ("inside the input", |input| input.join("run")),
        ("around the input", |input| {
            input.parent().unwrap().to_path_buf()
        }),
    ];
    for (placement, out_of) in placements {
        cases.push(case(
            format!("--out {placement}: a data.sequences folder"),
            move |dir| {
                let sequence = dir.join("data/sequence");
                copy_dir(&fixture().sequence, &sequence);
                let sequences = format!("[\"{}\"]", sequence.display());
                let recipe = write_recipe(
                    dir,
                    "temporal",
                    &[("data.sequences", &sequences), ("data.synthetic", "")],
                );
                let before = snapshot(dir);
                let outcome = train("temporal", &recipe, &out_of(&sequence), &[]);
                expect(
                    &outcome,
                    1,
                    &["would overwrite or lie inside", "data.sequences"],
                )?;
                unchanged(&before, dir)
            },
        ));
        cases.push(case(
            format!("--out {placement}: a sequence of a glob"),
            move |dir| {
                let sequence = dir.join("data/seq-a");
                copy_dir(&fixture().sequence, &sequence);
                let pattern = format!("[\"{}/seq-*\"]", dir.join("data").display());
                let recipe =
                    write_recipe(dir, "temporal", &[("data.validation_sequences", &pattern)]);
                let before = snapshot(dir);
                let outcome = train("temporal", &recipe, &out_of(&sequence), &[]);
                expect(
                    &outcome,
                    1,
                    &["would overwrite or lie inside", "data.validation_sequences"],
                )?;
                unchanged(&before, dir)
            },
        ));
        cases.push(case(format!("--out {placement}: --init"), move |dir| {
            let init = dir.join("runs/init");
            copy_dir(&fixture().theta, &init);
            let recipe = write_recipe(dir, "temporal", &[]);
            let before = snapshot(dir);
            let outcome = train(
                "temporal",
                &recipe,
                &out_of(&init),
                &["--init", path_str(&init)],
            );
            expect(&outcome, 1, &["would overwrite or lie inside", "--init"])?;
            unchanged(&before, dir)
        }));
        cases.push(case(format!("--out {placement}: --temporal"), move |dir| {
            let theta = dir.join("runs/theta");
            copy_dir(&fixture().theta, &theta);
            let recipe = write_recipe(dir, "spatial", &[]);
            let before = snapshot(dir);
            let outcome = train(
                "spatial",
                &recipe,
                &out_of(&theta),
                &["--temporal", path_str(&theta)],
            );
            expect(
                &outcome,
                1,
                &["would overwrite or lie inside", "--temporal"],
            )?;
            unchanged(&before, dir)
        }));
    }
    cases.push(case("--out inside a data.sources root", |dir| {
        let root = dir.join("dataset");
        copy_dir(&fixture().sequence, &root);
        let recipe = write_recipe(dir, "temporal", &[]);
        let text = std::fs::read_to_string(&recipe).unwrap()
            + &format!(
                "\n[[data.sources]]\nkind = \"native\"\nroot = \"{}\"\n",
                root.display()
            );
        std::fs::write(&recipe, text).unwrap();
        let before = snapshot(dir);
        let outcome = train("temporal", &recipe, &root.join("run"), &[]);
        expect(
            &outcome,
            1,
            &["would overwrite or lie inside", "data.sources.root"],
        )?;
        unchanged(&before, dir)
    }));
    run_cases(cases);
}

/// `tcod train … | head -1`: the reader goes after one line; the run ends quietly, exit 0.
#[test]
fn a_closed_stdout_ends_the_run_quietly() {
    use std::io::BufRead;
    let dir = tempfile::tempdir().unwrap();
    let recipe = write_recipe(dir.path(), "temporal", &[("steps", "2")]);
    let mut child = std::process::Command::new(tcod_binary())
        .args(["train", "temporal", "--config", path_str(&recipe), "--out"])
        .arg(dir.path().join("run"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    // The reader is dropped here: every later write meets a closed pipe.
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!first.is_empty(), "no first line");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(output.status.code(), Some(0), "{stderr}");
}

/// Two `tcod train` into one run folder: the second fails at once naming the first's PID, and
/// the first finishes its run unmixed.
#[test]
fn a_second_run_into_the_same_folder_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let recipe = write_recipe(dir.path(), "temporal", &[("steps", "6")]);
    let run = dir.path().join("run");
    let first = std::process::Command::new(tcod_binary())
        .args([
            "train",
            "temporal",
            "--config",
            path_str(&recipe),
            "--out",
            path_str(&run),
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // The first holds the lock from before it writes its log until it exits.
    let deadline = Instant::now() + std::time::Duration::from_secs(120);
    while losses(&run).is_empty() {
        assert!(
            Instant::now() < deadline,
            "no training step within 2 minutes"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let second = train("temporal", &recipe, &run, &["--force"]);
    let pid = format!("PID {}", first.id());
    let refused = expect(&second, 1, &["another tcod process", &pid]);
    let output = first.wait_with_output().unwrap();
    refused.unwrap();
    assert_eq!(
        output.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    log_matches(&run, 6, None).unwrap();
}
