//! The run folder as a record: `config.toml` (a folder made by another recipe is refused by
//! key), checkpoints that need `--resume`, a finished run that is not trained again, and the
//! final weights written atomically (see the layout in [`super`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use tcod_data::formats::StagedFile;
use tcod_nets::SafetensorsOptions;

use super::checkpoint::{complete_rounds, steps_of_round};
use super::{io, TrainError};
use crate::recipe::{Network, Recipe};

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
    if !path.is_file() {
        return Err(TrainError::Setup(format!(
            "{}: no such file",
            path.display()
        )));
    }
    Ok(path.to_owned())
}

/// Where a run starts, once its folder is checked and its config written.
pub(super) struct RunFolder {
    /// The last complete round when resuming.
    pub(super) last_round: Option<usize>,
    /// The steps that round's checkpoint recorded (0 for a new run).
    pub(super) first_step: usize,
}

impl RunFolder {
    /// Checks `out` against `recipe` (same config, checkpoints only with `resume`, not already
    /// finished after `total_steps`) and writes the resolved recipe to `out/config.toml`.
    pub(super) fn prepare(
        out: &Path,
        recipe: &Recipe,
        resume: bool,
        total_steps: usize,
    ) -> Result<Self, TrainError> {
        let checkpoints = out.join("checkpoints");
        std::fs::create_dir_all(&checkpoints).map_err(io(&checkpoints))?;
        let config_path = out.join("config.toml");
        let resolved = recipe.to_toml();
        let done_rounds = complete_rounds(&checkpoints);
        if config_path.is_file() {
            let existing = std::fs::read_to_string(&config_path).map_err(io(&config_path))?;
            let differing = differing_keys(&existing, &resolved);
            if !differing.is_empty() {
                return Err(TrainError::Setup(format!(
                    "{} was made by a different recipe (differing keys: {}); use another --out",
                    out.display(),
                    differing.join(", ")
                )));
            }
        }
        if !done_rounds.is_empty() && !resume {
            return Err(TrainError::Setup(format!(
            "{} already holds checkpoints: pass --resume to continue it, or choose another --out",
            out.display()
        )));
        }
        tcod_data::formats::write_staged(&config_path, resolved.as_bytes())
            .map_err(|e| TrainError::Setup(e.to_string()))?;
        let last_round = if resume {
            done_rounds.last().copied()
        } else {
            None
        };
        let first_step = last_round
            .and_then(|r| steps_of_round(&checkpoints, r))
            .unwrap_or(0);
        if first_step >= total_steps && final_weights(out, recipe.network).is_file() {
            return Err(TrainError::Setup(format!(
                "{} is finished ({total_steps} steps); its weights are in {}",
                out.display(),
                final_weights(out, recipe.network).display()
            )));
        }
        Ok(Self {
            last_round,
            first_step,
        })
    }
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
