//! The broken frame files: every kind of file a frame needs, in every frame.

use super::Case;
use std::path::{Path, PathBuf};

/// The file of `frame` in `folder`, whichever extension the sequence uses.
fn frame_file(seq: &Path, folder: &str, frame: usize) -> PathBuf {
    let stem = format!("{frame:06}");
    std::fs::read_dir(seq.join(folder))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.file_stem().is_some_and(|s| s == stem.as_str()))
        .unwrap_or_else(|| panic!("{folder}/{stem}.* in the fixture"))
}

fn replace_with_link(path: &Path, target: &str) {
    std::fs::remove_file(path).unwrap();
    std::os::unix::fs::symlink(target, path).unwrap();
}

pub fn cases() -> Vec<Case> {
    let mut cases = Vec::new();
    for folder in ["rgb", "depth", "gt"] {
        for frame in 0..3 {
            cases.push(Case {
                name: format!("{folder} of frame {frame} links to /dev/zero"),
                break_it: Box::new(move |seq| {
                    let path = frame_file(seq, folder, frame);
                    replace_with_link(&path, "/dev/zero");
                    path
                }),
                says: "not a regular file",
            });
        }
        cases.push(Case {
            name: format!("{folder} of frame 1 is a dangling link"),
            break_it: Box::new(move |seq| {
                let path = frame_file(seq, folder, 1);
                replace_with_link(&path, "/nonexistent/frame");
                path
            }),
            says: "dangling",
        });
        cases.push(Case {
            name: format!("{folder} of frame 2 is a folder"),
            break_it: Box::new(move |seq| {
                let path = frame_file(seq, folder, 2);
                std::fs::remove_file(&path).unwrap();
                std::fs::create_dir(&path).unwrap();
                path
            }),
            says: "a directory",
        });
    }
    for frame in 0..2 {
        cases.push(Case {
            name: format!("the flow out of frame {frame} is missing"),
            break_it: Box::new(move |seq| {
                let path = frame_file(seq, "flow", frame);
                std::fs::remove_file(&path).unwrap();
                path
            }),
            says: "missing",
        });
        cases.push(Case {
            name: format!("the flow out of frame {frame} links to /dev/zero"),
            break_it: Box::new(move |seq| {
                let path = frame_file(seq, "flow", frame);
                replace_with_link(&path, "/dev/zero");
                path
            }),
            says: "not a regular file",
        });
    }
    cases
}
