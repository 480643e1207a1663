//! burn-train checkpoints written atomically and sealed: each record goes to a temporary file
//! in the same folder, is flushed, and is renamed over its final name, so a write killed
//! midway leaves the previous checkpoint as it was (burn-train's own file checkpointer writes
//! in place); once the three records of a round are in, the round's step count and its seal
//! (see [`super::seal`]) follow. Resuming takes the newest round whose seal still matches its
//! files, so a checkpoint damaged on disk is never handed to burn-train (which panics on a
//! record it cannot read).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use burn::train::checkpoint::{Checkpoint, Checkpointer, CheckpointerError};
use tcod_data::formats::{write_staged, StagedFile};

use super::seal::{self, record_path, seal_path, steps_path, Damage, SealBook, PARTS};
use crate::run::schedule::StepCursor;

/// What a round's end must make sure of before its checkpoint may be sealed, given the steps
/// done: `Ok(true)` seal it, `Ok(false)` discard it (the losses diverged: weights worth
/// nothing), `Err` fail the run (the log could not keep up, so the record would be untrue).
pub type BeforeSeal = Box<dyn Fn(usize) -> Result<bool, String> + Send + Sync>;

/// What the three checkpointers of a run share: which records of which round are written, the
/// steps of each round, and the check before sealing.
pub struct RoundSealer {
    directory: PathBuf,
    book: SealBook,
    cursor: StepCursor,
    before_seal: BeforeSeal,
}

impl RoundSealer {
    pub fn new(directory: &Path, cursor: StepCursor, before_seal: BeforeSeal) -> Arc<Self> {
        Arc::new(Self {
            directory: directory.to_owned(),
            book: SealBook::default(),
            cursor,
            before_seal,
        })
    }

    /// Called by each checkpointer once its record of `round` is in place.
    fn written(&self, round: usize, part: &'static str) -> Result<(), CheckpointerError> {
        if !self.book.written(round, part) {
            return Ok(());
        }
        let other = |error: String| CheckpointerError::IOError(std::io::Error::other(error));
        let steps = self.cursor.steps_at_end_of(round).ok_or_else(|| {
            other(format!(
                "round {round} was checkpointed before its training split ended"
            ))
        })?;
        if !(self.before_seal)(steps).map_err(other)? {
            remove_round(&self.directory, round).map_err(CheckpointerError::IOError)?;
            return Ok(());
        }
        let path = steps_path(&self.directory, round);
        write_staged(&path, format!("{{\"steps\": {steps}}}\n").as_bytes())
            .map_err(|error| other(error.to_string()))?;
        let text = seal::seal_text(&self.directory, round).map_err(CheckpointerError::IOError)?;
        write_staged(&seal_path(&self.directory, round), text.as_bytes())
            .map_err(|error| other(error.to_string()))
    }
}

/// Removes every file of `round`, its seal first (so no seal outlives a file it covers).
fn remove_round(directory: &Path, round: usize) -> std::io::Result<()> {
    let mut paths = vec![seal_path(directory, round), steps_path(directory, round)];
    paths.extend(PARTS.iter().map(|part| record_path(directory, part, round)));
    for path in paths {
        match std::fs::remove_file(&path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(e),
            _ => {}
        }
    }
    Ok(())
}

/// `DIR/<part>-<round>.bpk`, each written through a [`StagedFile`] and reported to the run's
/// [`RoundSealer`].
pub struct AtomicCheckpointer {
    directory: PathBuf,
    part: &'static str,
    sealer: Arc<RoundSealer>,
}

impl AtomicCheckpointer {
    /// The checkpointer of `part` (one of [`PARTS`]).
    pub fn new(sealer: &Arc<RoundSealer>, part: &'static str) -> std::io::Result<Self> {
        std::fs::create_dir_all(&sealer.directory)?;
        Ok(Self {
            directory: sealer.directory.clone(),
            part,
            sealer: sealer.clone(),
        })
    }

