//! One writer per output. Before a command writes an output (a folder it stages and renames into
//! place, or a training run folder it keeps writing), it takes an exclusive OS lock on a small
//! file beside it, [`OutputLock::acquire`]; a second command meeting the lock fails at once
//! with the PID of the first, which the lock file holds. The lock is the operating system's
//! (`flock` on Unix, `LockFileEx` on Windows), so a killed writer releases it with its last
//! file descriptor: no stale lock can block a later run.
//!
//! The lock also makes cleaning up safe. A killed writer leaves its staging folder
//! (`.NAME.partial-PID`, see [`staging_name`]); whoever holds the lock of `NAME` knows that no
//! one else writes it, so [`remove_stale_staging`] removes those of dead processes.
//!
//! Names stay within the 255-byte name limit of common filesystems: a legal output name of up
//! to 255 bytes gets a lock file and staging names that fit, shortened with a hash of the whole
//! name when needed (so two long names sharing a beginning do not share a lock).

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

/// The longest file name (bytes) ext4, XFS, APFS and NTFS accept.
pub const MAX_NAME_BYTES: usize = 255;

/// What the staging names add to a target's name at most: `.` before, `.partial-` and a PID of
/// up to 10 digits after, and `.old` for the replaced folder of a forced commit.
const STAGING_OVERHEAD: usize = 1 + ".partial-".len() + 10 + ".old".len();

/// Why an output could not be locked.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another process holds the output's lock.
    #[error(
        "{target} is being written by another tcod process ({holder}, holding the lock {lock}); \
         wait for it to finish, or choose another output"
    )]
    Held {
        /// The output.
        target: PathBuf,
        /// The lock file.
        lock: PathBuf,
        /// `PID n`, or what is known when the holder has not written its PID yet.
        holder: String,
    },
    /// The lock file could not be created or locked.
    #[error("cannot lock {}: {source}", lock.display())]
    Io {
        /// The lock file.
        lock: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
}

/// An exclusive lock on one output, held until dropped (or until the process ends, however it
/// ends). Dropping it removes the lock file, so no litter is left beside the output.
#[derive(Debug)]
pub struct OutputLock {
    file: File,
    lock: PathBuf,
    target: PathBuf,
}

impl OutputLock {
    /// Takes the lock of `target` (which need not exist), failing at once with
    /// [`LockError::Held`] when another process holds it. The folder holding `target` must
    /// exist.
    pub fn acquire(target: &Path) -> Result<Self, LockError> {
        let lock = lock_path(target);
        let io = |source| LockError::Io {
            lock: lock.clone(),
            source,
        };
        // The holder removes the file on release: if it did so between our open and our lock,
        // we would hold a lock on a name no one else sees. Re-open until the locked file is the
        // one under the name.
        loop {
            let mut file = OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&lock)
                .map_err(io)?;
            match file.try_lock() {
                Ok(()) => {}
                Err(std::fs::TryLockError::WouldBlock) => {
                    return Err(LockError::Held {
                        target: target.to_path_buf(),
                        holder: holder_of(&mut file),
                        lock,
                    })
                }
                Err(std::fs::TryLockError::Error(e)) => return Err(io(e)),
            }
            if !same_file(&file, &lock) {
                continue;
            }
            file.set_len(0).map_err(io)?;
            file.rewind().map_err(io)?;
            writeln!(file, "{}", std::process::id()).map_err(io)?;
            file.sync_all().map_err(io)?;
            return Ok(Self {
                file,
                lock,
                target: target.to_path_buf(),
            });
        }
    }

    /// The output this lock guards.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// The lock file, beside the output.
    pub fn lock_file(&self) -> &Path {
        &self.lock
    }
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        // Removed while still held, so no one can lock the name in between.
        let _ = std::fs::remove_file(&self.lock);
        let _ = self.file.unlock();
    }
}

