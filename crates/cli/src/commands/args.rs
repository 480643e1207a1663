//! Argument types the subcommands share, so each is parsed and explained one way everywhere:
//! image sizes (always WIDTHxHEIGHT, width first, as `synth` and the README write them) and
//! devices.

use anyhow::Context;
use tcod_nets::{compiled_devices, device_by_name, Device};

/// The longest side a size argument may have: far beyond any frame, small enough that no pixel
/// count overflows.
pub const MAX_SIDE: usize = 65_536;

/// An image size, `WIDTHxHEIGHT` on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Size {
    pub width: usize,
    pub height: usize,
}

impl std::fmt::Display for Size {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}x{}", self.width, self.height)
    }
}

/// Parses `WIDTHxHEIGHT` (also `W×H`, `WxH` with a capital X), each side between 1 and
/// [`MAX_SIDE`]; commands with narrower bounds check them themselves.
pub fn parse_size(text: &str) -> Result<Size, String> {
    let explain = || {
        format!(
            "`{text}` is not WIDTHxHEIGHT (width first, e.g. 640x480) with sides between 1 and \
             {MAX_SIDE}"
        )
    };
    let (width, height) = text.split_once(['x', 'X', '×']).ok_or_else(explain)?;
    let side = |part: &str| {
        part.trim()
            .parse::<usize>()
            .ok()
            .filter(|v| (1..=MAX_SIDE).contains(v))
            .ok_or_else(explain)
    };
    Ok(Size {
        width: side(width)?,
        height: side(height)?,
    })
}

/// The device called `name`, with the list of compiled devices in the error.
/// The most sequences, frames or other items one argument may count: far beyond any real job,
/// but a bound, so a product of counts cannot overflow or size an endless loop.
pub const MAX_COUNT: usize = 1_000_000;

/// Fails unless `value` (of argument `what`) lies in `1..=max`, saying what was asked and the
/// bounds.
pub fn bounded_count(what: &str, value: usize, max: usize) -> anyhow::Result<usize> {
    anyhow::ensure!(
        (1..=max).contains(&value),
        "{what} {value}: must be between 1 and {max}"
    );
    Ok(value)
}

/// The memory this machine has free now (Linux's `MemAvailable`), or `None` where unknown.
pub fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib.saturating_mul(1024))
}

/// Fails when `bytes`, what `asked` (e.g. `--size 60000x60000`) implies, exceed the memory
/// free now, saying both; passes where the free memory is unknown.
pub fn require_memory(asked: &str, bytes: u64) -> anyhow::Result<()> {
    let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
    if let Some(free) = available_memory() {
        anyhow::ensure!(
            bytes <= free,
            "{asked} needs about {:.1} GiB of memory, but {:.1} GiB are free on this machine; ask for less",
            gib(bytes),
            gib(free)
        );
    }
    Ok(())
}

pub fn device_arg(name: &str) -> anyhow::Result<Device> {
    // Only CUDA numbers its devices; an index on another backend (`flex:99`) would silently
    // name the one device there is.
    if let Some((base, index)) = name.trim().split_once(':') {
        let base = base.to_ascii_lowercase();
        if base != "cuda" && index.trim() != "0" {
            anyhow::bail!(
                "device {name:?}: {base} has one device and no index (only cuda takes one, e.g. cuda:1); write {base}"
            );
        }
    }
    let device = device_by_name(name).with_context(|| {
        format!(
            "choosing the device (this build has: {})",
            compiled_devices().join(", ")
        )
    })?;
    #[cfg(feature = "wgpu")]
    if name.trim().eq_ignore_ascii_case("wgpu") {
        return wgpu_with_adapter();
    }
    Ok(device)
}

/// The wgpu device, acquired now: without an adapter burn-wgpu would panic inside its first
/// tensor operation instead of saying what is missing.
#[cfg(feature = "wgpu")]
fn wgpu_with_adapter() -> anyhow::Result<Device> {
    Device::wgpu_options().init().map_err(|error| {
        anyhow::anyhow!(
            "device wgpu: no wgpu adapter found ({error}); a GPU driver with Vulkan, Metal or \
             DX12 is needed, or Mesa's software Vulkan (lavapipe, `mesa-vulkan-drivers`)"
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_are_width_first() {
        let size = |width, height| Size { width, height };
        assert_eq!(parse_size("640x480"), Ok(size(640, 480)));
        assert_eq!(parse_size("70×100"), Ok(size(70, 100)));
        assert_eq!(parse_size("64X32"), Ok(size(64, 32)));
        assert_eq!(parse_size("65536x65536"), Ok(size(65_536, 65_536)));
        assert_eq!(size(640, 480).to_string(), "640x480");
        for bad in [
            "512",
            "0x5",
            "ax4",
            "4294967296x4294967296",
            "1x99999999",
            "",
        ] {
            let error = parse_size(bad).unwrap_err();
            assert!(
                error.contains("WIDTHxHEIGHT (width first"),
                "{bad}: {error}"
            );
        }
    }
}
