//! The training losses against hand-computed values and finite differences.

use burn::tensor::activation::sigmoid;
use burn::tensor::{Tensor, TensorData};
use tcod_nets::losses::{
    aleatoric, alpha_bce, alpha_bce_with_logits, alpha_target, blend, gradient_l1, masked_l1,
    temporal_loss_terms, valid_mask, TemporalLossTerms,
};
use tcod_nets::Device;

/// A 1×1×2×3 map (row-major) on `device`.
fn map(values: [f32; 6], device: &Device) -> Tensor<4> {
    Tensor::from_data(TensorData::new(values.to_vec(), [1, 1, 2, 3]), device)
}

fn scalar(loss: Tensor<1>) -> f32 {
    let values = tcod_nets::input::tensor_to_vec(loss).unwrap();
    assert_eq!(values.len(), 1);
    values[0]
}

fn values(x: Tensor<4>) -> Vec<f32> {
    tcod_nets::input::tensor_to_vec(x).unwrap()
}

fn assert_close(found: f32, expected: f64, tolerance: f64, what: &str) {
    assert!(
        (found as f64 - expected).abs() <= tolerance,
        "{what}: {found} vs expected {expected}"
    );
}

const PRED: [f32; 6] = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
const TARGET: [f32; 6] = [1.5, 2.0, 1.0, 4.0, 7.0, 0.0];
const MASK: [f32; 6] = [1.0, 1.0, 1.0, 1.0, 1.0, 0.0];
const NONE_VALID: [f32; 6] = [0.0; 6];

#[test]
fn masked_l1_is_the_mean_over_valid_pixels() {
    let device = Device::flex();
    let loss = masked_l1(map(PRED, &device), map(TARGET, &device), map(MASK, &device));
    // |0.5| + 0 + 2 + 0 + 2 over 5 valid pixels; the invalid one (error 6) is left out.
    assert_close(scalar(loss), 4.5 / 5.0, 1e-6, "masked L1");
}

#[test]
fn all_invalid_masks_give_exactly_zero() {
    let device = Device::flex();
    let (pred, target, none) = (
        map(PRED, &device),
        map(TARGET, &device),
        map(NONE_VALID, &device),
    );
    let logits = map([0.5, -1.0, 2.0, 0.0, -3.0, 1.0], &device);
    let losses = [
        (
            "masked_l1",
            masked_l1(pred.clone(), target.clone(), none.clone()),
        ),
        (
            "gradient_l1",
            gradient_l1(pred.clone(), target.clone(), none.clone()),
        ),
        (
            "aleatoric",
            aleatoric(
                logits.clone(),
                pred.clone(),
                target.clone(),
                none.clone(),
                0.03,
            ),
        ),
        (
            "alpha_bce_with_logits",
            alpha_bce_with_logits(
                logits.clone(),
                pred.clone(),
                target.clone(),
                target.clone(),
                none.clone(),
            ),
        ),
        (
            "alpha_bce",
            alpha_bce(sigmoid(logits), pred.clone(), target.clone(), target, none),
        ),
    ];
    for (name, loss) in losses {
        let value = scalar(loss);
        assert!(!value.is_nan(), "{name} is NaN");
        assert_eq!(value, 0.0, "{name}");
    }
}

// d_t, d_p, g of the BCE tests: at pixels 0, 2, 4 the new depth wins, at 1 the errors tie (the
// prior keeps it), at 3 and 5 the prior wins.
const DEPTH: [f32; 6] = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
const PRIOR: [f32; 6] = [2.0, 2.0, 2.5, 3.5, 9.0, 0.0];
const GT: [f32; 6] = [1.2, 3.0, 3.2, 3.5, 6.0, 0.0];
const TARGET_INDICATOR: [f32; 6] = [1.0, 0.0, 1.0, 0.0, 1.0, 0.0];
const LOGITS: [f32; 6] = [0.5, -1.0, 2.0, 0.0, -3.0, 1.0];

