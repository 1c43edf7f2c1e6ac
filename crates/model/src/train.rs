//! Training: MSE on the normalised e over evaluated traversable pixels plus a weighted
//! binary cross-entropy on the untraversable logit, Adam, checkpoints with optimiser state.
//! On several devices, each takes a shard of every batch (burn's data parallelism: the
//! weights forked to each device, the gradients moved back and summed, one optimiser step).

use std::collections::HashMap;
use std::path::Path;

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::optim::{AdamConfig, GradientsAccumulator, GradientsParams, ModuleOptimizer};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};
use energymap_eval::{MapMetrics, MetricsAccumulator};
use serde::{Deserialize, Serialize};

use crate::checkpoint::{OPTIMIZER_FILE, WEIGHTS_FILE};
use crate::config::Trainable;
use crate::error::{ModelError, Result};
use crate::example::Example;
use crate::net::{EnergyNet, check_batch, input_tensor, to_vec};
use crate::unet::UNet;

/// Optimisation settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Adam step size (the reference: 1e-4).
    pub learning_rate: f64,
    /// Examples per optimiser step (split over the devices with data parallelism).
    pub batch_size: usize,
    /// Weight of the untraversable cross-entropy against the e loss.
    pub untraversable_weight: f32,
    /// Weight of the pooled head's segment purity loss against the e loss: the spread of the
    /// true e within each soft segment, the error the head would make if every segment were
    /// measured everywhere. The e loss alone lets two classes share a segment wherever the
    /// transects happen to miss one of them, and the shared segment then takes their mean
    /// (real imagery: road and vegetation at 200 J/m where one is 160 and the other 240).
    /// No effect with the direct head. Older configurations read as 0, which they were.
    #[serde(default)]
    pub segment_purity_weight: f32,
    /// Batch norm normalises by its running statistics and leaves them as they are (its scale
    /// and shift still learn). For fine-tuning on a few images: in training mode batch norm
    /// would normalise by those images' statistics and move the running ones toward them.
    #[serde(default)]
    pub freeze_batch_norm: bool,
    /// The parts of the network that learn; the rest keeps its weights.
    #[serde(default)]
    pub trainable: Trainable,
    /// After every step each learning weight moves this fraction of its distance back toward
    /// its value when the trainer started (a decoupled L2-SP: a pull toward the pretrained
    /// weights, which bounds how far a few images can take them: about step size / pull).
    #[serde(default)]
    pub pull_to_start: f64,
}

/// [`TrainConfig::segment_purity_weight`]'s default: as much as the e loss, both being mean
/// squares of the normalised e.
pub const SEGMENT_PURITY_WEIGHT: f32 = 1.0;

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            learning_rate: 1e-4,
            batch_size: 4,
            untraversable_weight: 0.1,
            segment_purity_weight: SEGMENT_PURITY_WEIGHT,
            freeze_batch_norm: false,
            trainable: Trainable::All,
            pull_to_start: 0.0,
        }
    }
}

impl TrainConfig {
    /// Checks the numbers before any step is taken (a NaN step size would write NaN weights).
    pub fn validate(&self) -> Result<()> {
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return Err(ModelError::InvalidTraining(format!(
                "the step size must be a positive number, got {}",
                self.learning_rate
            )));
        }
        if self.batch_size == 0 {
            return Err(ModelError::InvalidTraining(
                "a batch needs at least one image".into(),
            ));
        }
        if !(self.untraversable_weight.is_finite() && self.untraversable_weight >= 0.0) {
            return Err(ModelError::InvalidTraining(format!(
                "the untraversable loss weight must be finite and non-negative, got {}",
                self.untraversable_weight
            )));
        }
        if !(self.segment_purity_weight.is_finite() && self.segment_purity_weight >= 0.0) {
            return Err(ModelError::InvalidTraining(format!(
                "the segment purity loss weight must be finite and non-negative, got {}",
                self.segment_purity_weight
            )));
        }
        if !(self.pull_to_start.is_finite() && (0.0..=1.0).contains(&self.pull_to_start)) {
            return Err(ModelError::InvalidTraining(format!(
                "the pull toward the starting weights is a fraction from 0 to 1, got {}",
                self.pull_to_start
            )));
        }
        Ok(())
    }
}

/// Losses of one step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepLoss {
    /// The loss minimised: `e_mse` plus the weighted cross-entropy and segment purity.
    pub total: f32,
    /// MSE of e / scale over evaluated traversable pixels.
    pub e_mse: f32,
    /// Binary cross-entropy of the untraversable logit over evaluated pixels (unweighted).
    pub untraversable_bce: f32,
    /// Mean within-segment variance of e / scale (0 with the direct head).
    #[serde(default)]
    pub segment_purity: f32,
}

