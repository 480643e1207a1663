//! A closed pipe ends a command quietly: stdout (or stderr) whose reader is gone before the
//! command writes makes it exit 0 without a panic, as `| head` expects. The pipe's read end
//! is closed before the process starts, so every write meets it: no race.

use super::*;

/// Runs `args` with stdout, or stderr too, on a pipe nobody reads.
fn run_with_closed(args: &[String], stderr_too: bool) -> Result<i32, String> {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let mut command = Command::new(tcod_binary());
    command
        .args(args)
        .stdin(Stdio::null())
        .stdout(writer.try_clone().unwrap());
    let captured = if stderr_too {
        command.stderr(writer);
        None
    } else {
        drop(writer);
        command.stderr(Stdio::piped());
        Some(())
    };
    let output = command.output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    if captured.is_some() && stderr.contains("panicked") {
        return Err(format!("panicked: {stderr}"));
    }
    output
        .status
        .code()
        .ok_or_else(|| format!("killed by a signal: {stderr}"))
}

pub fn cases() -> Vec<Case> {
    let mut cases = Vec::new();
    for stderr_too in [false, true] {
        let closed = if stderr_too {
            "stdout and stderr"
        } else {
            "stdout"
        };
        for writer in WRITERS {
            cases.push(case(format!("{writer:?}: {closed} closed"), move |dir| {
                match run_with_closed(&writer.args(&dir.join("out")), stderr_too)? {
                    0 => Ok(()),
                    code => Err(format!("exit {code}")),
                }
            }));
        }
        let seq = || path_str(&fixture().sequence).to_string();
        type Args = fn(&Path, String) -> Vec<String>;
        let readers: [(&str, Args); 3] = [
            ("check", |_, seq| vec!["check".into(), seq]),
            ("eval", |_, seq| {
                vec!["eval".into(), "--sequence".into(), seq]
            }),
            ("help", |_, _| vec!["infer".into(), "--help".into()]),
        ];
        for (label, args) in readers {
            cases.push(case(
                format!("{label}: {closed} closed"),
                move |dir| match run_with_closed(&args(dir, seq()), stderr_too)? {
                    0 => Ok(()),
                    code => Err(format!("exit {code}")),
                },
            ));
        }
    }
    cases
}
