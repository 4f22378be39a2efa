//! `mlp_padded`: the simplest learned encoder, an MLP over the zero-padded information
//! state, pretrained on the seq2seq's prediction task, on deer-nn's autodiff path (burn).
//!
//! ```text
//! x = s_t ⊕ a_t .. a_{t+z-1} ⊕ 0 .. 0 ⊕ onehot(z)       D action slots, delay z in 0..=D
//! r = ReLU(MLP(x))                                       the representation
//! ŝ_{t+1} .. ŝ_{t+D} = W r + b                           slot i predicts s_{t+i}
//! ```
//!
//! The one-hot of `z` tells padding from a zero action. `D` is the longest delay the model
//! is built for (the pretraining's `max_delay`). Online, each action recomputes `r` over
//! the longer information state: the model keeps the received state and the actions since
//! of the information state last started.
//!
//! ```toml
//! [model]
//! type = "mlp_padded"
//! hidden = [256, 256]   # the last is the representation's length
//! ```

use burn::module::Module;
use burn::nn::Linear;
use burn::prelude::*;
use burn::tensor::activation::relu;
use deer_core::bounds::{self, MAX_WIDTH};
use deer_core::{Error, MemoryEstimate, Result};
use deer_nn::autodiff::{Mlp, linear, matrix, plain_device, train_device, values};
use deer_nn::init::linear_bound;
use deer_nn::seq2seq::Seq2SeqBatch;
use deer_nn::{MlpConfig, burn};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::autodiff_batch::{BatchTensors, OnlineInfoState, masked_mse, predict_slot};
use crate::autodiff_model::{AutodiffModel, AutodiffSeq2Seq};
use crate::seq2seq_model::{ModelShape, Seq2SeqModel, Seq2SeqModelSpec};

/// The `format` tag of the model's weights file.
const WEIGHTS_FORMAT: &str = "deer-mlp-padded-v1";

/// The `[model]` table of `mlp_padded`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MlpPaddedSpec {
    /// The hidden layers' widths, ReLU after each; the last is the representation's length
    /// (default `[256, 256]`: the representation as long as the GRU's at K1 = 256).
    pub hidden: Vec<usize>,
}

impl Default for MlpPaddedSpec {
    fn default() -> Self {
        Self {
            hidden: vec![256, 256],
        }
    }
}

#[typetag::serde(name = "mlp_padded")]
impl Seq2SeqModelSpec for MlpPaddedSpec {
    fn validate(&self) -> Result<()> {
        if self.hidden.is_empty() || self.hidden.len() > 16 {
            return Err(Error::spec(format!(
                "mlp_padded: hidden must list 1 to 16 layer widths, got {}",
                self.hidden.len()
            )));
        }
        for width in &self.hidden {
            bounds::size("mlp_padded: hidden", *width, 1, MAX_WIDTH)?;
        }
        Ok(())
    }

    fn build(&self, shape: &ModelShape, seed: u64) -> Result<Box<dyn Seq2SeqModel>> {
        self.validate()?;
        bounds::size(
            "mlp_padded: max_delay",
            shape.max_delay,
            1,
            deer_core::delay::MAX_DELAY,
        )?;
        // Weights, gradients, Adam's two moments, and the copies pretraining and the online
        // encoders keep; checked before anything is allocated.
        let mut sizes = vec![input_width(shape)];
        sizes.extend(&self.hidden);
        sizes.push(shape.max_delay * shape.state_dim);
        let params: u128 = sizes
            .windows(2)
            .map(|w| (w[0] as u128 + 1) * w[1] as u128)
            .sum();
        MemoryEstimate::new()
            .floats(
                "the mlp_padded model's parameters",
                params.saturating_mul(6),
            )
            .check_fits("the mlp_padded model", deer_core::memory::available_bytes())?;
        Ok(Box::new(AutodiffModel::new(MlpPaddedModel::new(
            self, shape, seed,
        ))))
    }