#[test]
fn bce_target_marks_where_the_new_depth_is_strictly_better() {
    let device = Device::flex();
    let y = alpha_target(map(DEPTH, &device), map(PRIOR, &device), map(GT, &device));
    assert_eq!(values(y), TARGET_INDICATOR.to_vec());
    // Swapping the roles flips every strict win, and ties still go to the prior.
    let swapped = alpha_target(map(PRIOR, &device), map(DEPTH, &device), map(GT, &device));
    assert_eq!(values(swapped), vec![0.0, 0.0, 0.0, 1.0, 0.0, 1.0]);
}

/// −[y·log σ(z) + (1−y)·log(1−σ(z))] averaged over the valid pixels, the textbook form.
fn reference_bce(logits: &[f32], y: &[f32], mask: &[f32]) -> f64 {
    let mut sum = 0.0;
    let mut count = 0.0;
    for ((&z, &y), &m) in logits.iter().zip(y).zip(mask) {
        if m == 0.0 {
            continue;
        }
        let alpha = 1.0 / (1.0 + (-(z as f64)).exp());
        sum -= y as f64 * alpha.ln() + (1.0 - y as f64) * (1.0 - alpha).ln();
        count += 1.0;
    }
    sum / count
}

#[test]
fn bce_with_logits_matches_the_textbook_formula() {
    let device = Device::flex();
    let loss = alpha_bce_with_logits(
        map(LOGITS, &device),
        map(DEPTH, &device),
        map(PRIOR, &device),
        map(GT, &device),
        map(MASK, &device),
    );
    let expected = reference_bce(&LOGITS, &TARGET_INDICATOR, &MASK);
    // By hand: z=0.5,y=1: 0.474077; z=−1,y=0: 0.313262; z=2,y=1: 0.126928; z=0,y=0: 0.693147;
    // z=−3,y=1: 3.048587; mean 0.931200.
    assert_close(expected as f32, 0.931200, 1e-5, "reference");
    assert_close(scalar(loss), expected, 1e-5, "BCE with logits");

    // Large logits stay finite in the stable form.
    let loss = alpha_bce_with_logits(
        map([80.0, -80.0, 80.0, -80.0, 0.0, 0.0], &device),
        map(DEPTH, &device),
        map(PRIOR, &device),
        map(GT, &device),
        map([1.0, 1.0, 0.0, 0.0, 0.0, 0.0], &device),
    );
    // y = 1, z = 80 and y = 0, z = −80: both essentially right, loss ≈ e^−80.
    assert_close(scalar(loss), 0.0, 1e-6, "saturated BCE");
}

#[test]
fn bce_on_probabilities_agrees_and_clamps_its_logarithms() {
    let device = Device::flex();
    let alpha = sigmoid(map(LOGITS, &device));
    let loss = alpha_bce(
        alpha,
        map(DEPTH, &device),
        map(PRIOR, &device),
        map(GT, &device),
        map(MASK, &device),
    );
    assert_close(
        scalar(loss),
        reference_bce(&LOGITS, &TARGET_INDICATOR, &MASK),
        1e-5,
        "BCE on α",
    );
    // α = 0 where y = 1 costs 100 (log clamped at −100), α = 0 where y = 0 costs nothing.
    let loss = alpha_bce(
        map([0.0, 0.0, 0.5, 0.5, 0.5, 0.5], &device),
        map(DEPTH, &device),
        map(PRIOR, &device),
        map(GT, &device),
        map([1.0, 1.0, 0.0, 0.0, 0.0, 0.0], &device),
    );
    assert_close(scalar(loss), 50.0, 1e-4, "clamped BCE");
}

#[test]
fn gradient_l1_skips_differences_touching_invalid_pixels() {
    let device = Device::flex();
    let pred = map([1.0, 2.0, 4.0, 2.0, 5.0, 5.0], &device);
    let target = map([0.0, 2.0, 3.0, 1.0, 1.0, 1.0], &device);
    let mask = map([1.0, 1.0, 1.0, 1.0, 0.0, 1.0], &device);
    // x: row 0 |1−2| + |2−1| (2 valid); row 1 both touch the invalid pixel (1,1).
    // y: column 0 |1−1|, column 2 |1−(−2)| (2 valid); column 1 touches (1,1).
    // Pooled: (2 + 3) / 4. Counting the excluded ones would give 12/7.
    let loss = gradient_l1(pred.clone(), target.clone(), mask);
    assert_close(scalar(loss), 1.25, 1e-6, "L_G");
    let all = gradient_l1(pred, target, map([1.0; 6], &device));
    assert_close(scalar(all), 12.0 / 7.0, 1e-6, "L_G, all valid");

    // A single pixel has no differences at all.
    let one = |v: f32| Tensor::<4>::from_data(TensorData::new(vec![v], [1, 1, 1, 1]), &device);
    assert_eq!(scalar(gradient_l1(one(1.0), one(3.0), one(1.0))), 0.0);
}

