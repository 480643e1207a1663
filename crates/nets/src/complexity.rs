//! Parameter counts and multiply-accumulates of one forward pass, derived analytically from
//! the layer shapes of docs/method.md §2.
//!
//! What is counted as MACs: every convolution's kernel multiply-accumulates,
//! `C_out · C_in · k² · H_out · W_out`, which is the convention of the usual profilers (e.g.
//! `thop`, which the paper's Table 3 figures look like). Not counted: biases, normalisations,
//! activations, pooling, bilinear resampling, padding and concatenation (all O(C·H·W), a few
//! percent at most). Sizes that are not multiples of 16 are counted at the padded size the
//! networks actually run at.

use crate::input::{Padding, SIZE_MULTIPLE};
use crate::kind::NetKind;
use crate::spatial::SPATIAL_UNET;
use crate::temporal::{FEATURE_BLOCKS, TEMPORAL_UNET};
use crate::unet::UNetShape;

/// One convolution: its shape and the resolution it runs at, as a divisor of the input size.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConvLayer {
    /// The layer's module path in the network (e.g. `unet.levels.0.pre.conv1`).
    pub name: String,
    /// Input channels.
    pub channels_in: usize,
    /// Output channels.
    pub channels_out: usize,
    /// Kernel size `k` (the kernel is `k × k`).
    pub kernel: usize,
    /// The layer runs at `H / scale × W / scale`.
    pub scale: usize,
}

impl ConvLayer {
    fn new(
        name: String,
        channels_in: usize,
        channels_out: usize,
        kernel: usize,
        scale: usize,
    ) -> Self {
        Self {
            name,
            channels_in,
            channels_out,
            kernel,
            scale,
        }
    }

    /// Weights and bias.
    pub fn parameters(&self) -> usize {
        self.channels_out * self.channels_in * self.kernel * self.kernel + self.channels_out
    }

    /// Kernel multiply-accumulates at input size `height × width`.
    pub fn macs(&self, height: usize, width: usize) -> u64 {
        let pixels = (height / self.scale) as u64 * (width / self.scale) as u64;
        (self.channels_out * self.channels_in * self.kernel * self.kernel) as u64 * pixels
    }
}

/// A normalisation layer's channel count (one scale, one shift each).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NormLayer {
    /// The layer's module path in the network (e.g. `pre.norm1`).
    pub name: String,
    /// Channels normalised.
    pub channels: usize,
}

/// Every convolution and normalisation of a network.
#[derive(Debug, Clone, Default)]
pub struct LayerList {
    /// Every convolution, in forward order.
    pub convs: Vec<ConvLayer>,
    /// Every normalisation (group and batch norms), in forward order.
    pub norms: Vec<NormLayer>,
}

impl LayerList {
    fn conv(&mut self, name: String, cin: usize, cout: usize, kernel: usize, scale: usize) {
        self.convs
            .push(ConvLayer::new(name, cin, cout, kernel, scale));
    }

    fn norm(&mut self, name: String, channels: usize) {
        self.norms.push(NormLayer { name, channels });
    }

    /// `rconv(i→m), N, ReLU, rconv(m→o), N`.
    fn pair(&mut self, name: &str, [i, m, o]: [usize; 3], scale: usize) {
        self.conv(format!("{name}.conv1"), i, m, 3, scale);
        self.norm(format!("{name}.norm1"), m);
        self.conv(format!("{name}.conv2"), m, o, 3, scale);
        self.norm(format!("{name}.norm2"), o);
    }

    /// A U-Net block whose input runs at `scale`.
    fn unet(&mut self, name: &str, shape: UNetShape, scale: usize) {
        for level in 0..shape.depth {
            let (pre, post) = shape.level_channels(level);
            let level_scale = scale << level;
            self.pair(&format!("{name}.levels.{level}.pre"), pre, level_scale);
            self.pair(&format!("{name}.levels.{level}.post"), post, level_scale);
        }
        self.pair(
            &format!("{name}.bottom"),
            shape.bottom_channels(),
            scale << shape.depth,
        );
    }

    /// Trainable parameters: convolution weights and biases, norm scales and shifts.
    pub fn parameters(&self) -> usize {
        self.convs.iter().map(ConvLayer::parameters).sum::<usize>()
            + self.norms.iter().map(|n| 2 * n.channels).sum::<usize>()
    }

