//! Training Snapshot in burn (autodiff, CPU): the paper's schedule on dataset files.
//!
//! Loss: the ADE of the 60 positions decoded from the network's 30 (heading, speed) steps, each
//! step two 0.1 s sub-steps (the same decoding as inference, [`crate::decode`]). Adam (L2 weight
//! decay, as torch's `Adam(weight_decay=…)`), learning rate × `lr_factor` after `patience`
//! epochs without a better validation ADE. Stage 1 trains on all 10 observations; stage 2 splits
//! each batch across observation lengths 2…10 (older social columns zeroed, as
//! [`crate::features::social::keep_newest`]). Optional Gaussian noise on the observed positions.
//! Batch order and noise come from a generator seeded by (seed, epoch), so a resumed run is the
//! run that was interrupted. Each batch is split across the threads (data parallel: one forked
//! model per shard, gradients summed); training steps normalise with batch statistics, and after
//! each epoch the inference statistics of every batch norm are recomputed over
//! [`CALIBRATION_WINDOWS`] training windows ("precise BN"), so they do not depend on threads.

pub mod dataset;

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::Module;
use burn::optim::decay::WeightDecayConfig;
use burn::optim::{
    AdamConfig, GradientsParams, ModuleOptimizer, MultiGradientsParams, OptimizerRecord,
};
use burn::store::ModuleRecord;
use burn::tensor::{Device, Tensor, TensorData};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::PredictorError;
use crate::eval::ade_fde;
use crate::features::social::keep_newest;
use crate::features::windows::{FUTURE_STEPS, OBS_STEPS};
use crate::model::{OUT_STEPS, Snapshot, SnapshotInput};
use crate::{cvm, decode};
use dataset::{Dataset, DatasetError, MotionClass, Window};

/// The training schedule.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Epochs with all observations.
    pub stage1_epochs: usize,
    /// Epochs with each batch split across observation lengths 2…10.
    pub stage2_epochs: usize,
    /// Windows per batch.
    pub batch_size: usize,
    /// Initial learning rate.
    pub learning_rate: f64,
    /// L2 weight decay.
    pub weight_decay: f64,
    /// Epochs without a better validation ADE before the learning rate drops.
    pub patience: usize,
    /// Factor of each drop.
    pub lr_factor: f64,
    /// Standard deviation of Gaussian noise on observed positions (m; 0 = none).
    pub noise_std_m: f64,
    /// Each window's noise σ drawn uniformly from [0, `noise_std_m`] (perception from perfect to
    /// that), instead of `noise_std_m` for every window.
    #[serde(default)]
    pub noise_uniform: bool,
    /// Seed of the initial weights, the batch order and the noise.
    pub seed: u64,
    /// At most this many batches per epoch (a short run); all when absent.
    pub max_batches: Option<usize>,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            stage1_epochs: 20,
            stage2_epochs: 10,
            batch_size: 64,
            learning_rate: 1e-4,
            weight_decay: 5e-4,
            patience: 3,
            lr_factor: 0.2,
            noise_std_m: 0.0,
            noise_uniform: false,
            seed: 1,
            max_batches: None,
        }
    }
}

impl TrainConfig {
    /// Checks the numbers.
    pub fn validate(&self) -> Result<(), PredictorError> {
        let bad = |m: &str| Err(PredictorError::Input(format!("training schedule: {m}")));
        if self.batch_size == 0 {
            return bad("batch size must be at least 1");
        }
        if self.stage1_epochs + self.stage2_epochs == 0 {
            return bad("no epochs");
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return bad("learning rate must be positive");
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return bad("weight decay must be ≥ 0");
        }
        if !(self.lr_factor > 0.0 && self.lr_factor <= 1.0) {
            return bad("lr factor must be in (0, 1]");
        }
        if !(self.noise_std_m.is_finite() && self.noise_std_m >= 0.0) {
            return bad("noise must be ≥ 0");
        }
        Ok(())
    }

    /// All epochs.
    pub fn epochs(&self) -> usize {
        self.stage1_epochs + self.stage2_epochs
    }
}

