//! The run folder as a record: `config.toml` (a folder made by another recipe is refused by
//! key, save for the keys that cannot change the result), `record.json` (the other inputs, see
//! [`super::record`]), checkpoints that need `--resume`, a finished run that is not trained
//! again without `--force`, and the final weights written atomically (see the layout in
//! [`super`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use tcod_data::formats::StagedFile;
use tcod_nets::SafetensorsOptions;

use super::checkpoint::{any_checkpoint, resume_point};
use super::record::{record_path, RunRecord};
use super::{io, TrainError};
use crate::recipe::{Network, Recipe};

/// Recipe keys that cannot change what a run computes (loader threads, the frame cache), so a
/// resume may change them.
const RESULT_NEUTRAL_KEYS: [&str; 2] = ["data.workers", "data.cache_frames"];

/// What a run folder holds of a run, removed by `--force` before training afresh (burn-train's
/// own per-round metric folders included).
const RUN_CONTENTS: [&str; 8] = [
    "checkpoints",
    "final",
    "log.jsonl",
    "record.json",
    "config.toml",
    "curves.png",
    "train",
    "valid",
];

/// The file of the trained weights in `RUN/final/`.
pub fn final_weights(run: &Path, network: Network) -> PathBuf {
    run.join("final").join(match network {
        Network::Temporal => "temporal.safetensors",
        Network::Spatial => "spatial.safetensors",
    })
}

/// A weights file, or a run folder standing for its final weights.
pub fn resolve_weights(path: &Path, network: Network) -> Result<PathBuf, TrainError> {
    if path.is_dir() {
        let weights = final_weights(path, network);
        if !weights.is_file() {
            return Err(TrainError::Setup(format!(
                "{} is a folder without {}: not a finished run of this network",
                path.display(),
                weights.strip_prefix(path).unwrap_or(&weights).display()
            )));
        }
        return Ok(weights);
    }
    match std::fs::metadata(path) {
        Err(error) if error.kind() == std::io::ErrorKind::NotFound => {
            return Err(TrainError::Setup(format!(
                "{}: no such file",
                path.display()
            )))
        }
        Err(error) => return Err(io(path)(error)),
        Ok(meta) if !meta.is_file() => {
            return Err(TrainError::Setup(format!(
                "{}: not a regular file (a device, FIFO or socket), so it holds no weights",
                path.display()
            )))
        }
        Ok(_) => {}
    }
    if path.extension().is_some_and(|e| e == "bpk") {
        return Err(TrainError::Setup(format!(
            "{}: a checkpoint of a training run (burn-train's record of the learner, not the \
             network's weights): give the run folder itself, whose final/ holds the weights, \
             or continue that run with --resume and its --out",
            path.display()
        )));
    }
    Ok(path.to_owned())
}

/// Where a run starts, once its folder is checked and its config and record written.
pub(super) struct RunFolder {
    /// The checkpoint resumed from.
    pub(super) last_round: Option<usize>,
    /// The steps that round's checkpoint recorded (0 for a new run).
    pub(super) first_step: usize,
}

/// How a run meets its folder.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Start {
    /// A new run: the folder holds no run yet.
    New,
    /// `--resume`: continue the run in the folder.
    Resume,
    /// `--force`: replace the run in the folder, if any.
    Afresh,
}

