//! SAC's networks: the tanh-squashed Gaussian actor and the twin critics (CleanRL's shapes),
//! on [`DenseMlp`] (flat buffers, hand-written backward passes: SAC's update is the hot
//! loop of every experiment).

use deer_core::Result;
use deer_nn::activation::{exp, tanh};
use deer_nn::weights::{
    NamedTensor, ReadNamed, from_pytorch, named_linear, read_linear, to_pytorch,
};
use deer_nn::{DenseMlp, MlpConfig, Tape};
use rand::Rng;

/// `log σ` is squashed into `[LOG_STD_MIN, LOG_STD_MAX]` (CleanRL: -5 and 2).
pub const LOG_STD_MIN: f32 = -5.0;
/// See [`LOG_STD_MIN`].
pub const LOG_STD_MAX: f32 = 2.0;

/// `log √(2π)`, the Gaussian's normalising term (as PyTorch's `Normal.log_prob`).
const LOG_SQRT_2PI: f32 = 0.918_938_5;

/// The named arrays of `net`'s layers `layers` (all but a split head), under `prefix`, of
/// `flat` (its parameters or a vector in their layout).
fn named_layers(net: &DenseMlp, flat: &[f32], prefix: &str, layers: usize) -> Vec<NamedTensor> {
    (0..layers)
        .flat_map(|i| {
            let (w, b) = net.layer_of(flat, i);
            named_linear(&format!("{prefix}.layers.{i}"), w, b, net.sizes()[i])
        })
        .collect()
}

/// Sets `net`'s layers `layers` from the arrays `read` gives for their names under `prefix`.
fn set_named_layers(
    net: &mut DenseMlp,
    prefix: &str,
    layers: usize,
    read: &mut ReadNamed<'_>,
) -> Result<()> {
    for i in 0..layers {
        let fan_in = net.sizes()[i];
        let (weight, bias) = net.layer_mut(i);
        read_linear(&format!("{prefix}.layers.{i}"), weight, bias, fan_in, read)?;
    }
    Ok(())
}

/// The actor: a ReLU trunk, then a mean head and a `log σ` head, computed as one layer
/// (the last layer's outputs are the `action_dim` means, then the `action_dim` raw `log σ`).
#[derive(Clone, Debug, PartialEq)]
pub struct Actor {
    /// `obs → hidden… → 2·action`, ReLU after every hidden layer.
    pub net: DenseMlp,
    action_dim: usize,
}

/// What one pass of the actor leaves for the loss and its backward pass, reused between
/// steps (`[rows, action]` each unless noted).
#[derive(Clone, Debug, Default)]
pub struct ActorPass {
    /// The network's intermediates.
    pub tape: Tape,
    rows: usize,
    /// The pre-squash sample `x = μ + σ ε`.
    x: Vec<f32>,
    /// `tanh(x)`.
    y: Vec<f32>,
    /// `σ`.
    std: Vec<f32>,
    /// `tanh` of the raw `log σ` head.
    log_std_tanh: Vec<f32>,
    /// The noise `ε`.
    eps: Vec<f32>,
    /// The squashed, scaled action `tanh(x) · scale + bias`.
    pub action: Vec<f32>,
    /// `log π(action | obs)` with the tanh correction, `[rows]`.
    pub log_prob: Vec<f32>,
    /// The deterministic action `tanh(μ) · scale + bias`.
    pub mean_action: Vec<f32>,
    /// The gradient in the network's output, for [`Actor::backward`].
    grad_output: Vec<f32>,
}

impl Actor {
    /// An actor for `obs_dim → action_dim` with hidden widths `hidden` (at least one),
    /// initialised as PyTorch's `nn.Linear`: the trunk's layers, then the mean head, then
    /// the `log σ` head, each drawn weights-then-bias from `rng`.
    pub fn new<R: Rng + ?Sized>(
        obs_dim: usize,
        action_dim: usize,
        hidden: &[usize],
        rng: &mut R,
    ) -> Self {
        let width = hidden.last().copied().unwrap_or(obs_dim);
        let trunk = DenseMlp::init(
            &MlpConfig::new(obs_dim, &hidden[..hidden.len().saturating_sub(1)], width),
            rng,
        );
        let head = MlpConfig::new(width, &[], action_dim);
        let (mean, log_std) = (DenseMlp::init(&head, rng), DenseMlp::init(&head, rng));
        let mut sizes = trunk.sizes().to_vec();
        sizes.push(2 * action_dim);
        let mut net = DenseMlp::zeros(sizes);
        let trunk_len = trunk.params().len();
        net.params_mut()[..trunk_len].copy_from_slice(trunk.params());
        let last = net.layers() - 1;
        let (weight, bias) = net.layer_mut(last);
        for (k, head) in [&mean, &log_std].into_iter().enumerate() {
            let (w, b) = head.layer(0);
            let cols = k * action_dim..(k + 1) * action_dim;
            let pytorch = to_pytorch(w, width, action_dim, 0..action_dim);
            from_pytorch(&pytorch, weight, width, 2 * action_dim, cols.clone());
            bias[cols].copy_from_slice(b);
        }
        Self { net, action_dim }
    }

