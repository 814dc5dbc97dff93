//! Named parameters of a candle network and their seeded initialisation. Every
//! network keeps its weights in one [`ParamSet`] so saving, loading and optimising
//! are written once; the file format is [`crate::model::weights`]'.

use std::path::Path;

use candle_core::{DType, Device, Tensor, Var};

use super::layers::uniform;
use crate::error::ModelError;
use crate::model::weights::{self, Shape, WeightsFile};
use crate::rng::Rng;

/// Trainable weights and non-trained buffers (batch-norm running statistics,
/// feature scales), in creation order.
#[derive(Debug, Clone, Default)]
pub struct ParamSet {
    trainable: Vec<(String, Var)>,
    buffers: Vec<(String, Var)>,
}

impl ParamSet {
    pub fn new() -> Self {
        Self::default()
    }

    /// A trainable tensor drawn uniformly in [-bound, bound) (PyTorch's default
    /// initialisation of linear layers uses bound = 1 / sqrt(fan_in)).
    pub fn uniform(
        &mut self,
        name: &str,
        shape: &[usize],
        bound: f64,
        rng: &mut Rng,
    ) -> Result<Var, ModelError> {
        let v = Var::from_tensor(&uniform(rng, shape, bound, DType::F32, &Device::Cpu)?)?;
        self.trainable.push((name.to_string(), v.clone()));
        Ok(v)
    }

    /// A trainable tensor filled with one value (batch-norm scale 1 and shift 0).
    pub fn constant(&mut self, name: &str, shape: &[usize], value: f32) -> Result<Var, ModelError> {
        let v = Var::from_tensor(&Tensor::full(value, shape, &Device::Cpu)?)?;
        self.trainable.push((name.to_string(), v.clone()));
        Ok(v)
    }

    /// A buffer: saved and loaded with the weights, never given to the optimiser.
    pub fn buffer(&mut self, name: &str, shape: &[usize], value: f32) -> Result<Var, ModelError> {
        let v = Var::from_tensor(&Tensor::full(value, shape, &Device::Cpu)?)?;
        self.buffers.push((name.to_string(), v.clone()));
        Ok(v)
    }

    pub fn trainable(&self) -> impl Iterator<Item = &Var> {
        self.trainable.iter().map(|(_, v)| v)
    }

    /// Trainable tensors whose name starts with `prefix` (weight clipping of the WGAN
    /// critic leaves the class head alone).
    pub fn trainable_with_prefix<'a>(&'a self, prefix: &'a str) -> impl Iterator<Item = &'a Var> {
        self.trainable
            .iter()
            .filter(move |(n, _)| n.starts_with(prefix))
            .map(|(_, v)| v)
    }

    fn all(&self) -> impl Iterator<Item = &(String, Var)> {
        self.trainable.iter().chain(&self.buffers)
    }

    /// The tensor (trainable or buffer) named `name`.
    pub fn get(&self, name: &str) -> Option<&Var> {
        self.all().find(|(n, _)| n == name).map(|(_, v)| v)
    }

    /// Copies of every tensor, to go back to the weights of the best epoch.
    pub fn snapshot(&self) -> Result<Vec<Tensor>, ModelError> {
        Ok(self
            .all()
            .map(|(_, v)| v.as_tensor().copy())
            .collect::<candle_core::Result<_>>()?)
    }

    pub fn restore(&self, snapshot: &[Tensor]) -> Result<(), ModelError> {
        for ((_, v), t) in self.all().zip(snapshot) {
            v.set(t)?;
        }
        Ok(())
    }

    /// Number of scalars in trainable tensors.
    pub fn count(&self) -> usize {
        self.trainable.iter().map(|(_, v)| v.elem_count()).sum()
    }

    /// Writes every tensor (see [`weights::write`]).
    pub fn save(
        &self,
        path: &Path,
        kind: &'static str,
        config: serde_json::Value,
    ) -> Result<(), ModelError> {
        let tensors: Vec<_> = self
            .shapes()
            .into_iter()
            .zip(self.values()?)
            .map(|((name, shape), v)| (name, shape, v))
            .collect();
        weights::write(path, kind, config, &tensors)
    }

    /// Fills every tensor of this set (built from the file's config) from `file`,
    /// which must hold exactly these names and shapes (see [`WeightsFile::tensors`]).
    pub fn load_from(&self, file: &WeightsFile) -> Result<(), ModelError> {
        for ((_, v), data) in self.all().zip(file.tensors(&self.shapes())?) {
            v.set(&Tensor::from_vec(data, v.dims(), &Device::Cpu)?)?;
        }
        Ok(())
    }

    /// (name, shape) of every tensor, in creation order: what the network's file holds.
    pub fn shapes(&self) -> Vec<Shape> {
        self.all()
            .map(|(n, v)| (n.clone(), v.dims().to_vec()))
            .collect()
    }

    /// Every tensor's values, in creation order.
    pub fn values(&self) -> Result<Vec<Vec<f32>>, ModelError> {
        self.all()
            .map(|(_, v)| Ok(v.as_tensor().flatten_all()?.to_vec1()?))
            .collect()
    }
}
