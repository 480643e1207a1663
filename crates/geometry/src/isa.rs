//! The instruction set a hot loop runs on, chosen at run time: one plain-Rust body per kernel,
//! compiled once more under `#[target_feature]` for each wider set, and picked by what the CPU
//! reports. The CPU convolutions of `tcod-nets` and the matcher of `tcod-stereo` both choose
//! this way; each keeps its own kernels and the `#[target_feature]` lists they are compiled
//! with, and both lists are inside what [`Isa::is_available`] checks.

/// An instruction set of the run-time choice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Isa {
    /// Plain Rust for the build target's baseline.
    Portable,
    /// x86-64 AVX2 with FMA and POPCNT (8 f32 or 16 u16 lanes).
    Avx2,
    /// x86-64 AVX-512F and BW with POPCNT (16 f32 or 32 u16 lanes).
    Avx512,
}

impl Isa {
    /// Every instruction set, portable first.
    pub const ALL: [Isa; 3] = [Isa::Portable, Isa::Avx2, Isa::Avx512];

    /// The widest instruction set this CPU has.
    pub fn detect() -> Self {
        [Isa::Avx512, Isa::Avx2]
            .into_iter()
            .find(|isa| isa.is_available())
            .unwrap_or(Isa::Portable)
    }

    /// Whether this CPU can run it: every feature any kernel compiled for it enables.
    pub fn is_available(self) -> bool {
        match self {
            Isa::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                    && std::arch::is_x86_feature_detected!("popcnt")
            }
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => {
                std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512bw")
                    && std::arch::is_x86_feature_detected!("popcnt")
            }
            #[cfg(not(target_arch = "x86_64"))]
            Isa::Avx2 | Isa::Avx512 => false,
        }
    }

    /// The name `--help` texts and reports use.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Portable => "portable",
            Isa::Avx2 => "avx2",
            Isa::Avx512 => "avx512",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_detected_set_is_available_and_portable_always_is() {
        assert!(Isa::detect().is_available());
        assert!(Isa::Portable.is_available());
        // Detection picks the widest: nothing wider than it is available.
        let detected = Isa::ALL
            .iter()
            .position(|&isa| isa == Isa::detect())
            .unwrap();
        assert!(Isa::ALL[detected + 1..]
            .iter()
            .all(|isa| !isa.is_available()));
    }
}
