//! Shared by the nets integration tests: the parity fixtures and tensor helpers.
#![allow(dead_code)]

pub mod convs;
pub mod step;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::tensor::{Tensor, TensorData};
use tcod_nets::weights::{read_checkpoint, HostTensor};
use tcod_nets::Device;

/// `../shared/reference/parity`, or `None` (the test then prints a note and passes).
pub fn parity_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/reference/parity");
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!("note: {} not found, skipping", dir.display());
        None
    }
}

/// The tensors of a safetensors file by name.
pub fn read_io(path: &Path) -> BTreeMap<String, HostTensor> {
    read_checkpoint(path).expect("fixture reads").tensors
}

pub fn to_tensor(host: &HostTensor, device: &Device) -> Tensor<4> {
    let shape: [usize; 4] = host.shape.clone().try_into().expect("4-d");
    Tensor::from_data(TensorData::new(host.data.clone(), shape), device)
}

pub fn to_vec(tensor: Tensor<4>) -> Vec<f32> {
    tcod_nets::input::tensor_to_vec(tensor).unwrap()
}

pub fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len(), "lengths differ");
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// The wgpu device, or `None` (with a note) when this machine has no wgpu adapter — Mesa's
/// lavapipe counts as one — unless `CI` is set, where that fails. Initialised once per test
/// binary.
#[cfg(feature = "wgpu")]
pub fn wgpu_device() -> Option<Device> {
    static DEVICE: std::sync::OnceLock<Option<Device>> = std::sync::OnceLock::new();
    DEVICE
        .get_or_init(|| match Device::wgpu_options().init() {
            Ok(device) => Some(device),
            // CI installs Mesa's lavapipe for these tests: there a missing adapter is a
            // broken set-up, not a reason to pass silently.
            Err(error) if std::env::var_os("CI").is_some() => {
                panic!("CI is set but wgpu found no adapter ({error}); is mesa-vulkan-drivers installed?")
            }
            Err(error) => {
                eprintln!("note: no wgpu adapter ({error}), skipping the wgpu tests");
                None
            }
        })
        .clone()
}