#[test]
fn aleatoric_loss_by_hand() {
    let device = Device::flex();
    let s = [0.0, 1.0, -1.0, 0.5, 2.0, 0.0];
    let loss = aleatoric(
        map(s, &device),
        map(PRED, &device),
        map(TARGET, &device),
        map(MASK, &device),
        0.03,
    );
    // 1·0.5 + 0, e^−1·0 + 0.03, e·2 − 0.03, 0 + 0.015, e^−2·2 + 0.06 over 5 pixels.
    let e = std::f64::consts::E;
    let expected = (0.5 + 0.03 + (2.0 * e - 0.03) + 0.015 + (2.0 / (e * e) + 0.06)) / 5.0;
    assert_close(expected as f32, 1.256447, 1e-6, "by hand");
    assert_close(scalar(loss), expected, 1e-5, "L_Φ");
}

#[test]
fn blend_weights_the_new_depth_by_alpha() {
    let device = Device::flex();
    let fused = blend(
        map([0.0, 1.0, 0.25, 0.5, 0.75, 0.1], &device),
        map(DEPTH, &device),
        map(PRIOR, &device),
    );
    let expected = [2.0, 2.0, 2.625, 3.75, 6.0, 0.6];
    for (found, expected) in values(fused).into_iter().zip(expected) {
        assert_close(found, expected, 1e-6, "blend");
    }
}

#[test]
fn temporal_terms_blend_first_and_weighted_combines_them() {
    let device = Device::flex();
    // z = 0 → α = ½, d_f = (d_t + d_p)/2 = [1.5, 2, 2.75, 3.75, 7, 3].
    let terms = temporal_loss_terms(
        map([0.0; 6], &device),
        map(DEPTH, &device),
        map(PRIOR, &device),
        map(GT, &device),
        map(MASK, &device),
        None,
    );
    // |d_f − g| = 0.3, 1, 0.45, 0.25, 1 over 5 valid.
    assert_close(scalar(terms.l1.clone()), 3.0 / 5.0, 1e-6, "L1 of d_f");
    assert_close(
        scalar(terms.bce.clone()),
        std::f64::consts::LN_2,
        1e-6,
        "BCE at ½",
    );
    // x: row 0 |0.5−1.8| + |0.75−0.2|, row 1 |3.25−2.5| (the last pair is invalid);
    // y: |2.25−2.3|, |5−3| (column 2 invalid). Pooled over 5.
    let expected_gradient = (1.3 + 0.55 + 0.75 + 0.05 + 2.0) / 5.0;
    assert_close(
        scalar(terms.gradient.clone()),
        expected_gradient,
        1e-6,
        "L_G of d_f",
    );
    assert!(terms.vgg.is_none());

    let one = |v: f32| Tensor::<1>::from_floats([v], &device);
    let terms = TemporalLossTerms {
        l1: one(1.0),
        bce: one(2.0),
        gradient: one(3.0),
        vgg: Some(one(4.0)),
    };
    assert_close(
        scalar(terms.weighted(10.0, 0.1, 0.05, 0.05)),
        10.55,
        1e-5,
        "weighted",
    );
    let without = TemporalLossTerms { vgg: None, ..terms };
    assert_close(
        scalar(without.weighted(10.0, 0.1, 0.05, 0.05)),
        10.35,
        1e-5,
        "without VGG",
    );
}

#[test]
fn valid_mask_marks_positive_ground_truth() {
    let device = Device::flex();
    let mask = valid_mask(map([0.0, 1.0, -2.0, 0.5, 0.0, 3.0], &device));
    assert_eq!(values(mask), vec![0.0, 1.0, 0.0, 1.0, 0.0, 1.0]);
}

