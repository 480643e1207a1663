//! Errors of the online fuser.

use crate::config::ConfigError;

/// Why a fusion step could not run.
#[derive(Debug, thiserror::Error)]
pub enum FusionError {
    /// The settings are unusable.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// An input of the step does not fit the others (sizes, channels, invalid camera).
    #[error("bad input to the fusion step: {0}")]
    Input(String),
    /// One of the networks failed (or returned a map of the wrong size).
    #[error("{network} network failed: {source}")]
    Network {
        /// `temporal` or `spatial`.
        network: &'static str,
        /// The network's own error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

impl FusionError {
    /// Wraps a network's own error.
    pub fn network(
        network: &'static str,
        source: impl Into<Box<dyn std::error::Error + Send + Sync>>,
    ) -> Self {
        Self::Network {
            network,
            source: source.into(),
        }
    }
}
