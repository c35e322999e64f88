//! Fast CPU inference of the same Snapshot network, for the closed loop and benchmarks.
//!
//! The burn model ([`crate::Snapshot`]) is the reference; this path reads its weights, folds each
//! BatchNorm into the preceding convolution and runs per-sample buffers without the tensor graph's
//! layout conversions: the encoders as small GEMMs (the `gemm` crate, which burn's flex backend
//! also uses), the decoder channel-last with the stride-1 convolutions by Winograd tiles
//! (`winograd`: F(4,3) / F(6,3) need 2.25 / 1.8 multiplications per output instead of 9 for 3×3,
//! F(4,5) 4 instead of 25 for 5×5) and the transposed convolutions as phase-stacked F(5,2)
//! correlations; the tiles' small products run on a register-blocked kernel (`linalg`). The last
//! layer (one output channel) is a direct correlation (`direct`). Every layer reads its input
//! already zero-padded for its tiles and writes its output into the next layer's padded input,
//! so no activation is copied. Parity with burn is tested to 1e-4 on the golden cases.
//!
//! A batch runs in groups of up to [`GROUP`] samples: the encoders' linear layers on all rows of
//! the group at once (one GEMM per layer), the decoder one sample at a time. (The decoder's tiles
//! of several samples as one product per tile position were measured slower: a sample's
//! transformed tiles already fill the L2 cache.) Groups run in parallel on the rayon pool; the
//! kernels are compiled for the instruction set [`Isa`] picks (AVX-512: products and transforms
//! sixteen channels to a vector where the channels divide evenly).

mod attention;
mod conv;
mod direct;
mod isa;
mod linalg;
mod winograd;

pub use isa::Isa;

use burn::module::Param;
use burn::tensor::Tensor;
use rayon::prelude::*;

use attention::{Enc, Lin};
use conv::{Layer, Padded, Scratch};

use crate::default_weights::WeightsId;
use crate::error::PredictorError;
use crate::model::{
    MAP_COLS, MAP_ROWS, OUT_STEPS, SOCIAL_COLS, SOCIAL_ROWS, Snapshot, SnapshotInput,
    SnapshotOutput,
};

/// A tensor's values as `f32` (the model is built in `f32`, so another dtype is a bug of ours).
fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    let data = t.into_data().convert::<f32>();
    data.try_to_vec::<f32>()
        .expect("tensor data converted to f32 reads as f32")
}

fn param<const D: usize>(p: &Param<Tensor<D>>) -> Vec<f32> {
    values(p.val())
}

/// Per-thread buffers: layer scratch and the decoder's activations, each laid out as the layer
/// that reads it needs.
#[derive(Default)]
struct Workspace {
    scratch: Scratch,
    acts: Vec<(Padded, Vec<f32>)>,
}

/// One zero-padded buffer per layout in `acts`; a buffer is zeroed again only where its layout
/// changed (the layers write images only, so the zeros around them stay).
fn activations<'a>(
    acts: &'a mut Vec<(Padded, Vec<f32>)>,
    layouts: &[Padded],
) -> &'a mut [(Padded, Vec<f32>)] {
    acts.truncate(layouts.len());
    for (i, &layout) in layouts.iter().enumerate() {
        match acts.get_mut(i) {
            Some(act) if act.0 == layout => {}
            Some(act) => *act = (layout, vec![0.0; layout.len()]),
            None => acts.push((layout, vec![0.0; layout.len()])),
        }
    }
    acts
}

thread_local! {
    static WORKSPACE: std::cell::RefCell<Workspace> = std::cell::RefCell::default();
}

/// Most samples whose encoder rows run through each linear layer as one GEMM.
pub const GROUP: usize = 8;

/// Where a batch's time went, stage by stage ([`FastSnapshot::profile`]).
#[derive(Clone, Debug)]
pub struct Profile {
    /// The stages in the order they run: the encoders, each decoder layer, the output layer.
    pub stages: Vec<Stage>,
    /// Samples run.
    pub samples: usize,
}

impl Profile {
    /// `seconds` spent over the whole run as seconds per sample.
    pub fn per_sample(&self, seconds: f64) -> f64 {
        seconds / self.samples.max(1) as f64
    }
}

/// One stage of a [`Profile`].
#[derive(Clone, Debug)]
pub struct Stage {
    /// What it is; a decoder layer also says how it runs (Winograd tile or direct).
    pub name: String,
    /// Seconds spent in it over all the samples.
    pub seconds: f64,
    /// For a decoder layer: the multiply-add FLOP it executes per sample (a Winograd layer's
    /// element-wise products summed over input channels; its transforms come on top).
    pub flop: Option<f64>,
}

