//! A multi-layer perceptron for binary classification.
//!
//! One or two hidden layers (tanh or ReLU), a sigmoid output, binary
//! cross-entropy with L2 weight decay, trained by mini-batch Adam. Weights
//! start from a Glorot (tanh) or He (ReLU) uniform draw and batches are
//! shuffled each epoch, all from one `ChaCha8Rng` seeded by the caller, so
//! training is reproducible bit for bit. A mini-batch runs as one pass
//! with its rows as the inner loop, which vectorises, yet adds every sum
//! in the order a row-at-a-time pass would: the weights do not depend on
//! the processor's vector width.

use super::{bad_model, Samples};
use crate::error::{Error, Result};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The hidden layers' activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    /// Hyperbolic tangent.
    #[default]
    Tanh,
    /// Rectified linear unit.
    Relu,
}

/// MLP training settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MlpParams {
    /// Sizes of the hidden layers (one or two, each at least 1).
    pub hidden: Vec<usize>,
    /// Hidden activation.
    pub activation: Activation,
    /// Passes over the training data.
    pub epochs: usize,
    /// Adam step size.
    pub learning_rate: f64,
    /// L2 weight decay on the weights (not the biases).
    pub l2: f64,
    /// Rows per mini-batch.
    pub batch: usize,
    /// Networks trained from different seeds whose probabilities are
    /// averaged (1: a single network). Member 0 is the single network.
    #[serde(skip_serializing_if = "is_one")]
    pub ensemble: usize,
}

fn is_one(n: &usize) -> bool {
    *n == 1
}

impl Default for MlpParams {
    fn default() -> Self {
        MlpParams {
            hidden: vec![16],
            activation: Activation::Tanh,
            epochs: 60,
            learning_rate: 0.01,
            l2: 1e-4,
            batch: 32,
            ensemble: 1,
        }
    }
}

impl MlpParams {
    /// Checks the settings; the message names the field.
    pub fn validate(&self) -> Result<()> {
        let ctx = "mlp parameters";
        if self.hidden.is_empty() || self.hidden.len() > 2 || self.hidden.contains(&0) {
            return Err(Error::setting(
                ctx,
                format!(
                    "hidden = {:?}; give one or two hidden layer sizes, each at least 1",
                    self.hidden
                ),
            ));
        }
        if self.epochs == 0 || self.batch == 0 || self.ensemble == 0 {
            return Err(Error::setting(
                ctx,
                "epochs, batch and ensemble must be at least 1",
            ));
        }
        let bound = |k: &str, v: usize, hi: u64| {
            crate::limits::count(&format!("mlp.{k}"), v as u64, 1, hi)
                .map_err(|e| Error::setting(ctx, e.into_message()))
        };
        for &h in &self.hidden {
            bound("hidden", h, crate::limits::MLP_HIDDEN)?;
        }
        bound("epochs", self.epochs, crate::limits::MLP_EPOCHS)?;
        bound("ensemble", self.ensemble, crate::limits::MLP_ENSEMBLE)?;
        if !(self.learning_rate > 0.0 && self.learning_rate.is_finite()) {
            return Err(Error::setting(
                ctx,
                format!(
                    "learning_rate = {}; give a finite value > 0",
                    self.learning_rate
                ),
            ));
        }
        if !(self.l2 >= 0.0 && self.l2.is_finite()) {
            return Err(Error::setting(
                ctx,
                format!("l2 = {}; give a finite value >= 0", self.l2),
            ));
        }
        Ok(())
    }
}

/// One dense layer: `out = w * in + b`, `w` row-major `(outputs, inputs)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Layer {
    /// Inputs.
    pub inputs: usize,
    /// Outputs.
    pub outputs: usize,
    /// Weights, row-major `(outputs, inputs)`.
    pub w: Vec<f64>,
    /// Biases, one per output.
    pub b: Vec<f64>,
}

impl Layer {
    fn forward(&self, input: &[f64], out: &mut [f64]) {
        for (o, (row, b)) in out
            .iter_mut()
            .zip(self.w.chunks_exact(self.inputs).zip(&self.b))
        {
            *o = b + row.iter().zip(input).map(|(w, x)| w * x).sum::<f64>();
        }
    }
}

