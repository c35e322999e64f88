//! The Snapshot network in burn. Module names mirror the official state dict (see
//! [`Snapshot::from_state_dict`] for the mapping).
//!
//! - Social encoder: Linear(21→64) + LeakyReLU → LayerNorm → transformer block (self-attention,
//!   key padding mask `social[:,:,0] == 0`) → LeakyReLU → Linear(64→8) → (N, 1, 8, 8).
//! - Map encoder: Linear(6→64) + LeakyReLU → LayerNorm → transformer block with cross-attention
//!   (query: the social encoder's layer-normed embedding, the block's *input*; mask
//!   `map[:,:,0] == 0`, never masking vector 0) → LeakyReLU → Linear(64→8) → (N, 1, 8, 8).
//! - Decoder on concat([map, social]) (N, 2, 8, 8): ConvT(2→16,k4,s2) → Conv(16→16,k3,p1) ×2 →
//!   ConvT(16→32,k4,s2,p1) → Conv(32→32,k3,p1) → Conv(32→16,k5) → Conv(16→8,k3,p1) →
//!   Conv(8→1,k3), each with BatchNorm (running statistics) and LeakyReLU → (N, 30, 30) →
//!   Linear(30→2) → (N, 30, 2); channel 0 = tanh (heading/π), channel 1 = ReLU (speed, m/s).
//!
//! LeakyReLU slope 0.01 everywhere; 64-dim embedding, 8 heads; attention dropout 0.

use burn::module::{Module, Param, RunningState};
use burn::nn::attention::{MhaInput, MultiHeadAttention, MultiHeadAttentionConfig};
use burn::nn::conv::{Conv2d, Conv2dConfig, ConvTranspose2d, ConvTranspose2dConfig};
use burn::nn::{
    BatchNorm, BatchNormConfig, LayerNorm, LayerNormConfig, Linear, LinearConfig, PaddingConfig2d,
};
use burn::tensor::activation::{leaky_relu, relu, tanh};
use burn::tensor::{Bool, Device, Tensor, TensorData};

use crate::error::PredictorError;
use crate::weights::StateDict;

/// Rows of the social matrix (focal + 7 neighbours).
pub const SOCIAL_ROWS: usize = 8;
/// Columns of the social matrix (type + 10 positions).
pub const SOCIAL_COLS: usize = 21;
/// Rows of the map matrix.
pub const MAP_ROWS: usize = 100;
/// Columns of the map matrix (type, id, x1, y1, x2, y2).
pub const MAP_COLS: usize = 6;
/// Output steps (0.2 s each).
pub const OUT_STEPS: usize = 30;

const EMBED: usize = 64;
const HEADS: usize = 8;
const SLOPE: f64 = 0.01;

/// A batch of feature matrices, row-major `f32`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SnapshotInput {
    /// `n × 8 × 21` social matrices.
    pub social: Vec<f32>,
    /// `n × 100 × 6` map matrices.
    pub map: Vec<f32>,
}

/// Key padding masks of row-major `social` [·][8][21] and `map` [·][100][6] features (true =
/// ignore): a row whose first value is 0 is padding, except each sample's map vector 0.
pub fn key_masks(social: &[f32], map: &[f32]) -> (Vec<bool>, Vec<bool>) {
    let social_mask = social.chunks(SOCIAL_COLS).map(|r| r[0] == 0.0).collect();
    let map_mask = map
        .chunks(MAP_COLS)
        .enumerate()
        .map(|(i, r)| i % MAP_ROWS != 0 && r[0] == 0.0)
        .collect();
    (social_mask, map_mask)
}

