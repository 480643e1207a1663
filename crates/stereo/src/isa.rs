//! The matcher's kernels under the run-time choice of instruction set that `tcod-nets`' CPU
//! convolutions use too ([`tcod_geometry::isa`]): one plain-Rust body per kernel, compiled once
//! more under `#[target_feature]` for AVX2 and for AVX-512BW. Every kernel is integer
//! arithmetic, so all instruction sets give the same bits.

/// The instruction set the aggregation and the cost volume run on (AVX2: 16 u16 lanes,
/// AVX-512BW: 32).
pub use tcod_geometry::isa::Isa;

/// Defines `$name(isa, args…)`, which runs the `#[inline(always)]` body `$body(args…)` compiled
/// for `isa` (falling back to portable where the CPU lacks it, so a wrong request cannot fault).
macro_rules! dispatch {
    ($vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? => $body:path) => {
        #[allow(clippy::too_many_arguments)]
        $vis fn $name(isa: $crate::isa::Isa, $($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,popcnt")]
                #[allow(clippy::too_many_arguments)]
                unsafe fn avx2($($arg: $ty),*) $(-> $ret)? {
                    $body($($arg),*)
                }
                #[target_feature(enable = "avx512f,avx512bw,popcnt")]
                #[allow(clippy::too_many_arguments)]
                unsafe fn avx512($($arg: $ty),*) $(-> $ret)? {
                    $body($($arg),*)
                }
                match isa {
                    // SAFETY: `is_available` checked that this CPU has the features the
                    // function was compiled for.
                    $crate::isa::Isa::Avx512 if isa.is_available() => {
                        return unsafe { avx512($($arg),*) };
                    }
                    $crate::isa::Isa::Avx2 if isa.is_available() => {
                        return unsafe { avx2($($arg),*) };
                    }
                    _ => {}
                }
            }
            let _ = isa;
            $body($($arg),*)
        }
    };
}

pub(crate) use dispatch;