/// One finished epoch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    /// Epoch (1-based).
    pub epoch: usize,
    /// Stage (1 or 2).
    pub stage: u8,
    /// Learning rate used.
    pub learning_rate: f64,
    /// Mean training loss (ADE of the training batches, m).
    pub train_loss: f64,
    /// Validation ADE with all observations (m).
    pub val_ade: f64,
    /// Validation FDE (m).
    pub val_fde: f64,
    /// Stage 2: validation ADE with window `i` observed for `2 + i % 9` steps (m), the figure
    /// stage-2 epochs are selected on.
    #[serde(default)]
    pub val_ade_short: Option<f64>,
    /// Constant velocity on the same validation windows: ADE (m).
    pub cvm_ade: f64,
    /// Constant velocity: FDE (m).
    pub cvm_fde: f64,
    /// Training windows seen.
    pub windows: usize,
    /// Wall time of the training part (s).
    pub train_s: f64,
}

impl EpochRecord {
    /// The CSV header of [`EpochRecord::csv_row`].
    pub const CSV_HEADER: &str = "epoch,stage,learning_rate,train_loss,val_ade,val_fde,val_ade_short,cvm_ade,cvm_fde,windows,train_s,windows_per_s";

    /// One CSV line.
    pub fn csv_row(&self) -> String {
        format!(
            "{},{},{:.3e},{:.5},{:.5},{:.5},{},{:.5},{:.5},{},{:.2},{:.1}",
            self.epoch,
            self.stage,
            self.learning_rate,
            self.train_loss,
            self.val_ade,
            self.val_fde,
            self.val_ade_short
                .map(|v| format!("{v:.5}"))
                .unwrap_or_default(),
            self.cvm_ade,
            self.cvm_fde,
            self.windows,
            self.train_s,
            self.windows as f64 / self.train_s.max(1e-9)
        )
    }
}

/// Where a run is: what a checkpoint holds besides the weights and the optimizer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainState {
    /// The schedule.
    pub config: TrainConfig,
    /// Epochs finished.
    pub epochs_done: usize,
    /// Learning rate of the next epoch.
    pub learning_rate: f64,
    /// Best selection figure of the current stage so far (m): the validation ADE in stage 1, the
    /// short-history validation ADE ([`EpochRecord::val_ade_short`]) in stage 2.
    pub best_val_ade: Option<f64>,
    /// Epoch of that best (stage 2 starts afresh, so a finished run's best is a stage-2 epoch).
    pub best_epoch: Option<usize>,
    /// Epochs since the best (or since the last drop).
    pub bad_epochs: usize,
    /// Every finished epoch.
    pub history: Vec<EpochRecord>,
}

/// Progress inside an epoch.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    /// Batches done in this epoch.
    pub batch: usize,
    /// Batches in this epoch.
    pub batches: usize,
    /// Mean loss so far in this epoch (m).
    pub loss: f64,
}

