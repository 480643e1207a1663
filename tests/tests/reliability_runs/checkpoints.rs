//! Damaged checkpoints: every file of the newest round truncated or with a byte flipped. The
//! resume passes over it, says which file is wrong, continues from the round before and gives
//! the losses of the uninterrupted run; with no intact round left it refuses, naming the
//! damage, and changes nothing.

use super::*;

/// Ways to damage a file, by name.
type Damage = (&'static str, fn(&Path));

fn damages() -> Vec<Damage> {
    fn cut(path: &Path, keep: fn(usize) -> usize) {
        let bytes = std::fs::read(path).unwrap();
        std::fs::write(path, &bytes[..keep(bytes.len())]).unwrap();
    }
    fn flip(path: &Path, at: fn(usize) -> usize) {
        let mut bytes = std::fs::read(path).unwrap();
        let i = at(bytes.len());
        bytes[i] ^= 0x10;
        std::fs::write(path, bytes).unwrap();
    }
    vec![
        ("emptied", |p| cut(p, |_| 0)),
        ("cut in half", |p| cut(p, |n| n / 2)),
        ("short of its last byte", |p| cut(p, |n| n - 1)),
        ("first byte flipped", |p| flip(p, |_| 0)),
        ("middle byte flipped", |p| flip(p, |n| n / 2)),
        ("last byte flipped", |p| flip(p, |n| n - 1)),
    ]
}

/// The files of round `STEPS`, the newest.
fn newest_round_files() -> Vec<String> {
    let round = STEPS;
    vec![
        format!("model-{round}.bpk"),
        format!("optim-{round}.bpk"),
        format!("scheduler-{round}.bpk"),
        format!("steps-{round}.json"),
        format!("seal-{round}.txt"),
    ]
}

#[test]
fn damaged_checkpoints() {
    let mut cases = Vec::new();
    for file in newest_round_files() {
        for (how, damage) in damages() {
            let file = file.clone();
            cases.push(case(format!("{file} {how}"), move |dir| {
                let fixture = fixture();
                let run = interrupted_copy(&fixture.theta, dir, "run");
                damage(&run.join("checkpoints").join(&file));
                let recipe = run.join("config.toml");
                let outcome = train("temporal", &recipe, &run, &["--resume"]);
                // Resumed at the round before, saying which file it passed over and why.
                expect(
                    &outcome,
                    0,
                    &[
                        &file,
                        "resuming from round 2 at step 2",
                        "resumed at step 2",
                    ],
                )?;
                log_matches(&run, STEPS, Some(&fixture.theta))?;
                let final_weights = run.join("final/temporal.safetensors");
                if !final_weights.is_file() {
                    return Err("no final weights after the resume".into());
                }
                Ok(())
            }));
        }
    }
    // Both kept rounds damaged: nothing to resume from, and nothing is touched.
    for (first, second) in [("model", "optim"), ("seal", "scheduler")] {
        cases.push(case(
            format!("rounds 2 and 3 damaged ({first}, {second})"),
            move |dir| {
                let run = interrupted_copy(&fixture().theta, dir, "run");
                let name = |part: &str, round: usize| match part {
                    "seal" => format!("seal-{round}.txt"),
                    part => format!("{part}-{round}.bpk"),
                };
                let (a, b) = (name(first, 2), name(second, 3));
                for file in [&a, &b] {
                    let path = run.join("checkpoints").join(file);
                    let bytes = std::fs::read(&path).unwrap();
                    std::fs::write(&path, &bytes[..bytes.len() / 3]).unwrap();
                }
                let recipe = dir.join("recipe.toml");
                std::fs::copy(run.join("config.toml"), &recipe).unwrap();
                let before = snapshot(dir);
                let outcome = train("temporal", &recipe, &run, &["--resume"]);
                expect(&outcome, 1, &["no intact checkpoint", &a, &b])?;
                unchanged(&before, dir)
            },
        ));
    }
    // A checkpoint whose write was cut short before its seal is incomplete, not damaged.
    cases.push(case("seal of the newest round missing", |dir| {
        let fixture = fixture();
        let run = interrupted_copy(&fixture.theta, dir, "run");
        std::fs::remove_file(run.join(format!("checkpoints/seal-{STEPS}.txt"))).unwrap();
        let outcome = train("temporal", &run.join("config.toml"), &run, &["--resume"]);
        expect(&outcome, 0, &["not completed", "resumed at step 2"])?;
        log_matches(&run, STEPS, Some(&fixture.theta))
    }));
    // A resume of an intact run stopped after its last checkpoint only writes its weights.
    cases.push(case(
        "intact run stopped after its last checkpoint",
        |dir| {
            let fixture = fixture();
            let run = interrupted_copy(&fixture.theta, dir, "run");
            let outcome = train("temporal", &run.join("config.toml"), &run, &["--resume"]);
            expect(&outcome, 0, &["weights:"])?;
            if outcome.stderr.contains("warning") {
                return Err(format!("a warning for an intact run: {}", outcome.stderr));
            }
            log_matches(&run, STEPS, Some(&fixture.theta))?;
            let a = tensors(&run.join("final/temporal.safetensors"));
            let b = tensors(&fixture.theta.join("final/temporal.safetensors"));
            (a == b)
                .then_some(())
                .ok_or_else(|| "other final weights than the uninterrupted run's".to_string())
        },
    ));
    run_cases(cases);
}

/// Every tensor of a safetensors file by name: dtype, shape and bytes (the header's order is
/// the writer's, so files are compared by content, not byte for byte).
fn tensors(path: &Path) -> BTreeMap<String, (String, Vec<u8>)> {
    let bytes = std::fs::read(path).unwrap();
    let length = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Map<String, serde_json::Value> =
        serde_json::from_slice(&bytes[8..8 + length]).unwrap();
    let data = &bytes[8 + length..];
    header
        .iter()
        .filter(|(name, _)| *name != "__metadata__")
        .map(|(name, entry)| {
            let offsets = &entry["data_offsets"];
            let (start, end) = (
                offsets[0].as_u64().unwrap() as usize,
                offsets[1].as_u64().unwrap() as usize,
            );
            let kind = format!("{} {}", entry["dtype"], entry["shape"]);
            (name.clone(), (kind, data[start..end].to_vec()))
        })
        .collect()
}