/// A stage clock: the time since the last lap goes to the stage named.
struct Laps {
    at: std::time::Instant,
    seconds: Vec<f64>,
}

impl Laps {
    /// Adds the time since the last lap to `stage` (nothing when not profiling).
    fn lap(laps: &mut Option<Self>, stage: usize) {
        if let Some(l) = laps {
            let now = std::time::Instant::now();
            l.seconds[stage] += (now - l.at).as_secs_f64();
            l.at = now;
        }
    }
}

/// The fast inference engine.
pub struct FastSnapshot {
    social: Enc,
    map: Enc,
    /// ConvT, Conv × 2, ConvT, Conv × 4.
    decoder: Vec<Layer>,
    /// Each decoder layer's input layout, then the decoder's output (30 × 30, unpadded).
    layouts: Vec<Padded>,
    post: Lin,
    id: Option<WeightsId>,
    isa: Isa,
    group: usize,
}

impl FastSnapshot {
    /// Names the weights (reported by the runs that use this engine).
    pub fn with_id(mut self, id: WeightsId) -> Self {
        self.id = Some(id);
        self
    }

    /// The weights' identity, when given.
    pub fn id(&self) -> Option<&WeightsId> {
        self.id.as_ref()
    }

    /// Runs the kernels compiled for `isa` (default: [`Isa::detect`]); an instruction set this
    /// machine lacks is an error.
    pub fn with_isa(mut self, isa: Isa) -> Result<Self, PredictorError> {
        if !isa.supported() {
            return Err(PredictorError::Unsupported(format!(
                "this CPU cannot run the {} kernels",
                isa.name()
            )));
        }
        self.isa = isa;
        Ok(self)
    }

    /// The instruction set the kernels run on.
    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// Runs at most `group` samples together (1 … [`GROUP`]; default [`GROUP`]); the outputs do
    /// not depend on it.
    pub fn with_group(mut self, group: usize) -> Self {
        self.group = group.clamp(1, GROUP);
        self
    }