/// Errors of training.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A dataset file.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The model or the schedule.
    #[error(transparent)]
    Predictor(#[from] PredictorError),
    /// A checkpoint file.
    #[error("checkpoint {path}: {message}")]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// A model in training with its optimizer and schedule state.
pub struct Trainer {
    model: Snapshot,
    optim: ModuleOptimizer,
    state: TrainState,
    device: Device,
}

/// Training windows whose activations set the batch-norm statistics after each epoch.
pub const CALIBRATION_WINDOWS: usize = 512;

/// Files of a checkpoint directory.
const MODEL_FILE: &str = "model.record";
const OPTIM_FILE: &str = "optimizer.record";
const STATE_FILE: &str = "state.json";
/// The best weights so far (burnpack), in the checkpoint directory.
pub const BEST_FILE: &str = "best.bpk";
/// The epoch table, in the checkpoint directory.
pub const CSV_FILE: &str = "epochs.csv";

fn optimizer(config: &TrainConfig) -> ModuleOptimizer {
    AdamConfig::new()
        .with_weight_decay(
            (config.weight_decay > 0.0).then(|| WeightDecayConfig::new(config.weight_decay as f32)),
        )
        .init()
}

impl Trainer {
    /// A fresh run: weights initialised from the seed.
    pub fn new(config: TrainConfig) -> Result<Self, TrainError> {
        config.validate()?;
        let device = Device::flex().autodiff();
        device.seed(config.seed);
        Ok(Self {
            model: Snapshot::new(&device),
            optim: optimizer(&config),
            state: TrainState {
                learning_rate: config.learning_rate,
                config,
                epochs_done: 0,
                best_val_ade: None,
                best_epoch: None,
                bad_epochs: 0,
                history: Vec::new(),
            },
            device,
        })
    }

    /// A fresh run that starts from the weights in `init` (`.pth` or burnpack): fine-tuning.
    pub fn new_from(config: TrainConfig, init: &Path) -> Result<Self, TrainError> {
        let mut t = Self::new(config)?;
        t.model = Snapshot::load(init, &t.device)?;
        Ok(t)
    }

    /// Continues the run saved in `dir` by [`Trainer::save_checkpoint`].
    pub fn resume(dir: &Path) -> Result<Self, TrainError> {
        let fail = |file: &str, message: String| TrainError::Checkpoint {
            path: dir.join(file),
            message,
        };
        let read =
            |file: &str| std::fs::read(dir.join(file)).map_err(|e| fail(file, e.to_string()));
        let state: TrainState = serde_json::from_slice(&read(STATE_FILE)?)
            .map_err(|e| fail(STATE_FILE, e.to_string()))?;
        state.config.validate()?;
        let device = Device::flex().autodiff();
        let record =
            ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(read(MODEL_FILE)?))
                .map_err(|e| fail(MODEL_FILE, e.to_string()))?;
        let model = Snapshot::new(&device)
            .try_load_record(record)
            .map_err(|e| fail(MODEL_FILE, e.to_string()))?;
        if let Some(name) = model.first_non_finite() {
            return Err(fail(MODEL_FILE, format!("{name} holds NaN or infinity")));
        }
        let optim_record =
            OptimizerRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(read(OPTIM_FILE)?))
                .map_err(|e| fail(OPTIM_FILE, e.to_string()))?;
        let optim = optimizer(&state.config).load_record(optim_record);
        Ok(Self {
            model,
            optim,
            state,
            device,
        })
    }

    /// The run's state.
    pub fn state(&self) -> &TrainState {
        &self.state
    }

    /// Sets the number of epochs of each stage (to extend a resumed run).
    pub fn set_epochs(&mut self, stage1: usize, stage2: usize) -> Result<(), TrainError> {
        let mut c = self.state.config.clone();
        (c.stage1_epochs, c.stage2_epochs) = (stage1, stage2);
        c.validate()?;
        self.state.config = c;
        Ok(())
    }

    /// Sets the learning rate of the next epoch (to go on at another rate in a resumed run).
    pub fn set_learning_rate(&mut self, lr: f64) -> Result<(), TrainError> {
        if !(lr.is_finite() && lr > 0.0) {
            return Err(PredictorError::Input("learning rate must be positive".into()).into());
        }
        self.state.learning_rate = lr;
        Ok(())
    }

    /// Whether every epoch of the schedule is done.
    pub fn finished(&self) -> bool {
        self.state.epochs_done >= self.state.config.epochs()
    }

    /// The current weights for inference.
    pub fn model(&self) -> Snapshot {
        self.model.valid()
    }

    /// Trains one epoch on `train`, validates on `val`, applies the schedule.
    pub fn epoch(
        &mut self,
        train: &mut Dataset,
        val: &mut Dataset,
        progress: &mut dyn FnMut(Progress),
    ) -> Result<EpochRecord, TrainError> {
        let cfg = self.state.config.clone();
        let epoch = self.state.epochs_done + 1;
        let stage = if epoch <= cfg.stage1_epochs { 1 } else { 2 };
        let mut rng = ChaCha8Rng::seed_from_u64(
            cfg.seed ^ (epoch as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
        );
        let mut order: Vec<usize> = (0..train.len()).collect();
        order.shuffle(&mut rng);
        let mut batches: Vec<&[usize]> = order.chunks(cfg.batch_size).collect();
        if let Some(m) = cfg.max_batches {
            batches.truncate(m);
        }
        let started = Instant::now();
        let (mut loss_sum, mut windows) = (0.0, 0);
        for (b, idx) in batches.iter().enumerate() {
            let batch: Vec<Window> = idx
                .iter()
                .map(|&i| train.get(i))
                .collect::<Result<_, _>>()?;
            let loss = self.step(&batch, stage == 2, &mut rng)?;
            loss_sum += loss * batch.len() as f64;
            windows += batch.len();
            progress(Progress {
                batch: b + 1,
                batches: batches.len(),
                loss: loss_sum / windows as f64,
            });
        }
        let train_s = started.elapsed().as_secs_f64();
        self.recalibrate(train)?;
        let model = self.model.valid();
        let v = validate(&model, val)?;
        let short = if stage == 2 {
            Some(validate_with(&model, val, Observed::Cycling, |_| {})?.ade)
        } else {
            None
        };
        let record = EpochRecord {
            epoch,
            stage,
            learning_rate: self.state.learning_rate,
            train_loss: loss_sum / windows.max(1) as f64,
            val_ade: v.ade,
            val_fde: v.fde,
            val_ade_short: short,
            cvm_ade: v.cvm_ade,
            cvm_fde: v.cvm_fde,
            windows,
            train_s,
        };
        let s = &mut self.state;
        if epoch == cfg.stage1_epochs + 1 {
            (s.best_val_ade, s.bad_epochs) = (None, 0);
        }
        let score = short.unwrap_or(v.ade);
        if s.best_val_ade.is_none_or(|b| score < b) {
            s.best_val_ade = Some(score);
            s.best_epoch = Some(epoch);
            s.bad_epochs = 0;
        } else {
            s.bad_epochs += 1;
            if s.bad_epochs >= cfg.patience {
                s.learning_rate *= cfg.lr_factor;
                s.bad_epochs = 0;
            }
        }
        s.epochs_done = epoch;
        s.history.push(record.clone());
        Ok(record)
    }

    /// Precise batch-norm statistics from up to [`CALIBRATION_WINDOWS`] training windows spread
    /// over the file (all observations), for inference and the checkpoint.
    fn recalibrate(&mut self, train: &mut Dataset) -> Result<(), TrainError> {
        let n = train.len().min(CALIBRATION_WINDOWS);
        let stride = train.len() / n.max(1);
        let mut input = SnapshotInput::default();
        for k in 0..n {
            let w = train.get(k * stride)?;
            input.push(&w.social, &w.map);
        }
        let device = Device::flex();
        let mut inference = self.model.valid().to_device(&device);
        inference.recalibrate_batch_norm(&input, &device)?;
        self.model.copy_batch_norm_statistics(&inference);
        Ok(())
    }

    /// One optimisation step on `batch` (in stage 2 split across observation lengths 2…10, as
    /// [`Trainer::epoch`] does); noise draws come from `rng`. Returns the batch's loss (m).
    pub fn step(
        &mut self,
        batch: &[Window],
        stage2: bool,
        rng: &mut ChaCha8Rng,
    ) -> Result<f64, TrainError> {
        let (sigma, uniform) = (
            self.state.config.noise_std_m,
            self.state.config.noise_uniform,
        );
        let n = batch.len();
        let mut socials: Vec<dataset::SocialMatrix> = Vec::with_capacity(n);
        for (j, w) in batch.iter().enumerate() {
            let mut social = w.social;
            if sigma > 0.0 {
                let sigma = if uniform {
                    sigma * rng.random::<f64>()
                } else {
                    sigma
                };
                add_noise(&mut social, sigma, rng);
            }
            if stage2 {
                keep_newest(&mut social, observation_length(j, n));
            }
            socials.push(social);
        }
        // Data parallel: one shard of the batch per thread, each loss the shard's share of the
        // batch mean, so the summed gradients are the batch's.
        let shards = rayon::current_num_threads().clamp(1, n);
        let size = n.div_ceil(shards);
        let parts: Vec<(usize, usize)> = (0..n)
            .step_by(size)
            .map(|a| (a, (a + size).min(n)))
            .collect();
        let results: Vec<Result<(f64, GradientsParams), TrainError>> = parts
            .par_iter()
            .map(|&(a, b)| {
                let mut input = SnapshotInput::default();
                let (mut tx, mut ty) = (Vec::new(), Vec::new());
                for (social, w) in socials[a..b].iter().zip(&batch[a..b]) {
                    input.push(social, &w.map);
                    tx.extend(w.future.iter().map(|p| p[0]));
                    ty.extend(w.future.iter().map(|p| p[1]));
                }
                let m = b - a;
                let (social, map, social_mask, map_mask) = input.tensors(&self.device)?;
                let model = self.model.clone().fork(&self.device);
                let out = model.forward_tensors(social, map, social_mask, map_mask);
                let tx =
                    Tensor::<2>::from_data(TensorData::new(tx, [m, FUTURE_STEPS]), &self.device);
                let ty =
                    Tensor::<2>::from_data(TensorData::new(ty, [m, FUTURE_STEPS]), &self.device);
                let loss = ade_loss(out, tx, ty, &self.device) * (m as f64 / n as f64);
                let value = f64::from(loss.clone().into_scalar::<f32>());
                Ok((value, GradientsParams::from_grads(loss.backward(), &model)))
            })
            .collect();
        let mut value = 0.0;
        let mut grads = Vec::with_capacity(results.len());
        for r in results {
            let (v, g) = r?;
            value += v;
            grads.push((g, self.device.clone()));
        }
        if !value.is_finite() {
            return Err(PredictorError::Input(
                "training loss is not finite (NaN or infinity)".into(),
            )
            .into());
        }
        self.model = self.optim.step_multi(
            self.state.learning_rate,
            self.model.clone(),
            MultiGradientsParams { grads },
        );
        Ok(value)
    }

    /// Writes the checkpoint (weights with their parameter ids, optimizer, state, epoch table, best
    /// weights) into `dir`, each file replaced only once its new version is complete.
    pub fn save_checkpoint(&self, dir: &Path, best: bool) -> Result<(), TrainError> {
        std::fs::create_dir_all(dir).map_err(|e| TrainError::Checkpoint {
            path: dir.to_path_buf(),
            message: e.to_string(),
        })?;
        let write = |file: &str, bytes: &[u8]| -> Result<(), TrainError> {
            let path = dir.join(file);
            let tmp = dir.join(format!("{file}.partial"));
            std::fs::write(&tmp, bytes)
                .and_then(|()| std::fs::rename(&tmp, &path))
                .map_err(|e| TrainError::Checkpoint {
                    path,
                    message: e.to_string(),
                })
        };
        let fail = |file: &str, message: String| TrainError::Checkpoint {
            path: dir.join(file),
            message,
        };
        let model = self
            .model
            .clone()
            .into_record()
            .into_bytes()
            .map_err(|e| fail(MODEL_FILE, e.to_string()))?;
        let optim = self
            .optim
            .to_record()
            .into_bytes()
            .map_err(|e| fail(OPTIM_FILE, e.to_string()))?;
        let state =
            serde_json::to_vec_pretty(&self.state).map_err(|e| fail(STATE_FILE, e.to_string()))?;
        let mut csv = format!("{}\n", EpochRecord::CSV_HEADER);
        for r in &self.state.history {
            csv += &r.csv_row();
            csv.push('\n');
        }
        if best {
            write(BEST_FILE, &self.model().to_burnpack()?)?;
        }
        write(MODEL_FILE, &model)?;
        write(OPTIM_FILE, &optim)?;
        write(CSV_FILE, csv.as_bytes())?;
        write(STATE_FILE, &state)
    }
}