impl SnapshotInput {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.social.len() / (SOCIAL_ROWS * SOCIAL_COLS)
    }

    /// Whether the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.social.is_empty()
    }

    /// Checks that both batches hold the same number of samples and only finite values; returns
    /// the number of samples.
    pub fn validate(&self) -> Result<usize, PredictorError> {
        let n = self.len();
        if self.social.len() != n * SOCIAL_ROWS * SOCIAL_COLS
            || self.map.len() != n * MAP_ROWS * MAP_COLS
        {
            return Err(PredictorError::Input(format!(
                "batch of {n}: social has {} values, map {} (need {} and {})",
                self.social.len(),
                self.map.len(),
                n * SOCIAL_ROWS * SOCIAL_COLS,
                n * MAP_ROWS * MAP_COLS
            )));
        }
        if self.social.iter().chain(&self.map).any(|v| !v.is_finite()) {
            return Err(PredictorError::Input(
                "feature matrices contain NaN or infinity".into(),
            ));
        }
        Ok(n)
    }

    /// The batch as tensors on `device`: social (N, 8, 21), map (N, 100, 6) and their key
    /// padding masks (N, 8), (N, 100) (true = ignore; map vector 0 is never masked).
    pub fn tensors(
        &self,
        device: &Device,
    ) -> Result<(Tensor<3>, Tensor<3>, Tensor<2, Bool>, Tensor<2, Bool>), PredictorError> {
        let n = self.validate()?;
        let (social_mask, map_mask) = key_masks(&self.social, &self.map);
        Ok((
            Tensor::<3>::from_data(
                TensorData::new(self.social.clone(), [n, SOCIAL_ROWS, SOCIAL_COLS]),
                device,
            ),
            Tensor::<3>::from_data(
                TensorData::new(self.map.clone(), [n, MAP_ROWS, MAP_COLS]),
                device,
            ),
            Tensor::<2, Bool>::from_data(TensorData::new(social_mask, [n, SOCIAL_ROWS]), device),
            Tensor::<2, Bool>::from_data(TensorData::new(map_mask, [n, MAP_ROWS]), device),
        ))
    }

    /// Appends one sample.
    pub fn push(
        &mut self,
        social: &[[f32; SOCIAL_COLS]; SOCIAL_ROWS],
        map: &[[f32; MAP_COLS]; MAP_ROWS],
    ) {
        self.social.extend(social.iter().flatten());
        self.map.extend(map.iter().flatten());
    }
}

/// Raw network outputs of a batch: `n × 30 × 2` (tanh heading/π, ReLU speed m/s).
#[derive(Clone, Debug, PartialEq)]
pub struct SnapshotOutput {
    /// Row-major values.
    pub raw: Vec<f32>,
}

impl SnapshotOutput {
    /// An error naming the first sample whose outputs are not all finite.
    pub fn check_finite(&self) -> Result<(), PredictorError> {
        match self.raw.iter().position(|v| !v.is_finite()) {
            None => Ok(()),
            Some(i) => Err(PredictorError::NonFiniteOutput {
                sample: i / (OUT_STEPS * 2),
            }),
        }
    }

    /// The 30 (heading/π, speed) pairs of sample `i`.
    pub fn sample(&self, i: usize) -> &[f32] {
        &self.raw[i * OUT_STEPS * 2..(i + 1) * OUT_STEPS * 2]
    }
}

/// Post-norm transformer block: x = LN1(q + MHA(q, kv, kv)); out = LN2(x + FF(x)).
#[derive(Module, Debug)]
pub struct TransformerBlock {
    /// `multihead_attention` (torch packs q/k/v in `in_proj_weight`).
    pub multihead_attention: MultiHeadAttention,
    /// `layer_norm_1`.
    pub layer_norm_1: LayerNorm,
    /// `feed_forward.0`: Linear(64→256).
    pub feed_forward_0: Linear,
    /// `feed_forward.2`: Linear(256→64).
    pub feed_forward_2: Linear,
    /// `layer_norm_2`.
    pub layer_norm_2: LayerNorm,
}

impl TransformerBlock {
    fn new(device: &Device) -> Self {
        Self {
            multihead_attention: MultiHeadAttentionConfig::new(EMBED, HEADS)
                .with_dropout(0.0)
                .init(device),
            layer_norm_1: LayerNormConfig::new(EMBED).init(device),
            feed_forward_0: LinearConfig::new(EMBED, 4 * EMBED).init(device),
            feed_forward_2: LinearConfig::new(4 * EMBED, EMBED).init(device),
            layer_norm_2: LayerNormConfig::new(EMBED).init(device),
        }
    }

    /// # Shapes
    /// `query` (N, Lq, 64), `kv` (N, Lk, 64), `mask` (N, Lk) true = ignore → (N, Lq, 64).
    fn forward(&self, query: Tensor<3>, kv: Tensor<3>, mask: Tensor<2, Bool>) -> Tensor<3> {
        let attn = self
            .multihead_attention
            .forward(MhaInput::new(query.clone(), kv.clone(), kv).mask_pad(mask))
            .context;
        let x = self.layer_norm_1.forward(query + attn);
        let ff = self
            .feed_forward_2
            .forward(leaky_relu(self.feed_forward_0.forward(x.clone()), SLOPE));
        self.layer_norm_2.forward(x + ff)
    }
}

