//! Training: MSE on the normalised e over evaluated traversable pixels plus a weighted
//! binary cross-entropy on the untraversable logit, Adam, checkpoints with optimiser state.

use std::path::Path;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};
use energymap_eval::{MapMetrics, MetricsAccumulator};
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};
use crate::example::Example;
use crate::net::{EnergyNet, check_batch, input_tensor, to_vec};
use crate::unet::UNet;

/// Optimisation settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Adam step size (the reference: 1e-4).
    pub learning_rate: f64,
    pub batch_size: usize,
    /// Weight of the untraversable cross-entropy against the e loss.
    pub untraversable_weight: f32,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            learning_rate: 1e-4,
            batch_size: 4,
            untraversable_weight: 0.1,
        }
    }
}

/// Losses of one step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepLoss {
    pub total: f32,
    /// MSE of e / scale over evaluated traversable pixels.
    pub e_mse: f32,
    pub untraversable_bce: f32,
}

/// A network being trained, on an autodiff device.
pub struct Trainer {
    /// Always `Some` between steps; taken while the optimiser consumes it.
    net: Option<UNet>,
    config: crate::config::UNetConfig,
    train: TrainConfig,
    optim: ModuleOptimizer,
    device: Device,
    step: u64,
}

impl Trainer {
    /// Starts training `net` on `device` (autodiff is enabled on it).
    pub fn new(net: EnergyNet, train: TrainConfig, device: &Device) -> Self {
        let device = device.clone().autodiff();
        let config = net.config().clone();
        Self {
            net: Some(net.into_unet().to_device(&device).train()),
            config,
            train,
            optim: AdamConfig::new().init(),
            device,
            step: 0,
        }
    }

    pub fn steps(&self) -> u64 {
        self.step
    }

    /// Sets the step size of the following steps (a schedule's decay, say).
    pub fn set_learning_rate(&mut self, learning_rate: f64) {
        self.train.learning_rate = learning_rate;
    }

    pub fn train_config(&self) -> &TrainConfig {
        &self.train
    }

    /// One Adam step on a batch of same-size examples with targets.
    pub fn step(&mut self, batch: &[Example]) -> Result<StepLoss> {
        let refs: Vec<&Example> = batch.iter().collect();
        let (loss, parts) = self.loss(&refs)?;
        if !parts.total.is_finite() {
            return Err(ModelError::Diverged {
                step: self.step,
                loss: parts.total,
            });
        }
        let net = self.net.take().ok_or(ModelError::BadBatch)?;
        let grads = GradientsParams::from_grads(loss.backward(), &net);
        self.net = Some(self.optim.step(self.train.learning_rate, net, grads));
        self.step += 1;
        Ok(parts)
    }

    /// The loss on a batch without a step (training-mode forward).
    fn loss(&self, batch: &[&Example]) -> Result<(Tensor<1>, StepLoss)> {
        let (w, h) = check_batch(batch)?;
        self.config.check_input(w, h)?;
        let net = self.net.as_ref().ok_or(ModelError::BadBatch)?;
        let planes = |f: fn(&crate::example::Target) -> &Vec<f32>| -> Result<Tensor<4>> {
            let mut data = Vec::with_capacity(batch.len() * w * h);
            for e in batch {
                let t = e.target.as_ref().ok_or(ModelError::BadBatch)?;
                data.extend_from_slice(f(t));
            }
            Ok(Tensor::from_data(
                TensorData::new(data, [batch.len(), 1, h, w]),
                &self.device,
            ))
        };
        let target = planes(|t| &t.e)?;
        let e_weight = planes(|t| &t.e_weight)?;
        let untraversable = planes(|t| &t.untraversable)?;
        let evaluated = planes(|t| &t.evaluated)?;
        let out = net.forward(input_tensor(batch, &self.device)?);
        let b = batch.len();
        let e = out.clone().slice([0..b, 0..1, 0..h, 0..w]);
        let logit = out.slice([0..b, 1..2, 0..h, 0..w]);

        let e_count = e_weight.clone().sum().clamp_min(1.0);
        let e_mse = (e - target).powi_scalar(2).mul(e_weight).sum().div(e_count);
        // Numerically stable BCE with logits: max(x, 0) - x z + ln(1 + exp(-|x|)).
        let bce = relu(logit.clone()) - logit.clone().mul(untraversable)
            + logit.abs().neg().exp().log1p();
        let n_eval = evaluated.clone().sum().clamp_min(1.0);
        let bce = bce.mul(evaluated).sum().div(n_eval);
        let total = e_mse.clone() + bce.clone().mul_scalar(self.train.untraversable_weight);
        let scalar = |t: &Tensor<1>| -> Result<f32> { Ok(to_vec(t.clone())?[0]) };
        let parts = StepLoss {
            total: scalar(&total)?,
            e_mse: scalar(&e_mse)?,
            untraversable_bce: scalar(&bce)?,
        };
        Ok((total, parts))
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
    /// ([`crate::net::write_checkpoint`]).
    pub fn save(&self, dir: &Path, notes: serde_json::Value) -> Result<()> {
        let path = dir.join("optimizer.bpk");
        let bytes = self
            .optim
            .into_bytes()
            .map_err(|e| ModelError::Checkpoint {
                path: path.clone(),
                reason: e.to_string(),
            })?;
        let weights = dir.join("model.bpk");
        let net = self.snapshot();
        crate::net::write_checkpoint(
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
        let set = crate::net::resolve_checkpoint(
            &dir.join("model.bpk"),
            Some(&dir.join("optimizer.bpk")),
        )?;
        let optimizer = set.optimizer.clone();
        let (net, meta) = EnergyNet::load_set(&dir.join("model.bpk"), set, expected, &plain)?;
        let mut t = Self::new(net, train, device);
        if optimizer.is_none() && meta.step > 0 {
            return Err(ModelError::Checkpoint {
                path: dir.join("optimizer.bpk"),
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
    for chunk in examples.chunks(batch_size.max(1)) {
        let refs: Vec<&Example> = chunk.iter().collect();
        let preds = net.predict(&refs, untraversable_cost, device)?;
        for (ex, pred) in chunk.iter().zip(preds) {
            let (truth, mask) = truth_of(ex, untraversable_cost)?;
            acc.add(&pred, &truth, Some(&mask))
                .map_err(|e| ModelError::Io(e.to_string()))?;
        }
    }
    acc.finish().map_err(|e| ModelError::Io(e.to_string()))
}

/// Truth (J/m) and evaluated mask of an example with targets.
pub fn truth_of(
    ex: &Example,
    untraversable_cost: f32,
) -> Result<(energymap_data::Grid<f32>, energymap_data::Grid<bool>)> {
    let t = ex.target.as_ref().ok_or(ModelError::BadBatch)?;
    let n = ex.width * ex.height;
    let truth: Vec<f32> = (0..n)
        .map(|i| {
            if t.untraversable[i] > 0.5 {
                untraversable_cost
            } else if t.e_weight[i] > 0.5 {
                t.e[i] * ex.scale
            } else {
                f32::NAN
            }
        })
        .collect();
    let mask: Vec<bool> = (0..n).map(|i| t.evaluated[i] > 0.5).collect();
    let g = |v| energymap_data::Grid::from_vec(ex.width, ex.height, v).expect("one per pixel");
    Ok((
        g(truth),
        energymap_data::Grid::from_vec(ex.width, ex.height, mask).expect("one per pixel"),
    ))
}