/// Observation length of sample `j` of `n` in a stage-2 batch: the batch split evenly over 2…10.
fn observation_length(j: usize, n: usize) -> usize {
    2 + j * (OBS_STEPS - 1) / n.max(1)
}

/// Gaussian noise of standard deviation `sigma` (m) on every observed position of the social
/// matrix but the focal's newest (the frame origin); zero-padded columns stay zero.
fn add_noise(social: &mut dataset::SocialMatrix, sigma: f64, rng: &mut impl Rng) {
    for (r, row) in social.iter_mut().enumerate() {
        if row[0] == 0.0 {
            continue;
        }
        for k in 0..OBS_STEPS {
            if r == 0 && k == 0 {
                continue;
            }
            let (x, y) = (row[1 + 2 * k], row[2 + 2 * k]);
            if x == 0.0 && y == 0.0 {
                continue;
            }
            let (dx, dy): (f64, f64) = (StandardNormal.sample(rng), StandardNormal.sample(rng));
            row[1 + 2 * k] = x + (sigma * dx) as f32;
            row[2 + 2 * k] = y + (sigma * dy) as f32;
        }
    }
}

/// The ADE of the positions decoded from `out` (N, 30, 2) against `tx`, `ty` (N, 60): the mean
/// Euclidean distance over samples and steps.
pub fn ade_loss(out: Tensor<3>, tx: Tensor<2>, ty: Tensor<2>, device: &Device) -> Tensor<1> {
    let [n, steps, _] = out.dims();
    let heading = out.clone().narrow(2, 0, 1).reshape([n, steps]) * std::f64::consts::PI;
    let speed = out.narrow(2, 1, 1).reshape([n, steps]) * 0.1;
    let dx = heading.clone().cos() * speed.clone();
    let dy = heading.sin() * speed;
    // Position 2k + r (r = 0, 1) is 2·Σ_{i<k} d_i + (r + 1)·d_k.
    let mut m = vec![0.0f32; OUT_STEPS * 2 * OUT_STEPS];
    for j in 0..2 * OUT_STEPS {
        let (k, r) = (j / 2, j % 2);
        for i in 0..k {
            m[i * 2 * OUT_STEPS + j] = 2.0;
        }
        m[k * 2 * OUT_STEPS + j] = (r + 1) as f32;
    }
    let m = Tensor::<2>::from_data(TensorData::new(m, [OUT_STEPS, 2 * OUT_STEPS]), device);
    let ex = dx.matmul(m.clone()) - tx;
    let ey = dy.matmul(m) - ty;
    (ex.powi_scalar(2) + ey.powi_scalar(2) + 1e-9).sqrt().mean()
}