/// A trained perceptron.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mlp {
    /// Hidden activation.
    pub activation: Activation,
    /// The layers, input first; the last has one output (the logit).
    pub layers: Vec<Layer>,
}

fn sigmoid(z: f64) -> f64 {
    if z >= 0.0 {
        1.0 / (1.0 + (-z).exp())
    } else {
        let e = z.exp();
        e / (1.0 + e)
    }
}

/// Adam's state for one parameter vector.
struct Adam {
    m: Vec<f64>,
    v: Vec<f64>,
}

impl Adam {
    fn new(n: usize) -> Self {
        Adam {
            m: vec![0.0; n],
            v: vec![0.0; n],
        }
    }

    fn step(&mut self, p: &mut [f64], g: &[f64], lr: f64, t: i32) {
        const B1: f64 = 0.9;
        const B2: f64 = 0.999;
        const EPS: f64 = 1e-8;
        let c1 = 1.0 - B1.powi(t);
        let c2 = 1.0 - B2.powi(t);
        for i in 0..p.len() {
            self.m[i] = B1 * self.m[i] + (1.0 - B1) * g[i];
            self.v[i] = B2 * self.v[i] + (1.0 - B2) * g[i] * g[i];
            p[i] -= lr * (self.m[i] / c1) / ((self.v[i] / c2).sqrt() + EPS);
        }
    }
}

impl Mlp {
    /// Trains on `data` (both classes required, features finite).
    pub fn fit(data: &Samples, params: &MlpParams, seed: u64) -> Result<Mlp> {
        Self::fit_with(data, params, seed, Simd::detect())
    }

    fn fit_with(data: &Samples, params: &MlpParams, seed: u64, simd: Simd) -> Result<Mlp> {
        params.validate()?;
        data.validate_two_classes("mlp training")?;
        // No batch is longer than the data (however large `batch` is set).
        let cap = params.batch.min(data.rows());
        let mut work = Batch::new(&layer_sizes(data.dim, params), cap, simd);
        Self::descend(data, params, seed, |layers, batch, gw, gb| {
            work.pass(layers, params.activation, data, batch, gw, gb)
        })
    }