/// An encoder: pre-transform, layer norm, one transformer block, post-transform.
#[derive(Module, Debug)]
pub struct Encoder {
    /// `pre_transform.0`.
    pub pre_transform: Linear,
    /// `layer_norm`.
    pub layer_norm: LayerNorm,
    /// `attention_layers.0`.
    pub attention: TransformerBlock,
    /// `post_transform.1`.
    pub post_transform: Linear,
}

impl Encoder {
    fn new(d_in: usize, device: &Device) -> Self {
        Self {
            pre_transform: LinearConfig::new(d_in, EMBED).init(device),
            layer_norm: LayerNormConfig::new(EMBED).init(device),
            attention: TransformerBlock::new(device),
            post_transform: LinearConfig::new(EMBED, 8).init(device),
        }
    }

    /// Layer-normed embedding of the input rows: (N, L, d_in) → (N, L, 64).
    fn embed(&self, x: Tensor<3>) -> Tensor<3> {
        self.layer_norm
            .forward(leaky_relu(self.pre_transform.forward(x), SLOPE))
    }

    /// (N, 8, 64) → (N, 1, 8, 8).
    fn post(&self, x: Tensor<3>) -> Tensor<4> {
        let y = self.post_transform.forward(leaky_relu(x, SLOPE));
        let [n, l, c] = y.dims();
        y.reshape([n, 1, l, c])
    }
}

/// Convolution + batch norm + LeakyReLU.
#[derive(Module, Debug)]
pub struct ConvBlock {
    /// `.0`.
    pub conv: Conv2d,
    /// `.1`.
    pub norm: BatchNorm,
}

/// Transposed convolution + batch norm + LeakyReLU.
#[derive(Module, Debug)]
pub struct UpBlock {
    /// `.0`.
    pub conv: ConvTranspose2d,
    /// `.1`.
    pub norm: BatchNorm,
}

impl ConvBlock {
    fn new(cin: usize, cout: usize, k: usize, pad: usize, device: &Device) -> Self {
        Self {
            conv: Conv2dConfig::new([cin, cout], [k, k])
                .with_padding(PaddingConfig2d::Explicit(pad, pad, pad, pad))
                .init(device),
            norm: BatchNormConfig::new(cout).init(device),
        }
    }

    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        leaky_relu(self.norm.forward(self.conv.forward(x)), SLOPE)
    }
}

impl UpBlock {
    fn new(cin: usize, cout: usize, pad: usize, device: &Device) -> Self {
        Self {
            conv: ConvTranspose2dConfig::new([cin, cout], [4, 4])
                .with_stride([2, 2])
                .with_padding([pad, pad])
                .init(device),
            norm: BatchNormConfig::new(cout).init(device),
        }
    }

    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        leaky_relu(self.norm.forward(self.conv.forward(x)), SLOPE)
    }
}

/// The convolutional decoder `scenario_decoder.0` … `.7`.
#[derive(Module, Debug)]
pub struct Decoder {
    /// `.0`: ConvT(2→16, k4, s2, p0): 8 → 18.
    pub up0: UpBlock,
    /// `.1`: Conv(16→16, k3, p1).
    pub conv1: ConvBlock,
    /// `.2`: Conv(16→16, k3, p1).
    pub conv2: ConvBlock,
    /// `.3`: ConvT(16→32, k4, s2, p1): 18 → 36.
    pub up3: UpBlock,
    /// `.4`: Conv(32→32, k3, p1).
    pub conv4: ConvBlock,
    /// `.5`: Conv(32→16, k5, p0): 36 → 32.
    pub conv5: ConvBlock,
    /// `.6`: Conv(16→8, k3, p1).
    pub conv6: ConvBlock,
    /// `.7`: Conv(8→1, k3, p0): 32 → 30.
    pub conv7: ConvBlock,
}

