//! The one rule of every command that writes a folder: an existing output is refused unless
//! `--force`, an output never lies in (or holds, or is) an input, and results are written into
//! a temporary folder beside the output that is renamed into place only when the work is done,
//! so a failed run leaves no half-written results (and no mixture with an earlier run's).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

/// A folder being written: `dir()` while working, [`StagedOutput::commit`] at the end. Dropped
/// without committing (an error on the way), it removes what it wrote.
#[derive(Debug)]
pub struct StagedOutput {
    target: PathBuf,
    staging: PathBuf,
    committed: bool,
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
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .with_context(|| format!("{what} {} does not name a folder", target.display()))?;
        let parent = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent)
            .with_context(|| format!("{what}: cannot create {}", parent.display()))?;
        let staging = parent.join(format!(".{name}.partial-{}", std::process::id()));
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
