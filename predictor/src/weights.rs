//! Official Snapshot weights: PyTorch `.pth` state dicts read with burn-store's `PytorchStore`
//! into checked `f32` tensors, named as in the official state dict.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::store::{ModuleStore, PytorchStore};
use burn::tensor::{DType, Device, Tensor, TensorData};

use crate::error::PredictorError;

/// A state dict: tensor name → (shape, values), as read from the file.
pub struct StateDict {
    path: PathBuf,
    tensors: BTreeMap<String, (Vec<usize>, Vec<f32>)>,
    used: std::cell::RefCell<std::collections::BTreeSet<String>>,
}

impl StateDict {
    /// Reads every tensor of a `.pth` file (CUDA-saved files load on the CPU).
    pub fn load_pth(path: &Path) -> Result<Self, PredictorError> {
        if !path.is_file() {
            return Err(PredictorError::WeightFile {
                path: path.to_path_buf(),
                message: "no such file".into(),
            });
        }
        let mut store = PytorchStore::from_file(path).map_indices_contiguous(false);
        let all = store
            .get_all_tensors()
            .map_err(|e| PredictorError::WeightFile {
                path: path.to_path_buf(),
                message: e.to_string(),
            })?;
        let mut tensors = BTreeMap::new();
        for (name, t) in all {
            let bad = |message: String| PredictorError::BadTensor {
                path: path.to_path_buf(),
                tensor: name.clone(),
                message,
            };
            let shape: Vec<usize> = t.shape.iter().copied().collect();
            let bytes = t
                .to_bytes()
                .map_err(|e| bad(format!("cannot read data: {e}")))?;
            let values: Vec<f32> = match t.dtype {
                DType::F32 => bytes
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect(),
                DType::I64 if name.ends_with("num_batches_tracked") => Vec::new(),
                other => return Err(bad(format!("expected float32, found {other:?}"))),
            };
            let n: usize = shape.iter().product();
            if !values.is_empty() && values.len() != n {
                return Err(bad(format!(
                    "shape {shape:?} needs {n} values, file has {}",
                    values.len()
                )));
            }
            if values.iter().any(|v| !v.is_finite()) {
                return Err(bad("contains NaN or infinity".into()));
            }
            tensors.insert(name.clone(), (shape, values));
        }
        Ok(Self {
            path: path.to_path_buf(),
            tensors,
            used: Default::default(),
        })
    }

    /// The file the tensors came from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Tensor names in the file.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.tensors.keys().map(String::as_str)
    }

    /// Total number of values in float tensors whose names pass `keep`.
    pub fn count_values(&self, keep: impl Fn(&str) -> bool) -> usize {
        self.tensors
            .iter()
            .filter(|(n, _)| keep(n))
            .map(|(_, (_, v))| v.len())
            .sum()
    }

    /// The values of `name`, checked against `shape`.
    pub fn values(&self, name: &str, shape: &[usize]) -> Result<&[f32], PredictorError> {
        let (s, v) = self
            .tensors
            .get(name)
            .ok_or_else(|| PredictorError::MissingTensor {
                path: self.path.clone(),
                tensor: name.to_string(),
            })?;
        if s != shape {
            return Err(PredictorError::BadTensor {
                path: self.path.clone(),
                tensor: name.to_string(),
                message: format!("expected shape {shape:?}, found {s:?}"),
            });
        }
        self.used.borrow_mut().insert(name.to_string());
        Ok(v)
    }

    /// `name` as a burn tensor of rank `D`, checked against `shape`.
    pub fn tensor<const D: usize>(
        &self,
        name: &str,
        shape: [usize; D],
        device: &Device,
    ) -> Result<Tensor<D>, PredictorError> {
        let v = self.values(name, &shape)?;
        Ok(Tensor::from_data(
            TensorData::new(v.to_vec(), shape),
            device,
        ))
    }

    /// Names never taken by [`StateDict::values`] whose names do not pass `allowed`.
    pub fn unused(&self, allowed: impl Fn(&str) -> bool) -> Vec<String> {
        let used = self.used.borrow();
        self.tensors
            .keys()
            .filter(|n| !used.contains(*n) && !allowed(n))
            .cloned()
            .collect()
    }
}