impl Decoder {
    fn new(device: &Device) -> Self {
        Self {
            up0: UpBlock::new(2, 16, 0, device),
            conv1: ConvBlock::new(16, 16, 3, 1, device),
            conv2: ConvBlock::new(16, 16, 3, 1, device),
            up3: UpBlock::new(16, 32, 1, device),
            conv4: ConvBlock::new(32, 32, 3, 1, device),
            conv5: ConvBlock::new(32, 16, 5, 0, device),
            conv6: ConvBlock::new(16, 8, 3, 1, device),
            conv7: ConvBlock::new(8, 1, 3, 0, device),
        }
    }

    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        (0..Self::BLOCKS).fold(x, |x, k| self.block(k, x))
    }

    const BLOCKS: usize = 8;

    /// Block `k`'s convolution alone (before its batch norm).
    fn conv(&self, k: usize, x: Tensor<4>) -> Tensor<4> {
        match k {
            0 => self.up0.conv.forward(x),
            1 => self.conv1.conv.forward(x),
            2 => self.conv2.conv.forward(x),
            3 => self.up3.conv.forward(x),
            4 => self.conv4.conv.forward(x),
            5 => self.conv5.conv.forward(x),
            6 => self.conv6.conv.forward(x),
            _ => self.conv7.conv.forward(x),
        }
    }

    /// Block `k`'s batch norm.
    fn norm(&self, k: usize) -> &BatchNorm {
        match k {
            0 => &self.up0.norm,
            1 => &self.conv1.norm,
            2 => &self.conv2.norm,
            3 => &self.up3.norm,
            4 => &self.conv4.norm,
            5 => &self.conv5.norm,
            6 => &self.conv6.norm,
            _ => &self.conv7.norm,
        }
    }

    /// Block `k`'s batch norm, to change.
    fn norm_mut(&mut self, k: usize) -> &mut BatchNorm {
        match k {
            0 => &mut self.up0.norm,
            1 => &mut self.conv1.norm,
            2 => &mut self.conv2.norm,
            3 => &mut self.up3.norm,
            4 => &mut self.conv4.norm,
            5 => &mut self.conv5.norm,
            6 => &mut self.conv6.norm,
            _ => &mut self.conv7.norm,
        }
    }

    fn block(&self, k: usize, x: Tensor<4>) -> Tensor<4> {
        match k {
            0 => self.up0.forward(x),
            1 => self.conv1.forward(x),
            2 => self.conv2.forward(x),
            3 => self.up3.forward(x),
            4 => self.conv4.forward(x),
            5 => self.conv5.forward(x),
            6 => self.conv6.forward(x),
            _ => self.conv7.forward(x),
        }
    }
}

/// The Snapshot network.
#[derive(Module, Debug)]
pub struct Snapshot {
    /// `scenario_encoder` (social).
    pub scenario_encoder: Encoder,
    /// `map_encoder`.
    pub map_encoder: Encoder,
    /// `scenario_decoder`.
    pub scenario_decoder: Decoder,
    /// `decoder_post`: Linear(30→2).
    pub decoder_post: Linear,
}

/// State-dict tensors the official model carries but never uses.
pub fn is_unused_leftover(name: &str) -> bool {
    name.starts_with("scenario_encoder.upsample.")
        || name.starts_with("map_encoder.upsample.")
        || name.ends_with("num_batches_tracked")
}

impl Snapshot {
    /// A randomly initialised network.
    pub fn new(device: &Device) -> Self {
        Self {
            scenario_encoder: Encoder::new(SOCIAL_COLS, device),
            map_encoder: Encoder::new(MAP_COLS, device),
            scenario_decoder: Decoder::new(device),
            decoder_post: LinearConfig::new(30, 2).init(device),
        }
    }

    /// Loads the official weights from a `.pth` file.
    pub fn from_pth(path: &std::path::Path, device: &Device) -> Result<Self, PredictorError> {
        Self::from_state_dict(&StateDict::load_pth(path)?, device)
    }