impl RunFolder {
    /// Checks `out` against `recipe` and `record` (same recipe and inputs, checkpoints only
    /// with `--resume`, a finished run neither resumed nor replaced without `--force`), and
    /// writes the resolved recipe to `out/config.toml` and the record to `out/record.json`.
    pub(super) fn prepare(
        out: &Path,
        recipe: &Recipe,
        record: &RunRecord,
        start: Start,
        total_steps: usize,
    ) -> Result<Self, TrainError> {
        refuse_non_folder(out, "the run folder")?;
        let checkpoints = out.join("checkpoints");
        refuse_non_folder(&checkpoints, "the run's checkpoint folder")?;
        let config_path = out.join("config.toml");
        let resolved = recipe.to_toml();
        let final_path = final_weights(out, recipe.network);
        let has_config = config_path.is_file();
        if start == Start::Afresh {
            clear_run(out)?;
        } else {
            if has_config {
                check_same_recipe(out, &config_path, &resolved)?;
            }
            let has_checkpoints = any_checkpoint(&checkpoints);
            match start {
                Start::New if final_path.exists() => {
                    return Err(TrainError::Setup(format!(
                        "{} holds a finished run (its weights are in {}): pass --force to train \
                         it again from the start, replacing them, or choose another --out",
                        out.display(),
                        final_path.display()
                    )))
                }
                Start::New if has_checkpoints => {
                    return Err(TrainError::Setup(format!(
                        "{} already holds checkpoints: pass --resume to continue it, --force to \
                         start it afresh, or choose another --out",
                        out.display()
                    )))
                }
                Start::Resume if !has_config && !has_checkpoints => {
                    return Err(TrainError::Setup(format!(
                        "nothing to resume: {} holds no run (no config.toml, no checkpoints); \
                         leave out --resume to start one there",
                        out.display()
                    )))
                }
                Start::Resume => {
                    if let Some(recorded) = RunRecord::read(out)? {
                        let differences = recorded.differences(record);
                        if !differences.is_empty() {
                            return Err(TrainError::Setup(format!(
                                "{} cannot be resumed with other inputs than it was trained \
                                 from (recorded in {}):\n  {}",
                                out.display(),
                                record_path(out).display(),
                                differences.join("\n  ")
                            )));
                        }
                    }
                }
                _ => {}
            }
        }
        // A finished run is not trained again by a resume either: falling back past a damaged
        // last checkpoint would replace final/ without --force.
        if start == Start::Resume && final_path.exists() {
            return Err(TrainError::Setup(format!(
                "{} is finished ({total_steps} steps); its weights are in {} (pass --force \
                 instead of --resume to train it again from the start)",
                out.display(),
                final_path.display()
            )));
        }
        std::fs::create_dir_all(&checkpoints).map_err(io(&checkpoints))?;
        let (last_round, first_step) = if start == Start::Resume {
            resume_from(out, &checkpoints)?
        } else {
            (None, 0)
        };
        tcod_data::formats::write_staged(&config_path, resolved.as_bytes())
            .map_err(|e| TrainError::Setup(e.to_string()))?;
        tcod_data::formats::write_staged(&record_path(out), record.to_json().as_bytes())
            .map_err(|e| TrainError::Setup(e.to_string()))?;
        Ok(Self {
            last_round,
            first_step,
        })
    }
}

/// A path that exists but is not a folder cannot be (part of) a run folder.
fn refuse_non_folder(path: &Path, what: &str) -> Result<(), TrainError> {
    match std::fs::metadata(path) {
        Ok(meta) if !meta.is_dir() => Err(TrainError::Setup(format!(
            "{}: {what} exists and is not a folder; remove it or choose another --out",
            path.display()
        ))),
        _ => Ok(()),
    }
}

/// Refuses a run folder whose `config.toml` is not this recipe (keys that cannot change the
/// result aside), or is not a recipe at all.
fn check_same_recipe(out: &Path, config_path: &Path, resolved: &str) -> Result<(), TrainError> {
    let existing =
        tcod_data::formats::read_text_bounded(config_path, 16 << 20).map_err(io(config_path))?;
    if let Err(error) = existing.parse::<toml::Value>() {
        return Err(TrainError::Setup(format!(
            "{}: not a recipe tcod wrote ({}): the run folder is damaged or is not one; pass \
             --force to replace it, or choose another --out",
            config_path.display(),
            error.message()
        )));
    }
    let differing: Vec<String> = differing_keys(&existing, resolved)
        .into_iter()
        .filter(|key| !RESULT_NEUTRAL_KEYS.contains(&key.as_str()))
        .collect();
    if !differing.is_empty() {
        return Err(TrainError::Setup(format!(
            "{} was made by a different recipe (differing keys: {}); use another --out, or \
             --force to replace that run",
            out.display(),
            differing.join(", ")
        )));
    }
    Ok(())
}