    fn label(&self) -> String {
        let widths: Vec<String> = self.hidden.iter().map(ToString::to_string).collect();
        format!("mlp{}", widths.join("x"))
    }

    fn clone_spec(&self) -> Box<dyn Seq2SeqModelSpec> {
        Box::new(self.clone())
    }
}

deer_core::register_plugin!(
    Model,
    "mlp_padded",
    "an MLP over the zero-padded information state and a one-hot of its delay, predicting the D states ahead (`hidden`)"
);

/// The input's width: the state, `D` action slots and the delay's one-hot over `0..=D`.
fn input_width(shape: &ModelShape) -> usize {
    shape.state_dim + shape.max_delay * shape.action_dim + shape.max_delay + 1
}

/// The network, a burn module (`trunk.layers.<i>.weight`, …, `head.weight`).
#[derive(Module, Debug)]
pub struct PaddedMlp {
    trunk: Mlp,
    head: Linear,
}

impl PaddedMlp {
    /// The representations `[B, W]` of inputs `[B, input_width]`.
    fn represent(&self, x: Tensor<2>) -> Tensor<2> {
        relu(self.trunk.forward(x))
    }
}

/// The model: the network on burn's autodiff device and the online information state (a
/// [`Seq2SeqModel`] through [`AutodiffModel`]).
pub struct MlpPaddedModel {
    net: PaddedMlp,
    shape: ModelShape,
    width: usize,
    /// The information state last started.
    info: OnlineInfoState,
}

impl MlpPaddedModel {
    /// A model of `spec`'s widths for `shape`, its weights drawn from `seed`.
    pub fn new(spec: &MlpPaddedSpec, shape: &ModelShape, seed: u64) -> Self {
        let device = train_device();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let width = spec.hidden.last().copied().unwrap_or(1);
        let trunk = MlpConfig::new(
            input_width(shape),
            &spec.hidden[..spec.hidden.len().saturating_sub(1)],
            width,
        );
        let outputs = shape.max_delay * shape.state_dim;
        let net = PaddedMlp {
            trunk: Mlp::init(&trunk, &mut rng, &device),
            head: linear(width, outputs, linear_bound(width), &mut rng, &device),
        };
        Self {
            net,
            shape: *shape,
            width,
            info: OnlineInfoState::new(*shape),
        }
    }

    /// The inputs `[B, input_width]` of `batch`'s pairs.
    fn inputs(&self, batch: &Seq2SeqBatch, device: &Device) -> Result<Tensor<2>> {
        let (s, a, d) = (
            self.shape.state_dim,
            self.shape.action_dim,
            self.shape.max_delay,
        );
        if (batch.state_dim, batch.action_dim) != (s, a) {
            return Err(Error::Other(format!(
                "mlp_padded was built for {s}-d states and {a}-d actions; the batch has {}-d \
                 and {}-d",
                batch.state_dim, batch.action_dim
            )));
        }
        if batch.max_delay > d {
            return Err(Error::Other(format!(
                "mlp_padded was built for delays up to {d}; the batch holds delays up to {}",
                batch.max_delay
            )));
        }
        let padded = batch.max_delay * a;
        let mut x = Vec::with_capacity(batch.len() * input_width(&self.shape));
        for (b, &z) in batch.delays.iter().enumerate() {
            x.extend_from_slice(&batch.states[b * s..(b + 1) * s]);
            x.extend_from_slice(&batch.actions[b * padded..(b + 1) * padded]);
            x.extend(std::iter::repeat_n(0.0, (d - batch.max_delay) * a));
            x.extend((0..=d).map(|k| if k == z { 1.0 } else { 0.0 }));
        }
        Ok(matrix(x, batch.len(), input_width(&self.shape), device))
    }

    /// The input of the online information state.
    fn online_input(&self) -> Tensor<2> {
        let (a, d) = (self.shape.action_dim, self.shape.max_delay);
        let z = self.info.delay();
        let mut x = self.info.state().to_vec();
        x.extend_from_slice(self.info.actions());
        x.extend(std::iter::repeat_n(0.0, (d - z) * a));
        x.extend((0..=d).map(|k| if k == z { 1.0 } else { 0.0 }));
        matrix(x, 1, input_width(&self.shape), &plain_device())
    }

