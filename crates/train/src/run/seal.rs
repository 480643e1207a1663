//! The seal of a checkpoint: `checkpoints/seal-N.txt`, written after every file of round `N`
//! (the model, optimiser and scheduler records and tcod's step count) is in place, lists each
//! with its length and SHA-256, and ends with the SHA-256 of those lines.
//!
//! ```text
//! model-3.bpk 5301824 9f2c…
//! optim-3.bpk 10603712 41aa…
//! scheduler-3.bpk 96 07de…
//! steps-3.json 15 c3b1…
//! seal 5e0f…
//! ```
//!
//! A round is resumable only when its seal is there and every file still matches it: a file
//! truncated, flipped or replaced after the checkpoint, a write killed midway (no seal yet) and
//! a seal damaged itself all make the round unusable, and resuming falls back to the newest
//! round that is whole. Because the seal comes last, it is also the commit of the checkpoint:
//! burn-train writes the three records on three threads, in no fixed order.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use sha2::{Digest, Sha256};

/// The files a round's checkpoint consists of, in the order the seal lists them.
pub const PARTS: [&str; 3] = ["model", "optim", "scheduler"];

/// `DIR/<part>-<round>.bpk`.
pub fn record_path(directory: &Path, part: &str, round: usize) -> PathBuf {
    directory.join(format!("{part}-{round}.bpk"))
}

/// `DIR/steps-<round>.json`: the steps done when the round ended.
pub fn steps_path(directory: &Path, round: usize) -> PathBuf {
    directory.join(format!("steps-{round}.json"))
}

/// `DIR/seal-<round>.txt`.
pub fn seal_path(directory: &Path, round: usize) -> PathBuf {
    directory.join(format!("seal-{round}.txt"))
}

/// Every file the seal of `round` covers.
fn covered(directory: &Path, round: usize) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = PARTS
        .iter()
        .map(|part| record_path(directory, part, round))
        .collect();
    files.push(steps_path(directory, round));
    files
}

/// The SHA-256 of a file, in hex, and its length.
pub fn file_digest(path: &Path) -> std::io::Result<(u64, String)> {
    let mut file = std::fs::File::open(path)?;
    let mut hasher = Sha256::new();
    let mut buffer = vec![0u8; 1 << 16];
    let mut length = 0u64;
    loop {
        let read = file.read(&mut buffer)?;
        if read == 0 {
            break;
        }
        hasher.update(&buffer[..read]);
        length += read as u64;
    }
    Ok((length, hex(&hasher.finalize())))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn text_digest(text: &str) -> String {
    hex(&Sha256::digest(text.as_bytes()))
}

/// The text of the seal of `round`, from the files as they are now.
pub fn seal_text(directory: &Path, round: usize) -> std::io::Result<String> {
    let mut body = String::new();
    for path in covered(directory, round) {
        let (length, digest) = file_digest(&path)
            .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", path.display())))?;
        let name = path.file_name().unwrap_or_default().to_string_lossy();
        body.push_str(&format!("{name} {length} {digest}\n"));
    }
    let own = text_digest(&body);
    Ok(format!("{body}seal {own}\n"))
}

/// Why a round cannot be resumed from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// The file at fault.
    pub file: PathBuf,
    pub problem: String,
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.file.display(), self.problem)
    }
}

/// Checks every file of `round` against its seal.
pub fn verify(directory: &Path, round: usize) -> Result<(), Damage> {
    let seal = seal_path(directory, round);
    let damage = |file: &Path, problem: String| Damage {
        file: file.to_owned(),
        problem,
    };
    let text = match std::fs::read(&seal) {
        Ok(bytes) => {
            String::from_utf8(bytes).map_err(|_| damage(&seal, "damaged (not text)".into()))?
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(damage(
                &seal,
                "missing: the checkpoint was not completed (its write was cut short)".into(),
            ))
        }
        Err(e) => return Err(damage(&seal, format!("cannot be read: {e}"))),
    };
    // The seal's own last line covers the lines above it, so a damaged seal is seen as such
    // instead of passing off wrong lengths or digests.
    let body_end = text.trim_end_matches('\n').rfind('\n').map_or(0, |i| i + 1);
    let (body, last) = text.split_at(body_end);
    let own = last
        .strip_suffix('\n')
        .and_then(|l| l.strip_prefix("seal "));
    if own != Some(text_digest(body).as_str()) {
        return Err(damage(
            &seal,
            "damaged (its own checksum does not match)".into(),
        ));
    }
    let mut listed: BTreeMap<String, (u64, String)> = BTreeMap::new();
    for line in body.lines() {
        let fields: Vec<&str> = line.split(' ').collect();
        let [name, length, digest] = fields[..] else {
            return Err(damage(&seal, format!("damaged (line {line:?})")));
        };
        let length = length
            .parse::<u64>()
            .map_err(|_| damage(&seal, format!("damaged (line {line:?})")))?;
        listed.insert(name.to_owned(), (length, digest.to_owned()));
    }
    for path in covered(directory, round) {
        let name = path.file_name().unwrap_or_default().to_string_lossy();
        let Some((length, digest)) = listed.get(name.as_ref()) else {
            return Err(damage(&seal, format!("does not list {name}")));
        };
        let (actual_length, actual_digest) = match file_digest(&path) {
            Ok(found) => found,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(damage(&path, "missing".into()))
            }
            Err(e) => return Err(damage(&path, format!("cannot be read: {e}"))),
        };
        if actual_length != *length {
            return Err(damage(
                &path,
                format!(
                    "{actual_length} bytes where the seal records {length} (truncated or altered)"
                ),
            ));
        }
        if actual_digest != *digest {
            return Err(damage(
                &path,
                "its content does not match the checksum of its seal (damaged)".into(),
            ));
        }
    }
    Ok(())
}

