//! Our safetensors weights files, read and written without a tensor library: a
//! header entry naming the network's kind and config, then F32 tensors by name. The
//! networks that answer ([`super::extractor::FrozenExtractor`], [`super::discriminator::FastD`],
//! [`super::heads::LanguageHeads`]) load from here; the trainers' candle networks
//! write and read through the same two functions, so the format is written once.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::error::ModelError;

/// The one metadata entry of our weights files.
pub const HEADER_KEY: &str = "mmcgan";

/// A tensor's name and shape, as a network expects it in its file.
pub type Shape = (String, Vec<usize>);

/// A weights file read into memory with its header checked, before the network it
/// describes is built from the header's config.
#[derive(Debug)]
pub struct WeightsFile {
    pub path: PathBuf,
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
        serde_json::from_value(self.config.clone()).map_err(|e| self.bad(format!("config: {e}")))
    }

    fn bad(&self, message: String) -> ModelError {
        ModelError::BadModel {
            path: self.path.clone(),
            kind: self.kind,
            message,
        }
    }

    /// The values of the tensors `expected` names, in its order, after checking that
    /// the file holds exactly these names, each F32 of the expected shape and finite:
    /// a file of another shape or a damaged one is refused here, by name, rather than
    /// answering from misread weights.
    pub fn tensors(&self, expected: &[Shape]) -> Result<Vec<Vec<f32>>, ModelError> {
        let st = safetensors::SafeTensors::deserialize(&self.bytes)
            .map_err(|e| self.bad(e.to_string()))?;
        let names: std::collections::HashSet<&str> =
            expected.iter().map(|(n, _)| n.as_str()).collect();
        if let Some(extra) = st.names().into_iter().find(|n| !names.contains(&n[..])) {
            return Err(self.bad(format!("unexpected tensor {extra:?}")));
        }
        expected
            .iter()
            .map(|(name, shape)| {
                let t = st
                    .tensor(name)
                    .map_err(|_| self.bad(format!("tensor {name:?} is missing")))?;
                if t.dtype() != safetensors::Dtype::F32 {
                    return Err(self.bad(format!("{name}: dtype {:?}, expected F32", t.dtype())));
                }
                if t.shape() != shape.as_slice() {
                    return Err(
                        self.bad(format!("{name}: shape {:?}, expected {shape:?}", t.shape()))
                    );
                }
                let data: Vec<f32> = t
                    .data()
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect();
                if data.iter().any(|x| !x.is_finite()) {
                    return Err(self.bad(format!("{name}: holds NaN or infinity")));
                }
                Ok(data)
            })
            .collect()
    }
}

/// Writes `tensors` (name, shape, values) as F32 with the network's kind and config in
/// the header, through a temporary file so a reader never sees half of it. The header
/// holds one metadata entry: safetensors writes its metadata map in hash order, so two
/// entries would make the same weights different files (the tensors themselves it
/// orders by name, so the order given here does not matter).
pub fn write(
    path: &Path,
    kind: &'static str,
    config: serde_json::Value,
    tensors: &[(String, Vec<usize>, Vec<f32>)],
) -> Result<(), ModelError> {
    let bad = |message: String| ModelError::BadModel {
        path: path.to_path_buf(),
        kind,
        message,
    };
    let bytes: Vec<Vec<u8>> = tensors
        .iter()
        .map(|(_, _, values)| values.iter().flat_map(|x| x.to_le_bytes()).collect())
        .collect();
    let mut views = Vec::new();
    for ((name, shape, _), data) in tensors.iter().zip(&bytes) {
        let view =
            safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape.clone(), data)
                .map_err(|e| bad(format!("{name}: {e}")))?;
        views.push((name.as_str(), view));
    }
    let mut meta = HashMap::new();
    meta.insert(
        HEADER_KEY.to_string(),
        serde_json::json!({ "kind": kind, "config": config }).to_string(),
    );
    let out = safetensors::serialize(views, Some(meta)).map_err(|e| bad(e.to_string()))?;
    let tmp = path.with_extension("safetensors.tmp");
    std::fs::write(&tmp, out)
        .and_then(|()| std::fs::rename(&tmp, path))
        .map_err(|error| ModelError::Io {
            path: path.to_path_buf(),
            error,
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    const KIND: &str = "mmcgan-test";

    fn shapes() -> Vec<Shape> {
        vec![("a".into(), vec![2, 3]), ("b".into(), vec![3])]
    }

    fn tensors() -> Vec<(String, Vec<usize>, Vec<f32>)> {
        vec![
            ("a".into(), vec![2, 3], vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
            ("b".into(), vec![3], vec![-1.0, 0.5, 0.25]),
        ]
    }

    #[test]
    fn tensors_round_trip_in_the_expected_order_whatever_the_written_order() {
        let dir = tempfile::tempdir().unwrap();
        let (p, q) = (
            dir.path().join("p.safetensors"),
            dir.path().join("q.safetensors"),
        );
        write(&p, KIND, serde_json::json!({"x": 1}), &tensors()).unwrap();
        let mut reversed = tensors();
        reversed.reverse();
        write(&q, KIND, serde_json::json!({"x": 1}), &reversed).unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), std::fs::read(&q).unwrap());
        let f = WeightsFile::read(&p, KIND).unwrap();
        assert_eq!(f.config::<serde_json::Value>().unwrap()["x"], 1);
        let values = f.tensors(&shapes()).unwrap();
        assert_eq!(
            values,
            tensors().into_iter().map(|t| t.2).collect::<Vec<_>>()
        );
    }

    #[test]
    fn another_kind_shape_name_or_a_nan_is_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("p.safetensors");
        write(&p, KIND, serde_json::Value::Null, &tensors()).unwrap();
        let e = WeightsFile::read(&p, "mmcgan-other")
            .unwrap_err()
            .to_string();
        assert!(e.contains("\"mmcgan-test\" model"), "{e}");
        let f = WeightsFile::read(&p, KIND).unwrap();
        let wide = vec![("a".into(), vec![3, 2]), ("b".into(), vec![3])];
        let e = f.tensors(&wide).unwrap_err().to_string();
        assert!(e.contains("a: shape [2, 3], expected [3, 2]"), "{e}");
        let e = f.tensors(&shapes()[..1]).unwrap_err().to_string();
        assert!(e.contains("unexpected tensor \"b\""), "{e}");
        let more = [shapes(), vec![("c".into(), vec![1])]].concat();
        let e = f.tensors(&more).unwrap_err().to_string();
        assert!(e.contains("tensor \"c\" is missing"), "{e}");
        let mut nan = tensors();
        nan[1].2[0] = f32::NAN;
        write(&p, KIND, serde_json::Value::Null, &nan).unwrap();
        let e = WeightsFile::read(&p, KIND)
            .unwrap()
            .tensors(&shapes())
            .unwrap_err()
            .to_string();
        assert!(e.contains("b: holds NaN or infinity"), "{e}");
    }
}
