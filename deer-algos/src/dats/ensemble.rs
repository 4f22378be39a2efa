//! DATS's dynamics model: PETS's probabilistic ensemble (Chua et al. 2018, "Deep
//! Reinforcement Learning in a Handful of Trials"), as DATS configures it
//! (`baimingc/dambrl`: `dmbrl/modeling/models/BNN.py`, `dmbrl/modeling/layers/FC.py`,
//! `dmbrl/config/gym_*.py`), on deer-nn's fast path.
//!
//! Each of the `members` networks maps the standardised input `x = (s ⊕ a − μ) / σ` to a
//! mean and a raw log-variance of the target `y` (`next state − state`, and the reward when
//! the reward is learned), through hidden layers with swish. The log-variance is bounded
//! softly by two learnable vectors shared by all members:
//!
//! ```text
//! lv = max_lv − softplus(max_lv − raw)
//! lv = min_lv + softplus(lv − min_lv)
//! ```
//!
//! The training loss of one minibatch (one bootstrap batch per member) is PETS's:
//!
//! ```text
//! L = Σ_k mean_{b,d} [(μ_k − y)² e^{−lv_k} + lv_k]          (no ½, no log 2π)
//!   + Σ_k Σ_l decay_l · ½ ‖W_{k,l}‖²                          (weights only)
//!   + penalty · (Σ max_lv − Σ min_lv)
//! ```
//!
//! and one Adam step on everything. [`ProbabilisticEnsemble::loss_and_gradients`] derives
//! the gradients by hand; `deer-algos/tests/dats_vs_pytorch.rs` checks them against
//! PyTorch's autograd (`scripts/dats_reference.py`).

use deer_core::tensor_file::TensorFile;
use deer_core::{Error, Result, bounds};
use deer_nn::weights::{NamedTensor, from_pytorch, to_pytorch};
use deer_nn::{AdamSettings, DenseMlp, HiddenActivation, SliceAdam, Tape};
use rand::Rng;
use rand::seq::SliceRandom;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// The `[agent.model]` table of `dats`: the ensemble and its training. The defaults are
/// DATS's (`dmbrl/config/gym_pendulum.py`, `gym_cheetah.py`, …: the same in every env
/// it ran) and PETS's `BNN.py`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnsembleSpec {
    /// Networks in the ensemble (`default.py`: `num_nets = 5` for the "PE" model).
    pub members: usize,
    /// Hidden widths, each followed by swish (the `gym_*` configs: four `FC(200,
    /// activation="swish")`).
    pub hidden: Vec<usize>,
    /// Weight decay of each layer, hidden layers then the output (the `gym_*` configs:
    /// 2.5e-5, 5e-5, 7.5e-5, 7.5e-5, 1e-4), as `decay · ½‖W‖²` on the weights, not the
    /// biases (`FC.py`: `tf.nn.l2_loss`).
    pub weight_decays: Vec<f64>,
    /// The soft upper bound's initial value (`BNN.py`: `max_logvar` starts at 0.5).
    pub max_logvar: f32,
    /// The soft lower bound's initial value (`BNN.py`: `min_logvar` starts at −10).
    pub min_logvar: f32,
    /// The factor of `Σ max_lv − Σ min_lv` in the loss (`BNN.py`: 0.01).
    pub logvar_bound_penalty: f64,
    /// Adam's learning rate (the `gym_*` configs: 1e-3).
    pub learning_rate: f64,
    /// Adam's β₁, β₂, ε (TensorFlow's defaults, 0.9, 0.999, 1e-8, as PyTorch's).
    pub adam: AdamSettings,
    /// Passes over the data at each retraining (the `gym_*` configs: `epochs = 5`).
    pub epochs: usize,
    /// Minibatch rows per member (`BNN.train`'s default: 32).
    pub batch_size: usize,
}

