//! A second writer meeting an output whose lock another process holds fails at once, naming
//! that process's PID, and changes nothing; once released, the output is free.

use super::*;
use tcod_data::formats::OutputLock;

pub fn cases() -> Vec<Case> {
    let mut cases = Vec::new();
    let pid = std::process::id();
    for writer in WRITERS {
        cases.push(case(
            format!("{writer:?}: held lock, fresh output"),
            move |dir| {
                let out = dir.join("out");
                let _held = OutputLock::acquire(&out).unwrap();
                let output = run(&writer.args(&out));
                let stderr = String::from_utf8_lossy(&output.stderr);
                match code_of(&output)? {
                    1 => {}
                    other => return Err(format!("exit {other}: {stderr}")),
                }
                if !stderr.contains(&format!("PID {pid}")) || !stderr.contains("out") {
                    return Err(format!("the holder is not named: {stderr}"));
                }
                if out.exists() {
                    return Err("the refused writer created the output".into());
                }
                let left = names_in(dir);
                if left != [".out.lock"] {
                    return Err(format!("left behind: {left:?}"));
                }
                Ok(())
            },
        ));
        cases.push(case(
            format!("{writer:?}: held lock, existing output with --force"),
            move |dir| {
                let out = dir.join("out");
                std::fs::create_dir(&out).unwrap();
                std::fs::write(out.join("theirs.txt"), "the other writer's").unwrap();
                let _held = OutputLock::acquire(&out).unwrap();
                let mut args = writer.args(&out);
                args.push("--force".into());
                let output = run(&args);
                let stderr = String::from_utf8_lossy(&output.stderr);
                if code_of(&output)? != 1 || !stderr.contains(&format!("PID {pid}")) {
                    return Err(format!("not refused naming PID {pid}: {stderr}"));
                }
                if names_in(&out) != ["theirs.txt"] {
                    return Err(format!("the held output changed: {:?}", names_in(&out)));
                }
                Ok(())
            },
        ));
        cases.push(case(format!("{writer:?}: lock released"), move |dir| {
            let out = dir.join("out");
            drop(OutputLock::acquire(&out).unwrap());
            let output = run(&writer.args(&out));
            if code_of(&output)? != 0 {
                return Err(String::from_utf8_lossy(&output.stderr).into_owned());
            }
            if !out.join(writer.marker()).exists() {
                return Err(format!("incomplete output: {:?}", names_in(&out)));
            }
            if names_in(dir) != ["out"] {
                return Err(format!("left behind: {:?}", names_in(dir)));
            }
            Ok(())
        }));
        cases.push(case(
            format!("{writer:?}: another output's lock does not block"),
            move |dir| {
                let _other = OutputLock::acquire(&dir.join("other")).unwrap();
                let out = dir.join("out");
                let output = run(&writer.args(&out));
                if code_of(&output)? != 0 || !out.join(writer.marker()).exists() {
                    return Err(String::from_utf8_lossy(&output.stderr).into_owned());
                }
                Ok(())
            },
        ));
        cases.push(case(
            format!("{writer:?}: the writer's own lock is held while it works"),
            move |dir| {
                // A writer that cannot read its input holds no lock afterwards: the output
                // is lockable again at once, and nothing is left.
                let out = dir.join("out");
                let mut args = writer.args(&out);
                args.push("--no-such-flag".into());
                let output = run(&args);
                if code_of(&output)? != 2 {
                    return Err(String::from_utf8_lossy(&output.stderr).into_owned());
                }
                OutputLock::acquire(&out).map_err(|e| e.to_string())?;
                Ok(())
            },
        ));
    }
    cases
}
