//! The one rule of every command that writes a folder: one writer per output (an OS lock on the
//! output, taken before anything else, so a second command meeting it fails at once naming the
//! first's PID), an existing output is refused unless `--force`, an output never lies in (or
//! holds, or is) an input, and results are written into a temporary folder beside the output
//! that is renamed into place only when the work is done, so a failed run leaves no
//! half-written results (and no mixture with an earlier run's). Temporary folders that killed
//! writers left behind are removed by the next writer of the same output, which says so.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use tcod_data::formats::{remove_stale_staging, staging_name, OutputLock};

/// A folder being written: `dir()` while working, [`StagedOutput::commit`] at the end. Dropped
/// without committing (an error on the way), it removes what it wrote. It holds the output's
/// lock from `begin` until it is committed or dropped.
#[derive(Debug)]
pub struct StagedOutput {
    target: PathBuf,
    staging: PathBuf,
    committed: bool,
    /// Released after `Drop` has removed an uncommitted staging folder (fields drop last).
    _lock: OutputLock,
}

/// Creates `folder` and its missing parents, naming the file that stands where a folder must be
/// (rather than the bare "File exists (os error 17)").
pub fn create_folder(folder: &Path, what: &str) -> anyhow::Result<()> {
    let mut ancestor = Some(folder);
    while let Some(path) = ancestor {
        if let Ok(metadata) = std::fs::metadata(path) {
            if !metadata.is_dir() {
                bail!(
                    "{what}: {} is a file, not a folder; remove it or choose another place",
                    path.display()
                );
            }
            break;
        }
        ancestor = path.parent().filter(|p| !p.as_os_str().is_empty());
    }
    std::fs::create_dir_all(folder)
        .with_context(|| format!("{what}: cannot create {}", folder.display()))
}

/// Takes the lock of `target` for `what` (e.g. `--out`), then removes the staging that killed
/// writers of it left, naming them in one line on stderr.
pub fn lock_output(target: &Path, what: &str) -> anyhow::Result<OutputLock> {
    let lock =
        OutputLock::acquire(target).with_context(|| format!("{what} {}", target.display()))?;
    let removed = remove_stale_staging(target)
        .with_context(|| format!("{what} {}: removing stale staging", target.display()))?;
    if !removed.is_empty() {
        let names: Vec<String> = removed.iter().map(|p| p.display().to_string()).collect();
        eprintln!(
            "removed {} staging folder(s) of killed writers of {}: {}",
            removed.len(),
            target.display(),
            names.join(", ")
        );
    }
    Ok(lock)
}

/// The absolute, symlink-free form of `path` as far as it exists, with the missing rest
/// appended (so an output folder that does not exist yet still compares with the inputs).
fn resolved(path: &Path) -> PathBuf {
    let absolute = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let mut existing = absolute.clone();
    let mut rest = Vec::new();
    while !existing.exists() {
        match (existing.file_name(), existing.parent()) {
            (Some(name), Some(parent)) => {
                rest.push(name.to_os_string());
                existing = parent.to_path_buf();
            }
            _ => return absolute,
        }
    }
    let mut out = existing.canonicalize().unwrap_or(existing);
    out.extend(rest.iter().rev());
    out
}

/// Refuses an output that is, lies inside or contains one of `inputs` (`what` names the
/// argument, e.g. `--output`).
pub fn refuse_aliasing(output: &Path, what: &str, inputs: &[(&str, &Path)]) -> anyhow::Result<()> {
    let out = resolved(output);
    for (name, input) in inputs {
        let input_path = resolved(input);
        if out == input_path || out.starts_with(&input_path) || input_path.starts_with(&out) {
            bail!(
                "{what} {} would overwrite or lie inside the input {name} {}: choose an output \
                 folder outside it",
                output.display(),
                input.display()
            );
        }
    }
    Ok(())
}

impl StagedOutput {
    /// Starts writing `target`. It must not exist (or be an empty folder) unless `force`; the
    /// temporary folder is created now, so an unwritable location fails before any work.
    pub fn begin(target: &Path, what: &str, force: bool) -> anyhow::Result<Self> {
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .with_context(|| format!("{what} {} does not name a folder", target.display()))?;
        let parent = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        create_folder(&parent, what)?;
        // Locked before the checks, so they cannot change under us.
        let lock = lock_output(target, what)?;
        if target.exists() {
            if !target.is_dir() {
                bail!(
                    "{what} {} exists and is not a folder; remove it or choose another",
                    target.display()
                );
            }
            let empty = std::fs::read_dir(target)
                .with_context(|| format!("{what} {}: cannot list it", target.display()))?
                .next()
                .is_none();
            if !empty && !force {
                bail!(
                    "{what} {} already exists and is not empty; pass --force to replace it, or \
                     choose another folder",
                    target.display()
                );
            }
        }
        let staging = parent.join(staging_name(&name, std::process::id()));
        if staging.exists() {
            std::fs::remove_dir_all(&staging)
                .with_context(|| format!("removing the stale {}", staging.display()))?;
        }
        std::fs::create_dir(&staging).with_context(|| {
            format!(
                "{what} {}: cannot write into {}",
                target.display(),
                parent.display()
            )
        })?;
        Ok(Self {
            target: target.to_path_buf(),
            staging,
            committed: false,
            _lock: lock,
        })
    }