/// The newest intact checkpoint, saying which newer ones were passed over and why; an error
/// when there are checkpoints but none is intact (resuming must not quietly start afresh).
fn resume_from(out: &Path, checkpoints: &Path) -> Result<(Option<usize>, usize), TrainError> {
    let point = resume_point(checkpoints);
    let damaged: Vec<String> = point
        .damaged
        .iter()
        .map(|(round, damage)| format!("round {round}: {damage}"))
        .collect();
    match point.intact {
        Some((round, steps)) => {
            if !damaged.is_empty() {
                eprintln!(
                    "warning: passing over the newer checkpoint(s) that cannot be used \
                     ({}); resuming from round {round} at step {steps}, the newest intact one",
                    damaged.join("; ")
                );
            }
            Ok((Some(round), steps))
        }
        None if damaged.is_empty() => {
            eprintln!(
                "note: {} has no checkpoint yet (it stopped before its first): training from \
                 step 0",
                out.display()
            );
            Ok((None, 0))
        }
        None => Err(TrainError::Setup(format!(
            "{} has no intact checkpoint to resume from ({}); pass --force to start it \
             afresh, or choose another --out",
            out.display(),
            damaged.join("; ")
        ))),
    }
}

/// Removes what a run wrote into `out`, before `--force` trains it afresh.
fn clear_run(out: &Path) -> Result<(), TrainError> {
    for name in RUN_CONTENTS {
        let path = out.join(name);
        let Ok(meta) = std::fs::symlink_metadata(&path) else {
            continue;
        };
        if meta.is_dir() {
            std::fs::remove_dir_all(&path).map_err(io(&path))?;
        } else {
            std::fs::remove_file(&path).map_err(io(&path))?;
        }
    }
    Ok(())
}

/// Writes the final weights of a completed run.
pub(super) fn finish<N: tcod_nets::weights::FusionNetWeights>(
    net: &N,
    interrupted: bool,
    out: &Path,
    network: Network,
) -> Result<(Option<PathBuf>, bool), TrainError> {
    if interrupted {
        return Ok((None, true));
    }
    let path = final_weights(out, network);
    let folder = path.parent().expect("final/ has a parent");
    std::fs::create_dir_all(folder).map_err(io(folder))?;
    // Written beside and renamed: a run killed here must not leave a truncated file that a
    // later `tcod demo` or `--init` would take for the finished weights.
    let staged = StagedFile::new(&path);
    tcod_nets::weights::save_safetensors(net, staged.path(), SafetensorsOptions::default())?;
    staged.commit().map_err(|(file, error)| io(&file)(error))?;
    Ok((Some(path), false))
}

/// Dotted keys whose values differ between two TOML documents.
pub fn differing_keys(a: &str, b: &str) -> Vec<String> {
    fn flatten(prefix: &str, value: &toml::Value, out: &mut BTreeMap<String, String>) {
        match value {
            toml::Value::Table(table) => {
                for (key, value) in table {
                    let name = if prefix.is_empty() {
                        key.clone()
                    } else {
                        format!("{prefix}.{key}")
                    };
                    flatten(&name, value, out);
                }
            }
            other => {
                out.insert(prefix.to_owned(), other.to_string());
            }
        }
    }
    let parse = |text: &str| {
        let mut out = BTreeMap::new();
        if let Ok(value) = text.parse::<toml::Value>() {
            flatten("", &value, &mut out);
        }
        out
    };
    let (a, b) = (parse(a), parse(b));
    a.keys()
        .chain(b.keys())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .cloned()
        .collect()
}