/// Joins the three checkpointers of a run: each reports the record it wrote, and whoever
/// completes a round (with its step count) calls `seal` for it.
#[derive(Default)]
pub struct SealBook {
    written: Mutex<BTreeMap<usize, Vec<&'static str>>>,
}

impl SealBook {
    /// Records that `part` of `round` is on disk; true when this completes the round.
    pub fn written(&self, round: usize, part: &'static str) -> bool {
        let mut written = self.written.lock().unwrap_or_else(|e| e.into_inner());
        let parts = written.entry(round).or_default();
        if !parts.contains(&part) {
            parts.push(part);
        }
        if parts.len() == PARTS.len() {
            written.remove(&round);
            return true;
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn round_on_disk(directory: &Path, round: usize, seed: u64) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        for (part, length) in PARTS.iter().zip([3000, 1500, 40]) {
            let bytes: Vec<u8> = (0..length).map(|_| rng.gen()).collect();
            std::fs::write(record_path(directory, part, round), bytes).unwrap();
        }
        std::fs::write(steps_path(directory, round), "{\"steps\": 6}\n").unwrap();
        let text = seal_text(directory, round).unwrap();
        std::fs::write(seal_path(directory, round), text).unwrap();
    }

    #[test]
    fn an_untouched_round_verifies_and_a_missing_seal_is_an_unfinished_checkpoint() {
        let dir = tempfile::tempdir().unwrap();
        round_on_disk(dir.path(), 2, 1);
        assert_eq!(verify(dir.path(), 2), Ok(()));
        std::fs::remove_file(seal_path(dir.path(), 2)).unwrap();
        let damage = verify(dir.path(), 2).unwrap_err();
        assert!(damage.problem.contains("not completed"), "{damage}");
    }

    /// Any truncation and any single byte flip of any file of a round, the seal included, is
    /// caught (seeded offsets and flip masks over every file).
    #[test]
    fn every_truncation_and_byte_flip_is_detected() {
        let dir = tempfile::tempdir().unwrap();
        round_on_disk(dir.path(), 1, 7);
        let mut files = covered(dir.path(), 1);
        files.push(seal_path(dir.path(), 1));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(26);
        let mut cases = 0;
        for file in &files {
            let original = std::fs::read(file).unwrap();
            let mut offsets: Vec<usize> =
                (0..64).map(|_| rng.gen_range(0..original.len())).collect();
            offsets.extend([0, original.len() - 1]);
            for &offset in &offsets {
                let mut flipped = original.clone();
                flipped[offset] ^= rng.gen_range(1..=255u8);
                std::fs::write(file, &flipped).unwrap();
                assert!(
                    verify(dir.path(), 1).is_err(),
                    "{}: flip at {offset} not detected",
                    file.display()
                );
                std::fs::write(file, &original[..offset]).unwrap();
                assert!(
                    verify(dir.path(), 1).is_err(),
                    "{}: truncation to {offset} bytes not detected",
                    file.display()
                );
                cases += 2;
            }
            std::fs::write(file, &original).unwrap();
            assert_eq!(verify(dir.path(), 1), Ok(()));
        }
        assert!(cases >= 600, "{cases} cases");
    }

    #[test]
    fn the_book_completes_a_round_once_all_three_records_are_in() {
        let book = SealBook::default();
        assert!(!book.written(4, "optim"));
        assert!(!book.written(4, "optim"));
        assert!(!book.written(4, "scheduler"));
        assert!(book.written(4, "model"));
        assert!(!book.written(5, "model"));
    }
}