    pub fn path(&self, round: usize) -> PathBuf {
        record_path(&self.directory, self.part, round)
    }
}

impl<R: Checkpoint> Checkpointer<R> for AtomicCheckpointer {
    fn save(&self, round: usize, record: R) -> Result<(), CheckpointerError> {
        let staged = StagedFile::new(&self.path(round));
        record.save(staged.path().to_path_buf())?;
        staged
            .commit()
            .map_err(|(_, error)| CheckpointerError::IOError(error))?;
        self.sealer.written(round, self.part)
    }

    fn delete(&self, round: usize) -> Result<(), CheckpointerError> {
        // The model's checkpointer takes the seal and the step count with it, before its record.
        if self.part == PARTS[0] {
            for path in [
                seal_path(&self.directory, round),
                steps_path(&self.directory, round),
            ] {
                if path.exists() {
                    std::fs::remove_file(path).map_err(CheckpointerError::IOError)?;
                }
            }
        }
        let path = self.path(round);
        if path.exists() {
            std::fs::remove_file(path).map_err(CheckpointerError::IOError)?;
        }
        Ok(())
    }

    fn restore(&self, round: usize) -> Result<R, CheckpointerError> {
        R::load(self.path(round))
    }
}

/// The steps done at the end of `round`, as its checkpoint recorded them.
pub fn steps_of_round(directory: &Path, round: usize) -> Option<usize> {
    let text = std::fs::read_to_string(steps_path(directory, round)).ok()?;
    let value: serde_json::Value = serde_json::from_str(&text).ok()?;
    value.get("steps")?.as_u64().map(|s| s as usize)
}

/// Every round of `directory` with any file of its checkpoint, in increasing order.
fn rounds_present(directory: &Path) -> Vec<usize> {
    let Ok(entries) = std::fs::read_dir(directory) else {
        return Vec::new();
    };
    let mut rounds: Vec<usize> = entries
        .filter_map(Result::ok)
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            let (stem, extension) = name.rsplit_once('.')?;
            let (prefix, round) = stem.rsplit_once('-')?;
            let known = matches!(
                (prefix, extension),
                ("model" | "optim" | "scheduler", "bpk") | ("steps", "json") | ("seal", "txt")
            );
            known.then(|| round.parse::<usize>().ok()).flatten()
        })
        .collect();
    rounds.sort_unstable();
    rounds.dedup();
    rounds
}

/// The round a resume starts from: the newest intact one, and the newer ones passed over.
#[derive(Debug, Default)]
pub struct ResumePoint {
    /// `(round, steps done)` of the newest intact checkpoint, if any.
    pub intact: Option<(usize, usize)>,
    /// Newer rounds that are not intact, newest first, with what is wrong with each.
    pub damaged: Vec<(usize, Damage)>,
}

/// Verifies the rounds of `directory`, newest first, until one is intact.
pub fn resume_point(directory: &Path) -> ResumePoint {
    let mut point = ResumePoint::default();
    for round in rounds_present(directory).into_iter().rev() {
        let steps = seal::verify(directory, round).and_then(|()| {
            steps_of_round(directory, round).ok_or_else(|| Damage {
                file: steps_path(directory, round),
                problem: "does not hold a step count".into(),
            })
        });
        match steps {
            Ok(steps) => {
                point.intact = Some((round, steps));
                break;
            }
            Err(damage) => point.damaged.push((round, damage)),
        }
    }
    point
}

/// The rounds of `directory` whose files all match their seal, in increasing order.
pub fn complete_rounds(directory: &Path) -> Vec<usize> {
    rounds_present(directory)
        .into_iter()
        .filter(|&round| seal::verify(directory, round).is_ok())
        .collect()
}

/// Whether `directory` holds any file of any checkpoint, intact or not.
pub fn any_checkpoint(directory: &Path) -> bool {
    !rounds_present(directory).is_empty()
}