    /// Builds the network from an official state dict: torch Linear weights are transposed to
    /// burn's [in, out], `in_proj_weight`/`in_proj_bias` are split into q, k, v, norm weight/bias
    /// become gamma/beta. Unknown tensors are an error; the unused `upsample` leftovers are accepted.
    pub fn from_state_dict(sd: &StateDict, device: &Device) -> Result<Self, PredictorError> {
        let mut m = Self::new(device);
        load_encoder(
            &mut m.scenario_encoder,
            sd,
            "scenario_encoder",
            SOCIAL_COLS,
            device,
        )?;
        load_encoder(&mut m.map_encoder, sd, "map_encoder", MAP_COLS, device)?;
        let d = &mut m.scenario_decoder;
        load_up(&mut d.up0, sd, "scenario_decoder.0", [2, 16], device)?;
        load_conv(&mut d.conv1, sd, "scenario_decoder.1", [16, 16, 3], device)?;
        load_conv(&mut d.conv2, sd, "scenario_decoder.2", [16, 16, 3], device)?;
        load_up(&mut d.up3, sd, "scenario_decoder.3", [16, 32], device)?;
        load_conv(&mut d.conv4, sd, "scenario_decoder.4", [32, 32, 3], device)?;
        load_conv(&mut d.conv5, sd, "scenario_decoder.5", [32, 16, 5], device)?;
        load_conv(&mut d.conv6, sd, "scenario_decoder.6", [16, 8, 3], device)?;
        load_conv(&mut d.conv7, sd, "scenario_decoder.7", [8, 1, 3], device)?;
        load_linear(&mut m.decoder_post, sd, "decoder_post", 30, 2, device)?;
        let unused = sd.unused(is_unused_leftover);
        if !unused.is_empty() {
            return Err(PredictorError::UnexpectedTensors {
                path: sd.path().to_path_buf(),
                names: unused,
            });
        }
        Ok(m)
    }

    /// Runs the network on a batch.
    pub fn forward(
        &self,
        input: &SnapshotInput,
        device: &Device,
    ) -> Result<SnapshotOutput, PredictorError> {
        let n = input.validate()?;
        if n == 0 {
            return Ok(SnapshotOutput { raw: Vec::new() });
        }
        let (social, map, social_mask, map_mask) = input.tensors(device)?;
        let out = SnapshotOutput {
            raw: self
                .forward_tensors(social, map, social_mask, map_mask)
                .into_data()
                .try_to_vec::<f32>()
                .map_err(|e| PredictorError::Input(format!("{e:?}")))?,
        };
        out.check_finite()?;
        Ok(out)
    }

    /// # Shapes
    /// `social` (N, 8, 21), `map` (N, 100, 6), masks (N, 8) and (N, 100), true = ignore →
    /// (N, 30, 2).
    pub fn forward_tensors(
        &self,
        social: Tensor<3>,
        map: Tensor<3>,
        social_mask: Tensor<2, Bool>,
        map_mask: Tensor<2, Bool>,
    ) -> Tensor<3> {
        let fused = self.fused(social, map, social_mask, map_mask);
        let decoded = self.scenario_decoder.forward(fused);
        let [n, _, h, w] = decoded.dims();
        let out = self.decoder_post.forward(decoded.reshape([n, h, w]));
        let heading = tanh(out.clone().narrow(2, 0, 1));
        let speed = relu(out.narrow(2, 1, 1));
        Tensor::cat(vec![heading, speed], 2)
    }

    /// The encoders' outputs stacked as the decoder's input (N, 2, 8, 8).
    fn fused(
        &self,
        social: Tensor<3>,
        map: Tensor<3>,
        social_mask: Tensor<2, Bool>,
        map_mask: Tensor<2, Bool>,
    ) -> Tensor<4> {
        let se = &self.scenario_encoder;
        let s_embed = se.embed(social);
        let scenario = se.post(
            se.attention
                .forward(s_embed.clone(), s_embed.clone(), social_mask),
        );
        let me = &self.map_encoder;
        let m_embed = me.embed(map);
        let map_out = me.post(me.attention.forward(s_embed, m_embed, map_mask));
        Tensor::cat(vec![map_out, scenario], 1)
    }

