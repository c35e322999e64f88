//! Official Snapshot weights: PyTorch `.pth` state dicts read with burn-store's `PytorchStore`
//! into checked `f32` tensors, named as in the official state dict.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::store::{ModuleStore, PytorchStore};
use burn::tensor::{DType, Device, Tensor, TensorData};

use crate::error::PredictorError;

/// Largest weight file read (bytes): the official files are ≈ 0.6 MB.
pub const MAX_WEIGHT_FILE_BYTES: u64 = 1 << 30;

/// One tensor of the file: its shape and dtype, its bytes read (and checked) only when asked.
struct Entry {
    shape: Vec<usize>,
    dtype: DType,
    tensor: burn::store::burn_pack::Tensor,
    values: std::cell::OnceCell<Vec<f32>>,
}

/// A state dict: tensor name → (shape, values), as read from the file. Names, shapes and dtypes
/// are read up front; a tensor's values only when the network takes it, so unknown tensors are
/// refused before their data is read.
pub struct StateDict {
    path: PathBuf,
    tensors: BTreeMap<String, Entry>,
    used: std::cell::RefCell<std::collections::BTreeSet<String>>,
}

/// Checks that `path` is a regular file of at most `limit` bytes (not a device, FIFO or folder).
pub fn check_input_file(path: &Path, limit: u64) -> Result<(), PredictorError> {
    let bad = |message: String| PredictorError::WeightFile {
        path: path.to_path_buf(),
        message,
    };
    let meta = std::fs::metadata(path).map_err(|e| bad(e.to_string()))?;
    if !meta.is_file() {
        return Err(bad("not a regular file".into()));
    }
    if meta.len() > limit {
        return Err(bad(format!(
            "{} bytes is over the limit of {limit} bytes",
            meta.len()
        )));
    }
    Ok(())
}

impl StateDict {
    /// Reads the tensor table of a `.pth` file (CUDA-saved files load on the CPU).
    pub fn load_pth(path: &Path) -> Result<Self, PredictorError> {
        check_input_file(path, MAX_WEIGHT_FILE_BYTES)?;
        let mut store = PytorchStore::from_file(path).map_indices_contiguous(false);
        let all = store
            .get_all_tensors()
            .map_err(|e| PredictorError::WeightFile {
                path: path.to_path_buf(),
                message: e.to_string(),
            })?;
        let mut tensors = BTreeMap::new();
        for (name, t) in all {
            let shape: Vec<usize> = t.shape.iter().copied().collect();
            let ok = matches!(t.dtype, DType::F32)
                || (matches!(t.dtype, DType::I64) && name.ends_with("num_batches_tracked"));
            if !ok {
                return Err(PredictorError::BadTensor {
                    path: path.to_path_buf(),
                    tensor: name.clone(),
                    message: format!("expected float32, found {:?}", t.dtype),
                });
            }
            tensors.insert(
                name.clone(),
                Entry {
                    shape,
                    dtype: t.dtype,
                    tensor: t.clone(),
                    values: Default::default(),
                },
            );
        }
        Ok(Self {
            path: path.to_path_buf(),
            tensors,
            used: Default::default(),
        })
    }

    /// Reads and checks the values of one tensor (empty for integer counters).
    fn read<'a>(&self, name: &str, e: &'a Entry) -> Result<&'a [f32], PredictorError> {
        if let Some(v) = e.values.get() {
            return Ok(v);
        }
        let bad = |message: String| PredictorError::BadTensor {
            path: self.path.clone(),
            tensor: name.to_string(),
            message,
        };
        let values: Vec<f32> = if matches!(e.dtype, DType::F32) {
            let bytes = e
                .tensor
                .to_bytes()
                .map_err(|err| bad(format!("cannot read data: {err}")))?;
            bytes
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect()
        } else {
            Vec::new()
        };
        let n: usize = e.shape.iter().product();
        if !values.is_empty() && values.len() != n {
            return Err(bad(format!(
                "shape {:?} needs {n} values, file has {}",
                e.shape,
                values.len()
            )));
        }
        if values.iter().any(|v| !v.is_finite()) {
            return Err(bad("contains NaN or infinity".into()));
        }
        Ok(e.values.get_or_init(|| values))
    }

    /// The file the tensors came from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// How many tensors' data has been read so far (names, shapes and dtypes are read up front).
    pub fn tensors_read(&self) -> usize {
        self.tensors
            .values()
            .filter(|e| e.values.get().is_some())
            .count()
    }

    /// Tensor names in the file.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.tensors.keys().map(String::as_str)
    }

    /// Total number of values in float tensors whose names pass `keep`.
    pub fn count_values(&self, keep: impl Fn(&str) -> bool) -> usize {
        self.tensors
            .iter()
            .filter(|(n, e)| keep(n) && matches!(e.dtype, DType::F32))
            .map(|(_, e)| e.shape.iter().product::<usize>())
            .sum()
    }

    /// The values of `name`, checked against `shape`.
    pub fn values(&self, name: &str, shape: &[usize]) -> Result<&[f32], PredictorError> {
        let e = self
            .tensors
            .get(name)
            .ok_or_else(|| PredictorError::MissingTensor {
                path: self.path.clone(),
                tensor: name.to_string(),
            })?;
        if e.shape != shape {
            return Err(PredictorError::BadTensor {
                path: self.path.clone(),
                tensor: name.to_string(),
                message: format!("expected shape {shape:?}, found {:?}", e.shape),
            });
        }
        self.used.borrow_mut().insert(name.to_string());
        self.read(name, e)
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
