//! Named parameters of a network, their seeded initialisation and their safetensors
//! files. Every network keeps its weights in one [`ParamSet`] so saving, loading,
//! optimising and checking a file are written once.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{DType, Device, Tensor, Var};

use super::layers::uniform;
use crate::error::ModelError;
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

    /// Writes every tensor as F32 with the network's kind and config in the header.
    /// The header holds one metadata entry: safetensors writes its metadata map in
    /// hash order, so two entries would make the same weights different files.
    pub fn save(
        &self,
        path: &Path,
        kind: &'static str,
        config: serde_json::Value,
    ) -> Result<(), ModelError> {
        let bad = |message: String| ModelError::BadModel {
            path: path.to_path_buf(),
            kind,
            message,
        };
        let mut owned = Vec::new();
        for (name, v) in self.all() {
            let data: Vec<f32> = v.as_tensor().flatten_all()?.to_vec1()?;
            let bytes: Vec<u8> = data.iter().flat_map(|x| x.to_le_bytes()).collect();
            owned.push((name.clone(), v.dims().to_vec(), bytes));
        }
        let mut views = Vec::new();
        for (name, shape, bytes) in &owned {
            let view =
                safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape.clone(), bytes)
                    .map_err(|e| bad(format!("{name}: {e}")))?;
            views.push((name.as_str(), view));
        }
        let mut meta = HashMap::new();
        meta.insert(
            HEADER_KEY.to_string(),
            serde_json::json!({ "kind": kind, "config": config }).to_string(),
        );
        let bytes = safetensors::serialize(views, Some(meta)).map_err(|e| bad(e.to_string()))?;
        let tmp = path.with_extension("safetensors.tmp");
        std::fs::write(&tmp, bytes)
            .and_then(|()| std::fs::rename(&tmp, path))
            .map_err(|error| ModelError::Io {
                path: path.to_path_buf(),
                error,
            })
    }

    /// Fills every tensor of this set (built from the file's config) from `file`,
    /// checking that the file has exactly these names, each F32 of the same shape
    /// and finite.
    pub fn load_from(&self, file: &WeightsFile) -> Result<(), ModelError> {
        let bad = |message: String| ModelError::BadModel {
            path: file.path.clone(),
            kind: file.kind,
            message,
        };
        let st =
            safetensors::SafeTensors::deserialize(&file.bytes).map_err(|e| bad(e.to_string()))?;
        let expected: std::collections::HashSet<&str> =
            self.all().map(|(n, _)| n.as_str()).collect();
        if let Some(extra) = st.names().into_iter().find(|n| !expected.contains(&n[..])) {
            return Err(bad(format!("unexpected tensor {extra:?}")));
        }
        for (name, v) in self.all() {
            let t = st
                .tensor(name)
                .map_err(|_| bad(format!("tensor {name:?} is missing")))?;
            if t.dtype() != safetensors::Dtype::F32 {
                return Err(bad(format!("{name}: dtype {:?}, expected F32", t.dtype())));
            }
            if t.shape() != v.dims() {
                return Err(bad(format!(
                    "{name}: shape {:?}, expected {:?}",
                    t.shape(),
                    v.dims()
                )));
            }
            let data: Vec<f32> = t
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            if data.iter().any(|x| !x.is_finite()) {
                return Err(bad(format!("{name}: holds NaN or infinity")));
            }
            v.set(&Tensor::from_vec(data, v.dims(), &Device::Cpu)?)?;
        }
        Ok(())
    }
}

/// The one metadata entry of our weights files.
pub const HEADER_KEY: &str = "mmcgan";

/// A weights file read into memory with its header checked, before the network it
/// describes is built from the header's config.
#[derive(Debug)]
pub struct WeightsFile {
    pub path: std::path::PathBuf,
    pub kind: &'static str,
    config: serde_json::Value,
    bytes: Vec<u8>,
}

impl WeightsFile {
    /// Reads `path` and checks that its header is safetensors of `kind`.
    pub fn read(path: &Path, kind: &'static str) -> Result<Self, ModelError> {
        let bad = |message: String| ModelError::BadModel {
            path: path.to_path_buf(),
            kind,
            message,
        };
        let bytes = std::fs::read(path).map_err(|error| ModelError::Io {
            path: path.to_path_buf(),
            error,
        })?;
        let (_, header) = safetensors::SafeTensors::read_metadata(&bytes)
            .map_err(|e| bad(format!("unreadable safetensors header ({e}); truncated?")))?;
        let metadata = header.metadata().clone().unwrap_or_default();
        let entry: serde_json::Value = metadata
            .get(HEADER_KEY)
            .ok_or_else(|| bad(format!("no {HEADER_KEY:?} entry in the header")))
            .and_then(|t| serde_json::from_str(t).map_err(|e| bad(format!("header: {e}"))))?;
        match entry["kind"].as_str() {
            Some(k) if k == kind => {}
            Some(k) => return Err(bad(format!("the file holds a {k:?} model"))),
            None => return Err(bad("no kind in the header".into())),
        }
        Ok(Self {
            path: path.to_path_buf(),
            kind,
            config: entry["config"].clone(),
            bytes,
        })
    }

    /// The network's config from the header.
    pub fn config<T: serde::de::DeserializeOwned>(&self) -> Result<T, ModelError> {
        serde_json::from_value(self.config.clone()).map_err(|e| ModelError::BadModel {
            path: self.path.clone(),
            kind: self.kind,
            message: format!("config: {e}"),
        })
    }
}
