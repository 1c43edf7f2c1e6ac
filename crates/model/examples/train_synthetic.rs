//! A training run on fresh synthetic cornfield scenes with randomised Rover costs, validated on
//! a fixed set. `cargo run --profile dev -p energymap-model --example train_synthetic --
//! [minutes] [width] [size] [learning_rate] [out_dir] [direct|pooled]`

use std::time::Duration;

use energymap_data::SampleConfig;
use energymap_data::{Environment, RobotProfile};
use energymap_model::{
    CostRandomisation, EnergyNet, ExampleSource, Fusion, Schedule, SyntheticSource, TrainConfig,
    Trainer, UNetConfig, run,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn main() -> anyhow::Result<()> {
    energymap_model::keep_freed_memory();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |i: usize, d: &str| args.get(i).cloned().unwrap_or_else(|| d.to_string());
    let minutes: f64 = arg(0, "5").parse()?;
    let width: usize = arg(1, "16").parse()?;
    let size: usize = arg(2, "128").parse()?;
    let lr: f64 = arg(3, "1e-3").parse()?;
    let out = std::path::PathBuf::from(arg(4, "target/train_synthetic"));
    let device = energymap_model::device("cpu")?;
    let robot = RobotProfile::builtin("rover").expect("built-in");
    let sample = SampleConfig {
        size,
        ..SampleConfig::default()
    };
    let mut source = SyntheticSource {
        generate: energymap_synthetic::generate,
        environment: Environment::Cornfield,
        robot: robot.clone(),
        costs: CostRandomisation::default(),
        sample: sample.clone(),
        augment: true,
    };
    let mut val_source = SyntheticSource {
        augment: false,
        ..source.clone()
    };
    let validation = val_source.draw(16, &mut ChaCha8Rng::seed_from_u64(999))?;
    let config = UNetConfig {
        base_width: width,
        depth: 4,
        fusion: Fusion::Early,
        head: arg(5, "direct").parse()?,
        ..UNetConfig::default()
    };
    let train = TrainConfig {
        learning_rate: lr,
        batch_size: 4,
        ..TrainConfig::default()
    };
    let mut trainer = if energymap_model::has_checkpoint(&out) {
        Trainer::resume(&out, Some(&config), train, &device)?
    } else {
        Trainer::new(EnergyNet::new(&config, &device, 0)?, train, &device)
    };
    let schedule = Schedule {
        steps: 1_000_000,
        steps_per_epoch: 50,
        checkpoint_every: 200,
        time_limit: Some(Duration::from_secs_f64(minutes * 60.0)),
        seed: 1,
        notes: serde_json::Value::Null,
        decay: energymap_model::LrDecay::Constant,
        stop: Default::default(),
    };
    let records = run(
        &mut trainer,
        &mut source,
        &schedule,
        energymap_model::RunEnv {
            examples: &validation,
            untraversable_cost: robot.untraversable_cost,
            out_dir: Some(&out),
            device: &device,
        },
        &mut |p| {
            if p.step % 10 == 0 {
                eprintln!(
                    "step {} loss {:.4} val mare {:?}",
                    p.step, p.loss, p.last_val_mare
                );
            }
        },
    )?;
    for r in &records {
        println!(
            "epoch {} step {} {:.0} s loss {:.4} val {:?}",
            r.epoch,
            r.step,
            r.seconds,
            r.train_loss,
            r.val.map(|v| (v.mare, v.mae_j_per_m))
        );
    }
    Ok(())
}