    /// Sets each decoder batch norm's running statistics to the population statistics of its
    /// input over the samples of `input` ("precise BN"): block by block, each block seeing the
    /// earlier ones normalised with their new statistics. Needs an inference (non-autodiff)
    /// device; the batch statistics of training steps never reach the inference statistics
    /// otherwise, whatever the number of threads that trained.
    pub fn recalibrate_batch_norm(
        &mut self,
        input: &SnapshotInput,
        device: &Device,
    ) -> Result<(), PredictorError> {
        let n = input.validate()?;
        if n < 2 {
            return Err(PredictorError::Input(
                "batch-norm statistics need at least 2 samples".into(),
            ));
        }
        let (social, map, social_mask, map_mask) = input.tensors(device)?;
        let chunk = 256;
        let mut xs: Vec<Tensor<4>> = (0..n)
            .step_by(chunk)
            .map(|a| {
                let m = chunk.min(n - a);
                self.fused(
                    social.clone().narrow(0, a, m),
                    map.clone().narrow(0, a, m),
                    social_mask.clone().narrow(0, a, m),
                    map_mask.clone().narrow(0, a, m),
                )
            })
            .collect();
        for k in 0..Decoder::BLOCKS {
            let ys: Vec<Tensor<4>> = xs
                .iter()
                .map(|x| self.scenario_decoder.conv(k, x.clone()))
                .collect();
            let [_, c, h, w] = ys[0].dims();
            let mut sum = Tensor::<1>::zeros([c], device);
            let mut sq = Tensor::<1>::zeros([c], device);
            for y in &ys {
                let [m, ..] = y.dims();
                let flat = y.clone().swap_dims(0, 1).reshape([c, m * h * w]);
                sum = sum + flat.clone().sum_dim(1).reshape([c]);
                sq = sq + flat.powi_scalar(2).sum_dim(1).reshape([c]);
            }
            let count = (n * h * w) as f64;
            let mean = sum / count;
            // Unbiased, as torch's running_var.
            let var =
                (sq / count - mean.clone().powi_scalar(2)).clamp_min(0.0) * (count / (count - 1.0));
            let norm = self.scenario_decoder.norm_mut(k);
            norm.running_mean = RunningState::new(mean);
            norm.running_var = RunningState::new(var);
            xs = xs
                .into_iter()
                .map(|x| self.scenario_decoder.block(k, x))
                .collect();
        }
        Ok(())
    }

    /// Copies the decoder's batch-norm running statistics of `other` (on any device) into this
    /// model's device.
    pub fn copy_batch_norm_statistics(&mut self, other: &Snapshot) {
        for k in 0..Decoder::BLOCKS {
            let device = self.scenario_decoder.norm_mut(k).gamma.val().device();
            let src = other.scenario_decoder.norm(k);
            let (mean, var) = (src.running_mean.value(), src.running_var.value());
            let dst = self.scenario_decoder.norm_mut(k);
            dst.running_mean = RunningState::new(Tensor::from_data(mean.into_data(), &device));
            dst.running_var = RunningState::new(Tensor::from_data(var.into_data(), &device));
        }
    }
}

fn linear_weight(
    sd: &StateDict,
    name: &str,
    d_in: usize,
    d_out: usize,
    device: &Device,
) -> Result<Tensor<2>, PredictorError> {
    let v = sd.values(name, &[d_out, d_in])?;
    let mut t = vec![0.0f32; d_in * d_out];
    for o in 0..d_out {
        for i in 0..d_in {
            t[i * d_out + o] = v[o * d_in + i];
        }
    }
    Ok(Tensor::from_data(TensorData::new(t, [d_in, d_out]), device))
}

fn load_linear(
    l: &mut Linear,
    sd: &StateDict,
    prefix: &str,
    d_in: usize,
    d_out: usize,
    device: &Device,
) -> Result<(), PredictorError> {
    l.weight = Param::from_tensor(linear_weight(
        sd,
        &format!("{prefix}.weight"),
        d_in,
        d_out,
        device,
    )?);
    l.bias = Some(Param::from_tensor(sd.tensor(
        &format!("{prefix}.bias"),
        [d_out],
        device,
    )?));
    Ok(())
}

fn load_layer_norm(
    l: &mut LayerNorm,
    sd: &StateDict,
    prefix: &str,
    device: &Device,
) -> Result<(), PredictorError> {
    l.gamma = Param::from_tensor(sd.tensor(&format!("{prefix}.weight"), [EMBED], device)?);
    l.beta = Some(Param::from_tensor(sd.tensor(
        &format!("{prefix}.bias"),
        [EMBED],
        device,
    )?));
    Ok(())
}

