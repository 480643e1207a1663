//! Whole training steps of Θ and Φ on burn-flex with tcod's training convolutions
//! (`ops::train_conv`) against the same steps on burn's own convolution (`TCOD_CPU_CONV` off):
//! the seeded weights, batch and plain SGD step of `wgpu_step.rs`.
//!
//! The loss must agree within 1e-4. The update is compared by its largest difference and in L2,
//! on the scale of the step, against what rounding alone does to this step: burn's own step
//! with the colour input scaled by 1 + 3e-7 (about five f32 ulps). Φ's step is that sensitive —
//! its instance norms over the 7×9 values of the deepest level amplify rounding — and moved by
//! 7e-3 to 1.7e-2 (largest) in the runs measured, about as far as tcod's kernels move it
//! (8e-3 to 2.4e-2); Θ's by 1.5e-5. So the bound is twice that sensitivity, and at least the
//! 1e-2 of `wgpu_step.rs` (`common::step::update_bounds`); a wrong gradient in any layer moves
//! the step by tens of per cent, and each layer alone is held to 1e-5 in `train_conv.rs`.
//!
//! One test in its own binary: the kernels are switched for the whole process.

mod common;

use std::collections::BTreeMap;

use common::step::{
    phi_step_scaled, relative, saved, seeded, theta_step_scaled, update_bounds, update_difference,
    update_l2_difference, PERTURBATION,
};
use tcod_nets::ops::cpu_conv::flex::set_enabled;
use tcod_nets::weights::{HostTensor, SafetensorsOptions};
use tcod_nets::FusionNetWeights;
use tcod_nets::{Device, NormKind, SpatialFusionNet, TemporalFusionNet};

const LOSS_TOLERANCE: f64 = 1e-4;

type Weights = BTreeMap<String, HostTensor>;

/// Compares tcod's step with burn's, bounded by burn's step against its perturbed self.
fn check(name: &str, initial: &Weights, step: impl Fn(f64) -> (f64, Weights)) {
    set_enabled(false);
    let (loss_burn, burn) = step(1.0);
    let (_, perturbed) = step(1.0 + PERTURBATION);
    set_enabled(true);
    let (loss, tcod) = step(1.0);
    let sensitivity = update_difference(initial, &perturbed, &burn);
    let sensitivity_l2 = update_l2_difference(initial, &perturbed, &burn);
    let (bound, bound_l2) = update_bounds(initial, &burn, &perturbed);
    let loss_difference = relative(loss, loss_burn);
    let update = update_difference(initial, &tcod, &burn);
    let update_l2 = update_l2_difference(initial, &tcod, &burn);
    eprintln!(
        "{name} step: loss {loss_burn:.6} (burn) vs {loss:.6} (tcod), relative \
         {loss_difference:.2e}; update tcod vs burn {update:.2e} (largest), {update_l2:.2e} \
         (L2); burn vs its input × (1 + {PERTURBATION:e}) {sensitivity:.2e}, {sensitivity_l2:.2e}"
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
fn theta_and_phi_steps_on_tcods_kernels_match_burns() {
    let flex = Device::flex();
    let theta = seeded(|| TemporalFusionNet::new(NormKind::Layer, &flex));
    let phi = seeded(|| SpatialFusionNet::new(NormKind::Instance, &flex));
    let options = SafetensorsOptions::default;
    let theta_initial = saved(|path| theta.save_safetensors(path, options()).unwrap());
    let phi_initial = saved(|path| phi.save_safetensors(path, options()).unwrap());
    check("Θ", &theta_initial, |scale| {
        theta_step_scaled(theta.clone(), &flex, scale)
    });
    check("Φ", &phi_initial, |scale| {
        phi_step_scaled(phi.clone(), &flex, scale)
    });
}
