//! U-Net throughput on the CPU (flex): one training step (forward, backward, Adam) and one
//! inference pass on a batch of 4 images of 256x256, base widths 16 and 32, depth 4.
//! Criterion reports images/s. The PyTorch peer: `python3 experiments/unet_torch.py`.
//!
//! Run: `cargo bench --profile dev -p energymap-model`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use energymap_data::SampleConfig;
use energymap_data::{Environment, RobotProfile};
use energymap_model::{
    CostRandomisation, EnergyNet, ExampleSource, Fusion, SyntheticSource, TrainConfig, Trainer,
    UNetConfig,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const BATCH: usize = 4;

fn benches(c: &mut Criterion) {
    let device = energymap_model::device("cpu").expect("the CPU device");
    let mut source = SyntheticSource {
        generate: energymap_synthetic::generate,
        environment: Environment::Cornfield,
        robot: RobotProfile::builtin("rover").expect("built-in"),
        costs: CostRandomisation::default(),
        sample: SampleConfig::default(),
        augment: true,
    };
    let batch = source
        .draw(BATCH, &mut ChaCha8Rng::seed_from_u64(0))
        .expect("examples");
    let refs: Vec<_> = batch.iter().collect();
    let mut group = c.benchmark_group("unet_256");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .throughput(Throughput::Elements(BATCH as u64));
    for width in [16, 32] {
        let config = UNetConfig {
            base_width: width,
            depth: 4,
            fusion: Fusion::Early,
            ..UNetConfig::default()
        };
        let net = EnergyNet::new(&config, &device, 0).expect("net");
        group.bench_with_input(BenchmarkId::new("infer", width), &width, |b, _| {
            b.iter(|| black_box(net.predict(&refs, 250.0, &device).expect("predict")))
        });
        let mut trainer = Trainer::new(net, TrainConfig::default(), &device);
        group.bench_with_input(BenchmarkId::new("train_step", width), &width, |b, _| {
            b.iter(|| black_box(trainer.step(&batch).expect("step")))
        });
    }
    group.finish();
}

criterion_group!(unet, benches);
criterion_main!(unet);