/// A network being trained, on an autodiff device.
pub struct Trainer {
    /// Always `Some` between steps; taken while the optimiser consumes it.
    net: Option<UNet>,
    config: crate::config::UNetConfig,
    train: TrainConfig,
    optim: ModuleOptimizer,
    device: Device,
    /// Data parallelism: the devices the shards of a batch run on (autodiff); empty for the
    /// main device alone.
    shards: Vec<Device>,
    step: u64,
    /// The weights [`TrainConfig::pull_to_start`] pulls toward, by parameter, flattened.
    anchor: HashMap<String, Tensor<1>>,
}

impl Trainer {
    /// Starts training `net` on `device` (autodiff is enabled on it).
    /// What learns follows `train` ([`TrainConfig::trainable`], [`TrainConfig::freeze_batch_norm`]),
    /// whatever the network was trained with before.
    pub fn new(net: EnergyNet, train: TrainConfig, device: &Device) -> Self {
        let device = device.clone().autodiff();
        let config = net.config().clone();
        let unet = net
            .into_unet()
            .to_device(&device)
            .unfreeze()
            .train()
            .restricted(train.trainable, train.freeze_batch_norm);
        let anchor = if train.pull_to_start > 0.0 {
            anchor_of(&unet)
        } else {
            HashMap::new()
        };
        Self {
            net: Some(unet),
            config,
            train,
            optim: AdamConfig::new().init(),
            device,
            shards: Vec::new(),
            step: 0,
            anchor,
        }
    }

    /// Pulls toward `net`'s weights ([`TrainConfig::pull_to_start`]) instead of those the
    /// trainer started from: a resumed fine-tuning keeps its pretrained anchor.
    pub fn anchor_to(&mut self, net: &EnergyNet) -> Result<()> {
        if net.config() != &self.config {
            return Err(ModelError::InvalidTraining(
                "the anchor network has another architecture than the one trained".into(),
            ));
        }
        if self.train.pull_to_start > 0.0 {
            let unet = net.unet().clone().to_device(&self.device);
            self.anchor = anchor_of(&unet);
        }
        Ok(())
    }

    /// Splits every batch over `devices`, a shard of consecutive examples each, in parallel
    /// threads: burn's data parallelism (as its multi-device learner does it), the weights
    /// forked to each device, the gradients moved to this trainer's device and summed, one
    /// Adam step there. Batch norm normalises each shard by its own statistics. One device
    /// (or none) trains on the main device alone.
    pub fn with_data_parallel(mut self, devices: &[Device]) -> Self {
        self.shards = if devices.len() > 1 {
            devices.iter().map(|d| d.clone().autodiff()).collect()
        } else {
            Vec::new()
        };
        self
    }

    /// The devices a batch is split over (one: no data parallelism).
    pub fn devices(&self) -> usize {
        self.shards.len().max(1)
    }

    /// Optimiser steps taken, those before a resume included.
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// Sets the step size of the following steps (a schedule's decay, say).
    pub fn set_learning_rate(&mut self, learning_rate: f64) {
        self.train.learning_rate = learning_rate;
    }

    /// The settings it trains with.
    pub fn train_config(&self) -> &TrainConfig {
        &self.train
    }

    /// One Adam step on a batch of same-size examples with targets.
    pub fn step(&mut self, batch: &[Example]) -> Result<StepLoss> {
        // Zero is a schedule's end, not an error; NaN or a negative step size would write
        // garbage into the weights.
        let lr = self.train.learning_rate;
        if !(lr.is_finite() && lr >= 0.0) {
            return Err(ModelError::InvalidTraining(format!(
                "the step size must be a non-negative number, got {lr}"
            )));
        }
        let refs: Vec<&Example> = batch.iter().collect();
        let (w, h) = check_batch(&refs)?;
        self.config.check_input(w, h)?;
        let weight = LossWeights::of(&self.train);
        let (grads, parts) = {
            let net = self.net.as_ref().ok_or(ModelError::BadBatch)?;
            if self.shards.is_empty() {
                let (loss, parts) = batch_loss(net, &refs, &self.device, weight)?;
                check_finite(parts, self.step)?;
                (GradientsParams::from_grads(loss.backward(), net), parts)
            } else {
                sharded_gradients(net, &refs, &self.shards, &self.device, weight, self.step)?
            }
        };
        let net = self.net.take().ok_or(ModelError::BadBatch)?;
        let mut net = self.optim.step(self.train.learning_rate, net, grads);
        if self.train.pull_to_start > 0.0 && !self.anchor.is_empty() {
            net = net.map(&mut PullToAnchor {
                anchor: &self.anchor,
                fraction: self.train.pull_to_start,
                path: Vec::new(),
            });
        }
        self.net = Some(net);
        self.step += 1;
        Ok(parts)
    }

