//! Choosing the device the networks run on, by name, at run time.
//!
//! burn-flex is always compiled in and is the CPU default. `ndarray`, `wgpu` and `cuda` are
//! cargo features of this crate (forwarded to burn); naming one that is not compiled in is an
//! error that says which feature to enable.

use burn::tensor::Device;

use crate::error::NetError;

/// The device names this crate understands, in the order `--help` lists them.
pub const DEVICE_NAMES: [&str; 4] = ["flex", "ndarray", "wgpu", "cuda"];

/// The names of the devices compiled into this build.
pub fn compiled_devices() -> Vec<&'static str> {
    let mut names = vec!["flex"];
    if cfg!(feature = "ndarray") {
        names.push("ndarray");
    }
    if cfg!(feature = "wgpu") {
        names.push("wgpu");
    }
    if cfg!(feature = "cuda") {
        names.push("cuda");
    }
    names
}

/// The CPU default: burn-flex.
pub fn default_device() -> Device {
    Device::flex()
}

/// The device called `name` (`flex`, `ndarray`, `wgpu`, `cuda`; `cuda:N` picks a GPU index).
pub fn device_by_name(name: &str) -> Result<Device, NetError> {
    let lower = name.trim().to_ascii_lowercase();
    let (base, index) = match lower.split_once(':') {
        Some((base, index)) => {
            let index = index
                .parse::<usize>()
                .map_err(|_| NetError::UnknownDevice(name.to_string()))?;
            (base.to_string(), index)
        }
        None => (lower, 0),
    };
    match base.as_str() {
        "flex" | "cpu" => Ok(Device::flex()),
        "ndarray" => ndarray_device(),
        "wgpu" => wgpu_device(),
        "cuda" => cuda_device(index),
        _ => Err(NetError::UnknownDevice(name.to_string())),
    }
}

#[cfg(feature = "ndarray")]
fn ndarray_device() -> Result<Device, NetError> {
    // burn 0.22 deprecates ndarray in favour of flex; it stays here as a second CPU reference.
    #[allow(deprecated)]
    Ok(Device::ndarray())
}

#[cfg(not(feature = "ndarray"))]
fn ndarray_device() -> Result<Device, NetError> {
    Err(NetError::DeviceNotCompiled {
        name: "ndarray".into(),
        feature: "ndarray",
    })
}

/// The wgpu device, its adapter acquired now: without one, burn-wgpu would panic inside the
/// first tensor operation instead of saying what is missing.
#[cfg(feature = "wgpu")]
fn wgpu_device() -> Result<Device, NetError> {
    Device::wgpu_options()
        .init()
        .map_err(|error| NetError::NoWgpuAdapter {
            reason: error.to_string(),
        })
}

#[cfg(not(feature = "wgpu"))]
fn wgpu_device() -> Result<Device, NetError> {
    Err(NetError::DeviceNotCompiled {
        name: "wgpu".into(),
        feature: "wgpu",
    })
}

#[cfg(feature = "cuda")]
fn cuda_device(index: usize) -> Result<Device, NetError> {
    Ok(Device::cuda(index))
}

#[cfg(not(feature = "cuda"))]
fn cuda_device(_index: usize) -> Result<Device, NetError> {
    Err(NetError::DeviceNotCompiled {
        name: "cuda".into(),
        feature: "cuda",
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flex_is_always_available() {
        assert!(device_by_name("flex").is_ok());
        assert_eq!(compiled_devices()[0], "flex");
    }

    #[test]
    fn unknown_names_are_rejected() {
        assert!(matches!(
            device_by_name("tpu"),
            Err(NetError::UnknownDevice(_))
        ));
    }

    #[cfg(not(feature = "wgpu"))]
    #[test]
    fn missing_backend_names_its_feature() {
        let error = device_by_name("wgpu").unwrap_err();
        assert!(
            error.to_string().contains("cargo feature `wgpu`"),
            "{error}"
        );
    }
}
