//! Which of the two networks a thing belongs to.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// The temporal fusion network Θ or the spatial fusion network Φ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NetKind {
    /// Θ: α from the current and the prior frame.
    Temporal,
    /// Φ: log-uncertainty from one depth and colour.
    Spatial,
}

impl NetKind {
    /// The lower-case name used on the command line, in manifests and in messages.
    pub fn name(self) -> &'static str {
        match self {
            NetKind::Temporal => "temporal",
            NetKind::Spatial => "spatial",
        }
    }
}

impl fmt::Display for NetKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for NetKind {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        match text.to_ascii_lowercase().as_str() {
            "temporal" | "theta" => Ok(NetKind::Temporal),
            "spatial" | "phi" => Ok(NetKind::Spatial),
            other => Err(format!(
                "unknown network `{other}` (expected temporal or spatial)"
            )),
        }
    }
}
