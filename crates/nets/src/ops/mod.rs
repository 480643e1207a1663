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
//! | `matmul_conv` | burn-flex computes a weight gradient as a convolution with an H×W "kernel": 5–50× the forward for 2–8 input channels | its unit test matches burn's gradients within 1e-5; `tcod bench train --profile` measures the gain | burn-flex's backward of a few-tap convolution costs ≤ 3× its forward |
//! | [`cpu_conv`] | burn-flex's im2col + gemm leaves most FMA units idle at 24–96 channels (Θ + 2Φ at 512²: 0.59 of PyTorch's time with it) | `tests/cpu_conv.rs` (every shape, ISA against portable, thread counts) | `TCOD_CPU_CONV=off tcod bench nets` is as fast |
//! | `weights::zip_repair` | the zip crate under burn-store misreads a PyTorch zip whose first directory entry is 76 bytes long (its ZIP64 end records) | `tests/vgg.rs` loads such a file (`../shared/reference/vgg`) only through it | burn-store reads that file directly |

pub mod batch_norm;
pub mod conv;
pub mod cpu_conv;
pub mod gather;
pub(crate) mod matmul_conv;
pub mod norm;