    /// The action dimensions.
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// Samples `tanh(μ + σ ε)` scaled to the action box for `obs` (`[rows, obs]`) and the
    /// standard-normal noise `eps` (`[rows, action]`), into `pass`; `scale` and `bias` are
    /// the box's half-widths and centres.
    ///
    /// The log-probability follows PyTorch's `Normal.log_prob` of the pre-squash sample,
    /// `-(x-μ)²/(2σ²) - log σ - log √(2π)`, less `log(scale (1 - tanh²) + 1e-6)` (CleanRL).
    pub fn sample(
        &self,
        obs: &[f32],
        rows: usize,
        eps: &[f32],
        scale: &[f32],
        bias: &[f32],
        pass: &mut ActorPass,
    ) {
        let a = self.action_dim;
        assert_eq!(eps.len(), rows * a, "actor: noise size");
        let out = self.net.forward(obs, rows, &mut pass.tape);
        pass.rows = rows;
        for v in [
            &mut pass.x,
            &mut pass.y,
            &mut pass.std,
            &mut pass.log_std_tanh,
            &mut pass.action,
            &mut pass.mean_action,
        ] {
            v.resize(rows * a, 0.0);
        }
        pass.eps.clear();
        pass.eps.extend_from_slice(eps);
        pass.log_prob.resize(rows, 0.0);
        let half_range = 0.5 * (LOG_STD_MAX - LOG_STD_MIN);
        for r in 0..rows {
            let (mean, raw) = out[r * 2 * a..(r + 1) * 2 * a].split_at(a);
            let mut log_prob = 0.0;
            for j in 0..a {
                let k = r * a + j;
                let l = tanh(raw[j]);
                let log_std = (l + 1.0) * half_range + LOG_STD_MIN;
                let std = exp(log_std);
                let x = mean[j] + std * eps[k];
                let y = tanh(x);
                let d = x - mean[j];
                // log σ where PyTorch takes `scale.log()` of σ = exp(log σ): the same to
                // an ulp, and one logarithm fewer.
                let normal = -(d * d) / (2.0 * (std * std)) - log_std - LOG_SQRT_2PI;
                let correction = (scale[j] * (1.0 - y * y) + 1e-6).ln();
                log_prob += normal - correction;
                pass.x[k] = x;
                pass.y[k] = y;
                pass.std[k] = std;
                pass.log_std_tanh[k] = l;
                pass.action[k] = y * scale[j] + bias[j];
                pass.mean_action[k] = tanh(mean[j]) * scale[j] + bias[j];
            }
            pass.log_prob[r] = log_prob;
        }
    }

    /// The backward pass of the last [`Actor::sample`] on `obs` for a loss whose gradient
    /// in the actions is `grad_action` (`[rows, action]`) and in each row's `log π` is
    /// `grad_log_prob`; writes the parameters' gradients into `grads` (the layout of
    /// `self.net.params()`).
    pub fn backward(
        &self,
        obs: &[f32],
        grad_action: &[f32],
        grad_log_prob: f32,
        scale: &[f32],
        pass: &mut ActorPass,
        grads: &mut [f32],
    ) {
        let (a, rows) = (self.action_dim, pass.rows);
        let c = grad_log_prob;
        let half_range = 0.5 * (LOG_STD_MAX - LOG_STD_MIN);
        pass.grad_output.resize(rows * 2 * a, 0.0);
        let out = pass.tape.output();
        for r in 0..rows {
            let mean = &out[r * 2 * a..r * 2 * a + a];
            let (g_mean, g_raw) = pass.grad_output[r * 2 * a..(r + 1) * 2 * a].split_at_mut(a);
            for j in 0..a {
                let k = r * a + j;
                let (x, y, std, l) = (pass.x[k], pass.y[k], pass.std[k], pass.log_std_tanh[k]);
                let one_minus_y2 = 1.0 - y * y;
                let inner = scale[j] * one_minus_y2 + 1e-6;
                // ∂/∂x of the action and of −log(scale (1 − y²) + 1e-6), through y = tanh x.
                let mut g_x = grad_action[k] * scale[j] * one_minus_y2
                    + c * (2.0 * y * scale[j] / inner) * one_minus_y2;
                // The Gaussian term −(x − μ)²/(2σ²) − log σ, in x, μ and σ.
                let d = x - mean[j];
                let var = std * std;
                g_x += c * (-d / var);
                let g_mu = g_x + c * (d / var);
                let g_std = g_x * pass.eps[k] + c * (d * d / (var * std) - 1.0 / std);
                g_mean[j] = g_mu;
                g_raw[j] = g_std * std * half_range * (1.0 - l * l);
            }
        }
        let grad_output = std::mem::take(&mut pass.grad_output);
        self.net
            .backward(obs, &mut pass.tape, &grad_output, Some(grads), None);
        pass.grad_output = grad_output;
    }