/// Validation figures of a model on a dataset.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Validation {
    /// Windows.
    pub windows: usize,
    /// Mean ADE (m).
    pub ade: f64,
    /// Mean FDE (m).
    pub fde: f64,
    /// Constant velocity: mean ADE (m).
    pub cvm_ade: f64,
    /// Constant velocity: mean FDE (m).
    pub cvm_fde: f64,
    /// The same by what the pedestrian does over the future, in [`MotionClass::ALL`] order.
    pub by_motion: [MotionSplit; 4],
}

/// ADE of the model and of constant velocity on one class of windows ([`MotionClass`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MotionSplit {
    /// Windows of the class.
    pub windows: usize,
    /// Mean ADE of the model (m; NaN without windows).
    pub ade: f64,
    /// Mean ADE of constant velocity (m; NaN without windows).
    pub cvm_ade: f64,
}

/// One window's errors in a validation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct WindowErrors {
    /// Index of the window in the dataset.
    pub index: usize,
    /// What the pedestrian does over the future.
    pub motion: MotionClass,
    /// ADE of the model (m).
    pub ade: f64,
    /// FDE of the model (m).
    pub fde: f64,
    /// ADE of constant velocity (m).
    pub cvm_ade: f64,
    /// FDE of constant velocity (m).
    pub cvm_fde: f64,
}

