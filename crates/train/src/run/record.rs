//! `RUN/record.json`: what a run was trained from besides its recipe — the weights it started
//! from and, for Φ, the Θ it fused with, each identified by the SHA-256 of its file; the
//! sequences it trained and validated on, with their frame counts and sizes; the number of
//! devices (each step takes one batch per device, so it shapes every batch).
//!
//! A resume compares the record with what it is given and refuses a difference, naming both:
//! continuing Φ on another Θ, or on other data, would give a run that no single set of inputs
//! explains.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::seal::file_digest;
use super::TrainError;
use crate::sources::sequence::SequenceSource;

/// A weights file as the run used it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct WeightsIdentity {
    /// As given (a run folder resolves to its final weights).
    pub path: String,
    pub sha256: String,
}

impl WeightsIdentity {
    /// Hashes `file`.
    pub fn of(file: &Path) -> Result<Self, TrainError> {
        let (_, sha256) = file_digest(file).map_err(super::io(file))?;
        Ok(Self {
            path: file.display().to_string(),
            sha256,
        })
    }
}

impl std::fmt::Display for WeightsIdentity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let short = self.sha256.get(..16).unwrap_or(&self.sha256);
        write!(f, "{} (sha256 {short}…)", self.path)
    }
}

/// One sequence as the run read it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SourceIdentity {
    pub name: String,
    pub frames: usize,
    /// `[width, height]`.
    pub size: [usize; 2],
}

impl SourceIdentity {
    pub fn of(source: &dyn SequenceSource) -> Self {
        let (width, height) = source.size();
        Self {
            name: source.name().to_owned(),
            frames: source.frame_count(),
            size: [width, height],
        }
    }
}

impl std::fmt::Display for SourceIdentity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} ({} frames of {}x{})",
            self.name, self.frames, self.size[0], self.size[1]
        )
    }
}

/// The record of one run.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunRecord {
    pub devices: usize,
    /// `--init`: the weights the run started from.
    pub init: Option<WeightsIdentity>,
    /// `--temporal`: for Φ on d_f, the frozen Θ its samples were fused with.
    pub temporal: Option<WeightsIdentity>,
    pub training: Vec<SourceIdentity>,
    pub validation: Vec<SourceIdentity>,
}

/// The record's file in a run folder.
pub fn record_path(run: &Path) -> std::path::PathBuf {
    run.join("record.json")
}

impl RunRecord {
    pub fn to_json(&self) -> String {
        let mut text = serde_json::to_string_pretty(self).expect("a record always serialises");
        text.push('\n');
        text
    }

    /// The record of `run`, if it has one; an unreadable record is an error naming it.
    pub fn read(run: &Path) -> Result<Option<Self>, TrainError> {
        let path = record_path(run);
        if !path.exists() {
            return Ok(None);
        }
        let text =
            tcod_data::formats::read_text_bounded(&path, 16 << 20).map_err(super::io(&path))?;
        serde_json::from_str(&text).map(Some).map_err(|error| {
            TrainError::Setup(format!(
                "{}: not a run record tcod wrote ({error}); the run folder is damaged, so it \
                 cannot be resumed",
                path.display()
            ))
        })
    }

    /// What differs between the record of a run (`self`) and what a resume is given, one line
    /// per difference naming both. `--init` is compared only when given: a resume starts from
    /// the checkpoint, whatever the first weights were.
    pub fn differences(&self, given: &RunRecord) -> Vec<String> {
        let mut out = Vec::new();
        let weights = |w: &Option<WeightsIdentity>| match w {
            Some(w) => w.to_string(),
            None => "none".to_string(),
        };
        if self.temporal.as_ref().map(|w| &w.sha256) != given.temporal.as_ref().map(|w| &w.sha256) {
            out.push(format!(
                "--temporal: the run fused with Θ {}, and is given {}",
                weights(&self.temporal),
                weights(&given.temporal)
            ));
        }
        if given.init.is_some()
            && self.init.as_ref().map(|w| &w.sha256) != given.init.as_ref().map(|w| &w.sha256)
        {
            out.push(format!(
                "--init: the run started from {}, and is given {}",
                weights(&self.init),
                weights(&given.init)
            ));
        }
        if self.devices != given.devices {
            out.push(format!(
                "--devices: the run took one batch on each of {} device(s) per step, and is \
                 given {}",
                self.devices, given.devices
            ));
        }
        for (what, recorded, now) in [
            ("training", &self.training, &given.training),
            ("validation", &self.validation, &given.validation),
        ] {
            if let Some(line) = source_difference(what, recorded, now) {
                out.push(line);
            }
        }
        out
    }
}

/// The first difference between two lists of sequences, if any.
fn source_difference(
    what: &str,
    recorded: &[SourceIdentity],
    now: &[SourceIdentity],
) -> Option<String> {
    if recorded.len() != now.len() {
        return Some(format!(
            "the {what} data: the run read {} sequence(s), and the recipe now gives {}",
            recorded.len(),
            now.len()
        ));
    }
    recorded
        .iter()
        .zip(now)
        .find(|(a, b)| a != b)
        .map(|(a, b)| format!("the {what} data: the run read {a}, and is given {b}"))
}
