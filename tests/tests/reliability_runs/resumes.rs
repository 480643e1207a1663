//! Resumes with other inputs than the run's record (another Θ, other data, other devices,
//! another recipe) are refused naming both and change nothing; settings that cannot change the
//! result (`data.workers`, `data.cache_frames`) do not refuse; weights arguments that are not
//! weights are named for what they are; the printed resume command works when pasted.

use super::*;

fn theta_final(run: &Path) -> String {
    run.join("final/temporal.safetensors").display().to_string()
}

#[test]
fn mismatched_resumes_and_bad_weights() {
    let mut cases = vec![
        case("Φ resumed on another Θ", |dir| {
            let f = fixture();
            let run = interrupted_copy(&f.phi, dir, "phi");
            let before = snapshot(dir);
            let other = path_str(&f.other_theta);
            let outcome = train(
                "spatial",
                &run.join("config.toml"),
                &run,
                &["--resume", "--temporal", other],
            );
            expect(
                &outcome,
                1,
                &[
                    "--temporal",
                    &theta_final(&f.theta),
                    &theta_final(&f.other_theta),
                ],
            )?;
            unchanged(&before, dir)
        }),
        case("Φ resumed without its Θ", |dir| {
            let run = interrupted_copy(&fixture().phi, dir, "phi");
            let before = snapshot(dir);
            let outcome = train("spatial", &run.join("config.toml"), &run, &["--resume"]);
            expect(&outcome, 1, &["--temporal"])?;
            unchanged(&before, dir)
        }),
        case("Φ resumed on its Θ's weights file", |dir| {
            let f = fixture();
            let run = interrupted_copy(&f.phi, dir, "phi");
            let weights = theta_final(&f.theta);
            let outcome = train(
                "spatial",
                &run.join("config.toml"),
                &run,
                &["--resume", "--temporal", &weights],
            );
            expect(&outcome, 0, &["weights:"])
        }),
        case("Φ resumed on a copy of its Θ", |dir| {
            let f = fixture();
            let run = interrupted_copy(&f.phi, dir, "phi");
            let copy = dir.join("theta-copy");
            copy_dir(&f.theta, &copy);
            let outcome = train(
                "spatial",
                &run.join("config.toml"),
                &run,
                &["--resume", "--temporal", path_str(&copy)],
            );
            expect(&outcome, 0, &["weights:"])
        }),
        case("Θ resumed on two devices", |dir| {
            let run = interrupted_copy(&fixture().theta, dir, "run");
            let before = snapshot(dir);
            let outcome = train(
                "temporal",
                &run.join("config.toml"),
                &run,
                &["--resume", "--devices", "flex,flex"],
            );
            expect(&outcome, 1, &["--devices", "1 device(s)", "given 2"])?;
            unchanged(&before, dir)
        }),
        case("Θ resumed with --init other weights", |dir| {
            let f = fixture();
            let run = interrupted_copy(&f.theta, dir, "run");
            let before = snapshot(dir);
            let outcome = train(
                "temporal",
                &run.join("config.toml"),
                &run,
                &["--resume", "--init", path_str(&f.other_theta)],
            );
            expect(&outcome, 1, &["--init", &theta_final(&f.other_theta)])?;
            unchanged(&before, dir)
        }),
        case("Θ resumed with another learning rate", |dir| {
            let run = interrupted_copy(&fixture().theta, dir, "run");
            let recipe = write_recipe(dir, "temporal", &[("learning_rate", "2e-3")]);
            let before = snapshot(dir);
            let outcome = train("temporal", &recipe, &run, &["--resume"]);
            expect(&outcome, 1, &["different recipe", "learning_rate"])?;
            unchanged(&before, dir)
        }),
        case("garbled config.toml", |dir| {
            let run = interrupted_copy(&fixture().theta, dir, "run");
            std::fs::write(run.join("config.toml"), "network = \"temporal\nsteps = [[3").unwrap();
            let recipe = write_recipe(dir, "temporal", &[]);
            let before = snapshot(dir);
            let outcome = train("temporal", &recipe, &run, &["--resume"]);
            expect(&outcome, 1, &["config.toml", "not a recipe tcod wrote"])?;
            unchanged(&before, dir)
        }),
        case("--resume on a missing run", |dir| {
            let recipe = write_recipe(dir, "temporal", &[]);
            let run = dir.join("nowhere");
            let outcome = train("temporal", &recipe, &run, &["--resume"]);
            expect(&outcome, 1, &["nothing to resume", "nowhere"])?;
            (!run.exists())
                .then_some(())
                .ok_or_else(|| "the missing run was created".into())
        }),
        case("--resume on an empty folder", |dir| {
            let recipe = write_recipe(dir, "temporal", &[]);
            let run = dir.join("empty");
            std::fs::create_dir(&run).unwrap();
            let before = snapshot(dir);
            let outcome = train("temporal", &recipe, &run, &["--resume"]);
            expect(&outcome, 1, &["nothing to resume"])?;
            unchanged(&before, dir)
        }),
        case("--temporal given to train temporal", |dir| {
            let recipe = write_recipe(dir, "temporal", &[]);
            let before = snapshot(dir);
            let theta = path_str(&fixture().theta);
            let outcome = train(
                "temporal",
                &recipe,
                &dir.join("run"),
                &["--temporal", theta],
            );
            expect(&outcome, 1, &["--temporal", "only `tcod train spatial`"])?;
            unchanged(&before, dir)
        }),
        case("--temporal given to Φ on d_t", |dir| {
            let recipe = write_recipe(dir, "spatial", &[("data.phi_input", "\"depth\"")]);
            let before = snapshot(dir);
            let theta = path_str(&fixture().theta);
            let outcome = train("spatial", &recipe, &dir.join("run"), &["--temporal", theta]);
            expect(&outcome, 1, &["--temporal", "data.phi_input"])?;
            unchanged(&before, dir)
        }),
    ];
    // Settings that cannot change the result do not refuse a resume, and the run stays exact.
    for (key, value) in [
        ("data.workers", "3"),
        ("data.workers", "0"),
        ("data.cache_frames", "7"),
    ] {
        cases.push(case(
            format!("Θ resumed with {key} = {value}"),
            move |dir| {
                let f = fixture();
                let run = interrupted_copy(&f.theta, dir, "run");
                std::fs::remove_file(run.join(format!("checkpoints/seal-{STEPS}.txt"))).unwrap();
                let recipe = write_recipe(dir, "temporal", &[(key, value)]);
                let outcome = train("temporal", &recipe, &run, &["--resume"]);
                expect(&outcome, 0, &["resumed at step 2"])?;
                log_matches(&run, STEPS, Some(&f.theta))
            },
        ));
    }
    // Arguments that name no weights, each for what it is.
    // (what, the path in the case's folder, what the message calls it)
    type BadWeights = (&'static str, fn(&Path) -> PathBuf, &'static str);
    let bad_weights: Vec<BadWeights> = vec![
        (
            "/dev/null",
            |_| PathBuf::from("/dev/null"),
            "not a regular file",
        ),
        (
            "a missing file",
            |d| d.join("missing.safetensors"),
            "no such file",
        ),
        (
            "a training checkpoint",
            |_| {
                fixture()
                    .theta
                    .join(format!("checkpoints/model-{STEPS}.bpk"))
            },
            "checkpoint of a training run",
        ),
        (
            "a folder without final weights",
            |d| {
                std::fs::create_dir_all(d.join("not-a-run")).unwrap();
                d.join("not-a-run")
            },
            "not a finished run",
        ),
    ];
    for (what, path, subject) in bad_weights {
        for flag in ["--init", "--temporal"] {
            cases.push(case(format!("{flag} {what}"), move |dir| {
                let network = if flag == "--init" {
                    "temporal"
                } else {
                    "spatial"
                };
                let recipe = write_recipe(dir, network, &[]);
                let weights = path(dir);
                let before = snapshot(dir);
                let outcome = train(
                    network,
                    &recipe,
                    &dir.join("run"),
                    &[flag, path_str(&weights)],
                );
                expect(&outcome, 1, &[subject, path_str(&weights)])?;
                unchanged(&before, dir)
            }));
        }
    }
    // Data that changed under a run: its record names the frames it read.
    cases.push(case("Θ resumed on a sequence that changed", |dir| {
        let f = fixture();
        let sequence = dir.join("sequence");
        copy_dir(&f.sequence, &sequence);
        let sequences = format!("[\"{}\"]", sequence.display());
        let edits = [
            ("data.sequences", sequences.as_str()),
            ("data.synthetic", ""),
            ("steps", "2"),
        ];
        let recipe = write_recipe(dir, "temporal", &edits);
        let run = dir.join("run");
        expect(&train("temporal", &recipe, &run, &[]), 0, &["weights:"])?;
        std::fs::remove_dir_all(run.join("final")).unwrap();
        std::fs::remove_dir_all(&sequence).unwrap();
        copy_dir(&f.longer_sequence, &sequence);
        let before = snapshot(dir);
        let outcome = train("temporal", &recipe, &run, &["--resume"]);
        expect(&outcome, 1, &["the training data", "4 frames", "5 frames"])?;
        unchanged(&before, dir)
    }));
    run_cases(cases);
}

