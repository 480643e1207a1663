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

/// Parses `WIDTHxHEIGHT` (also `W×H`, `WxH` with a capital X) or the named form
/// `width=W,height=H` (either order), each side between 1 and [`MAX_SIDE`]; commands with
/// narrower bounds check them themselves.
pub fn parse_size(text: &str) -> Result<Size, String> {
    let explain = || {
        format!(
            "`{text}` is not WIDTHxHEIGHT (width first, e.g. 640x480, or width=640,height=480) \
             with sides between 1 and {MAX_SIDE}"
        )
    };
    let side = |part: &str| {
        part.trim()
            .parse::<usize>()
            .ok()
            .filter(|v| (1..=MAX_SIDE).contains(v))
            .ok_or_else(explain)
    };
    if text.contains('=') {
        return parse_named_size(text, side).ok_or_else(explain)?;
    }
    let (width, height) = text.split_once(['x', 'X', '×']).ok_or_else(explain)?;
    Ok(Size {
        width: side(width)?,
        height: side(height)?,
    })
}

/// `width=W,height=H` in either order (`w=`/`h=` too); `None` when the keys are not exactly
/// one width and one height.
fn parse_named_size(
    text: &str,
    side: impl Fn(&str) -> Result<usize, String>,
) -> Option<Result<Size, String>> {
    let (mut width, mut height) = (None, None);
    for part in text.split(',') {
        let (key, value) = part.split_once('=')?;
        let slot = match key.trim().to_ascii_lowercase().as_str() {
            "width" | "w" => &mut width,
            "height" | "h" => &mut height,
            _ => return None,
        };
        if slot.replace(value).is_some() {
            return None;
        }
    }
    let (width, height) = (width?, height?);
    let size = || {
        Ok(Size {
            width: side(width)?,
            height: side(height)?,
        })
    };
    Some(size())
}

/// [`parse_size`] for the commands that read HEIGHTxWIDTH before every size became width first
/// (`model`, `samples --crop`, `bench nets|pipeline|samples|train`): a portrait `AxB` there is
/// most likely the old order, so it is refused with both readings unless written with named
/// sides. Landscape and square sizes read the same in both orders' intent.
pub fn parse_size_once_height_first(text: &str) -> Result<Size, String> {
    let size = parse_size(text)?;
    if size.height > size.width && !text.contains('=') {
        let Size { width, height } = size;
        return Err(format!(
            "`{text}` reads as {width} wide and {height} high: sizes are WIDTHxHEIGHT, width \
             first, and this command read HEIGHTxWIDTH before. For {height} wide and {width} \
             high write {height}x{width}; to mean the portrait size, write \
             width={width},height={height}"
        ));
    }
    Ok(size)
}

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

/// The device called `name`, with the list of compiled devices in the error.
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
    device_by_name(name).with_context(|| {
        format!(
            "choosing the device (this build has: {})",
            compiled_devices().join(", ")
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

    #[test]
    fn named_sides_read_in_either_order() {
        let size = |width, height| Size { width, height };
        assert_eq!(parse_size("width=480,height=640"), Ok(size(480, 640)));
        assert_eq!(parse_size("H=640, w=480"), Ok(size(480, 640)));
        for bad in [
            "width=480",
            "width=480,width=640",
            "width=480,depth=640",
            "width=0,height=4",
            "width=4,height=x",
            "width=4;height=4",
        ] {
            let error = parse_size(bad).unwrap_err();
            assert!(error.contains("width=640,height=480"), "{bad}: {error}");
        }
    }

    #[test]
    fn a_portrait_size_where_the_order_flipped_is_refused_with_both_readings() {
        let size = |width, height| Size { width, height };
        assert_eq!(parse_size_once_height_first("640x480"), Ok(size(640, 480)));
        assert_eq!(parse_size_once_height_first("256x256"), Ok(size(256, 256)));
        let error = parse_size_once_height_first("256x320").unwrap_err();
        for part in [
            "256 wide and 320 high",
            "this command read HEIGHTxWIDTH before",
            "write 320x256",
            "width=256,height=320",
        ] {
            assert!(error.contains(part), "{part}: {error}");
        }
        assert_eq!(
            parse_size_once_height_first("width=256,height=320"),
            Ok(size(256, 320))
        );
    }
}