    /// The predictions `[B, L, S]` of `batch` (the first `L` of the `D` slots).
    fn predict(
        &self,
        net: &PaddedMlp,
        batch: &Seq2SeqBatch,
        steps: usize,
        device: &Device,
    ) -> Result<Tensor<3>> {
        let (s, d) = (self.shape.state_dim, self.shape.max_delay);
        let all = net.head.forward(net.represent(self.inputs(batch, device)?));
        Ok(all.reshape([batch.len(), d, s]).narrow(1, 0, steps))
    }

    /// The loss of `batch` on the autodiff device (what an optimiser step minimises) and
    /// its predictions `[B, L, S]`.
    ///
    /// # Errors
    /// If the batch holds longer delays than the model was built for.
    pub fn loss(&self, batch: &Seq2SeqBatch) -> Result<(Tensor<1>, Tensor<3>)> {
        let device = train_device();
        let tensors = BatchTensors::new(batch, None, &device)?;
        let predictions = self.predict(&self.net, batch, tensors.steps, &device)?;
        Ok((masked_mse(predictions.clone(), &tensors), predictions))
    }

    /// The network.
    pub fn net(&self) -> &PaddedMlp {
        &self.net
    }

    /// The model with the network replaced (e.g. by one whose weights were set by name).
    pub fn with_net(mut self, net: PaddedMlp) -> Self {
        self.net = net;
        self
    }
}

impl AutodiffSeq2Seq for MlpPaddedModel {
    type Net = PaddedMlp;
    const WEIGHTS_FORMAT: &'static str = WEIGHTS_FORMAT;

    fn net(&self) -> &PaddedMlp {
        &self.net
    }

    fn set_net(&mut self, net: PaddedMlp) {
        self.net = net;
    }

    fn state_dim(&self) -> usize {
        self.shape.state_dim
    }

    fn action_dim(&self) -> usize {
        self.shape.action_dim
    }

    fn representation_dim(&self) -> usize {
        self.width
    }

    /// The teacher forcing does not apply: every slot is predicted from the input alone.
    fn training_loss(&self, batch: &Seq2SeqBatch, _feed: &[f32]) -> Result<Tensor<1>> {
        self.loss(batch).map(|(loss, _)| loss)
    }

    fn validation_predictions(&self, batch: &Seq2SeqBatch) -> Result<Tensor<3>> {
        let steps = batch.delays.iter().copied().max().unwrap_or(0);
        self.predict(&self.net.valid(), batch, steps, &plain_device())
    }

    fn fork(&self) -> Self {
        Self {
            net: self.net.clone().fork(&train_device()),
            shape: self.shape,
            width: self.width,
            info: OnlineInfoState::new(self.shape),
        }
    }

    fn clear_online(&mut self) {
        self.info.clear();
    }

    fn start(&mut self, state: &[f32], states: &mut Vec<f32>) -> Result<()> {
        self.info.start(state)?;
        states.clear();
        states.extend(values(self.net.valid().represent(self.online_input()))?);
        Ok(())
    }

    fn push_actions(&mut self, actions: &[f32], states: &mut Vec<f32>) -> Result<()> {
        self.info.check_actions(actions)?;
        let net = self.net.valid();
        for action in actions.chunks_exact(self.shape.action_dim) {
            self.info.push(action)?;
            states.extend(values(net.represent(self.online_input()))?);
        }
        Ok(())
    }

    fn predict_last(&mut self, states: &[f32]) -> Result<Vec<f32>> {
        let w = self.width;
        predict_slot(states, w, &self.shape, |last| {
            let last = matrix(last.to_vec(), 1, w, &plain_device());
            values(self.net.valid().head.forward(last))
        })
    }
}
