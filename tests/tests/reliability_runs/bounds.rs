//! Recipe numbers out of bounds, and allocations beyond the machine's memory: refused before
//! anything is written, naming the key.

use super::*;

#[test]
fn recipe_numbers_out_of_bounds() {
    let cases_of: Vec<(&str, &str, &str)> = vec![
        ("crop", "[32, 48, 3]", "crop"),
        ("crop", "[32]", "crop"),
        ("crop", "[0, 48]", "crop"),
        ("crop", "[100000, 48]", "crop"),
        ("batch_size", "0", "batch_size"),
        ("batch_size", "100000", "batch_size"),
        ("steps", "0", "steps"),
        ("steps", "1000000000000", "steps"),
        ("epochs", "0", "epochs"),
        ("checkpoint_every", "0", "checkpoint_every"),
        ("log_every", "1000000000000", "log_every"),
        ("max_frame_offset", "1000000000", "max_frame_offset"),
        ("learning_rate", "1e30", "learning_rate"),
        ("learning_rate", "nan", "learning_rate"),
        ("learning_rate", "0.0", "learning_rate"),
        ("weight_decay", "-1.0", "weight_decay"),
        ("data.workers", "100000", "data.workers"),
        ("data.cache_frames", "1000000000000", "data.cache_frames"),
        ("data.synthetic.width", "100000", "data.synthetic.width"),
        (
            "data.synthetic.frames",
            "1000000000",
            "data.synthetic.frames",
        ),
        (
            "data.synthetic.sequences",
            "1000000000",
            "data.synthetic.sequences",
        ),
        ("temporal_loss.l1", "-1.0", "temporal_loss.l1"),
    ];
    let mut cases = Vec::new();
    for (key, value, subject) in cases_of {
        cases.push(case(format!("{key} = {value}"), move |dir| {
            let recipe = write_recipe(dir, "temporal", &[(key, value)]);
            let before = snapshot(dir);
            let outcome = train("temporal", &recipe, &dir.join("run"), &[]);
            expect(&outcome, 1, &[subject])?;
            unchanged(&before, dir)
        }));
    }
    cases.push(case("every temporal loss weight 0", |dir| {
        let zero = [
            ("temporal_loss.l1", "0.0"),
            ("temporal_loss.bce", "0.0"),
            ("temporal_loss.gradient", "0.0"),
        ];
        let recipe = write_recipe(dir, "temporal", &zero);
        let before = snapshot(dir);
        let outcome = train("temporal", &recipe, &dir.join("run"), &[]);
        expect(&outcome, 1, &["temporal_loss", "every weight is 0"])?;
        unchanged(&before, dir)
    }));
    // Within the bounds, but beyond any machine's memory: what was asked and what fits.
    cases.push(case("a training step beyond the memory", |dir| {
        let edits = [
            ("batch_size", "4096"),
            ("crop", "[16384, 16384]"),
            ("data.synthetic.width", "48"),
        ];
        let recipe = write_recipe(dir, "temporal", &edits);
        let before = snapshot(dir);
        let outcome = train("temporal", &recipe, &dir.join("run"), &[]);
        expect(
            &outcome,
            1,
            &["batch_size = 4096", "crops of that size fit"],
        )?;
        unchanged(&before, dir)
    }));
    cases.push(case("a frame cache beyond the memory", |dir| {
        let edits = [
            ("data.cache_frames", "1000000"),
            ("data.synthetic.width", "8192"),
            ("data.synthetic.height", "8192"),
            ("data.synthetic.frames", "100000"),
        ];
        let recipe = write_recipe(dir, "temporal", &edits);
        let before = snapshot(dir);
        let outcome = train("temporal", &recipe, &dir.join("run"), &[]);
        expect(&outcome, 1, &["data.cache_frames = 1000000", "frames fit"])?;
        unchanged(&before, dir)
    }));
    cases.push(case("--steps 0", |dir| {
        let recipe = write_recipe(dir, "temporal", &[]);
        let outcome = train("temporal", &recipe, &dir.join("run"), &["--steps", "0"]);
        expect(&outcome, 1, &["--steps"])
    }));
    run_cases(cases);
}