/// Φ stopped by Ctrl-C prints a resume command; pasted, it finishes the run as the
/// uninterrupted one would have.
#[cfg(unix)]
#[test]
fn the_printed_resume_command_works_when_pasted() {
    let dir = tempfile::tempdir().unwrap();
    let f = fixture();
    let recipe = write_recipe(dir.path(), "spatial", &[("checkpoint_every", "8")]);
    let run = dir.path().join("phi run");
    let child = std::process::Command::new(tcod_binary())
        .args([
            "train",
            "spatial",
            "--config",
            path_str(&recipe),
            "--out",
            path_str(&run),
        ])
        .args(["--temporal", path_str(&f.theta), "--steps", "8"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + std::time::Duration::from_secs(120);
    while losses(&run).len() < 2 {
        assert!(
            Instant::now() < deadline,
            "no training step within 2 minutes"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let pid = child.id().to_string();
    assert!(std::process::Command::new("kill")
        .args(["-INT", &pid])
        .status()
        .unwrap()
        .success());
    let output = child.wait_with_output().unwrap();
    assert_eq!(output.status.code(), Some(130));
    let stdout = String::from_utf8_lossy(&output.stdout);
    let command = stdout
        .lines()
        .find_map(|l| l.strip_prefix("interrupted: continue with `"))
        .and_then(|l| l.strip_suffix('`'))
        .unwrap_or_else(|| panic!("no resume command in:\n{stdout}"));
    assert!(
        command.contains("--temporal") && command.contains("--steps 8"),
        "{command}"
    );
    // Pasted into a shell, with the tcod of this build.
    let pasted = command.replacen("tcod", &format!("'{}'", tcod_binary().display()), 1);
    let status = std::process::Command::new("sh")
        .args(["-c", &pasted])
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(status.success(), "`{pasted}` failed");
    log_matches(&run, 8, None).unwrap();
    assert!(run.join("final/spatial.safetensors").is_file());
}
