//! The key table: every tensor of Θ and Φ, release key ↔ burn module path, built from the
//! networks' structure (docs/method.md §2) in the release's order.

use super::{KeyMapping, KeyRole};
use crate::kind::NetKind;
use crate::unet::UNetShape;

struct TableBuilder {
    entries: Vec<KeyMapping>,
}

impl TableBuilder {
    fn push(&mut self, release: String, module: String, role: KeyRole) {
        self.entries.push(KeyMapping {
            release,
            module,
            role,
        });
    }

    /// A convolution: `weight`, `bias` under both names.
    fn conv(&mut self, release: &str, module: &str) {
        for name in ["weight", "bias"] {
            self.push(
                format!("{release}.{name}"),
                format!("{module}.{name}"),
                KeyRole::Parameter,
            );
        }
    }

    /// A group norm: PyTorch's `weight`/`bias` are burn's `gamma`/`beta`.
    fn group_norm(&mut self, release: &str, module: &str) {
        self.push(
            format!("{release}.weight"),
            format!("{module}.gamma"),
            KeyRole::Parameter,
        );
        self.push(
            format!("{release}.bias"),
            format!("{module}.beta"),
            KeyRole::Parameter,
        );
    }

    /// A batch norm: affine parameters, running statistics, and the ignored counter.
    fn batch_norm(&mut self, release: &str, module: &str) {
        self.group_norm(release, module);
        for name in ["running_mean", "running_var"] {
            self.push(
                format!("{release}.{name}"),
                format!("{module}.{name}"),
                KeyRole::Buffer,
            );
        }
        self.push(
            format!("{release}.num_batches_tracked"),
            String::new(),
            KeyRole::Ignored,
        );
    }

    /// `rconv, N, ReLU, rconv, N, act` as the release's Sequential indexes it
    /// (0 pad, 1 conv, 2 norm, 3 ReLU, 4 pad, 5 conv, 6 norm, 7 act).
    fn conv_norm_pair(&mut self, release: &str, module: &str) {
        self.conv(&format!("{release}.1"), &format!("{module}.conv1"));
        self.group_norm(&format!("{release}.2"), &format!("{module}.norm1"));
        self.conv(&format!("{release}.5"), &format!("{module}.conv2"));
        self.group_norm(&format!("{release}.6"), &format!("{module}.norm2"));
    }

    /// A U-Net block: level `i` is `process` nested `i+1` times, the bottom one level deeper.
    fn unet(&mut self, shape: UNetShape, release: &str, module: &str) {
        let mut prefix = release.to_string();
        for level in 0..shape.depth {
            self.conv_norm_pair(
                &format!("{prefix}.pre"),
                &format!("{module}.levels.{level}.pre"),
            );
            self.conv_norm_pair(
                &format!("{prefix}.post"),
                &format!("{module}.levels.{level}.post"),
            );
            prefix.push_str(".process");
        }
        self.conv_norm_pair(&prefix, &format!("{module}.bottom"));
    }

    /// Θ's residual block: `convs.0` = (0 BN, 1 LeakyReLU, 2 conv, 3 BN, 4 LeakyReLU, 5 conv),
    /// `convs.1` = (0 conv, 1 ReLU).
    fn res_block(&mut self, release: &str, module: &str) {
        self.batch_norm(&format!("{release}.convs.0.0"), &format!("{module}.bn1"));
        self.conv(&format!("{release}.convs.0.2"), &format!("{module}.conv1"));
        self.batch_norm(&format!("{release}.convs.0.3"), &format!("{module}.bn2"));
        self.conv(&format!("{release}.convs.0.5"), &format!("{module}.conv2"));
        self.conv(&format!("{release}.convs.1.0"), &format!("{module}.skip"));
    }
}

/// Every tensor of a network, release key ↔ module path, in the release's order.
pub fn key_table(net: NetKind) -> Vec<KeyMapping> {
    let mut table = TableBuilder {
        entries: Vec::new(),
    };
    match net {
        NetKind::Temporal => {
            for tower in ["dfeats", "cfeats"] {
                for block in 0..crate::temporal::FEATURE_BLOCKS.len() {
                    table.res_block(&format!("{tower}.{block}"), &format!("{tower}.{block}"));
                }
            }
            table.conv_norm_pair("pre", "pre");
            table.unet(crate::temporal::TEMPORAL_UNET, "process", "unet");
            table.conv("post.1", "post_conv1");
            table.group_norm("post.2", "post_norm");
            table.conv("post.5", "post_conv2");
        }
        NetKind::Spatial => {
            table.conv("pre.1", "pre_conv1");
            table.conv("pre.4", "pre_conv2");
            table.unet(crate::spatial::SPATIAL_UNET, "process", "unet");
            table.conv("uncertainty_depth.1", "head_conv1");
            table.conv("uncertainty_depth.4", "head_conv2");
            table.conv("uncertainty_depth.7", "head_conv3");
        }
    }
    table.entries
}

/// The release keys of Θ's last convolution, the one the α conventions differ by.
pub(super) const TEMPORAL_LOGIT_KEYS: [&str; 2] = ["post.5.weight", "post.5.bias"];