/// ADE/FDE of `model` (inference mode) and of constant velocity on every window of `data`.
pub fn validate(model: &Snapshot, data: &mut Dataset) -> Result<Validation, TrainError> {
    validate_each(model, data, |_| {})
}

/// [`validate`], handing every window's errors to `each` in dataset order.
pub fn validate_each(
    model: &Snapshot,
    data: &mut Dataset,
    each: impl FnMut(WindowErrors),
) -> Result<Validation, TrainError> {
    validate_with(model, data, Observed::All, each)
}

/// How many of its observed steps each validation window keeps (older social columns zeroed,
/// as in stage-2 training).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Observed {
    /// All ten.
    All,
    /// Short histories: window `i` keeps [`short_length`]`(i)`, 2…10 in turn.
    Cycling,
    /// The newest `k` (2…10).
    Newest(usize),
}

impl Observed {
    /// Steps window `i` keeps.
    fn length(self, i: usize) -> usize {
        match self {
            Observed::All => OBS_STEPS,
            Observed::Cycling => short_length(i),
            Observed::Newest(k) => k.clamp(2, OBS_STEPS),
        }
    }
}

/// Observation length of validation window `i` in a short-history validation: 2…10 in turn.
fn short_length(i: usize) -> usize {
    2 + i % (OBS_STEPS - 1)
}

/// [`validate_each`] with each window observed for the steps `observed` keeps.
pub fn validate_with(
    model: &Snapshot,
    data: &mut Dataset,
    observed: Observed,
    mut each: impl FnMut(WindowErrors),
) -> Result<Validation, TrainError> {
    let model = crate::fast::FastSnapshot::from_model(&model.valid().to_device(&Device::flex()));
    let (mut sums, mut n) = ([0.0f64; 4], 0usize);
    // Per motion class: windows, model ADE, CVM ADE.
    let mut split = [(0usize, 0.0f64, 0.0f64); 4];
    for start in (0..data.len()).step_by(256) {
        let batch: Vec<Window> = (start..data.len().min(start + 256))
            .map(|i| data.get(i))
            .collect::<Result<_, _>>()?;
        let mut input = SnapshotInput::default();
        for (i, w) in batch.iter().enumerate() {
            let mut social = w.social;
            let k = observed.length(start + i);
            if k < OBS_STEPS {
                keep_newest(&mut social, k);
            }
            input.push(&social, &w.map);
        }
        let raw = model.forward(&input)?;
        for (i, w) in batch.iter().enumerate() {
            let truth = w.future_positions();
            let (a, f) = ade_fde(&decode::positions(raw.sample(i)), &truth);
            let (prev, last) = w.last_two();
            let (ca, cf) = ade_fde(&cvm::predict(prev, last), &truth);
            for (s, v) in sums.iter_mut().zip([a, f, ca, cf]) {
                *s += v;
            }
            let motion = MotionClass::of(w);
            each(WindowErrors {
                index: start + i,
                motion,
                ade: a,
                fde: f,
                cvm_ade: ca,
                cvm_fde: cf,
            });
            let class = &mut split[motion as usize];
            class.0 += 1;
            class.1 += a;
            class.2 += ca;
            n += 1;
        }
    }
    let mean = |s: f64| if n == 0 { f64::NAN } else { s / n as f64 };
    let class = |(k, a, c): (usize, f64, f64)| MotionSplit {
        windows: k,
        ade: if k == 0 { f64::NAN } else { a / k as f64 },
        cvm_ade: if k == 0 { f64::NAN } else { c / k as f64 },
    };
    Ok(Validation {
        windows: n,
        ade: mean(sums[0]),
        fde: mean(sums[1]),
        cvm_ade: mean(sums[2]),
        cvm_fde: mean(sums[3]),
        by_motion: split.map(class),
    })
}