impl Default for EnsembleSpec {
    fn default() -> Self {
        Self {
            members: 5,
            hidden: vec![200; 4],
            weight_decays: vec![2.5e-5, 5e-5, 7.5e-5, 7.5e-5, 1e-4],
            max_logvar: 0.5,
            min_logvar: -10.0,
            logvar_bound_penalty: 0.01,
            learning_rate: 1e-3,
            adam: AdamSettings {
                beta1: 0.9,
                beta2: 0.999,
                eps: 1e-8,
            },
            epochs: 5,
            batch_size: 32,
        }
    }
}

impl EnsembleSpec {
    /// Checks the fields.
    ///
    /// # Errors
    /// A spec error naming the field.
    pub fn validate(&self) -> Result<()> {
        let field = |name: &str| format!("dats: model.{name}");
        bounds::size(&field("members"), self.members, 1, 64)?;
        bounds::widths(&field("hidden"), &self.hidden)?;
        if self.weight_decays.len() != self.hidden.len() + 1 {
            return Err(Error::spec(format!(
                "dats: model.weight_decays has {} values; it needs one per layer, {} (the {} \
                 hidden layers and the output)",
                self.weight_decays.len(),
                self.hidden.len() + 1,
                self.hidden.len()
            )));
        }
        for (i, &decay) in self.weight_decays.iter().enumerate() {
            bounds::real(
                &field(&format!("weight_decays[{i}]")),
                decay,
                std::ops::Bound::Included(0.0),
                std::ops::Bound::Included(1.0),
            )?;
        }
        for (name, v) in [
            ("max_logvar", self.max_logvar),
            ("min_logvar", self.min_logvar),
        ] {
            bounds::real(
                &field(name),
                f64::from(v),
                std::ops::Bound::Included(-30.0),
                std::ops::Bound::Included(30.0),
            )?;
        }
        if self.min_logvar >= self.max_logvar {
            return Err(Error::spec(format!(
                "dats: model.min_logvar = {} must be below model.max_logvar = {}",
                self.min_logvar, self.max_logvar
            )));
        }
        bounds::real(
            &field("logvar_bound_penalty"),
            self.logvar_bound_penalty,
            std::ops::Bound::Included(0.0),
            std::ops::Bound::Included(1e3),
        )?;
        bounds::learning_rate(&field("learning_rate"), self.learning_rate)?;
        self.adam.validate("dats: model.adam")?;
        bounds::size(&field("epochs"), self.epochs, 1, 10_000)?;
        bounds::size(&field("batch_size"), self.batch_size, 1, bounds::MAX_BATCH)?;
        Ok(())
    }

    /// Parameters of the whole ensemble (its members and the two bounds).
    pub fn parameter_count(&self, input: usize, output: usize) -> usize {
        let sizes = self.sizes(input, output);
        let member: usize = sizes.windows(2).map(|w| (w[0] + 1) * w[1]).sum();
        self.members * member + 2 * output
    }

    fn sizes(&self, input: usize, output: usize) -> Vec<usize> {
        let mut sizes = vec![input];
        sizes.extend(&self.hidden);
        sizes.push(2 * output);
        sizes
    }
}

/// `ln(1 + e^x)`, without overflow.
fn softplus(x: f32) -> f32 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

/// `1 / (1 + e^{−x})`, as [`softplus`]'s derivative.
fn logistic(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// A draw from the standard normal truncated to `[−2, 2]` (TensorFlow's
/// `truncated_normal`: redrawn outside two standard deviations).
pub fn truncated_standard_normal<R: Rng + ?Sized>(rng: &mut R) -> f32 {
    loop {
        let z: f32 = StandardNormal.sample(rng);
        if z.abs() <= 2.0 {
            return z;
        }
    }
}

/// The ensemble: its members, the shared log-variance bounds and the input statistics.
#[derive(Clone, Debug, PartialEq)]
pub struct ProbabilisticEnsemble {
    members: Vec<DenseMlp>,
    /// `max_lv` (`output` values) then `min_lv` (`output` values).
    bounds: Vec<f32>,
    input_mean: Vec<f32>,
    input_std: Vec<f32>,
    input: usize,
    output: usize,
}

/// One member's minibatch: its standardised inputs and its targets, `rows` of each.
#[derive(Clone, Copy, Debug)]
pub struct MemberBatch<'a> {
    /// `[rows, input]`, standardised.
    pub inputs: &'a [f32],
    /// `[rows, output]`.
    pub targets: &'a [f32],
    /// Rows.
    pub rows: usize,
}

