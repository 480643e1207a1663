//! Staging that killed writers left (`.NAME.partial-PID`, its `.old`, `.PID.partial.NAME`) is
//! removed by the next writer of the same output, named in one line; that of a live process
//! and that of other outputs are left alone.

use super::*;

/// Above Linux's largest PID (2^22): no process has it.
const DEAD: u32 = 4_194_303;

pub fn cases() -> Vec<Case> {
    let mut cases = Vec::new();
    for writer in WRITERS {
        for (label, entries) in [
            ("a staging folder", vec![format!(".out.partial-{DEAD}")]),
            (
                "a staging folder and its .old",
                vec![
                    format!(".out.partial-{DEAD}"),
                    format!(".out.partial-{DEAD}.old"),
                ],
            ),
            ("a staged file", vec![format!(".{DEAD}.partial.out")]),
        ] {
            cases.push(case(
                format!("{writer:?}: {label} of a dead writer"),
                move |dir| {
                    for entry in &entries {
                        let path = dir.join(entry);
                        if entry.ends_with(".out") {
                            std::fs::write(&path, "half").unwrap();
                        } else {
                            std::fs::create_dir_all(path.join("depth")).unwrap();
                            std::fs::write(path.join("depth/000000.npy"), "half").unwrap();
                        }
                    }
                    let output = run(&writer.args(&dir.join("out")));
                    let stderr = String::from_utf8_lossy(&output.stderr);
                    if code_of(&output)? != 0 {
                        return Err(stderr.into_owned());
                    }
                    let line = stderr
                        .lines()
                        .find(|l| l.contains("staging folder(s) of killed writers"))
                        .ok_or_else(|| format!("no line names the removal: {stderr}"))?;
                    for entry in &entries {
                        if !line.contains(entry.as_str()) {
                            return Err(format!("{entry} not named: {line}"));
                        }
                    }
                    if names_in(dir) != ["out"] {
                        return Err(format!("left behind: {:?}", names_in(dir)));
                    }
                    Ok(())
                },
            ));
        }
        cases.push(case(
            format!("{writer:?}: a live process's staging and another output's are kept"),
            move |dir| {
                let live = dir.join(".out.partial-1");
                let other = dir.join(format!(".other.partial-{DEAD}"));
                std::fs::create_dir(&live).unwrap();
                std::fs::create_dir(&other).unwrap();
                let output = run(&writer.args(&dir.join("out")));
                if code_of(&output)? != 0 {
                    return Err(String::from_utf8_lossy(&output.stderr).into_owned());
                }
                if !live.is_dir() || !other.is_dir() {
                    return Err(
                        "removed staging that was not a dead writer's of this output".into(),
                    );
                }
                Ok(())
            },
        ));
    }
    cases
}