    /// Reads the weights of a loaded burn model.
    pub fn from_model(m: &Snapshot) -> Self {
        let d = &m.scenario_decoder;
        // Each layer is tiled for the size it sees: the decoder starts at 8 × 8.
        enum Block<'a> {
            Up(&'a crate::model::UpBlock),
            Conv(&'a crate::model::ConvBlock),
        }
        let blocks = [
            Block::Up(&d.up0),
            Block::Conv(&d.conv1),
            Block::Conv(&d.conv2),
            Block::Up(&d.up3),
            Block::Conv(&d.conv4),
            Block::Conv(&d.conv5),
            Block::Conv(&d.conv6),
            Block::Conv(&d.conv7),
        ];
        let mut size = SOCIAL_ROWS;
        let mut decoder = Vec::with_capacity(blocks.len());
        let mut layouts = Vec::with_capacity(blocks.len() + 1);
        for block in blocks {
            let layer = match block {
                Block::Up(u) => Layer::from_up(u, size),
                Block::Conv(c) => Layer::from_conv(c, size),
            };
            layouts.push(layer.input(size, size));
            size = layer.out_size(size);
            decoder.push(layer);
        }
        debug_assert_eq!(size, OUT_STEPS);
        layouts.push(Padded::dense(OUT_STEPS, OUT_STEPS, 1));
        Self {
            social: Enc::from(&m.scenario_encoder),
            map: Enc::from(&m.map_encoder),
            decoder,
            layouts,
            post: Lin::from(&m.decoder_post),
            id: None,
            isa: Isa::detect(),
            group: GROUP,
        }
    }

    /// One group of samples: `social` [g][8][21], `map` [g][100][6] → `out` [g][30][2]; the
    /// encoders' linear layers on all rows of the group at once, the decoder per sample.
    fn group(
        &self,
        social: &[f32],
        map: &[f32],
        out: &mut [f32],
        ws: &mut Workspace,
        laps: &mut Option<Laps>,
    ) {
        let isa = self.isa;
        let g = out.len() / (OUT_STEPS * 2);
        let (s_ignore, m_ignore) = crate::model::key_masks(social, map);
        let s_embed = self.social.embed(isa, social, g * SOCIAL_ROWS);
        let scen = self.social.post(
            self.social
                .block
                .forward(isa, &s_embed, SOCIAL_ROWS, &s_embed, SOCIAL_ROWS, &s_ignore),
            g * SOCIAL_ROWS,
        );
        Laps::lap(laps, 0);
        let m_embed = self.map.embed(isa, map, g * MAP_ROWS);
        let mapm = self.map.post(
            self.map
                .block
                .forward(isa, &s_embed, SOCIAL_ROWS, &m_embed, MAP_ROWS, &m_ignore),
            g * SOCIAL_ROWS,
        );
        Laps::lap(laps, 1);
        let Workspace { scratch, acts } = ws;
        let acts = activations(acts, &self.layouts);
        let fused = SOCIAL_ROWS * SOCIAL_ROWS;
        for ((m, s), out) in mapm
            .chunks_exact(fused)
            .zip(scen.chunks_exact(fused))
            .zip(out.chunks_exact_mut(OUT_STEPS * 2))
        {
            let (first, input) = &mut acts[0];
            for (i, (m, s)) in m.iter().zip(s).enumerate() {
                let at = first.at(i / SOCIAL_ROWS, i % SOCIAL_ROWS);
                input[at..at + 2].copy_from_slice(&[*m, *s]);
            }
            for (i, layer) in self.decoder.iter().enumerate() {
                let (done, next) = acts.split_at_mut(i + 1);
                let (xin, x) = &done[i];
                let (yout, y) = &mut next[0];
                layer.run(isa, x, *xin, scratch, y, *yout);
                Laps::lap(laps, 2 + i);
            }
            let (_, y) = &acts[self.decoder.len()];
            let y = self.post.forward(&y[..OUT_STEPS * OUT_STEPS], OUT_STEPS);
            for (o, pair) in out.chunks_exact_mut(2).zip(y.chunks_exact(2)) {
                o[0] = pair[0].tanh();
                o[1] = pair[1].max(0.0);
            }
            Laps::lap(laps, 2 + self.decoder.len());
        }
    }

    /// The network's stages in the order they run, with the FLOP each decoder layer executes
    /// per sample.
    fn stages(&self) -> Vec<Stage> {
        let named = |name: &str| Stage {
            name: name.to_owned(),
            seconds: 0.0,
            flop: None,
        };
        let mut stages = vec![named("social encoder"), named("map encoder")];
        for (layer, xin) in self.decoder.iter().zip(&self.layouts) {
            let (name, flop) = layer.stage(xin.h, xin.w);
            stages.push(Stage {
                name,
                seconds: 0.0,
                flop: Some(flop),
            });
        }
        stages.push(named("output: Linear(30→2), tanh | ReLU"));
        stages
    }

    /// Runs a batch on this thread, groups one after another as [`Self::forward`] runs them on
    /// one thread, and times each stage; the outputs are [`Self::forward`]'s.
    pub fn profile(
        &self,
        input: &SnapshotInput,
    ) -> Result<(SnapshotOutput, Profile), PredictorError> {
        let n = input.validate()?;
        let mut raw = vec![0.0f32; n * OUT_STEPS * 2];
        let mut stages = self.stages();
        let mut laps = Some(Laps {
            at: std::time::Instant::now(),
            seconds: vec![0.0; stages.len()],
        });
        let g = n.clamp(1, self.group);
        WORKSPACE.with_borrow_mut(|ws| {
            for ((out, s), m) in raw
                .chunks_mut(g * OUT_STEPS * 2)
                .zip(input.social.chunks(g * SOCIAL_ROWS * SOCIAL_COLS))
                .zip(input.map.chunks(g * MAP_ROWS * MAP_COLS))
            {
                if let Some(l) = laps.as_mut() {
                    l.at = std::time::Instant::now();
                }
                self.group(s, m, out, ws, &mut laps);
            }
        });
        if let Some(l) = laps {
            for (stage, secs) in stages.iter_mut().zip(l.seconds) {
                stage.seconds = secs;
            }
        }
        let out = SnapshotOutput { raw };
        out.check_finite()?;
        Ok((out, Profile { stages, samples: n }))
    }

    /// Runs the network on a batch (groups of samples in parallel on the current rayon pool).
    pub fn forward(&self, input: &SnapshotInput) -> Result<SnapshotOutput, PredictorError> {
        let n = input.validate()?;
        let mut raw = vec![0.0f32; n * OUT_STEPS * 2];
        // Every worker gets a group while there are fewer than `group` samples per worker.
        let g = n
            .div_ceil(rayon::current_num_threads())
            .clamp(1, self.group);
        raw.par_chunks_mut(g * OUT_STEPS * 2)
            .zip(input.social.par_chunks(g * SOCIAL_ROWS * SOCIAL_COLS))
            .zip(input.map.par_chunks(g * MAP_ROWS * MAP_COLS))
            .for_each(|((out, s), m)| {
                WORKSPACE.with_borrow_mut(|ws| self.group(s, m, out, ws, &mut None));
            });
        let out = SnapshotOutput { raw };
        out.check_finite()?;
        Ok(out)
    }
}