/// The gradients of [`ProbabilisticEnsemble::loss_and_gradients`], in the layout of the
/// members' parameters and of the bounds.
#[derive(Clone, Debug, Default)]
pub struct EnsembleGradients {
    /// One flat vector per member ([`DenseMlp::params`]'s layout).
    pub members: Vec<Vec<f32>>,
    /// `max_lv` then `min_lv`.
    pub bounds: Vec<f32>,
}

/// The parts of one minibatch's loss.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EnsembleLoss {
    /// The whole loss.
    pub total: f64,
    /// `Σ_k mean (μ_k − y)² e^{−lv_k}`.
    pub weighted_mse: f64,
    /// `Σ_k mean lv_k`.
    pub logvar: f64,
}

impl ProbabilisticEnsemble {
    /// A fresh ensemble for inputs of `input` values and targets of `output`: weights drawn
    /// from the normal truncated at two standard deviations, `std = 1 / (2 √fan_in)`,
    /// biases 0 (PETS's `FC.py`); bounds at the spec's initial values; the input
    /// statistics 0 and 1 until [`ProbabilisticEnsemble::fit_inputs`].
    pub fn init<R: Rng + ?Sized>(
        spec: &EnsembleSpec,
        input: usize,
        output: usize,
        rng: &mut R,
    ) -> Self {
        let sizes = spec.sizes(input, output);
        let members = (0..spec.members)
            .map(|_| {
                let mut net =
                    DenseMlp::zeros(sizes.clone()).with_activation(HiddenActivation::Swish);
                for (layer, &fan_in) in sizes.iter().enumerate().take(net.layers()) {
                    let std = 1.0 / (2.0 * (fan_in as f32).sqrt());
                    let (weight, _bias) = net.layer_mut(layer);
                    for w in weight {
                        *w = std * truncated_standard_normal(rng);
                    }
                }
                net
            })
            .collect();
        let mut bounds = vec![spec.max_logvar; output];
        bounds.extend(std::iter::repeat_n(spec.min_logvar, output));
        Self {
            members,
            bounds,
            input_mean: vec![0.0; input],
            input_std: vec![1.0; input],
            input,
            output,
        }
    }

    /// The members.
    pub fn members(&self) -> &[DenseMlp] {
        &self.members
    }

    /// Input values per row.
    pub fn input_size(&self) -> usize {
        self.input
    }

    /// Target values per row.
    pub fn output_size(&self) -> usize {
        self.output
    }

    /// Sets the input statistics to the mean and the population standard deviation of
    /// each column of `inputs` (`[rows, input]`), a deviation below 1e-12 counting as 1
    /// (PETS's `TensorStandardScaler.fit`, refit before each retraining).
    pub fn fit_inputs(&mut self, inputs: &[f32], rows: usize) {
        let d = self.input;
        let mut mean = vec![0.0_f64; d];
        for row in inputs.chunks_exact(d).take(rows) {
            for (m, &x) in mean.iter_mut().zip(row) {
                *m += f64::from(x);
            }
        }
        let n = rows.max(1) as f64;
        mean.iter_mut().for_each(|m| *m /= n);
        let mut var = vec![0.0_f64; d];
        for row in inputs.chunks_exact(d).take(rows) {
            for ((v, &x), m) in var.iter_mut().zip(row).zip(&mean) {
                *v += (f64::from(x) - m).powi(2);
            }
        }
        self.input_mean = mean.iter().map(|&m| m as f32).collect();
        self.input_std = var
            .iter()
            .map(|&v| {
                let std = (v / n).sqrt();
                if std < 1e-12 { 1.0 } else { std as f32 }
            })
            .collect();
    }