    /// An inference copy of the network being trained.
    pub fn snapshot(&self) -> EnergyNet {
        let plain = self.device.clone().without_autodiff();
        let net = self
            .net
            .as_ref()
            .expect("the network is back after every step");
        EnergyNet::from_parts(self.config.clone(), net.valid().to_device(&plain))
    }

    /// Writes `dir/optimizer.bpk`, `dir/model.bpk` and its `.json` (the step) as one
    /// checkpoint: a save cut short leaves the previous one whole
    /// ([`crate::checkpoint::write_checkpoint`]).
    pub fn save(&self, dir: &Path, notes: serde_json::Value) -> Result<()> {
        let path = dir.join(OPTIMIZER_FILE);
        let bytes = self
            .optim
            .into_bytes()
            .map_err(|e| ModelError::Checkpoint {
                path: path.clone(),
                reason: e.to_string(),
            })?;
        let weights = dir.join(WEIGHTS_FILE);
        let net = self.snapshot();
        // Weights gone NaN or infinite are a diverged run, not a checkpoint worth keeping.
        if !net.all_finite() {
            return Err(ModelError::NonFiniteWeights { step: self.step });
        }
        crate::checkpoint::write_checkpoint(
            &weights,
            &net.to_bytes(&weights)?,
            self.step,
            &self.config,
            notes,
            Some((&path, &bytes)),
        )
    }

    /// Continues from a directory written by [`save`](Self::save): weights, optimiser moments and
    /// step count, so an interrupted run resumes where it stopped. With `expected`, a checkpoint
    /// of another architecture is an error.
    pub fn resume(
        dir: &Path,
        expected: Option<&crate::config::UNetConfig>,
        train: TrainConfig,
        device: &Device,
    ) -> Result<Self> {
        let plain = device.clone().without_autodiff();
        let set = crate::checkpoint::resolve_checkpoint(
            &dir.join(WEIGHTS_FILE),
            Some(&dir.join(OPTIMIZER_FILE)),
        )?;
        let optimizer = set.optimizer.clone();
        let (net, meta) = EnergyNet::load_set(&dir.join(WEIGHTS_FILE), set, expected, &plain)?;
        let mut t = Self::new(net, train, device);
        if optimizer.is_none() && meta.step > 0 {
            return Err(ModelError::Checkpoint {
                path: dir.join(OPTIMIZER_FILE),
                reason: "missing: the optimiser state of a run that took steps".into(),
            });
        }
        if let Some(path) = optimizer {
            let optim = AdamConfig::new().init();
            t.optim = optim.load(&path).map_err(|e| ModelError::Checkpoint {
                path: path.clone(),
                reason: e.to_string(),
            })?;
        }
        t.step = meta.step;
        Ok(t)
    }
}

/// Metrics of `net` on examples with targets, in J/m against the targets' truth
/// (e x scale on traversable pixels, `untraversable_cost` on untraversable ones).
pub fn evaluate(
    net: &EnergyNet,
    examples: &[Example],
    untraversable_cost: f32,
    batch_size: usize,
    device: &Device,
) -> Result<MapMetrics> {
    let mut acc = MetricsAccumulator::default();
    let preds = net.predict_batched(examples, untraversable_cost, batch_size, false, device)?;
    for (ex, pred) in examples.iter().zip(preds) {
        let truth = ex.truth(untraversable_cost)?;
        acc.add(&pred, &truth.map, Some(&truth.evaluated))
            .map_err(|e| ModelError::Io(e.to_string()))?;
    }
    acc.finish().map_err(|e| ModelError::Io(e.to_string()))
}

