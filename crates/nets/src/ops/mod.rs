//! The operators under the networks where tcod does not simply call burn: its own CPU kernels,
//! and the workarounds for defects of burn 0.22.1's backends. `crate::layers` calls them; the
//! network definitions (`temporal`, `spatial`, `unet`, `vgg`) never do, so each network exists
//! once whichever path runs it.
//!
//! | module | upstream defect or cost | pinning test | it can go when |
//! |---|---|---|---|
//! | [`norm`] | burn-wgpu's one-axis `mean_dim`/`sum_dim` is wrong past 2¹⁸ elements; burn's `GroupNorm` reduces a whole group in one axis (0.56 off at Θ's 24×112×144) | `tests/wgpu_reductions.rs`: `mean_dim_and_sum_dim_are_right_below_2_18_and_wrong_from_it`, `layer_norm_of_more_than_2_18_values_is_wrong_in_burn_and_right_in_ours` | both fail (burn is right): back to burn's `GroupNorm`, same keys |
//! | [`norm`], [`batch_norm`] (explicit `expand`) | burn-autodiff reduces an implicit broadcast's gradient with one multi-axis `sum_dims`, 32 % off on wgpu over C·H·W | `per_channel_parameter_gradients_over_more_than_2_18_values` (the per-sample broadcast) | its first assertion fails: broadcast implicitly |
//! | [`batch_norm`] | burn's `batch_norm_train` reduces N·H·W per channel in one axis (wrong on wgpu past 2¹⁸) | `batch_norm_statistics_in_training_are_right` | it fails: back to burn's `BatchNorm`, same fields |
//! | [`conv`] (bias expanded off flex) | burn's conv bias gradient is one N·H·W sum, 6 % off on wgpu over 278,528 values | `per_channel_parameter_gradients_over_more_than_2_18_values` (the conv bias) | its last assertion fails: `Conv2d::forward` everywhere |
//! | [`gather`] | burn-cubecl's bilinear `interpolate` has no working backward on wgpu (panics); reflect pad by concatenation zeroes a full-size tensor per slice in the backward | `tests/wgpu_backward.rs` and `tests/wgpu_step.rs` run the training forms on wgpu | `interpolate`'s backward runs on wgpu and is no slower on flex (`tcod bench train --profile`) |
//! | [`train_conv`] | burn-flex 0.22.1 implements only the convolution's forward: under autodiff its gradients run burn's generic ops (the convolutions were about 73 % of Θ's step, their backward three quarters of that) | `tests/train_conv.rs` (every shape's gradients against burn's, bits across ISAs and threads), `tests/train_step.rs` (whole steps) | `TCOD_CPU_CONV=off tcod bench train` is as fast |
//! | [`train_resize`] | the resizes' index selections scatter per selection in their backward (8 % of Θ's step once the convolutions ran tcod's kernels) | `layers::tests::resizes_match_interpolate_on_every_path` (values and gradients against burn's `interpolate` on flex) | `TCOD_CPU_CONV=off tcod bench train` is as fast |
//! | [`train_norm`] | the composed group norm (one-axis means, expanded operands) and the ReLU after it are about a dozen full-size autodiff nodes (18 % of Θ's step at batch 4, 128², with the convolutions on tcod's kernels) | `tests/train_layers.rs` (values and the gradients of x, γ, β against the composed form, layer and instance, with and without the ReLU) | `TCOD_CPU_CONV=off tcod bench train` is as fast |
//! | [`train_pool`] | burn-flex's `max_pool2d_with_indices` and its scattered backward (11.6 ms forward for Θ's first pool at batch 4, 128²) | `tests/train_layers.rs` (values and gradients against burn's `max_pool2d`) | `TCOD_CPU_CONV=off tcod bench train` is as fast |
//! | [`train_activation`] | burn composes the LeakyReLU of a mask, a product and a selection, each a full-size node (35 ms of Θ's step) | `tests/train_layers.rs` (values and gradients against burn's `relu` and `leaky_relu`) | `TCOD_CPU_CONV=off tcod bench train` is as fast |
//! | [`cpu_conv`] | burn-flex's im2col + gemm leaves most FMA units idle at 24–96 channels (Θ + 2Φ at 512²: 0.59 of PyTorch's time with it) | `tests/cpu_conv.rs` (every shape, ISA against portable, thread counts) | `TCOD_CPU_CONV=off tcod bench nets` is as fast |
//! | `weights::zip_repair` | the zip crate under burn-store misreads a PyTorch zip whose first directory entry is 76 bytes long (its ZIP64 end records) | `tests/vgg.rs` loads such a file (`../shared/reference/vgg`) only through it | burn-store reads that file directly |

pub mod batch_norm;
pub mod conv;
pub mod cpu_conv;
pub mod gather;
pub mod norm;
pub mod train_activation;
pub mod train_conv;
pub mod train_norm;
pub mod train_pool;
pub mod train_resize;
