//! Deterministic randomness: seed derivation by hashing, a seeded generator with the few
//! distributions the generator needs, and hash-based lattice noise.
//!
//! Everything random in `synth` flows from one `u64` seed through [`derive_seed`], so a scene,
//! a frame's estimator noise or a texture never depends on thread scheduling or call order.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// SplitMix64's finaliser: a bijective, well-mixing map on `u64`.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A seed derived from a parent seed and a sequence of parts (indices, tags).
pub fn derive_seed(parent: u64, parts: &[u64]) -> u64 {
    parts
        .iter()
        .fold(mix64(parent), |h, &p| mix64(h ^ mix64(p)))
}

/// A stable 64-bit tag of a short string (FNV-1a), for naming seed streams.
pub fn tag(name: &str) -> u64 {
    name.bytes().fold(0xCBF2_9CE4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01B3)
    })
}

/// The seeded generator used everywhere in `synth` (ChaCha8: portable, reproducible).
pub struct SynthRng(ChaCha8Rng);

impl SynthRng {
    /// The generator of `seed`.
    pub fn new(seed: u64) -> Self {
        Self(ChaCha8Rng::seed_from_u64(seed))
    }

    /// A generator for a named sub-stream of `seed`.
    pub fn stream(seed: u64, name: &str, index: u64) -> Self {
        Self::new(derive_seed(seed, &[tag(name), index]))
    }

    /// Uniform in `[low, high)`.
    pub fn uniform(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.0.gen::<f64>()
    }

    /// `exp(uniform(ln low, ln high))`: scale-like quantities spread evenly in ratio.
    pub fn log_uniform(&mut self, low: f64, high: f64) -> f64 {
        self.uniform(low.ln(), high.ln()).exp()
    }

    /// Uniform integer in `[low, high]`.
    pub fn int(&mut self, low: usize, high: usize) -> usize {
        self.0.gen_range(low..=high)
    }

    /// `true` with probability `probability`.
    pub fn chance(&mut self, probability: f64) -> bool {
        self.0.gen::<f64>() < probability
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.0.gen::<f64>(); // (0, 1], so the log is finite
        let u2 = self.0.gen::<f64>();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// A uniformly distributed unit vector.
    pub fn unit_vector(&mut self) -> nalgebra::Vector3<f64> {
        let z = self.uniform(-1.0, 1.0);
        let phi = self.uniform(0.0, std::f64::consts::TAU);
        let r = (1.0 - z * z).sqrt();
        nalgebra::Vector3::new(r * phi.cos(), r * phi.sin(), z)
    }

    /// 64 uniformly random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0.gen()
    }
}

/// Hash of an integer lattice point to `[-1, 1]`.
#[inline]
fn lattice_value(seed: u64, i: i64, j: i64) -> f64 {
    let h = mix64(seed ^ mix64((i as u64).wrapping_mul(0x8CB9_2BA7_2F3D_8DD7) ^ (j as u64)));
    (h >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

#[inline]
fn smoothstep(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

/// 2-D value noise: random values on the integer lattice, smoothly interpolated (C¹).
/// Output in `[-1, 1]`; features are about one lattice cell wide.
#[inline]
pub fn value_noise(seed: u64, u: f64, v: f64) -> f64 {
    let (fu, fv) = (u.floor(), v.floor());
    let (i, j) = (fu as i64, fv as i64);
    let (tu, tv) = (smoothstep(u - fu), smoothstep(v - fv));
    let a = lattice_value(seed, i, j);
    let b = lattice_value(seed, i + 1, j);
    let c = lattice_value(seed, i, j + 1);
    let d = lattice_value(seed, i + 1, j + 1);
    let top = a + (b - a) * tu;
    let bottom = c + (d - c) * tu;
    top + (bottom - top) * tv
}

/// Fractal sum of `octaves` value-noise layers, each twice the frequency and half the
/// amplitude of the last, normalised back to `[-1, 1]`.
pub fn fractal_noise(seed: u64, u: f64, v: f64, octaves: u32) -> f64 {
    let (mut sum, mut norm, mut amplitude, mut frequency) = (0.0, 0.0, 1.0, 1.0);
    for octave in 0..octaves {
        sum += amplitude
            * value_noise(
                derive_seed(seed, &[octave as u64]),
                u * frequency,
                v * frequency,
            );
        norm += amplitude;
        amplitude *= 0.5;
        frequency *= 2.0;
    }
    sum / norm
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<u64> = (0..4)
            .map(|_| SynthRng::stream(7, "scene", 0).next_u64())
            .collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        assert_ne!(
            SynthRng::stream(7, "scene", 0).next_u64(),
            SynthRng::stream(7, "scene", 1).next_u64()
        );
        assert_ne!(derive_seed(1, &[2, 3]), derive_seed(1, &[3, 2]));
    }

    #[test]
    fn normal_has_unit_variance() {
        let mut rng = SynthRng::new(3);
        let samples: Vec<f64> = (0..20000).map(|_| rng.normal()).collect();
        let mean = samples.iter().sum::<f64>() / samples.len() as f64;
        let var = samples.iter().map(|s| (s - mean).powi(2)).sum::<f64>() / samples.len() as f64;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "mean {mean} var {var}"
        );
    }

    #[test]
    fn value_noise_is_continuous_and_bounded() {
        for k in 0..1000 {
            let u = k as f64 * 0.0137 - 3.0;
            let v = k as f64 * 0.0071 + 1.0;
            let n = value_noise(5, u, v);
            assert!((-1.0..=1.0).contains(&n));
            // Lipschitz: smoothstep interpolation of values in [-1, 1] has slope ≤ 3 per axis.
            let step = value_noise(5, u + 1e-4, v) - n;
            assert!(step.abs() < 1e-3, "jump {step} at {u},{v}");
        }
        assert_eq!(value_noise(5, 2.0, 3.0), lattice_value(5, 2, 3));
    }
}