/// `PID n` of the lock file's holder, as it wrote it.
fn holder_of(file: &mut File) -> String {
    let mut text = String::new();
    let _ = file.read_to_string(&mut text);
    match text.trim().parse::<u32>() {
        Ok(pid) => format!("PID {pid}"),
        Err(_) => "a process that has not written its PID yet".into(),
    }
}

/// Whether the open `file` is the one named `path` now.
#[cfg(unix)]
fn same_file(file: &File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), std::fs::metadata(path)) {
        (Ok(open), Ok(named)) => open.dev() == named.dev() && open.ino() == named.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_file(_: &File, path: &Path) -> bool {
    // Windows cannot remove a file that is open, so the name cannot have moved on.
    path.exists()
}

/// The lock file of `target`: `.NAME.lock` beside it (within the name limit).
pub fn lock_path(target: &Path) -> PathBuf {
    let name = file_name(target);
    let limit = MAX_NAME_BYTES - ".".len() - ".lock".len();
    target.with_file_name(format!(".{}.lock", fitted(&name, limit)))
}

/// The staging folder name of `target_name` for process `pid`: `.NAME.partial-PID`, with NAME
/// shortened (and a hash of the whole name added) when the result, or its `.old` sibling,
/// would pass the name limit.
pub fn staging_name(target_name: &str, pid: u32) -> String {
    format!(
        ".{}.partial-{pid}",
        fitted(target_name, MAX_NAME_BYTES - STAGING_OVERHEAD)
    )
}

/// Removes the staging folders and files `target`'s writers left behind when they died (the
/// patterns of [`staging_name`] and of [`super::StagedFile`]: `.NAME.partial-PID`, its `.old`,
/// `.PID.partial.NAME`), and returns what it removed. Call it holding `target`'s
/// [`OutputLock`]: then no live process writes them. Those of a live process (a writer that
/// takes no lock) are left alone.
pub fn remove_stale_staging(target: &Path) -> std::io::Result<Vec<PathBuf>> {
    let name = file_name(target);
    let folder = match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let staging_prefix = format!(
        ".{}.partial-",
        fitted(&name, MAX_NAME_BYTES - STAGING_OVERHEAD)
    );
    let file_suffix = format!(".partial.{name}");
    let mut removed = Vec::new();
    let entries = match std::fs::read_dir(&folder) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(removed),
        Err(e) => return Err(e),
    };
    for entry in entries {
        let entry = entry?;
        let entry_name = entry.file_name().to_string_lossy().into_owned();
        let pid = if let Some(rest) = entry_name.strip_prefix(&staging_prefix) {
            rest.strip_suffix(".old")
                .unwrap_or(rest)
                .parse::<u32>()
                .ok()
        } else if let Some(rest) = entry_name
            .strip_prefix('.')
            .and_then(|r| r.strip_suffix(&file_suffix))
        {
            rest.parse::<u32>().ok()
        } else {
            None
        };
        let Some(pid) = pid else { continue };
        if pid == std::process::id() || process_alive(pid) {
            continue;
        }
        let path = entry.path();
        let kind = entry.file_type()?;
        if kind.is_dir() {
            std::fs::remove_dir_all(&path)?;
        } else {
            std::fs::remove_file(&path)?;
        }
        removed.push(path);
    }
    removed.sort();
    Ok(removed)
}

/// Whether process `pid` runs (Linux: its `/proc` entry; elsewhere unknown, so assumed alive
/// and its files kept).
fn process_alive(pid: u32) -> bool {
    let proc_root = Path::new("/proc/self");
    if !proc_root.exists() {
        return true;
    }
    Path::new("/proc").join(pid.to_string()).exists()
}

fn file_name(target: &Path) -> String {
    target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "output".into())
}

/// `name` itself when it has at most `limit` bytes, else its longest beginning that leaves
/// room for `~` and 16 hex digits of a hash of the whole name.
pub(crate) fn fitted(name: &str, limit: usize) -> String {
    if name.len() <= limit {
        return name.to_string();
    }
    let mut end = limit - 17;
    while !name.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}~{:016x}", &name[..end], fnv1a(name.as_bytes()))
}

