//! burn-train checkpoints written atomically through [`StagedFile`]: each record goes to a
//! temporary file in the same folder, is flushed, and is renamed over its final name, so a
//! write killed midway leaves the previous checkpoint as it was (burn-train's own file
//! checkpointer writes in place).

use std::path::{Path, PathBuf};

use burn::train::checkpoint::{Checkpoint, Checkpointer, CheckpointerError};
use tcod_data::formats::{write_staged, StagedFile};

use crate::run::schedule::StepCursor;

/// `DIR/<name>-<round>.bpk`, each written through a [`StagedFile`].
pub struct AtomicCheckpointer {
    directory: PathBuf,
    name: String,
    /// For the model's checkpointer: writes `steps-<round>.json` beside each record, the
    /// steps done at that round's end (rounds cut short by a stop are shorter).
    cursor: Option<StepCursor>,
}

impl AtomicCheckpointer {
    pub fn new(directory: &Path, name: &str) -> std::io::Result<Self> {
        std::fs::create_dir_all(directory)?;
        Ok(Self {
            directory: directory.to_owned(),
            name: name.to_owned(),
            cursor: None,
        })
    }

    /// Also records the steps done with each checkpoint.
    pub fn with_steps(mut self, cursor: StepCursor) -> Self {
        self.cursor = Some(cursor);
        self
    }

    pub fn path(&self, round: usize) -> PathBuf {
        self.directory.join(format!("{}-{round}.bpk", self.name))
    }
}

impl<R: Checkpoint> Checkpointer<R> for AtomicCheckpointer {
    fn save(&self, round: usize, record: R) -> Result<(), CheckpointerError> {
        let staged = StagedFile::new(&self.path(round));
        record.save(staged.path().to_path_buf())?;
        staged
            .commit()
            .map_err(|(_, error)| CheckpointerError::IOError(error))?;
        if let Some(steps) = self.cursor.as_ref().and_then(|c| c.steps_at_end_of(round)) {
            let path = steps_path(&self.directory, round);
            write_staged(&path, format!("{{\"steps\": {steps}}}\n").as_bytes())
                .map_err(|error| CheckpointerError::IOError(std::io::Error::other(error)))?;
        }
        Ok(())
    }

    fn delete(&self, round: usize) -> Result<(), CheckpointerError> {
        let mut paths = vec![self.path(round)];
        if self.cursor.is_some() {
            paths.push(steps_path(&self.directory, round));
        }
        for path in paths {
            if path.exists() {
                std::fs::remove_file(path).map_err(CheckpointerError::IOError)?;
            }
        }
        Ok(())
    }

    fn restore(&self, round: usize) -> Result<R, CheckpointerError> {
        R::load(self.path(round))
    }
}

fn steps_path(directory: &Path, round: usize) -> PathBuf {
    directory.join(format!("steps-{round}.json"))
}

/// The steps done at the end of `round`, as its checkpoint recorded them.
pub fn steps_of_round(directory: &Path, round: usize) -> Option<usize> {
    let text = std::fs::read_to_string(steps_path(directory, round)).ok()?;
    let value: serde_json::Value = serde_json::from_str(&text).ok()?;
    value.get("steps")?.as_u64().map(|s| s as usize)
}

/// The rounds of `directory` whose model, optimiser and scheduler records and step count are
/// all complete, in increasing order.
pub fn complete_rounds(directory: &Path) -> Vec<usize> {
    let round_of = |prefix: &str| -> Vec<usize> {
        let Ok(entries) = std::fs::read_dir(directory) else {
            return Vec::new();
        };
        entries
            .filter_map(Result::ok)
            .filter_map(|e| {
                let name = e.file_name().into_string().ok()?;
                name.strip_prefix(prefix)?
                    .strip_suffix(".bpk")?
                    .parse::<usize>()
                    .ok()
            })
            .collect()
    };
    let optim = round_of("optim-");
    let scheduler = round_of("scheduler-");
    let mut rounds: Vec<usize> = round_of("model-")
        .into_iter()
        .filter(|r| optim.contains(r) && scheduler.contains(r))
        .filter(|&r| steps_of_round(directory, r).is_some())
        .collect();
    rounds.sort_unstable();
    rounds
}