    /// Mini-batch Adam from a seeded start, with `gradients(layers, batch,
    /// gw, gb)` adding a batch's summed loss gradients to the zeroed `gw`
    /// and `gb`. `params` and `data` must be valid.
    fn descend(
        data: &Samples,
        params: &MlpParams,
        seed: u64,
        mut gradients: impl FnMut(&[Layer], &[usize], &mut [Vec<f64>], &mut [Vec<f64>]),
    ) -> Result<Mlp> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let sizes = layer_sizes(data.dim, params);
        let mut layers: Vec<Layer> = sizes
            .windows(2)
            .map(|s| {
                let (i, o) = (s[0], s[1]);
                let limit = match params.activation {
                    Activation::Tanh => (6.0 / (i + o) as f64).sqrt(),
                    Activation::Relu => (6.0 / i as f64).sqrt(),
                };
                Layer {
                    inputs: i,
                    outputs: o,
                    w: (0..i * o)
                        .map(|_| rng.random_range(-limit..limit))
                        .collect(),
                    b: vec![0.0; o],
                }
            })
            .collect();
        let mut adam_w: Vec<Adam> = layers.iter().map(|l| Adam::new(l.w.len())).collect();
        let mut adam_b: Vec<Adam> = layers.iter().map(|l| Adam::new(l.b.len())).collect();
        let mut gw: Vec<Vec<f64>> = layers.iter().map(|l| vec![0.0; l.w.len()]).collect();
        let mut gb: Vec<Vec<f64>> = layers.iter().map(|l| vec![0.0; l.b.len()]).collect();
        let mut order: Vec<usize> = (0..data.rows()).collect();
        let nl = layers.len();
        let mut t = 0i32;
        for _ in 0..params.epochs {
            order.shuffle(&mut rng);
            let mut batches = order.chunks(params.batch).peekable();
            while let Some(batch) = batches.next() {
                if let Some(next) = batches.peek() {
                    prefetch_rows(data, next);
                }
                gw.iter_mut().for_each(|g| g.fill(0.0));
                gb.iter_mut().for_each(|g| g.fill(0.0));
                gradients(&layers, batch, &mut gw, &mut gb);
                t = t.saturating_add(1);
                let inv = 1.0 / batch.len() as f64;
                for l in 0..nl {
                    for (g, w) in gw[l].iter_mut().zip(&layers[l].w) {
                        *g = *g * inv + params.l2 * w;
                    }
                    gb[l].iter_mut().for_each(|g| *g *= inv);
                    adam_w[l].step(&mut layers[l].w, &gw[l], params.learning_rate, t);
                    adam_b[l].step(&mut layers[l].b, &gb[l], params.learning_rate, t);
                }
            }
        }
        if layers
            .iter()
            .any(|l| l.w.iter().chain(&l.b).any(|v| !v.is_finite()))
        {
            return Err(Error::numerical(
                "mlp training",
                "the weights diverged to non-finite values; lower learning_rate or standardise the features",
            ));
        }
        Ok(Mlp {
            activation: params.activation,
            layers,
        })
    }

    /// Number of input features.
    pub fn dim(&self) -> usize {
        self.layers.first().map_or(0, |l| l.inputs)
    }

    /// Checks a loaded network against what [`fit`](Self::fit) makes of
    /// `dim` features and the hidden sizes `hidden`: the layers `dim ->
    /// hidden... -> 1`, each with `inputs x outputs` finite weights and
    /// `outputs` finite biases. The message starts with the field
    /// (`layers[1].w`, ...).
    pub fn check(&self, dim: usize, hidden: &[usize]) -> crate::Result<()> {
        let mut sizes = vec![dim];
        sizes.extend_from_slice(hidden);
        sizes.push(1);
        if self.layers.len() != sizes.len() - 1 {
            return Err(bad_model(format!(
                "layers: {} layers; {} hidden layer(s) of {hidden:?} and the output make {}",
                self.layers.len(),
                hidden.len(),
                sizes.len() - 1
            )));
        }
        for (k, (l, io)) in self.layers.iter().zip(sizes.windows(2)).enumerate() {
            if (l.inputs, l.outputs) != (io[0], io[1]) {
                return Err(bad_model(format!(
                    "layers[{k}]: {} inputs and {} outputs; expected {} and {} (the network is {sizes:?})",
                    l.inputs, l.outputs, io[0], io[1]
                )));
            }
            if l.w.len() != l.inputs * l.outputs {
                return Err(bad_model(format!(
                    "layers[{k}].w: {} weights; inputs x outputs = {} x {} = {}",
                    l.w.len(),
                    l.inputs,
                    l.outputs,
                    l.inputs * l.outputs
                )));
            }
            if l.b.len() != l.outputs {
                return Err(bad_model(format!(
                    "layers[{k}].b: {} biases for {} outputs",
                    l.b.len(),
                    l.outputs
                )));
            }
            for (name, v) in [("w", &l.w), ("b", &l.b)] {
                if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                    return Err(bad_model(format!(
                        "layers[{k}].{name}[{i}]: {} is not finite; weights must be finite",
                        v[i]
                    )));
                }
            }
        }
        Ok(())
    }

    /// The output logit for `row` (which must hold [`dim`](Self::dim) values).
    pub fn logit(&self, row: &[f64]) -> f64 {
        let mut cur = row.to_vec();
        let nl = self.layers.len();
        for (l, layer) in self.layers.iter().enumerate() {
            let mut next = vec![0.0; layer.outputs];
            layer.forward(&cur, &mut next);
            if l + 1 < nl {
                activate(self.activation, &mut next);
            }
            cur = next;
        }
        cur.first().copied().unwrap_or(0.0)
    }

    /// The sigmoid of the output: the network's estimate of P(class 1).
    pub fn predict_proba(&self, row: &[f64]) -> f64 {
        sigmoid(self.logit(row))
    }
}