/// FNV-1a, 64 bits: a hash that is the same in every process and build (the lock of a long
/// name must be found by every writer).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |hash, &byte| {
        (hash ^ byte as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_fails_at_once_naming_the_holders_pid_and_is_free_after_release() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out");
        let first = OutputLock::acquire(&target).unwrap();
        let error = OutputLock::acquire(&target).unwrap_err();
        let message = error.to_string();
        assert!(
            message.contains(&format!("PID {}", std::process::id())) && message.contains("out"),
            "{message}"
        );
        assert!(matches!(error, LockError::Held { .. }));
        let lock_file = first.lock_file().to_path_buf();
        assert!(lock_file.exists());
        drop(first);
        assert!(!lock_file.exists(), "no lock file is left behind");
        let again = OutputLock::acquire(&target).unwrap();
        assert_eq!(again.target(), target);
    }

    #[test]
    fn locks_of_different_outputs_do_not_meet() {
        let dir = tempfile::tempdir().unwrap();
        let _a = OutputLock::acquire(&dir.path().join("a")).unwrap();
        let _b = OutputLock::acquire(&dir.path().join("b")).unwrap();
    }

    #[test]
    fn a_lock_file_left_by_a_killed_writer_does_not_block() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out");
        std::fs::write(lock_path(&target), "4194303\n").unwrap();
        let lock = OutputLock::acquire(&target).unwrap();
        let pid = std::fs::read_to_string(lock.lock_file()).unwrap();
        assert_eq!(pid.trim(), std::process::id().to_string());
    }

    #[test]
    fn names_fit_the_limit_and_long_names_differ_by_their_hash() {
        for length in [1, 200, 231, 232, 245, 255] {
            let name = "n".repeat(length);
            let staging = staging_name(&name, u32::MAX);
            assert!(staging.len() + ".old".len() <= MAX_NAME_BYTES, "{length}");
            let lock = lock_path(Path::new(&name));
            assert!(lock.as_os_str().len() <= MAX_NAME_BYTES, "{length}");
        }
        assert_eq!(staging_name("out", 12), ".out.partial-12");
        let a = format!("{}a", "x".repeat(250));
        let b = format!("{}b", "x".repeat(250));
        assert_ne!(staging_name(&a, 1), staging_name(&b, 1));
        assert_ne!(lock_path(Path::new(&a)), lock_path(Path::new(&b)));
        // Multi-byte characters are cut at a character boundary.
        let wide = "é".repeat(127);
        assert!(staging_name(&wide, 1).len() <= MAX_NAME_BYTES);
    }

    #[test]
    fn stale_staging_of_dead_processes_is_removed_and_live_ones_kept() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out");
        let dead = 4_194_303; // above Linux's largest PID
        let stale_dir = dir.path().join(staging_name("out", dead));
        std::fs::create_dir_all(stale_dir.join("depth")).unwrap();
        let stale_old = dir
            .path()
            .join(format!("{}.old", staging_name("out", dead)));
        std::fs::create_dir(&stale_old).unwrap();
        let stale_file = dir.path().join(format!(".{dead}.partial.out"));
        std::fs::write(&stale_file, "half").unwrap();
        let live = dir.path().join(staging_name("out", 1));
        std::fs::create_dir(&live).unwrap();
        let other = dir.path().join(staging_name("other", dead));
        std::fs::create_dir(&other).unwrap();
        let removed = remove_stale_staging(&target).unwrap();
        let mut expected = vec![stale_dir.clone(), stale_old.clone(), stale_file.clone()];
        expected.sort();
        if Path::new("/proc/self").exists() {
            assert_eq!(removed, expected);
            assert!(!stale_dir.exists() && !stale_old.exists() && !stale_file.exists());
        }
        assert!(live.exists(), "PID 1 is alive");
        assert!(
            other.exists(),
            "another output's staging is not ours to remove"
        );
    }
}