#[cfg(test)]
mod tests {
    use super::dataset::{DatasetHeader, DatasetWriter};
    use super::*;
    use crate::features::Selection;
    use crate::features::windows::Mode;
    use crate::model::{MAP_COLS, MAP_ROWS, SOCIAL_COLS, SOCIAL_ROWS};

    /// Straight walkers at speeds 0…2 m/s along the agent frame's forward axis (+y), bending a
    /// little in their future.
    fn walkers(path: &Path, n: usize, seed: u64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let header = DatasetHeader {
            mode: Mode::Causal,
            selection: Selection::Distance,
            source: "test walkers".into(),
        };
        let mut w = DatasetWriter::create(path, &header).expect("create");
        for _ in 0..n {
            let v: f32 = rng.random_range(0.0..2.0);
            let bend: f32 = rng.random_range(-0.02..0.02);
            let mut social = [[0.0f32; SOCIAL_COLS]; SOCIAL_ROWS];
            social[0][0] = -1.0;
            for k in 0..OBS_STEPS {
                social[0][2 + 2 * k] = -0.1 * v * k as f32;
            }
            let future = std::array::from_fn(|k| {
                let t = (k + 1) as f32;
                [bend * t * t * v, 0.1 * v * t]
            });
            w.push(&Window {
                social,
                map: Box::new([[0.0; MAP_COLS]; MAP_ROWS]),
                future,
            })
            .expect("push");
        }
        w.finish().expect("finish");
    }

    #[test]
    fn observation_lengths_cover_two_to_ten_across_a_batch() {
        let ks: Vec<usize> = (0..18).map(|j| observation_length(j, 18)).collect();
        assert_eq!(ks.first(), Some(&2));
        assert_eq!(ks.last(), Some(&10));
        assert!(ks.windows(2).all(|p| p[0] <= p[1]));
    }