fn load_batch_norm(
    b: &mut BatchNorm,
    sd: &StateDict,
    prefix: &str,
    c: usize,
    device: &Device,
) -> Result<(), PredictorError> {
    b.gamma = Param::from_tensor(sd.tensor(&format!("{prefix}.weight"), [c], device)?);
    b.beta = Param::from_tensor(sd.tensor(&format!("{prefix}.bias"), [c], device)?);
    b.running_mean =
        RunningState::new(sd.tensor(&format!("{prefix}.running_mean"), [c], device)?);
    b.running_var = RunningState::new(sd.tensor(&format!("{prefix}.running_var"), [c], device)?);
    Ok(())
}

/// Weight (`shape`) and bias (`cout`) of the convolution `{prefix}.0`.
type ConvParams = (Param<Tensor<4>>, Option<Param<Tensor<1>>>);

fn conv_params(
    sd: &StateDict,
    prefix: &str,
    shape: [usize; 4],
    cout: usize,
    device: &Device,
) -> Result<ConvParams, PredictorError> {
    let w = Param::from_tensor(sd.tensor(&format!("{prefix}.0.weight"), shape, device)?);
    let b = Param::from_tensor(sd.tensor(&format!("{prefix}.0.bias"), [cout], device)?);
    Ok((w, Some(b)))
}

fn load_conv(
    b: &mut ConvBlock,
    sd: &StateDict,
    prefix: &str,
    [cin, cout, k]: [usize; 3],
    device: &Device,
) -> Result<(), PredictorError> {
    (b.conv.weight, b.conv.bias) = conv_params(sd, prefix, [cout, cin, k, k], cout, device)?;
    load_batch_norm(&mut b.norm, sd, &format!("{prefix}.1"), cout, device)
}

fn load_up(
    b: &mut UpBlock,
    sd: &StateDict,
    prefix: &str,
    [cin, cout]: [usize; 2],
    device: &Device,
) -> Result<(), PredictorError> {
    (b.conv.weight, b.conv.bias) = conv_params(sd, prefix, [cin, cout, 4, 4], cout, device)?;
    load_batch_norm(&mut b.norm, sd, &format!("{prefix}.1"), cout, device)
}

fn load_encoder(
    e: &mut Encoder,
    sd: &StateDict,
    prefix: &str,
    d_in: usize,
    device: &Device,
) -> Result<(), PredictorError> {
    load_linear(
        &mut e.pre_transform,
        sd,
        &format!("{prefix}.pre_transform.0"),
        d_in,
        EMBED,
        device,
    )?;
    load_layer_norm(
        &mut e.layer_norm,
        sd,
        &format!("{prefix}.layer_norm"),
        device,
    )?;
    load_linear(
        &mut e.post_transform,
        sd,
        &format!("{prefix}.post_transform.1"),
        EMBED,
        8,
        device,
    )?;
    let b = &mut e.attention;
    let p = format!("{prefix}.attention_layers.0");
    let w = sd.values(
        &format!("{p}.multihead_attention.in_proj_weight"),
        &[3 * EMBED, EMBED],
    )?;
    let bias = sd.values(
        &format!("{p}.multihead_attention.in_proj_bias"),
        &[3 * EMBED],
    )?;
    let mha = &mut b.multihead_attention;
    for (k, lin) in [&mut mha.query, &mut mha.key, &mut mha.value]
        .into_iter()
        .enumerate()
    {
        // torch rows [k·64, (k+1)·64) are [out, in]; burn wants [in, out].
        let mut t = vec![0.0f32; EMBED * EMBED];
        for o in 0..EMBED {
            for i in 0..EMBED {
                t[i * EMBED + o] = w[(k * EMBED + o) * EMBED + i];
            }
        }
        lin.weight = Param::from_tensor(Tensor::from_data(
            TensorData::new(t, [EMBED, EMBED]),
            device,
        ));
        let bk = bias[k * EMBED..(k + 1) * EMBED].to_vec();
        lin.bias = Some(Param::from_tensor(Tensor::from_data(
            TensorData::new(bk, [EMBED]),
            device,
        )));
    }
    load_linear(
        &mut mha.output,
        sd,
        &format!("{p}.multihead_attention.out_proj"),
        EMBED,
        EMBED,
        device,
    )?;
    load_layer_norm(
        &mut b.layer_norm_1,
        sd,
        &format!("{p}.layer_norm_1"),
        device,
    )?;
    load_linear(
        &mut b.feed_forward_0,
        sd,
        &format!("{p}.feed_forward.0"),
        EMBED,
        4 * EMBED,
        device,
    )?;
    load_linear(
        &mut b.feed_forward_2,
        sd,
        &format!("{p}.feed_forward.2"),
        4 * EMBED,
        EMBED,
        device,
    )?;
    load_layer_norm(
        &mut b.layer_norm_2,
        sd,
        &format!("{p}.layer_norm_2"),
        device,
    )
}

