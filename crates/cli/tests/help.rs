//! The binary's own integration test. Besides checking the help text, its presence makes
//! `cargo test --workspace` build the `tcod` binary that the end-to-end tests in `tests/` drive.

use std::process::Command;

fn tcod(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tcod"))
        .args(args)
        .output()
        .expect("tcod starts")
}

#[test]
fn help_lists_every_subcommand() {
    let output = tcod(&["--help"]);
    assert!(output.status.success());
    let text = String::from_utf8_lossy(&output.stdout);
    for command in [
        "demo", "check", "synth", "eval", "model", "infer", "export", "bench",
    ] {
        assert!(
            text.lines()
                .any(|line| line.trim_start().starts_with(command)),
            "`tcod --help` does not list `{command}`:\n{text}"
        );
    }
}

#[test]
fn unknown_subcommand_is_a_usage_error() {
    let output = tcod(&["no-such-command"]);
    assert_eq!(output.status.code(), Some(2));
    let text = String::from_utf8_lossy(&output.stderr);
    assert!(
        text.contains("no-such-command"),
        "stderr should name the bad word: {text}"
    );
}