    #[test]
    fn noise_spares_the_origin_and_the_padding_and_has_the_given_spread() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut m = [[0.0f32; SOCIAL_COLS]; SOCIAL_ROWS];
        m[0][0] = -1.0;
        for k in 1..OBS_STEPS {
            m[0][1 + 2 * k] = -0.1 * k as f32;
        }
        let clean = m;
        let (mut sum, mut sq, mut n) = (0.0f64, 0.0f64, 0usize);
        for _ in 0..2000 {
            let mut noisy = clean;
            add_noise(&mut noisy, 0.05, &mut rng);
            assert_eq!(&noisy[0][..3], &clean[0][..3], "the origin is exact");
            assert!(
                noisy[1..].iter().flatten().all(|v| *v == 0.0),
                "padding stays 0"
            );
            for k in 1..OBS_STEPS {
                for c in [1 + 2 * k, 2 + 2 * k] {
                    let d = f64::from(noisy[0][c] - clean[0][c]);
                    (sum, sq, n) = (sum + d, sq + d * d, n + 1);
                }
            }
        }
        let mean = sum / n as f64;
        let sd = (sq / n as f64 - mean * mean).sqrt();
        assert!(
            mean.abs() < 0.002 && (sd - 0.05).abs() < 0.002,
            "{mean} {sd}"
        );
    }

    #[test]
    fn short_history_validation_cycles_through_two_to_ten_observations() {
        let ks: Vec<usize> = (0..20).map(short_length).collect();
        assert_eq!(&ks[..9], &[2, 3, 4, 5, 6, 7, 8, 9, 10]);
        assert_eq!(&ks[9..18], &ks[..9]);
        assert_eq!(ks[18], 2);
        assert!((0..20).all(|i| Observed::Cycling.length(i) == ks[i]));
        assert!((0..20).all(|i| Observed::All.length(i) == OBS_STEPS));
        assert!((0..20).all(|i| Observed::Newest(3).length(i) == 3));
    }

    #[test]
    fn the_loss_is_the_ade_of_the_decoded_positions() {
        let device = Device::flex();
        // Straight ahead at 1 m/s: heading/π = 0.5 on every step; truth 0.5 m to the side.
        let raw: Vec<f32> = (0..OUT_STEPS).flat_map(|_| [0.5f32, 1.0]).collect();
        let positions = decode::positions(&raw);
        let tx: Vec<f32> = positions.iter().map(|p| p.x as f32 + 0.5).collect();
        let ty: Vec<f32> = positions.iter().map(|p| p.y as f32).collect();
        let out = Tensor::<3>::from_data(TensorData::new(raw, [1, OUT_STEPS, 2]), &device);
        let loss = ade_loss(
            out,
            Tensor::from_data(TensorData::new(tx, [1, FUTURE_STEPS]), &device),
            Tensor::from_data(TensorData::new(ty, [1, FUTURE_STEPS]), &device),
            &device,
        );
        let v = loss.into_scalar::<f32>();
        assert!((v - 0.5).abs() < 1e-4, "{v}");
    }

    #[test]
    fn a_short_run_lowers_the_loss_and_a_checkpoint_reloads_to_identical_outputs() {
        let dir = tempfile::tempdir().expect("tempdir");
        let (train_path, val_path) = (dir.path().join("t.windows"), dir.path().join("v.windows"));
        walkers(&train_path, 256, 1);
        walkers(&val_path, 64, 2);
        let (mut train, mut val) = (
            Dataset::open(&train_path).expect("train"),
            Dataset::open(&val_path).expect("val"),
        );
        let mut t = Trainer::new(TrainConfig {
            stage1_epochs: 3,
            stage2_epochs: 1,
            batch_size: 32,
            learning_rate: 2e-3,
            max_batches: Some(8),
            ..TrainConfig::default()
        })
        .expect("trainer");
        let before = validate(&t.model(), &mut val).expect("validate");
        let mut last = None;
        for _ in 0..3 {
            last = Some(t.epoch(&mut train, &mut val, &mut |_| {}).expect("epoch"));
        }
        let first = &t.state().history[0];
        let last = last.expect("epochs ran");
        assert!(
            last.train_loss < first.train_loss,
            "{} → {}",
            first.train_loss,
            last.train_loss
        );
        assert!(
            last.val_ade < before.ade,
            "validation ADE {} → {}",
            before.ade,
            last.val_ade
        );
        let ckpt = dir.path().join("ckpt");
        t.save_checkpoint(&ckpt, true).expect("save");
        let resumed = Trainer::resume(&ckpt).expect("resume");
        assert_eq!(resumed.state(), t.state());
        let w = val.get(0).expect("window");
        let mut input = SnapshotInput::default();
        input.push(&w.social, &w.map);
        let device = Device::flex();
        let a = t.model().forward(&input, &device).expect("forward");
        let b = resumed.model().forward(&input, &device).expect("forward");
        assert_eq!(a, b, "the checkpoint reloads to identical outputs");
        let best = Snapshot::load_burnpack(&ckpt.join(BEST_FILE), &device).expect("best weights");
        assert_eq!(best.forward(&input, &device).expect("forward"), a);
        // The resumed run goes on where it stopped: one more epoch, the stage-2 one.
        let mut resumed = resumed;
        let r = resumed
            .epoch(&mut train, &mut val, &mut |_| {})
            .expect("epoch 4");
        assert_eq!((r.epoch, r.stage), (4, 2));
        assert!(resumed.finished());
        // Stage 1 is selected on the full-history ADE, stage 2 afresh on the short-history one.
        assert!(t.state().history.iter().all(|e| e.val_ade_short.is_none()));
        let short = r
            .val_ade_short
            .expect("a stage-2 epoch validates short histories");
        assert_eq!(resumed.state().best_epoch, Some(4));
        assert_eq!(resumed.state().best_val_ade, Some(short));
        assert!(
            short.is_finite() && short != r.val_ade,
            "{short} vs {}",
            r.val_ade
        );
    }
}