/// The loss of `net` on a batch (training-mode forward) on `device`.
fn batch_loss(
    net: &UNet,
    batch: &[&Example],
    device: &Device,
    weights: LossWeights,
) -> Result<(Tensor<1>, StepLoss)> {
    let (w, h) = check_batch(batch)?;
    let planes = |f: fn(&crate::example::Target) -> &Vec<f32>| -> Result<Tensor<4>> {
        let mut data = Vec::with_capacity(batch.len() * w * h);
        for e in batch {
            let t = e.target.as_ref().ok_or(ModelError::BadBatch)?;
            data.extend_from_slice(f(t));
        }
        Ok(Tensor::from_data(
            TensorData::new(data, [batch.len(), 1, h, w]),
            device,
        ))
    };
    let target = planes(|t| &t.e)?;
    let e_weight = planes(|t| &t.e_weight)?;
    let untraversable = planes(|t| &t.untraversable)?;
    let evaluated = planes(|t| &t.evaluated)?;
    let (out, segments) = net.forward_with_segments(input_tensor(batch, device)?);
    let b = batch.len();
    let e = out.clone().slice([0..b, 0..1, 0..h, 0..w]);
    let logit = out.slice([0..b, 1..2, 0..h, 0..w]);

    let e_count = e_weight.clone().sum().clamp_min(1.0);
    let purity =
        segments.map(|a| segment_spread(a, target.clone(), e_weight.clone()).div(e_count.clone()));
    let e_mse = (e - target).powi_scalar(2).mul(e_weight).sum().div(e_count);
    // Numerically stable BCE with logits: max(x, 0) - x z + ln(1 + exp(-|x|)).
    let bce =
        relu(logit.clone()) - logit.clone().mul(untraversable) + logit.abs().neg().exp().log1p();
    let n_eval = evaluated.clone().sum().clamp_min(1.0);
    let bce = bce.mul(evaluated).sum().div(n_eval);
    let mut total = e_mse.clone() + bce.clone().mul_scalar(weights.untraversable);
    if let Some(p) = &purity {
        total = total + p.clone().mul_scalar(weights.segment_purity);
    }
    let scalar = |t: &Tensor<1>| -> Result<f32> { Ok(to_vec(t.clone())?[0]) };
    let parts = StepLoss {
        total: scalar(&total)?,
        e_mse: scalar(&e_mse)?,
        untraversable_bce: scalar(&bce)?,
        segment_purity: purity.as_ref().map(scalar).transpose()?.unwrap_or(0.0),
    };
    Ok((total, parts))
}

/// The weights of the loss terms against the e loss.
#[derive(Debug, Clone, Copy)]
struct LossWeights {
    untraversable: f32,
    segment_purity: f32,
}

impl LossWeights {
    fn of(train: &TrainConfig) -> Self {
        Self {
            untraversable: train.untraversable_weight,
            segment_purity: train.segment_purity_weight,
        }
    }
}

/// The summed squared deviation of `target` from its mean within each soft segment of
/// `assign` (`[b, SEGMENTS, h, w]`), per image, counting the pixels of `weight`: zero exactly
/// when every segment holds one value, whatever the values are.
fn segment_spread(assign: Tensor<4>, target: Tensor<4>, weight: Tensor<4>) -> Tensor<1> {
    let pool = |t: Tensor<4>| t.sum_dim(3).sum_dim(2);
    let aw = assign * weight;
    let mass = pool(aw.clone());
    let sum = pool(aw.clone() * target.clone());
    let squares = pool(aw * target.powi_scalar(2));
    // Per segment: sum of (t - mean)^2 = sum t^2 - (sum t)^2 / mass (clamped: rounding).
    (squares - sum.powi_scalar(2) / mass.add_scalar(1e-6))
        .clamp_min(0.0)
        .sum()
}

/// The summed gradients of `net` over shards of `batch`, one per device of `shards`, each
/// weighted by its share of the batch, on `main`; and the batch's losses, averaged likewise.
fn sharded_gradients(
    net: &UNet,
    batch: &[&Example],
    shards: &[Device],
    main: &Device,
    weights: LossWeights,
    step: u64,
) -> Result<(GradientsParams, StepLoss)> {
    let per = batch.len().div_ceil(shards.len());
    let results: Vec<Result<(GradientsParams, StepLoss, f32)>> = std::thread::scope(|s| {
        let workers: Vec<_> = batch
            .chunks(per)
            .zip(shards)
            .map(|(shard, device)| {
                let model = net.clone();
                s.spawn(move || {
                    let model = model.fork(device);
                    let (loss, parts) = batch_loss(&model, shard, device, weights)?;
                    check_finite(parts, step)?;
                    let share = shard.len() as f32 / batch.len() as f32;
                    let grads =
                        GradientsParams::from_grads(loss.mul_scalar(share).backward(), &model);
                    Ok((grads.to_device(main, &model), parts, share))
                })
            })
            .collect();
        workers
            .into_iter()
            .map(|w| {
                w.join().unwrap_or_else(|_| {
                    Err(ModelError::Device(
                        "a data-parallel training worker panicked".into(),
                    ))
                })
            })
            .collect()
    });
    let mut sum = GradientsAccumulator::<UNet>::new();
    let mut parts = StepLoss {
        total: 0.0,
        e_mse: 0.0,
        untraversable_bce: 0.0,
        segment_purity: 0.0,
    };
    for r in results {
        let (grads, p, share) = r?;
        sum.accumulate(net, grads);
        parts.total += share * p.total;
        parts.e_mse += share * p.e_mse;
        parts.untraversable_bce += share * p.untraversable_bce;
        parts.segment_purity += share * p.segment_purity;
    }
    Ok((sum.grads(), parts))
}