    /// Kernel MACs at `height × width` (already multiples of 16).
    pub fn macs(&self, height: usize, width: usize) -> u64 {
        self.convs.iter().map(|c| c.macs(height, width)).sum()
    }
}

/// The layers of a network.
pub fn layers(net: NetKind) -> LayerList {
    let mut list = LayerList::default();
    match net {
        NetKind::Temporal => {
            for (tower, channels_in) in [("dfeats", 2), ("cfeats", 6)] {
                for (index, &(cin, cout, kernel)) in FEATURE_BLOCKS.iter().enumerate() {
                    let cin = if cin == 0 { channels_in } else { cin };
                    let name = format!("{tower}.{index}");
                    // The towers run on the ×½ input.
                    list.norm(format!("{name}.bn1"), cin);
                    list.conv(format!("{name}.conv1"), cin, cout, 3, 2);
                    list.norm(format!("{name}.bn2"), cout);
                    list.conv(format!("{name}.conv2"), cout, cout, kernel, 2);
                    list.conv(format!("{name}.skip"), cin, cout, 1, 2);
                }
            }
            list.pair("pre", [52, 24, 24], 1);
            list.unet("unet", TEMPORAL_UNET, 2);
            list.conv("post_conv1".into(), 72, 24, 3, 1);
            list.norm("post_norm".into(), 24);
            list.conv("post_conv2".into(), 24, 1, 3, 1);
        }
        NetKind::Spatial => {
            list.conv("pre_conv1".into(), 4, 24, 3, 1);
            list.conv("pre_conv2".into(), 24, 24, 3, 1);
            list.unet("unet", SPATIAL_UNET, 2);
            list.conv("head_conv1".into(), 72, 48, 3, 1);
            list.conv("head_conv2".into(), 48, 24, 3, 1);
            list.conv("head_conv3".into(), 24, 1, 3, 1);
        }
    }
    list
}

/// Parameters and MACs of one forward pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Complexity {
    /// Trainable parameters: convolution weights and biases, norm scales and shifts.
    pub parameters: usize,
    /// Kernel multiply-accumulates at the padded size.
    pub macs: u64,
    /// The height the network runs at (the input's, padded to a multiple of 16).
    pub padded_height: usize,
    /// The width the network runs at (the input's, padded to a multiple of 16).
    pub padded_width: usize,
}

/// Parameters and kernel MACs of one forward pass of `net` on a `height × width` input.
pub fn complexity(net: NetKind, height: usize, width: usize) -> Complexity {
    let padding = Padding::to_multiple(height, width, SIZE_MULTIPLE);
    let padded_height = height + padding.top + padding.bottom;
    let padded_width = width + padding.left + padding.right;
    let list = layers(net);
    Complexity {
        parameters: list.parameters(),
        macs: list.macs(padded_height, padded_width),
        padded_height,
        padded_width,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spatial::SPATIAL_PARAMETERS;
    use crate::temporal::TEMPORAL_PARAMETERS;

    #[test]
    fn analytic_parameter_counts_match_the_release() {
        assert_eq!(layers(NetKind::Temporal).parameters(), TEMPORAL_PARAMETERS);
        assert_eq!(layers(NetKind::Spatial).parameters(), SPATIAL_PARAMETERS);
    }

    #[test]
    fn macs_scale_with_pixels_and_padding() {
        let small = complexity(NetKind::Spatial, 64, 64);
        let large = complexity(NetKind::Spatial, 128, 128);
        assert_eq!(large.macs, 4 * small.macs);
        // 70×100 runs at 80×112.
        let odd = complexity(NetKind::Temporal, 70, 100);
        assert_eq!((odd.padded_height, odd.padded_width), (80, 112));
        assert_eq!(odd.macs, complexity(NetKind::Temporal, 80, 112).macs);
    }

    #[test]
    fn one_conv_counts_by_hand() {
        let conv = ConvLayer::new("c".into(), 4, 24, 3, 2);
        assert_eq!(conv.macs(16, 32), 24 * 4 * 9 * 8 * 16);
        assert_eq!(conv.parameters(), 24 * 4 * 9 + 24);
    }
}