    /// Where to write while working.
    pub fn dir(&self) -> &Path {
        &self.staging
    }

    /// Moves the finished folder into place (replacing an old one, which `begin` allowed only
    /// with `--force`).
    pub fn commit(mut self) -> anyhow::Result<()> {
        if self.target.exists() {
            // A name of this run's own, so a stale one from a crashed run cannot block the move.
            let old = PathBuf::from(format!("{}.old", self.staging.display()));
            if old.exists() {
                std::fs::remove_dir_all(&old)
                    .with_context(|| format!("removing the stale {}", old.display()))?;
            }
            std::fs::rename(&self.target, &old)
                .with_context(|| format!("moving the old {} aside", self.target.display()))?;
            if let Err(error) = std::fs::rename(&self.staging, &self.target) {
                // Put the old results back and keep the new ones where they are: nothing lost.
                let _ = std::fs::rename(&old, &self.target);
                self.committed = true;
                return Err(error).with_context(|| {
                    format!(
                        "moving the results into {} (they are kept in {})",
                        self.target.display(),
                        self.staging.display()
                    )
                });
            }
            self.committed = true;
            if let Err(error) = std::fs::remove_dir_all(&old) {
                eprintln!(
                    "warning: the results are in {}, but the replaced folder {} could not be removed: {error}",
                    self.target.display(),
                    old.display()
                );
            }
        } else {
            std::fs::rename(&self.staging, &self.target)
                .with_context(|| format!("moving the results into {}", self.target.display()))?;
            self.committed = true;
        }
        Ok(())
    }
}

impl Drop for StagedOutput {
    fn drop(&mut self) {
        if !self.committed {
            // Best effort: a failed run must not leave a half-written folder behind.
            let _ = std::fs::remove_dir_all(&self.staging);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_forced_replacement_swaps_folders_even_with_a_stale_old_one_beside() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out");
        std::fs::create_dir(&target).unwrap();
        std::fs::write(target.join("old.txt"), "old").unwrap();
        let staged = StagedOutput::begin(&target, "--out", true).unwrap();
        // Left by a crashed run of the same pid: must not block the move.
        let stale = PathBuf::from(format!("{}.old", staged.dir().display()));
        std::fs::create_dir_all(stale.join("x")).unwrap();
        std::fs::write(staged.dir().join("new.txt"), "new").unwrap();
        staged.commit().unwrap();
        assert!(target.join("new.txt").exists() && !target.join("old.txt").exists());
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(left.len(), 1, "only the output remains: {left:?}");
    }

    #[test]
    fn an_existing_output_needs_force_and_a_failed_run_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out");
        std::fs::create_dir(&target).unwrap();
        std::fs::write(target.join("old.txt"), "old").unwrap();
        let error = StagedOutput::begin(&target, "--out", false).unwrap_err();
        assert!(error.to_string().contains("--force"), "{error}");
        {
            let staged = StagedOutput::begin(&target, "--out", true).unwrap();
            std::fs::write(staged.dir().join("new.txt"), "new").unwrap();
            // Dropped without commit: the old output stays whole, the staging folder goes.
        }
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        assert!(target.join("old.txt").is_file());
        let staged = StagedOutput::begin(&target, "--out", true).unwrap();
        std::fs::write(staged.dir().join("new.txt"), "new").unwrap();
        staged.commit().unwrap();
        assert!(target.join("new.txt").is_file() && !target.join("old.txt").exists());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn a_second_writer_of_one_output_fails_at_once_naming_the_first() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out");
        let first = StagedOutput::begin(&target, "--out", false).unwrap();
        let error = StagedOutput::begin(&target, "--out", true).unwrap_err();
        let message = format!("{error:#}");
        assert!(
            message.contains(&format!("PID {}", std::process::id())),
            "{message}"
        );
        std::fs::write(first.dir().join("a.txt"), "a").unwrap();
        first.commit().unwrap();
        // Free again once committed; the output holds only the first writer's results.
        let second = StagedOutput::begin(&target, "--out", true).unwrap();
        drop(second);
        assert!(target.join("a.txt").is_file());
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(left.len(), 1, "no lock or staging left: {left:?}");
    }

    #[test]
    fn a_long_legal_name_is_staged_and_a_file_in_the_way_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("o".repeat(245));
        let staged = StagedOutput::begin(&target, "--out", false).unwrap();
        staged.commit().unwrap();
        assert!(target.is_dir());
        std::fs::write(dir.path().join("checkpoints"), "").unwrap();
        let error = StagedOutput::begin(&dir.path().join("checkpoints/run"), "--out", false)
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("checkpoints is a file, not a folder"),
            "{error}"
        );
    }

    #[test]
    fn outputs_inside_or_around_inputs_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("seq");
        std::fs::create_dir(&input).unwrap();
        for output in [input.clone(), input.join("out"), dir.path().to_path_buf()] {
            assert!(refuse_aliasing(&output, "--output", &[("--input", &input)]).is_err());
        }
        assert!(refuse_aliasing(&dir.path().join("o"), "--output", &[("--input", &input)]).is_ok());
    }
}
