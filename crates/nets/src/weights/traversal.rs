//! Walking a network's module tree: the shape of every float tensor, every tensor read back to
//! the host, and host tensors written in by module path.

use std::collections::BTreeMap;

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::tensor::{Tensor, TensorData};

use super::HostTensor;
use crate::error::NetError;
use crate::input::tensor_to_vec;

/// Records the module path and shape of every float tensor (parameters and buffers).
#[derive(Default)]
struct ShapeCollector {
    path: Vec<String>,
    shapes: BTreeMap<String, Vec<usize>>,
}

impl ModuleVisitor for ShapeCollector {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }
    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.shapes
            .insert(self.path.join("."), param.lazy_shape().to_vec());
    }
}

/// Module path → shape of every float tensor of `net`.
pub fn module_shapes<M: Module>(net: &M) -> BTreeMap<String, Vec<usize>> {
    let mut collector = ShapeCollector::default();
    net.visit(&mut collector);
    collector.shapes
}

/// Reads every float tensor of `net` back to the host, by module path.
struct HostCollector {
    path: Vec<String>,
    tensors: BTreeMap<String, HostTensor>,
    error: Option<NetError>,
}

impl ModuleVisitor for HostCollector {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }
    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let tensor = param.val();
        let shape = tensor.shape().to_vec();
        match tensor_to_vec(tensor) {
            Ok(data) => {
                self.tensors
                    .insert(self.path.join("."), HostTensor { shape, data });
            }
            Err(error) => self.error = Some(error),
        }
    }
}

pub(super) fn host_tensors<M: Module>(net: &M) -> Result<BTreeMap<String, HostTensor>, NetError> {
    let mut collector = HostCollector {
        path: Vec::new(),
        tensors: BTreeMap::new(),
        error: None,
    };
    net.visit(&mut collector);
    match collector.error {
        Some(error) => Err(error),
        None => Ok(collector.tensors),
    }
}

/// Replaces every float tensor whose module path is in `tensors` (shapes already checked).
pub(super) struct HostLoader {
    /// Module names from the root to the module being visited.
    pub(super) path: Vec<String>,
    /// The tensors still to be placed, by module path.
    pub(super) tensors: BTreeMap<String, HostTensor>,
}

impl ModuleMapper for HostLoader {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }
    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let Some(host) = self.tensors.remove(&self.path.join(".")) else {
            return param;
        };
        let device = param.lazy_device();
        let id = param.id;
        let tensor = Tensor::from_data(TensorData::new(host.data, host.shape), &device);
        param.transform_for_load(tensor, id)
    }
}
