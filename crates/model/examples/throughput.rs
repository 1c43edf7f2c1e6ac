//! Training and inference throughput of the U-Net (flex backend unless `ENERGYMAP_DEVICE`
//! names another device of the build, `libtorch` with the `tch` feature, say).
//! `cargo run --profile dev -p energymap-model --example throughput -- [width] [batch] [size] [steps]`

use std::time::Instant;

use burn::tensor::Device;
use energymap_data::{Environment, RobotProfile, SampleConfig};
use energymap_model::{
    CostRandomisation, EnergyNet, ExampleSource, Fusion, SyntheticSource, TrainConfig, Trainer,
    UNetConfig,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let width = args.first().copied().unwrap_or(16);
    let batch = args.get(1).copied().unwrap_or(4);
    let size = args.get(2).copied().unwrap_or(256);
    let steps = args.get(3).copied().unwrap_or(3);
    let name = std::env::var("ENERGYMAP_DEVICE").unwrap_or_else(|_| "cpu".into());
    let device: Device = energymap_model::device(&name).expect("a device of this build");
    let config = UNetConfig {
        base_width: width,
        depth: 4,
        fusion: Fusion::Early,
        ..UNetConfig::default()
    };
    let mut source = SyntheticSource {
        environment: Environment::Cornfield,
        robot: RobotProfile::builtin("rover").unwrap(),
        costs: CostRandomisation::default(),
        sample: SampleConfig {
            size,
            ..SampleConfig::default()
        },
        augment: true,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let t = Instant::now();
    let examples = source.draw(batch, &mut rng).unwrap();
    println!(
        "data: {:.3} s per example",
        t.elapsed().as_secs_f64() / batch as f64
    );
    let net = EnergyNet::new(&config, &device, 0).unwrap();
    println!("params: {}", net.num_params());
    let refs: Vec<_> = examples.iter().collect();
    net.predict(&refs, 250.0, &device).unwrap();
    let t = Instant::now();
    for _ in 0..steps {
        net.predict(&refs, 250.0, &device).unwrap();
    }
    let inf = (steps * batch) as f64 / t.elapsed().as_secs_f64();
    let mut trainer = Trainer::new(net, TrainConfig::default(), &device);
    trainer.step(&examples).unwrap();
    let t = Instant::now();
    for _ in 0..steps {
        trainer.step(&examples).unwrap();
    }
    let tr = (steps * batch) as f64 / t.elapsed().as_secs_f64();
    println!(
        "width {width} batch {batch} size {size}: train {tr:.3} images/s, infer {inf:.3} images/s"
    );
}