/// One mini-batch's activations and errors, laid out so that the inner
/// loops run over the batch's rows (and vectorise) while every sum keeps
/// the order of a row-at-a-time pass: each row's dot products add their
/// terms input by input, and each gradient adds the rows in batch order,
/// so the weights come out bit for bit as they would one row at a time.
struct Batch {
    /// Per layer (input first), activations feature-major: `[unit * b + row]`.
    cols: Vec<Vec<f64>>,
    /// Per layer's input, activations row-major: `[row * units + unit]`.
    rows: Vec<Vec<f64>>,
    /// Per layer (index 0, the input, left empty), errors feature-major.
    deltas: Vec<Vec<f64>>,
    /// One sum per row.
    acc: Vec<f64>,
    /// The instructions [`pass`](Self::pass) runs on (only read on x86-64).
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    simd: Simd,
}

/// The instructions the batched pass is compiled for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Simd {
    /// The target's baseline.
    Baseline,
    /// AVX2, on an x86-64 processor that has it.
    #[cfg(target_arch = "x86_64")]
    Avx2,
}

impl Simd {
    fn detect() -> Simd {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            return Simd::Avx2;
        }
        Simd::Baseline
    }
}

impl Batch {
    fn new(sizes: &[usize], cap: usize, simd: Simd) -> Self {
        let per = |s: &usize| vec![0.0; s * cap];
        Batch {
            cols: sizes.iter().map(per).collect(),
            rows: sizes.iter().map(per).collect(),
            deltas: sizes
                .iter()
                .enumerate()
                .map(|(l, s)| if l == 0 { Vec::new() } else { per(s) })
                .collect(),
            acc: vec![0.0; cap],
            simd,
        }
    }

