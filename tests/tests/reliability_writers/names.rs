//! Output names up to the 255-byte limit are written (their lock and staging names fit), and a
//! file standing where a folder must be is named.

use super::*;

pub fn cases() -> Vec<Case> {
    let mut cases = Vec::new();
    for writer in [Writer::Synth, Writer::Export] {
        for length in [1, 100, 200, 231, 232, 238, 240, 245, 250, 255] {
            cases.push(case(
                format!("{writer:?}: a {length}-byte output name"),
                move |dir| {
                    let name = "n".repeat(length);
                    let out = dir.join(&name);
                    let output = run(&writer.args(&out));
                    if code_of(&output)? != 0 {
                        return Err(String::from_utf8_lossy(&output.stderr).into_owned());
                    }
                    if !out.join(writer.marker()).exists() {
                        return Err(format!("incomplete output: {:?}", names_in(&out)));
                    }
                    if names_in(dir) != [name] {
                        return Err(format!("left behind: {:?}", names_in(dir)));
                    }
                    Ok(())
                },
            ));
        }
    }
    for writer in WRITERS {
        cases.push(case(
            format!("{writer:?}: a file named checkpoints where a folder must be"),
            move |dir| {
                std::fs::write(dir.join("checkpoints"), "a file").unwrap();
                let output = run(&writer.args(&dir.join("checkpoints/run")));
                let stderr = String::from_utf8_lossy(&output.stderr);
                if code_of(&output)? != 1
                    || !stderr.contains("checkpoints is a file, not a folder")
                    || stderr.contains("os error 17")
                {
                    return Err(stderr.into_owned());
                }
                if std::fs::read_to_string(dir.join("checkpoints")).unwrap() != "a file" {
                    return Err("the file in the way changed".into());
                }
                Ok(())
            },
        ));
    }
    cases
}