impl Snapshot {
    /// The weights in burn's native format (burnpack), as bytes to write where the caller wants.
    pub fn to_burnpack(&self) -> Result<Vec<u8>, PredictorError> {
        use burn::store::{BurnpackStore, ModuleSnapshot};
        let err = |message: String| PredictorError::WeightFile {
            path: "burnpack".into(),
            message,
        };
        let mut store = BurnpackStore::from_bytes(None);
        self.save_into(&mut store).map_err(|e| err(e.to_string()))?;
        let bytes = store.get_bytes().map_err(|e| err(e.to_string()))?;
        Ok(bytes.to_vec())
    }

    /// Saves the weights in burn's native format (burnpack) at exactly `path`.
    pub fn save_burnpack(&self, path: &std::path::Path) -> Result<(), PredictorError> {
        std::fs::write(path, self.to_burnpack()?).map_err(|e| PredictorError::WeightFile {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    }

    /// Loads weights saved by [`Snapshot::save_burnpack`]; every tensor must be finite.
    pub fn load_burnpack(path: &std::path::Path, device: &Device) -> Result<Self, PredictorError> {
        crate::weights::check_input_file(path, crate::weights::MAX_WEIGHT_FILE_BYTES)?;
        let bytes = std::fs::read(path).map_err(|e| PredictorError::WeightFile {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Self::from_burnpack_bytes(bytes, path, device)
    }

    /// Weights from burnpack bytes (`origin` names them in errors); every tensor must be finite.
    pub fn from_burnpack_bytes(
        bytes: Vec<u8>,
        origin: &std::path::Path,
        device: &Device,
    ) -> Result<Self, PredictorError> {
        use burn::store::{BurnpackStore, ModuleSnapshot};
        let err = |message: String| PredictorError::WeightFile {
            path: origin.to_path_buf(),
            message,
        };
        let mut model = Self::new(device);
        let mut store = BurnpackStore::from_bytes(Some(burn::tensor::Bytes::from_bytes_vec(bytes)));
        let result = model
            .load_from(&mut store)
            .map_err(|e| err(e.to_string()))?;
        if !result.missing.is_empty() {
            return Err(PredictorError::MissingTensor {
                path: origin.to_path_buf(),
                tensor: format!("{:?}", result.missing),
            });
        }
        if let Some(name) = model.first_non_finite() {
            return Err(PredictorError::BadTensor {
                path: origin.to_path_buf(),
                tensor: name,
                message: "contains NaN or infinity".into(),
            });
        }
        Ok(model)
    }

    /// The module path of the first parameter holding NaN or infinity, if any.
    pub fn first_non_finite(&self) -> Option<String> {
        #[derive(Default)]
        struct Finite {
            path: Vec<String>,
            bad: Option<String>,
        }
        impl burn::module::ModuleVisitor for Finite {
            fn enter_module(&mut self, name: &str, _container: &str) {
                self.path.push(name.to_string());
            }
            fn exit_module(&mut self, _name: &str, _container: &str) {
                self.path.pop();
            }
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                if self.bad.is_some() {
                    return;
                }
                let data = param.val().to_data();
                let finite = data
                    .as_slice::<f32>()
                    .map(|v| v.iter().all(|x| x.is_finite()))
                    .unwrap_or(false);
                if !finite {
                    self.bad = Some(self.path.join("."));
                }
            }
        }
        let mut v = Finite::default();
        self.visit(&mut v);
        v.bad
    }

    /// Loads `.pth` (official PyTorch) or burnpack weights, by file extension.
    pub fn load(path: &std::path::Path, device: &Device) -> Result<Self, PredictorError> {
        match path.extension().and_then(|e| e.to_str()) {
            Some("pth" | "pt") => Self::from_pth(path, device),
            _ => Self::load_burnpack(path, device),
        }
    }
}