    /// Forward and backward pass of the rows `batch` of `data`: adds the
    /// batch's gradients (not yet averaged) to `gw` and `gb`. On x86-64
    /// processors with AVX2 the same code runs compiled for it (twice the
    /// values per instruction, no fused multiply-adds, so the same bits).
    fn pass(
        &mut self,
        layers: &[Layer],
        act: Activation,
        data: &Samples,
        batch: &[usize],
        gw: &mut [Vec<f64>],
        gb: &mut [Vec<f64>],
    ) {
        #[cfg(target_arch = "x86_64")]
        if self.simd == Simd::Avx2 {
            // SAFETY: `Simd::detect` gives `Avx2` only when the processor
            // has AVX2.
            unsafe { self.pass_avx2(layers, act, data, batch, gw, gb) };
            return;
        }
        self.forward(layers, act, data, batch);
        self.backward(layers, act, data, batch, gw, gb);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn pass_avx2(
        &mut self,
        layers: &[Layer],
        act: Activation,
        data: &Samples,
        batch: &[usize],
        gw: &mut [Vec<f64>],
        gb: &mut [Vec<f64>],
    ) {
        self.forward(layers, act, data, batch);
        self.backward(layers, act, data, batch, gw, gb);
    }

    /// Forward pass of the rows `batch` of `data`.
    #[inline(always)]
    fn forward(&mut self, layers: &[Layer], act: Activation, data: &Samples, batch: &[usize]) {
        let b = batch.len();
        let n0 = data.dim;
        for (s, &r) in batch.iter().enumerate() {
            let row = data.row(r);
            self.rows[0][s * n0..(s + 1) * n0].copy_from_slice(row);
            for (i, &v) in row.iter().enumerate() {
                self.cols[0][i * b + s] = v;
            }
        }
        let nl = layers.len();
        for (l, layer) in layers.iter().enumerate() {
            let (lo, hi) = self.cols.split_at_mut(l + 1);
            let (input, out) = (&lo[l], &mut hi[0]);
            for o in 0..layer.outputs {
                let z = &mut out[o * b..(o + 1) * b];
                z.fill(-0.0);
                let w = &layer.w[o * layer.inputs..(o + 1) * layer.inputs];
                for (i, &wi) in w.iter().enumerate() {
                    for (zs, &a) in z.iter_mut().zip(&input[i * b..(i + 1) * b]) {
                        *zs += wi * a;
                    }
                }
                let bias = layer.b[o];
                z.iter_mut().for_each(|zs| *zs += bias);
            }
            if l + 1 < nl {
                let n = layer.outputs;
                activate(act, &mut out[..n * b]);
                let rows = &mut self.rows[l + 1];
                for o in 0..n {
                    for s in 0..b {
                        rows[s * n + o] = out[o * b + s];
                    }
                }
            }
        }
    }

    /// Backward pass after [`forward`](Self::forward): adds the batch's
    /// gradients (not yet averaged) to `gw` and `gb`.
    #[inline(always)]
    fn backward(
        &mut self,
        layers: &[Layer],
        act: Activation,
        data: &Samples,
        batch: &[usize],
        gw: &mut [Vec<f64>],
        gb: &mut [Vec<f64>],
    ) {
        let b = batch.len();
        let nl = layers.len();
        for (s, &r) in batch.iter().enumerate() {
            let p = sigmoid(self.cols[nl][s]);
            self.deltas[nl][s] = p - if data.y[r] { 1.0 } else { 0.0 };
        }
        for l in (1..nl).rev() {
            let layer = &layers[l];
            let (lo, hi) = self.deltas.split_at_mut(l + 1);
            let (below, above) = (&mut lo[l], &hi[0]);
            let acc = &mut self.acc[..b];
            for i in 0..layer.inputs {
                acc.fill(-0.0);
                for o in 0..layer.outputs {
                    let w = layer.w[o * layer.inputs + i];
                    for (a, &d) in acc.iter_mut().zip(&above[o * b..(o + 1) * b]) {
                        *a += w * d;
                    }
                }
                let cur = &self.cols[l][i * b..(i + 1) * b];
                for ((dst, &sum), &a) in below[i * b..(i + 1) * b].iter_mut().zip(&*acc).zip(cur) {
                    *dst = sum * slope(act, a);
                }
            }
        }
        for (l, layer) in layers.iter().enumerate() {
            let n = layer.inputs;
            let rows = &self.rows[l];
            let d = &self.deltas[l + 1];
            for o in 0..layer.outputs {
                let g = &mut gw[l][o * n..(o + 1) * n];
                for s in 0..b {
                    let ds = d[o * b + s];
                    gb[l][o] += ds;
                    for (gi, &a) in g.iter_mut().zip(&rows[s * n..(s + 1) * n]) {
                        *gi += ds * a;
                    }
                }
            }
        }
    }
}

/// Units per layer, input first: `dim`, the hidden sizes, 1.
fn layer_sizes(dim: usize, params: &MlpParams) -> Vec<usize> {
    let mut sizes = vec![dim];
    sizes.extend(&params.hidden);
    sizes.push(1);
    sizes
}

/// Asks the processor to start loading the rows `batch` of `data` (a
/// shuffled batch reads rows from all over the samples, and the wait for
/// them was a sixth of the training time). A hint only: results do not
/// depend on it.
fn prefetch_rows(data: &Samples, batch: &[usize]) {
    #[cfg(target_arch = "x86_64")]
    for &r in batch {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let row = data.row(r);
        // One hint per 64-byte cache line (8 values), and the row's last.
        for v in row.iter().step_by(8).chain(row.last()) {
            // SAFETY: a prefetch is a hint that never faults or reads into
            // the program, whatever the address; this one is in bounds.
            unsafe { _mm_prefetch::<_MM_HINT_T0>((v as *const f64).cast::<i8>()) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (data, batch);
}

/// The activation's derivative, from its output `a`.
fn slope(act: Activation, a: f64) -> f64 {
    match act {
        Activation::Tanh => 1.0 - a * a,
        Activation::Relu => {
            if a > 0.0 {
                1.0
            } else {
                0.0
            }
        }
    }
}

fn activate(a: Activation, v: &mut [f64]) {
    match a {
        Activation::Tanh => v.iter_mut().for_each(|x| *x = x.tanh()),
        Activation::Relu => v.iter_mut().for_each(|x| *x = x.max(0.0)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The gradients as they were computed before the batched pass: one
    /// row at a time, every sum in its natural order. The batched pass must
    /// give the same weights bit for bit.
    fn row_at_a_time(
        layers: &[Layer],
        act: Activation,
        data: &Samples,
        batch: &[usize],
        gw: &mut [Vec<f64>],
        gb: &mut [Vec<f64>],
    ) {
        let nl = layers.len();
        let mut acts: Vec<Vec<f64>> = std::iter::once(data.dim)
            .chain(layers.iter().map(|l| l.outputs))
            .map(|n| vec![0.0; n])
            .collect();
        let mut deltas = acts.clone();
        for &r in batch {
            acts[0].copy_from_slice(data.row(r));
            for l in 0..nl {
                let (lo, hi) = acts.split_at_mut(l + 1);
                layers[l].forward(&lo[l], &mut hi[0]);
                if l + 1 < nl {
                    activate(act, &mut hi[0]);
                }
            }
            let p = sigmoid(acts[nl][0]);
            deltas[nl][0] = p - if data.y[r] { 1.0 } else { 0.0 };
            for l in (0..nl).rev() {
                let layer = &layers[l];
                for o in 0..layer.outputs {
                    let d = deltas[l + 1][o];
                    gb[l][o] += d;
                    let row = &mut gw[l][o * layer.inputs..(o + 1) * layer.inputs];
                    for (g, a) in row.iter_mut().zip(&acts[l]) {
                        *g += d * a;
                    }
                }
                if l > 0 {
                    for i in 0..layer.inputs {
                        let s: f64 = deltas[l + 1]
                            .iter()
                            .enumerate()
                            .map(|(o, d)| layer.w[o * layer.inputs + i] * d)
                            .sum();
                        let a = acts[l][i];
                        deltas[l][i] = s * slope(act, a);
                    }
                }
            }
        }
    }

    fn samples(rows: usize, dim: usize) -> Samples {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut s = Samples::new(dim);
        for r in 0..rows {
            let row: Vec<f64> = (0..dim).map(|_| rng.random_range(-2.0..2.0)).collect();
            let label = row.iter().map(|v| v * v).sum::<f64>() < dim as f64 || r % 7 == 0;
            s.push(&row, label);
        }
        s
    }

    #[test]
    fn the_batched_pass_gives_the_row_at_a_time_weights_bit_for_bit() {
        // 203 rows: the last batch is partial for every batch size tried.
        let data = samples(203, 5);
        for (hidden, activation, batch) in [
            (vec![6], Activation::Tanh, 32),
            (vec![6, 4], Activation::Tanh, 17),
            (vec![6, 3], Activation::Relu, 1),
            (vec![4], Activation::Relu, 500),
        ] {
            let params = MlpParams {
                hidden: hidden.clone(),
                activation,
                epochs: 4,
                batch,
                ..MlpParams::default()
            };
            let slow = Mlp::descend(&data, &params, 11, |layers, rows, gw, gb| {
                row_at_a_time(layers, activation, &data, rows, gw, gb)
            })
            .unwrap();
            // Both compilations of the pass that this processor can run.
            let mut paths = vec![Simd::Baseline];
            if Simd::detect() != Simd::Baseline {
                paths.push(Simd::detect());
            }
            for simd in paths {
                let fast = Mlp::fit_with(&data, &params, 11, simd).unwrap();
                let what = format!("{hidden:?} {activation:?} batch {batch} {simd:?}");
                for (a, b) in fast.layers.iter().zip(&slow.layers) {
                    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&a.w), bits(&b.w), "{what}");
                    assert_eq!(bits(&a.b), bits(&b.b), "{what}");
                }
                assert_eq!(fast.layers.len(), hidden.len() + 1);
            }
        }
    }

    #[test]
    fn a_batch_longer_than_the_data_is_one_batch_of_all_rows() {
        let data = samples(50, 3);
        let fit = |batch| {
            let params = MlpParams {
                batch,
                epochs: 3,
                ..MlpParams::default()
            };
            Mlp::fit(&data, &params, 5).unwrap()
        };
        // usize::MAX would not fit in memory as a buffer length.
        assert_eq!(fit(usize::MAX), fit(50));
        assert_ne!(fit(25), fit(50));
    }
}