/// Central differences of `f` at `x` (one coordinate at a time, step `h`).
fn central_differences(x: [f32; 6], h: f32, f: impl Fn([f32; 6]) -> f32) -> Vec<f32> {
    (0..6)
        .map(|i| {
            let (mut plus, mut minus) = (x, x);
            plus[i] += h;
            minus[i] -= h;
            (f(plus) - f(minus)) / (2.0 * h)
        })
        .collect()
}

fn assert_gradients(found: &[f32], expected: &[f32], tolerance: f32, what: &str) {
    for (i, (a, b)) in found.iter().zip(expected).enumerate() {
        assert!(
            (a - b).abs() <= tolerance,
            "{what}[{i}]: autodiff {a} vs finite differences {b}"
        );
    }
}

#[test]
fn l1_through_the_blend_has_the_right_gradient_in_alpha() {
    let device = Device::flex();
    let autodiff = Device::flex().autodiff();
    let alpha0 = [0.2, 0.7, 0.4, 0.9, 0.3, 0.5];
    let loss_at = |alpha: [f32; 6], device: &Device| {
        let fused = blend(map(alpha, device), map(DEPTH, device), map(PRIOR, device));
        masked_l1(fused, map(GT, device), map(MASK, device))
    };

    let alpha = map(alpha0, &autodiff).require_grad();
    let fused = blend(alpha.clone(), map(DEPTH, &autodiff), map(PRIOR, &autodiff));
    let loss = masked_l1(fused, map(GT, &autodiff), map(MASK, &autodiff));
    let grads = loss.backward();
    let grad = values(alpha.grad(&grads).expect("α has a gradient"));

    let numeric = central_differences(alpha0, 1e-2, |a| scalar(loss_at(a, &device)));
    assert_gradients(&grad, &numeric, 1e-4, "∂L1/∂α");
    // By hand: sign(d_f − g)·(d_t − d_p)/5, 0 at the invalid pixel.
    // d_f = [1.8, 2, 2.7, 3.95, 7.8, ·] vs g = [1.2, 3, 3.2, 3.5, 6]: signs +, 0/−, −, +, +.
    assert_gradients(
        &[grad[0], grad[2], grad[3], grad[4]],
        &[-0.2, -0.1, 0.1, -0.8],
        1e-6,
        "by hand",
    );
    assert_eq!(grad[5], 0.0, "the invalid pixel gets no gradient");
}

#[test]
fn bce_with_logits_has_the_right_gradient_in_the_logits() {
    let device = Device::flex();
    let autodiff = Device::flex().autodiff();
    let loss_at = |logits: [f32; 6], device: &Device| {
        alpha_bce_with_logits(
            map(logits, device),
            map(DEPTH, device),
            map(PRIOR, device),
            map(GT, device),
            map(MASK, device),
        )
    };

    let logits = map(LOGITS, &autodiff).require_grad();
    // The depths require grad too, to show the target is detached (their gradient is 0).
    let depth = map(DEPTH, &autodiff).require_grad();
    let loss = alpha_bce_with_logits(
        logits.clone(),
        depth.clone(),
        map(PRIOR, &autodiff),
        map(GT, &autodiff),
        map(MASK, &autodiff),
    );
    let grads = loss.backward();
    let grad = values(logits.grad(&grads).expect("logits have a gradient"));

    let numeric = central_differences(LOGITS, 1e-2, |z| scalar(loss_at(z, &device)));
    assert_gradients(&grad, &numeric, 2e-4, "∂BCE/∂z");
    // Analytically (σ(z) − y)/5 on valid pixels.
    for i in 0..5 {
        let z = LOGITS[i] as f64;
        let expected = (1.0 / (1.0 + (-z).exp()) - TARGET_INDICATOR[i] as f64) / 5.0;
        assert_close(grad[i], expected, 1e-6, "σ(z) − y");
    }
    assert_eq!(grad[5], 0.0);
    if let Some(depth_grad) = depth.grad(&grads) {
        assert!(values(depth_grad).iter().all(|g| *g == 0.0));
    }
}
