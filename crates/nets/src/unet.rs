//! The recursive U-Net block `U(cin, c0, cout, n, act)` of docs/method.md §2, unrolled into its levels.
//!
//! Level `i` (0 outermost) runs `pre` at its resolution, hands `pool(f)` to level `i+1` and
//! finishes with `post(cat(f, up(inner)))`. The innermost `process` (the `n = 1` case) is
//! [`UNet::bottom`]. Only level 0's `post` may end in the identity; nested levels end in ReLU.

use burn::module::Module;
use burn::tensor::{Device, Tensor};

use crate::layers::{concat_channels, max_pool, upsample2, ConvNormPair, NormKind};

/// One level of the U-Net: its `pre` and `post` pairs.
#[derive(Module, Debug)]
pub struct UNetLevel {
    /// The level's `pre`: `rconv(i→c), N, ReLU, rconv(c→c), N, ReLU`.
    pub pre: ConvNormPair,
    /// The level's `post`: `rconv(3c→c), N, ReLU, rconv(c→o), N(o)`, then `act` (level 0) or
    /// ReLU.
    pub post: ConvNormPair,
}

/// `U(cin, c0, cout, n, act)`.
#[derive(Module, Debug)]
pub struct UNet {
    /// Outermost first; level `i` works with `c0·2^i` channels at 1/2^i of the input size.
    pub levels: Vec<UNetLevel>,
    /// The innermost `process`: `c → 2c → 2c` at the coarsest resolution.
    pub bottom: ConvNormPair,
}

/// The shape of a U-Net block, as docs/method.md §2 writes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UNetShape {
    /// `i`: input channels.
    pub channels_in: usize,
    /// `c`: channels of the outermost level (doubling at each level down).
    pub base_channels: usize,
    /// `o`: output channels.
    pub channels_out: usize,
    /// `n`: levels, i.e. how many times the input is pooled.
    pub depth: usize,
    /// Whether the outermost `post` ends in ReLU (`act = ReLU`) or the identity.
    pub final_relu: bool,
}

impl UNetShape {
    /// `[input, middle, output]` channels of level `level`'s `pre` and `post`, and of the bottom
    /// (`level == depth`).
    pub fn level_channels(&self, level: usize) -> ([usize; 3], [usize; 3]) {
        let width = self.base_channels << level;
        let input = if level == 0 {
            self.channels_in
        } else {
            width / 2
        };
        let output = if level == 0 { self.channels_out } else { width };
        ([input, width, width], [3 * width, width, output])
    }

    /// `[input, middle, output]` of the bottom pair.
    pub fn bottom_channels(&self) -> [usize; 3] {
        let width = self.base_channels << (self.depth - 1);
        [width, 2 * width, 2 * width]
    }
}

impl UNet {
    /// A freshly initialised U-Net of `shape` with normalisation `norm` on `device`.
    pub fn new(shape: UNetShape, norm: NormKind, device: &Device) -> Self {
        assert!(shape.depth >= 1, "a U-Net block has at least one level");
        let levels = (0..shape.depth)
            .map(|level| {
                let (pre, post) = shape.level_channels(level);
                UNetLevel {
                    pre: ConvNormPair::new(pre, norm, true, device),
                    post: ConvNormPair::new(post, norm, level > 0 || shape.final_relu, device),
                }
            })
            .collect();
        let bottom = ConvNormPair::new(shape.bottom_channels(), norm, true, device);
        Self { levels, bottom }
    }

    /// Input `[N, cin, H, W]` with H and W multiples of 2^(depth); output `[N, cout, H, W]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let mut skips = Vec::with_capacity(self.levels.len());
        let mut x = x;
        for level in &self.levels {
            let features = level.pre.forward(x);
            x = max_pool(features.clone());
            skips.push(features);
        }
        let mut y = self.bottom.forward(x);
        for level in self.levels.iter().rev() {
            let features = skips.pop().expect("one skip per level");
            y = level
                .post
                .forward(concat_channels(vec![features, upsample2(y, false)]));
        }
        y
    }
}