    /// Standardises `rows` (`[n, input]`) in place with the fitted statistics.
    pub fn standardise(&self, rows: &mut [f32]) {
        for row in rows.chunks_exact_mut(self.input) {
            for ((x, m), s) in row.iter_mut().zip(&self.input_mean).zip(&self.input_std) {
                *x = (*x - m) / s;
            }
        }
    }

    /// Member `k`'s outputs on standardised `inputs` (`rows` of them): `[rows, 2·output]`,
    /// the means then the raw log-variances of each row, left in `tape` (for inference:
    /// no backward pass follows).
    pub fn forward<'t>(
        &self,
        k: usize,
        inputs: &[f32],
        rows: usize,
        tape: &'t mut Tape,
    ) -> &'t [f32] {
        self.members[k].infer(inputs, rows, tape)
    }

    /// The bounded log-variance of a raw output `raw` of target dimension `d`.
    pub fn bounded_logvar(&self, raw: f32, d: usize) -> f32 {
        let (max, min) = (self.bounds[d], self.bounds[self.output + d]);
        let upper = max - softplus(max - raw);
        min + softplus(upper - min)
    }

    /// The loss of one minibatch, member `k` on `batches[k]`, and its gradients into
    /// `grads` (resized as needed); `tapes` holds one tape per member.
    ///
    /// # Errors
    /// If `batches` or `tapes` do not hold one entry per member, or a batch's shapes do not
    /// match the ensemble.
    pub fn loss_and_gradients(
        &self,
        spec: &EnsembleSpec,
        batches: &[MemberBatch<'_>],
        tapes: &mut [Tape],
        grads: &mut EnsembleGradients,
    ) -> Result<EnsembleLoss> {
        let (members, out) = (self.members.len(), self.output);
        if batches.len() != members || tapes.len() != members {
            return Err(Error::Other(format!(
                "dats: {} batches and {} tapes for {members} ensemble members",
                batches.len(),
                tapes.len()
            )));
        }
        grads.members.resize_with(members, Vec::new);
        grads.bounds.clear();
        grads.bounds.resize(2 * out, 0.0);
        let mut loss = EnsembleLoss::default();
        let mut upstream = Vec::new();
        for (k, batch) in batches.iter().enumerate() {
            let rows = batch.rows;
            if batch.inputs.len() != rows * self.input || batch.targets.len() != rows * out {
                return Err(Error::Other(format!(
                    "dats: member {k}'s batch has {} inputs and {} targets for {rows} rows \
                     of {} and {out}",
                    batch.inputs.len(),
                    batch.targets.len(),
                    self.input
                )));
            }
            let raw = self.members[k].forward(batch.inputs, rows, &mut tapes[k]);
            let scale = 1.0 / (rows * out).max(1) as f32;
            upstream.clear();
            upstream.resize(rows * 2 * out, 0.0);
            let (mut mse, mut logvar) = (0.0_f64, 0.0_f64);
            for ((row, target), up) in raw
                .chunks_exact(2 * out)
                .zip(batch.targets.chunks_exact(out))
                .zip(upstream.chunks_exact_mut(2 * out))
            {
                for d in 0..out {
                    let (max, min) = (self.bounds[d], self.bounds[out + d]);
                    let u = max - row[out + d];
                    let upper = max - softplus(u);
                    let v = upper - min;
                    let lv = min + softplus(v);
                    let inv_var = (-lv).exp();
                    let diff = row[d] - target[d];
                    mse += f64::from(diff * diff * inv_var);
                    logvar += f64::from(lv);
                    let g_lv = scale * (1.0 - diff * diff * inv_var);
                    let (sv, su) = (logistic(v), logistic(u));
                    up[d] = scale * 2.0 * diff * inv_var;
                    up[out + d] = g_lv * sv * su;
                    grads.bounds[d] += g_lv * sv * (1.0 - su);
                    grads.bounds[out + d] += g_lv * (1.0 - sv);
                }
            }
            loss.weighted_mse += mse * f64::from(scale);
            loss.logvar += logvar * f64::from(scale);
            let net = &self.members[k];
            let g = &mut grads.members[k];
            g.resize(net.params().len(), 0.0);
            net.backward(batch.inputs, &mut tapes[k], &upstream, Some(g), None);
            // The weight decays: decay · ½‖W‖², weights only.
            let mut decay = 0.0_f64;
            for (layer, &wd) in spec.weight_decays.iter().enumerate() {
                let (w, _) = net.layer(layer);
                let (gw_layer, _) = net.layer_of_mut(g, layer);
                let wd32 = wd as f32;
                for (gw, &x) in gw_layer.iter_mut().zip(w) {
                    *gw += wd32 * x;
                    decay += 0.5 * wd * f64::from(x) * f64::from(x);
                }
            }
            loss.total += decay;
        }
        let penalty = spec.logvar_bound_penalty as f32;
        let mut bound_penalty = 0.0_f64;
        for d in 0..out {
            grads.bounds[d] += penalty;
            grads.bounds[out + d] -= penalty;
            bound_penalty += f64::from(self.bounds[d]) - f64::from(self.bounds[out + d]);
        }
        loss.total += loss.weighted_mse + loss.logvar + spec.logvar_bound_penalty * bound_penalty;
        Ok(loss)
    }

    /// Applies one Adam step per member and one on the bounds.
    pub fn apply(
        &mut self,
        grads: &EnsembleGradients,
        optim: &mut EnsembleOptimizer,
        spec: &EnsembleSpec,
    ) {
        for ((net, g), adam) in self
            .members
            .iter_mut()
            .zip(&grads.members)
            .zip(&mut optim.members)
        {
            adam.step(net.params_mut(), g, spec.learning_rate, &spec.adam);
        }
        optim.bounds.step(
            &mut self.bounds,
            &grads.bounds,
            spec.learning_rate,
            &spec.adam,
        );
    }

    /// Every parameter and statistic as named arrays in PyTorch's layout:
    /// `members.{k}.layers.{i}.weight` (`[out, in]`) and `.bias`, `max_logvar`,
    /// `min_logvar`, `input_mean`, `input_std`.
    pub fn named(&self) -> Vec<NamedTensor> {
        let mut named = Vec::new();
        for (k, net) in self.members.iter().enumerate() {
            for i in 0..net.layers() {
                let (fan_in, fan_out) = (net.sizes()[i], net.sizes()[i + 1]);
                let (w, b) = net.layer(i);
                let prefix = format!("members.{k}.layers.{i}");
                named.push(NamedTensor {
                    name: format!("{prefix}.weight"),
                    shape: vec![fan_out, fan_in],
                    values: to_pytorch(w, fan_in, fan_out, 0..fan_out),
                });
                named.push(NamedTensor {
                    name: format!("{prefix}.bias"),
                    shape: vec![fan_out],
                    values: b.to_vec(),
                });
            }
        }
        let out = self.output;
        for (name, values) in [
            ("max_logvar", &self.bounds[..out]),
            ("min_logvar", &self.bounds[out..]),
            ("input_mean", &self.input_mean[..]),
            ("input_std", &self.input_std[..]),
        ] {
            named.push(NamedTensor {
                name: name.into(),
                shape: vec![values.len()],
                values: values.to_vec(),
            });
        }
        named
    }

    /// Sets everything from named arrays in [`ProbabilisticEnsemble::named`]'s layout
    /// (every value finite); on an error nothing is changed.
    ///
    /// # Errors
    /// If an array is missing, of another shape, or not finite.
    pub fn set_named(&mut self, file: &TensorFile) -> Result<()> {
        let mut next = self.clone();
        for (k, net) in next.members.iter_mut().enumerate() {
            for i in 0..net.layers() {
                let (fan_in, fan_out) = (net.sizes()[i], net.sizes()[i + 1]);
                let prefix = format!("members.{k}.layers.{i}");
                let w = file.finite_f32s(&format!("{prefix}.weight"), &[fan_out, fan_in])?;
                let b = file.finite_f32s(&format!("{prefix}.bias"), &[fan_out])?;
                let (dw, db) = net.layer_mut(i);
                from_pytorch(&w, dw, fan_in, fan_out, 0..fan_out);
                db.copy_from_slice(&b);
            }
        }
        let out = self.output;
        let max = file.finite_f32s("max_logvar", &[out])?;
        let min = file.finite_f32s("min_logvar", &[out])?;
        next.bounds = [max, min].concat();
        next.input_mean = file.finite_f32s("input_mean", &[self.input])?;
        next.input_std = file.finite_f32s("input_std", &[self.input])?;
        if next.input_std.iter().any(|&s| s <= 0.0) {
            return Err(file.corrupt("input_std holds a value that is not positive"));
        }
        *self = next;
        Ok(())
    }

    /// Whether every parameter and statistic is finite.
    pub fn is_finite(&self) -> bool {
        self.members
            .iter()
            .flat_map(|n| n.params())
            .chain(&self.bounds)
            .chain(&self.input_mean)
            .chain(&self.input_std)
            .all(|v| v.is_finite())
    }
}