    /// The parameters (or a vector in their layout, such as their gradients) by PyTorch's
    /// names: `trunk.layers.i.*`, `mean.layers.0.*`, `log_std.layers.0.*`.
    pub fn named(&self, flat: &[f32]) -> Vec<NamedTensor> {
        let last = self.net.layers() - 1;
        let mut out = named_layers(&self.net, flat, "trunk", last);
        let (fan_in, a) = (self.net.sizes()[last], self.action_dim);
        let (w, b) = self.net.layer_of(flat, last);
        for (k, head) in ["mean", "log_std"].into_iter().enumerate() {
            let cols = k * a..(k + 1) * a;
            out.push(NamedTensor {
                name: format!("{head}.layers.0.weight"),
                shape: vec![a, fan_in],
                values: to_pytorch(w, fan_in, 2 * a, cols.clone()),
            });
            out.push(NamedTensor {
                name: format!("{head}.layers.0.bias"),
                shape: vec![a],
                values: b[cols].to_vec(),
            });
        }
        out
    }

    /// Sets the parameters from the arrays `read` gives for the names of [`Actor::named`].
    pub fn set_named(&mut self, read: &mut ReadNamed<'_>) -> Result<()> {
        let mut net = self.net.clone();
        let last = net.layers() - 1;
        set_named_layers(&mut net, "trunk", last, read)?;
        let (fan_in, a) = (net.sizes()[last], self.action_dim);
        let (weight, bias) = net.layer_mut(last);
        for (k, head) in ["mean", "log_std"].into_iter().enumerate() {
            let cols = k * a..(k + 1) * a;
            let w = read(&format!("{head}.layers.0.weight"), &[a, fan_in])?;
            let b = read(&format!("{head}.layers.0.bias"), &[a])?;
            from_pytorch(&w, weight, fan_in, 2 * a, cols.clone());
            bias[cols].copy_from_slice(&b);
        }
        self.net = net;
        Ok(())
    }
}

/// Two critics `Q(s, a)` on `[obs, action]` inputs, each with its own optimizer state (the
/// same as CleanRL's one optimizer over both: Adam's state is per parameter).
#[derive(Clone, Debug, PartialEq)]
pub struct TwinCritic {
    /// The two critics, `[obs, action] → hidden… → 1`.
    pub q: [DenseMlp; 2],
}

impl TwinCritic {
    /// Twin critics for `obs_dim + action_dim → hidden → 1`, the first drawn first.
    pub fn new<R: Rng + ?Sized>(
        obs_dim: usize,
        action_dim: usize,
        hidden: &[usize],
        rng: &mut R,
    ) -> Self {
        let config = MlpConfig::new(obs_dim + action_dim, hidden, 1);
        let q1 = DenseMlp::init(&config, rng);
        let q2 = DenseMlp::init(&config, rng);
        Self { q: [q1, q2] }
    }

    /// Polyak averaging towards `online`: `θ' ← τ θ + (1 - τ) θ'`.
    pub fn polyak_from(&mut self, online: &TwinCritic, tau: f32) {
        for (t, o) in self.q.iter_mut().zip(&online.q) {
            t.polyak_from(o, tau);
        }
    }

    /// The two critics' parameters (or vectors in their layouts) by PyTorch's names:
    /// `q1.layers.i.*`, `q2.layers.i.*`.
    pub fn named(&self, flats: [&[f32]; 2]) -> Vec<NamedTensor> {
        let mut out = Vec::new();
        for (k, (net, flat)) in self.q.iter().zip(flats).enumerate() {
            out.extend(named_layers(
                net,
                flat,
                &format!("q{}", k + 1),
                net.layers(),
            ));
        }
        out
    }

    /// Sets the parameters from the arrays `read` gives for the names of
    /// [`TwinCritic::named`].
    pub fn set_named(&mut self, read: &mut ReadNamed<'_>) -> Result<()> {
        let mut q = self.q.clone();
        for (k, net) in q.iter_mut().enumerate() {
            let layers = net.layers();
            set_named_layers(net, &format!("q{}", k + 1), layers, read)?;
        }
        self.q = q;
        Ok(())
    }
}
