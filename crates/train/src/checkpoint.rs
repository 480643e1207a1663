//! burn-train checkpoints written atomically: each record goes to a temporary file in the same
//! folder, is flushed, and is renamed over its final name, so a write killed midway leaves the
//! previous checkpoint as it was (burn-train's own file checkpointer writes in place).

use std::path::{Path, PathBuf};

use burn::train::checkpoint::{Checkpoint, Checkpointer, CheckpointerError};

/// `DIR/<name>-<round>.bpk`, written through `DIR/.<name>-<round>.bpk.partial`.
pub struct AtomicCheckpointer {
    directory: PathBuf,
    name: String,
}

impl AtomicCheckpointer {
    pub fn new(directory: &Path, name: &str) -> std::io::Result<Self> {
        std::fs::create_dir_all(directory)?;
        Ok(Self {
            directory: directory.to_owned(),
            name: name.to_owned(),
        })
    }

    pub fn path(&self, round: usize) -> PathBuf {
        self.directory.join(format!("{}-{round}.bpk", self.name))
    }

    fn partial_path(&self, round: usize) -> PathBuf {
        self.directory
            .join(format!(".{}-{round}.bpk.partial", self.name))
    }
}

impl<R: Checkpoint> Checkpointer<R> for AtomicCheckpointer {
    fn save(&self, round: usize, record: R) -> Result<(), CheckpointerError> {
        let partial = self.partial_path(round);
        record.save(partial.clone())?;
        std::fs::File::open(&partial)
            .and_then(|f| f.sync_all())
            .map_err(CheckpointerError::IOError)?;
        std::fs::rename(&partial, self.path(round)).map_err(CheckpointerError::IOError)
    }

    fn delete(&self, round: usize) -> Result<(), CheckpointerError> {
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

/// The rounds of `directory` whose model, optimiser and scheduler records are all complete.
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
        .collect();
    rounds.sort_unstable();
    rounds
}