/// Adam's state for the ensemble: one per member, one for the bounds.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EnsembleOptimizer {
    /// Per member.
    pub members: Vec<SliceAdam>,
    /// For `max_lv` then `min_lv`.
    pub bounds: SliceAdam,
}

impl EnsembleOptimizer {
    /// Fresh moments for `ensemble`.
    pub fn new(ensemble: &ProbabilisticEnsemble) -> Self {
        Self {
            members: ensemble
                .members
                .iter()
                .map(|n| SliceAdam::new(n.params().len()))
                .collect(),
            bounds: SliceAdam::new(ensemble.bounds.len()),
        }
    }
}

/// The training data's rows in PETS's order: per member, the indices of a bootstrap
/// sample of `rows` rows (drawn with replacement), reshuffled before every epoch.
pub fn bootstrap<R: Rng + ?Sized>(members: usize, rows: usize, rng: &mut R) -> Vec<Vec<usize>> {
    (0..members)
        .map(|_| (0..rows).map(|_| rng.random_range(0..rows)).collect())
        .collect()
}

/// Reshuffles each member's indices (PETS's `shuffle_rows`, after every epoch).
pub fn shuffle_rows<R: Rng + ?Sized>(indices: &mut [Vec<usize>], rng: &mut R) {
    for row in indices {
        row.shuffle(rng);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use deer_nn::noise::seeded;

    fn small() -> EnsembleSpec {
        EnsembleSpec {
            members: 2,
            hidden: vec![5, 4],
            weight_decays: vec![0.1, 0.2, 0.3],
            ..EnsembleSpec::default()
        }
    }

    #[test]
    fn gradients_match_central_differences() {
        let spec = small();
        let mut rng = seeded(4);
        let mut ens = ProbabilisticEnsemble::init(&spec, 3, 2, &mut rng);
        // Bounds close to the outputs, so both softplus branches matter.
        ens.bounds = vec![0.3, -0.2, -1.0, -1.5];
        let rows = 4;
        let inputs: Vec<Vec<f32>> = (0..2)
            .map(|k| {
                (0..rows * 3)
                    .map(|i| ((i + k) as f32 * 0.7).sin())
                    .collect()
            })
            .collect();
        let targets: Vec<Vec<f32>> = (0..2)
            .map(|k| {
                (0..rows * 2)
                    .map(|i| ((i * k) as f32 * 0.3).cos())
                    .collect()
            })
            .collect();
        let batches: Vec<MemberBatch<'_>> = (0..2)
            .map(|k| MemberBatch {
                inputs: &inputs[k],
                targets: &targets[k],
                rows,
            })
            .collect();
        let mut tapes = vec![Tape::default(), Tape::default()];
        let mut grads = EnsembleGradients::default();
        ens.loss_and_gradients(&spec, &batches, &mut tapes, &mut grads)
            .unwrap();
        let loss = |e: &ProbabilisticEnsemble| {
            let mut tapes = vec![Tape::default(), Tape::default()];
            e.loss_and_gradients(
                &spec,
                &batches,
                &mut tapes,
                &mut EnsembleGradients::default(),
            )
            .unwrap()
            .total
        };
        let h = 1e-2;
        for k in 0..2 {
            for p in (0..ens.members[k].params().len()).step_by(3) {
                let (mut a, mut b) = (ens.clone(), ens.clone());
                a.members[k].params_mut()[p] += h;
                b.members[k].params_mut()[p] -= h;
                let numeric = (loss(&a) - loss(&b)) / f64::from(2.0 * h);
                let got = f64::from(grads.members[k][p]);
                assert!(
                    (numeric - got).abs() < 2e-3,
                    "member {k} param {p}: {numeric} vs {got}"
                );
            }
        }
        for p in 0..4 {
            let (mut a, mut b) = (ens.clone(), ens.clone());
            a.bounds[p] += h;
            b.bounds[p] -= h;
            let numeric = (loss(&a) - loss(&b)) / f64::from(2.0 * h);
            let got = f64::from(grads.bounds[p]);
            assert!(
                (numeric - got).abs() < 2e-3,
                "bound {p}: {numeric} vs {got}"
            );
        }
    }

    #[test]
    fn input_statistics_are_the_population_ones_with_a_floor() {
        let spec = small();
        let mut ens = ProbabilisticEnsemble::init(&spec, 3, 1, &mut seeded(1));
        ens.fit_inputs(&[1.0, 5.0, 2.0, 3.0, 5.0, 4.0], 2);
        assert_eq!(ens.input_mean, vec![2.0, 5.0, 3.0]);
        assert_eq!(ens.input_std, vec![1.0, 1.0, 1.0]);
        ens.fit_inputs(&[0.0, 0.0, 0.0, 4.0, 0.0, 2.0], 2);
        assert_eq!(ens.input_std, vec![2.0, 1.0, 1.0]);
        let mut row = vec![4.0, 1.0, 2.0];
        ens.standardise(&mut row);
        assert_eq!(row, vec![1.0, 1.0, 1.0]);
    }

    #[test]
    fn the_log_variance_stays_inside_its_bounds() {
        let spec = small();
        let ens = ProbabilisticEnsemble::init(&spec, 3, 2, &mut seeded(2));
        for raw in [-1e4_f32, -50.0, -10.0, 0.0, 0.5, 3.0, 1e4] {
            let lv = ens.bounded_logvar(raw, 0);
            // Soft bounds: above, by at most ln(1 + e^{min - max}) ≈ 2.8e-5.
            assert!((-10.0..=0.5 + 3e-5).contains(&lv), "{raw} -> {lv}");
        }
        assert!((ens.bounded_logvar(-3.0, 0) + 3.0).abs() < 0.1);
    }

    #[test]
    fn weights_start_within_two_standard_deviations() {
        let spec = EnsembleSpec::default();
        let ens = ProbabilisticEnsemble::init(&spec, 20, 18, &mut seeded(3));
        assert_eq!(ens.members().len(), 5);
        let (w, b) = ens.members()[0].layer(0);
        let std = 1.0 / (2.0 * 20f32.sqrt());
        assert!(w.iter().all(|x| x.abs() <= 2.0 * std));
        assert!(b.iter().all(|&x| x == 0.0));
        let var = w.iter().map(|x| x * x).sum::<f32>() / w.len() as f32;
        // A normal truncated at 2σ has variance 0.774 σ².
        assert!(
            (var / (std * std) - 0.774).abs() < 0.05,
            "{}",
            var / (std * std)
        );
        assert_eq!(
            spec.parameter_count(20, 18),
            5 * ((21 * 200) + 3 * (201 * 200) + 201 * 36) + 36
        );
    }
}
