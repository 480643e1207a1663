//! One training step of Θ and of Φ — forward, loss, backward, a gradient step — on wgpu against
//! burn-flex from the same weights and batch (issue 17). The batch is one 112×144 sample, where
//! Θ's full-resolution layer norms hold 387,072 values per group (beyond the 2¹⁸ that burn-wgpu
//! reduces right).
//!
//! The step is plain SGD, so the update is the gradient itself. Adam's first step,
//! `−lr·g/(|g| + ε)`, scales every gradient up to about `±lr`, so rounding noise in a gradient
//! near zero (a conv bias before a norm that removes its shift) becomes a full step: judged on
//! Adam's update, Θ missed a bound of 3× the CPU backends' own disagreement on CI's lavapipe
//! (5.9e-4 against flex, ndarray 1.5e-4). Adam itself is elementwise burn code, the same on
//! every backend.
//!
//! What "agree" can mean was measured on this step: f32 rounding alone moves it a lot. Scaling
//! the colour input by 1 + 3e-7 (about five ulps) moves flex's own Φ step by 1.7e-2 of the step
//! (the instance norms over the 7×9 values of Φ's deepest level amplify rounding), Θ's by
//! 1.5e-5; two CPU backends (flex and ndarray) differ on Φ by 7.5e-3. The initialisation is
//! seeded and drawn one test at a time, so a run is reproducible. The backend defects this test
//! exists for are far larger (issue 17: burn's GroupNorm on wgpu 0.56 off, the N·H·W bias sum
//! 6 % off), and every layer form alone is held to 8e-6 in `wgpu_backward.rs`. So the loss must
//! agree within 1e-4, and the update, by its largest difference and in L2, within twice flex's
//! own movement under that perturbation and at least 1e-2 (`common::step::update_bounds`).
//!
//! In CI wgpu runs on Mesa's software Vulkan (lavapipe); without an adapter the tests skip.
#![cfg(feature = "wgpu")]

mod common;

use std::collections::BTreeMap;

use common::step::{
    phi_step_scaled, relative, saved, seeded, theta_step_scaled, update_bounds, update_difference,
    update_l2_difference, worst_tensor_difference, PERTURBATION,
};
use common::wgpu_device;
use tcod_nets::weights::{HostTensor, SafetensorsOptions};
use tcod_nets::FusionNetWeights;
use tcod_nets::{Device, NormKind, SpatialFusionNet, TemporalFusionNet};

/// Relative agreement of the loss.
const LOSS_TOLERANCE: f64 = 1e-4;

/// Checks one network's step on wgpu against flex and prints the figures.
fn check_step<N: Clone>(
    name: &str,
    net: N,
    save: impl Fn(&N, &std::path::Path),
    step: impl Fn(N, &Device, f64) -> (f64, BTreeMap<String, HostTensor>),
    wgpu: &Device,
) {
    let initial = saved(|path| save(&net, path));
    let (loss_flex, weights_flex) = step(net.clone(), &Device::flex(), 1.0);
    let (_, perturbed) = step(net.clone(), &Device::flex(), 1.0 + PERTURBATION);
    let (bound, bound_l2) = update_bounds(&initial, &weights_flex, &perturbed);
    let (loss_wgpu, weights_wgpu) = step(net, wgpu, 1.0);
    let loss_difference = relative(loss_wgpu, loss_flex);
    let update = update_difference(&initial, &weights_wgpu, &weights_flex);
    let update_l2 = update_l2_difference(&initial, &weights_wgpu, &weights_flex);
    let (weight_difference, key) = worst_tensor_difference(&weights_wgpu, &weights_flex);
    eprintln!(
        "{name} step: loss {loss_flex:.6} (flex) vs {loss_wgpu:.6} (wgpu), relative \
         {loss_difference:.2e}; update wgpu vs flex {update:.2e} (largest), {update_l2:.2e} \
         (L2), allowed {bound:.2e}, {bound_l2:.2e}; worst weight tensor {key}: \
         {weight_difference:.2e}"
    );
    assert!(
        loss_difference <= LOSS_TOLERANCE,
        "{name} loss: {loss_difference}"
    );
    assert!(
        update <= bound && update_l2 <= bound_l2,
        "{name} update differs by {update:.2e} (largest) and {update_l2:.2e} (L2); allowed \
         {bound:.2e} and {bound_l2:.2e}"
    );
}

#[test]
fn a_theta_training_step_on_wgpu_matches_flex() {
    let Some(wgpu) = wgpu_device() else { return };
    let net = seeded(|| TemporalFusionNet::new(NormKind::Layer, &Device::flex()));
    let save = |net: &TemporalFusionNet, path: &std::path::Path| {
        net.save_safetensors(path, SafetensorsOptions::default())
            .unwrap()
    };
    check_step("Θ", net, save, theta_step_scaled, &wgpu);
}

#[test]
fn a_phi_training_step_on_wgpu_matches_flex() {
    let Some(wgpu) = wgpu_device() else { return };
    let net = seeded(|| SpatialFusionNet::new(NormKind::Instance, &Device::flex()));
    let save = |net: &SpatialFusionNet, path: &std::path::Path| {
        net.save_safetensors(path, SafetensorsOptions::default())
            .unwrap()
    };
    check_step("Φ", net, save, phi_step_scaled, &wgpu);
}
