//! A multi-layer perceptron for binary classification.
//!
//! One or two hidden layers (tanh or ReLU), a sigmoid output, binary
//! cross-entropy with L2 weight decay, trained by mini-batch Adam. Weights
//! start from a Glorot (tanh) or He (ReLU) uniform draw and batches are
//! shuffled each epoch, all from one `ChaCha8Rng` seeded by the caller, so
//! training is reproducible bit for bit.

use super::Samples;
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
            return Err(Error::invalid(
                ctx,
                format!(
                    "hidden = {:?}; give one or two hidden layer sizes, each at least 1",
                    self.hidden
                ),
            ));
        }
        if self.epochs == 0 || self.batch == 0 || self.ensemble == 0 {
            return Err(Error::invalid(
                ctx,
                "epochs, batch and ensemble must be at least 1",
            ));
        }
        if !(self.learning_rate > 0.0 && self.learning_rate.is_finite()) {
            return Err(Error::invalid(
                ctx,
                format!(
                    "learning_rate = {}; give a finite value > 0",
                    self.learning_rate
                ),
            ));
        }
        if !(self.l2 >= 0.0 && self.l2.is_finite()) {
            return Err(Error::invalid(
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
        params.validate()?;
        data.validate_two_classes("mlp training")?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut sizes = vec![data.dim];
        sizes.extend(&params.hidden);
        sizes.push(1);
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
        // Activations per layer (input included) and back-propagated errors.
        let mut acts: Vec<Vec<f64>> = sizes.iter().map(|&s| vec![0.0; s]).collect();
        let mut deltas: Vec<Vec<f64>> = sizes.iter().map(|&s| vec![0.0; s]).collect();
        let mut order: Vec<usize> = (0..data.rows()).collect();
        let nl = layers.len();
        let mut t = 0i32;
        for _ in 0..params.epochs {
            order.shuffle(&mut rng);
            for batch in order.chunks(params.batch) {
                gw.iter_mut().for_each(|g| g.fill(0.0));
                gb.iter_mut().for_each(|g| g.fill(0.0));
                for &r in batch {
                    acts[0].copy_from_slice(data.row(r));
                    for l in 0..nl {
                        let (lo, hi) = acts.split_at_mut(l + 1);
                        layers[l].forward(&lo[l], &mut hi[0]);
                        if l + 1 < nl {
                            activate(params.activation, &mut hi[0]);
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
                                deltas[l][i] = s * match params.activation {
                                    Activation::Tanh => 1.0 - a * a,
                                    Activation::Relu => {
                                        if a > 0.0 {
                                            1.0
                                        } else {
                                            0.0
                                        }
                                    }
                                };
                            }
                        }
                    }
                }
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
            return Err(Error::invalid(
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

fn activate(a: Activation, v: &mut [f64]) {
    match a {
        Activation::Tanh => v.iter_mut().for_each(|x| *x = x.tanh()),
        Activation::Relu => v.iter_mut().for_each(|x| *x = x.max(0.0)),
    }
}
