//! `--devices`: every step of the budget trains, whatever the rounds and batches, and the log
//! shows each once with a finite loss.

use super::*;

#[test]
fn every_step_of_a_multi_device_budget_trains() {
    let mut cases = Vec::new();
    // (devices, steps, checkpoint_every, batch_size)
    for (devices, steps, every, batch) in [
        ("flex,flex", 4, 1, 1),
        ("flex,flex", 4, 2, 1),
        ("flex,flex", 3, 1, 2),
        ("flex,flex,flex", 3, 1, 1),
        ("flex,flex", 2, 4, 1),
    ] {
        let name = format!("--devices {devices}, {steps} steps, a round of {every}, batch {batch}");
        cases.push(case(name, move |dir| {
            let (every, batch) = (every.to_string(), batch.to_string());
            let edits = [
                ("checkpoint_every", every.as_str()),
                ("batch_size", batch.as_str()),
            ];
            let recipe = write_recipe(dir, "temporal", &edits);
            let run = dir.join("run");
            let steps_arg = steps.to_string();
            let outcome = train(
                "temporal",
                &recipe,
                &run,
                &["--devices", devices, "--steps", &steps_arg],
            );
            expect(&outcome, 0, &[&format!("{steps} steps in"), "weights:"])?;
            log_matches(&run, steps, None)
        }));
    }
    run_cases(cases);
}