/// Every float parameter's value, flattened, by its path in the module tree (ids need not
/// survive a checkpoint): what [`PullToAnchor`] pulls toward.
fn anchor_of(net: &UNet) -> HashMap<String, Tensor<1>> {
    struct Collect {
        path: Vec<String>,
        values: HashMap<String, Tensor<1>>,
    }
    impl ModuleVisitor for Collect {
        fn enter_module(&mut self, name: &str, _: &str) {
            self.path.push(name.to_string());
        }
        fn exit_module(&mut self, _: &str, _: &str) {
            self.path.pop();
        }
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let value = param.val().inner();
            let n = value.shape().num_elements();
            self.values.insert(self.path.join("."), value.reshape([n]));
        }
    }
    let mut collect = Collect {
        path: Vec::new(),
        values: HashMap::new(),
    };
    net.visit(&mut collect);
    collect.values
}

/// Moves every learning parameter `fraction` of the way back to its anchor.
struct PullToAnchor<'a> {
    anchor: &'a HashMap<String, Tensor<1>>,
    fraction: f64,
    path: Vec<String>,
}

impl ModuleMapper for PullToAnchor<'_> {
    fn enter_module(&mut self, name: &str, _: &str) {
        self.path.push(name.to_string());
    }

    fn exit_module(&mut self, _: &str, _: &str) {
        self.path.pop();
    }

    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let Some(anchor) = self.anchor.get(&self.path.join(".")) else {
            return param;
        };
        if !param.is_require_grad() || anchor.dims()[0] != param.val().shape().num_elements() {
            return param;
        }
        let anchor = anchor.clone();
        let fraction = self.fraction;
        param.map(|t| {
            // On the inner backend, outside the graph, as the optimiser writes its steps.
            let dims = t.dims();
            let t = t.inner();
            let device = t.device();
            let pulled = t.mul_scalar(1.0 - fraction)
                + anchor.to_device(&device).reshape(dims).mul_scalar(fraction);
            Tensor::from_inner(pulled).require_grad()
        })
    }
}

fn check_finite(parts: StepLoss, step: u64) -> Result<()> {
    if parts.total.is_finite() {
        Ok(())
    } else {
        Err(ModelError::Diverged {
            step,
            loss: parts.total,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane(v: &[f32], channels: usize, device: &Device) -> Tensor<4> {
        let n = v.len() / channels;
        Tensor::from_data(TensorData::new(v.to_vec(), [1, channels, 1, n]), device)
    }

    /// Segments of one value each cost nothing whatever the values; a segment holding two
    /// values costs their squared deviations from its mean; unweighted pixels do not count.
    #[test]
    fn segment_spread_is_the_squared_deviation_within_segments() {
        let device = Device::flex();
        // Four pixels: e 1, 1, 3, 3; the last has no weight.
        let target = plane(&[1.0, 1.0, 3.0, 3.0], 1, &device);
        let weight = plane(&[1.0, 1.0, 1.0, 0.0], 1, &device);
        let spread = |assign: &[f32]| -> f32 {
            let a = plane(assign, 2, &device);
            to_vec(segment_spread(a, target.clone(), weight.clone())).unwrap()[0]
        };
        // Segment 0 holds pixels 0 and 1 (both 1), segment 1 pixels 2 and 3.
        assert!(spread(&[1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0]).abs() < 1e-5);
        // One segment holds all: weighted values 1, 1, 3, mean 5/3.
        let merged = spread(&[1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
        let mean = 5.0 / 3.0;
        let want = 2.0 * (1.0f32 - mean).powi(2) + (3.0f32 - mean).powi(2);
        assert!((merged - want).abs() < 1e-4, "{merged} against {want}");
        // The unweighted pixel 3 may sit in either segment.
        assert!(spread(&[1.0, 1.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0]).abs() < 1e-5);
    }
}
