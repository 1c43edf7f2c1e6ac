//! Shapes, checkpoints, training and the scale behaviour of the network, on tiny sizes.

use burn::tensor::Device;
use energymap_data::SampleConfig;
use energymap_data::{Environment, Measurement, Measurements, RobotProfile};
use energymap_model::{
    CostRandomisation, EnergyNet, Example, ExampleSource, Fusion, Head, ModelError,
    SyntheticSource, TrainConfig, Trainer, UNetConfig,
};
use image::RgbImage;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// burn seeds weight initialisation through the device's shared generator, so tests that build
/// networks take turns: each then sees exactly the weights its seed gives.
static DEVICE_RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    DEVICE_RNG.lock().unwrap_or_else(|e| e.into_inner())
}

fn tiny(fusion: Fusion) -> UNetConfig {
    tiny_with(fusion, Head::Direct)
}

fn tiny_with(fusion: Fusion, head: Head) -> UNetConfig {
    UNetConfig {
        base_width: 4,
        depth: 2,
        fusion,
        head,
        ..UNetConfig::default()
    }
}

const VARIANTS: [(Fusion, Head); 4] = [
    (Fusion::Early, Head::Direct),
    (Fusion::Late, Head::Direct),
    (Fusion::Early, Head::Pooled),
    (Fusion::Late, Head::Pooled),
];

fn example(w: usize, h: usize, seed: u64) -> Example {
    let rgb = RgbImage::from_fn(w as u32, h as u32, |x, y| {
        image::Rgb([
            (x * 7 + y) as u8,
            (y * 5) as u8,
            ((x ^ y) as u64 * seed) as u8,
        ])
    });
    let points = (0..w)
        .step_by(3)
        .map(|x| Measurement {
            x,
            y: h / 2,
            e: 120.0 + x as f32,
            length_px: 1.0,
        })
        .collect();
    Example::new(&rgb, &Measurements::new(w, h, points).unwrap()).unwrap()
}

#[test]
fn both_variants_map_any_divisible_size_to_two_channels() {
    let _turn = serial();
    let device = Device::flex();
    for (fusion, head) in VARIANTS {
        let net = EnergyNet::new(&tiny_with(fusion, head), &device, 1).unwrap();
        for (w, h) in [(32, 32), (48, 16), (16, 64)] {
            let ex = example(w, h, 3);
            let out = net.forward(&[&ex, &ex], &device).unwrap();
            assert_eq!(out.dims(), [2, 2, h, w], "{fusion:?} {head:?} {w}x{h}");
            let e = out.to_data().try_to_vec::<f32>().unwrap();
            assert!(e.iter().all(|v| v.is_finite()), "{fusion:?} {head:?}");
        }
        let bad = example(30, 32, 1);
        assert!(matches!(
            net.forward(&[&bad], &device),
            Err(ModelError::Config(_))
        ));
    }
}

#[test]
fn output_scales_exactly_with_the_measurements() {
    let _turn = serial();
    let device = Device::flex();
    let rgb = RgbImage::from_fn(32, 32, |x, y| {
        image::Rgb([(x * 7 + y) as u8, (y * 5) as u8, 9])
    });
    let points = |k: f32| {
        (0..32)
            .step_by(3)
            .map(|x| Measurement {
                x,
                y: 16,
                e: k * (120.0 + x as f32),
                length_px: 1.0,
            })
            .collect()
    };
    let ex = Example::new(&rgb, &Measurements::new(32, 32, points(1.0)).unwrap()).unwrap();
    let doubled = Example::new(&rgb, &Measurements::new(32, 32, points(2.0)).unwrap()).unwrap();
    assert_eq!(ex.input, doubled.input);
    for (fusion, head) in VARIANTS {
        let net = EnergyNet::new(&tiny_with(fusion, head), &device, 2).unwrap();
        let a = net.predict(&[&ex], 250.0, &device).unwrap();
        let b = net.predict(&[&doubled], 250.0, &device).unwrap();
        for (x, y) in a[0].as_slice().iter().zip(b[0].as_slice()) {
            if *x != 250.0 {
                assert!((2.0 * x - y).abs() <= 1e-4 * y.abs().max(1.0), "{x} {y}");
            }
        }
    }
}

/// The pooled head's segments take the mean of the measurements on them: with every pixel
/// measured at one value, any segmentation, even an untrained one, gives that value back.
#[test]
fn the_pooled_head_returns_the_measured_value_of_a_uniform_image() {
    let _turn = serial();
    let device = Device::flex();
    let rgb = RgbImage::from_fn(32, 32, |x, y| {
        image::Rgb([(x * 8) as u8, (y * 8) as u8, 40])
    });
    let points = (0..32 * 32)
        .map(|i| Measurement {
            x: i % 32,
            y: i / 32,
            e: 173.0,
            length_px: 1.0,
        })
        .collect();
    let ex = Example::new(&rgb, &Measurements::new(32, 32, points).unwrap()).unwrap();
    for fusion in [Fusion::Early, Fusion::Late] {
        let out = EnergyNet::new(&tiny_with(fusion, Head::Pooled), &device, 8)
            .unwrap()
            .forward(&[&ex], &device)
            .unwrap();
        let e = out
            .slice([0..1, 0..1, 0..32, 0..32])
            .to_data()
            .try_to_vec::<f32>()
            .unwrap();
        // Normalised units: the scale is 173, and a segment of n measured pixels trusts its
        // mean by n / (n + 4), the rest is the (untrained) direct value.
        for v in e {
            assert!((v - 1.0).abs() < 0.1, "{v}");
        }
    }
}

#[test]
fn checkpoints_round_trip_and_refuse_other_architectures() {
    let _turn = serial();
    let device = Device::flex();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.bpk");
    let net = EnergyNet::new(&tiny(Fusion::Late), &device, 3).unwrap();
    net.save(&path, 7, serde_json::json!({"robot": "rover"}))
        .unwrap();
    let (back, meta) = EnergyNet::load(&path, Some(&tiny(Fusion::Late)), &device).unwrap();
    assert_eq!(meta.step, 7);
    let ex = example(32, 32, 9);
    let a = net.predict(&[&ex], 250.0, &device).unwrap();
    let b = back.predict(&[&ex], 250.0, &device).unwrap();
    assert_eq!(a, b);

    // Asking for another fusion variant is refused by name.
    let e = EnergyNet::load(&path, Some(&tiny(Fusion::Early)), &device).unwrap_err();
    assert!(matches!(e, ModelError::ArchitectureMismatch { .. }), "{e}");
    assert!(e.to_string().contains("late"), "{e}");
    // And another head.
    let e =
        EnergyNet::load(&path, Some(&tiny_with(Fusion::Late, Head::Pooled)), &device).unwrap_err();
    assert!(e.to_string().contains("pooled head"), "{e}");

    // Weights of one architecture under the description of another: refused, no panic.
    let other = dir.path().join("other.bpk");
    EnergyNet::new(&tiny(Fusion::Early), &device, 4)
        .unwrap()
        .save(&other, 0, serde_json::Value::Null)
        .unwrap();
    std::fs::copy(
        energymap_model::meta_path(&path),
        energymap_model::meta_path(&other),
    )
    .unwrap();
    let e = EnergyNet::load(&other, None, &device).unwrap_err();
    assert!(
        matches!(
            e,
            ModelError::ArchitectureMismatch { .. } | ModelError::Checkpoint { .. }
        ),
        "{e}"
    );

    // Corrupt weights and a missing description are clear errors.
    std::fs::write(&path, b"not a checkpoint").unwrap();
    assert!(matches!(
        EnergyNet::load(&path, None, &device),
        Err(ModelError::Checkpoint { .. })
    ));
    let e = EnergyNet::load(&dir.path().join("none.bpk"), None, &device).unwrap_err();
    assert!(e.to_string().contains("none.bpk"), "{e}");
}

fn source() -> SyntheticSource {
    SyntheticSource {
        generate: energymap_synthetic::generate,
        environment: Environment::Garden,
        robot: RobotProfile::builtin("husky").unwrap(),
        costs: CostRandomisation::default(),
        sample: SampleConfig {
            size: 32,
            ..SampleConfig::default()
        },
        augment: true,
    }
}

#[test]
fn a_few_steps_reduce_the_loss_on_a_fixed_batch() {
    let _turn = serial();
    let device = Device::flex();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let batch = source().draw(2, &mut rng).unwrap();
    for head in [Head::Direct, Head::Pooled, Head::PooledHard] {
        let net = EnergyNet::new(&tiny_with(Fusion::Early, head), &device, 5).unwrap();
        let mut trainer = Trainer::new(
            net,
            TrainConfig {
                learning_rate: 3e-3,
                ..TrainConfig::default()
            },
            &device,
        );
        let first = trainer.step(&batch).unwrap();
        let mut last = first;
        for _ in 0..29 {
            last = trainer.step(&batch).unwrap();
        }
        // The pooled head starts from the measured values (a tenth of the direct head's
        // first loss here), so it has less left to gain.
        let bar = if head.is_pooled() { 0.8 } else { 0.7 };
        let (first_total, last_total) = (first.total, last.total);
        assert!(
            last_total < bar * first_total,
            "{head:?}: loss {first_total} -> {last_total}"
        );
        assert_eq!(trainer.steps(), 30);
        // Segments that start out mixing the garden's classes become purer; the direct
        // head has none. Straight through the most likely segment they do not, in these 30
        // steps (0.0214 -> 0.0213): its e loss pulls the soft assignment where the hard one
        // errs, not toward one cost per segment.
        if head == Head::PooledHard {
            assert!(first.segment_purity > 0.0 && last.segment_purity.is_finite());
        } else if head == Head::Pooled {
            assert!(first.segment_purity > 0.0, "{first:?}");
            assert!(
                last.segment_purity < 0.9 * first.segment_purity,
                "segment purity {} -> {}",
                first.segment_purity,
                last.segment_purity
            );
        } else {
            assert_eq!((first.segment_purity, last.segment_purity), (0.0, 0.0));
        }
    }
}

#[test]
fn late_fusion_trains_both_encoders_and_resumes() {
    let _turn = serial();
    let device = Device::flex();
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let batch = source().draw(2, &mut rng).unwrap();
    let net = EnergyNet::new(&tiny(Fusion::Late), &device, 6).unwrap();
    let before = net.clone();
    let mut trainer = Trainer::new(
        net,
        TrainConfig {
            learning_rate: 1e-2,
            ..TrainConfig::default()
        },
        &device,
    );
    trainer.step(&batch).unwrap();
    let after = trainer.snapshot();
    let (rgb_moved, meas_moved) = energymap_model::encoder_change(&before, &after);
    assert!(
        rgb_moved > 0.0 && meas_moved > 0.0,
        "rgb {rgb_moved}, measurements {meas_moved}"
    );

    let dir = tempfile::tempdir().unwrap();
    trainer.save(dir.path(), serde_json::Value::Null).unwrap();
    let train = TrainConfig {
        learning_rate: 1e-2,
        ..TrainConfig::default()
    };
    let mut resumed =
        Trainer::resume(dir.path(), Some(&tiny(Fusion::Late)), train, &device).unwrap();
    assert_eq!(resumed.steps(), 1);
    let ex = &batch[0];
    assert_eq!(
        resumed.snapshot().predict(&[ex], 250.0, &device).unwrap(),
        after.predict(&[ex], 250.0, &device).unwrap()
    );
    // One more step on each: equal only if the optimiser's moments came back too.
    trainer.step(&batch).unwrap();
    resumed.step(&batch).unwrap();
    let (a, b) = (
        trainer.snapshot().predict(&[ex], 250.0, &device).unwrap(),
        resumed.snapshot().predict(&[ex], 250.0, &device).unwrap(),
    );
    for (x, y) in a[0].as_slice().iter().zip(b[0].as_slice()) {
        assert!((x - y).abs() <= 1e-3 * x.abs().max(1.0), "{x} vs {y}");
    }
    let e = Trainer::resume(
        dir.path(),
        Some(&tiny(Fusion::Early)),
        TrainConfig::default(),
        &device,
    );
    assert!(matches!(e, Err(ModelError::ArchitectureMismatch { .. })));
    std::fs::remove_file(dir.path().join("optimizer.bpk")).unwrap();
    assert!(matches!(
        Trainer::resume(dir.path(), None, TrainConfig::default(), &device),
        Err(ModelError::Checkpoint { .. })
    ));
}

#[test]
fn transforms_keep_examples_consistent() {
    let ex = example(8, 6, 2);
    let turned = ex.transformed(1, false);
    assert_eq!((turned.width, turned.height), (6, 8));
    let back = turned.transformed(3, false);
    assert_eq!(back, ex);
    let flipped = ex.transformed(0, true).transformed(0, true);
    assert_eq!(flipped, ex);
    let c = ex.crop(2, 1, 4, 4).unwrap();
    assert_eq!((c.width, c.height), (4, 4));
    assert_eq!(c.input[0], ex.input[8 + 2]);
    assert!(ex.crop(6, 0, 4, 4).is_none());
    assert!(ex.crop(0, 0, 0, 4).is_none());
    assert!(ex.crop(usize::MAX, 0, 4, 4).is_none());
}

#[test]
fn devices_are_picked_by_name() {
    assert!(energymap_model::device("cpu").is_ok());
    let e = energymap_model::device("quantum").unwrap_err();
    assert!(e.to_string().contains("cpu"), "{e}");
    assert!(energymap_model::device("cuda:x").is_err());
    assert!(energymap_model::device("cpu:3").is_err());
}

#[test]
fn finetuning_reports_errors_before_and_after() {
    let _turn = serial();
    let device = Device::flex();
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let test = source().draw(2, &mut rng).unwrap();
    let net = EnergyNet::new(&tiny(Fusion::Early), &device, 7).unwrap();
    let schedule = energymap_model::Schedule {
        steps: 4,
        steps_per_epoch: 2,
        checkpoint_every: 0,
        time_limit: None,
        seed: 3,
        notes: serde_json::Value::Null,
        decay: energymap_model::LrDecay::Cosine { floor: 0.05 },
        stop: Default::default(),
    };
    let dir = tempfile::tempdir().unwrap();
    let (_, report) = energymap_model::finetune(
        net,
        &mut source(),
        TrainConfig {
            batch_size: 2,
            learning_rate: 3e-3,
            ..TrainConfig::default()
        },
        &schedule,
        energymap_model::RunEnv {
            examples: &test,
            untraversable_cost: 250.0,
            out_dir: Some(dir.path()),
            device: &device,
        },
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(report.steps, 4);
    assert_eq!(report.records.len(), 2);
    assert!(report.before.mare.is_finite() && report.after.mare.is_finite());
    assert!(dir.path().join("model.bpk").is_file());
    let csv = std::fs::read_to_string(dir.path().join("metrics.csv")).unwrap();
    assert!(csv.starts_with("epoch,step,seconds,train_loss"), "{csv}");
}

/// A tiny untrained network and a 160 px cornfield sample to predict.
fn tiny_net_and_scene(seed: u64) -> (Device, EnergyNet, energymap_data::Sample) {
    let device = Device::flex();
    let net = EnergyNet::new(&tiny(Fusion::Early), &device, 5).unwrap();
    let robot = RobotProfile::builtin("rover").unwrap();
    let config = SampleConfig {
        size: 160,
        ..SampleConfig::default()
    };
    let sample =
        energymap_synthetic::generate_sample(Environment::Cornfield, &robot, &config, seed)
            .unwrap();
    (device, net, sample)
}

#[test]
fn a_prediction_streamed_in_bands_equals_the_whole_one() {
    use energymap_model::{TileOptions, TilePredictor, predict_tiled};
    let _turn = serial();
    let (device, net, sample) = tiny_net_and_scene(4);
    let (rgb, m) = (&sample.scene.rgb, &sample.measurements);
    let options = TileOptions {
        tile: 64,
        overlap: 16,
        batch_size: 2,
        untraversable_cost: 250.0,
        average_views: false,
    };
    let whole = predict_tiled(&net, rgb, m, &options, &device, &mut |_, _| {}).unwrap();
    // Bands of 48 rows (not a multiple of the tile stride), pulled in order as a writer does.
    let mut p = TilePredictor::new(&net, (160, 160), m, &options, &device).unwrap();
    let mut read = |x0: usize, y0: usize, w: usize, h: usize| {
        Ok(image::imageops::crop_imm(rgb, x0 as u32, y0 as u32, w as u32, h as u32).to_image())
    };
    let mut banded = Vec::new();
    for y0 in (0..160).step_by(48) {
        let mut rows = vec![0.0f32; 160 * 48.min(160 - y0)];
        p.rows(&mut read, y0, &mut rows, &mut |_, _| {}).unwrap();
        banded.extend(rows);
    }
    assert_eq!(banded.as_slice(), whole.map.as_slice());
    // Rows out of order are refused, not silently wrong.
    let mut p = TilePredictor::new(&net, (160, 160), m, &options, &device).unwrap();
    let mut rows = vec![0.0f32; 160];
    assert!(p.rows(&mut read, 10, &mut rows, &mut |_, _| {}).is_err());
}

#[test]
fn shards_started_at_their_rows_equal_the_whole_prediction_bit_for_bit() {
    use energymap_model::{TileOptions, TilePredictor, predict_tiled};
    let _turn = serial();
    let (device, net, sample) = tiny_net_and_scene(6);
    let (rgb, m) = (&sample.scene.rgb, &sample.measurements);
    let options = TileOptions {
        tile: 32,
        overlap: 8,
        batch_size: 3,
        untraversable_cost: 250.0,
        average_views: false,
    };
    let whole = predict_tiled(&net, rgb, m, &options, &device, &mut |_, _| {}).unwrap();
    let mut read = |x0: usize, y0: usize, w: usize, h: usize| {
        Ok(image::imageops::crop_imm(rgb, x0 as u32, y0 as u32, w as u32, h as u32).to_image())
    };
    for of in [1, 2, 3, 5] {
        let mut joined = Vec::new();
        for shard in 0..of {
            let mut p = TilePredictor::new(&net, (160, 160), m, &options, &device).unwrap();
            let rows = p.shard_rows(shard, of).unwrap();
            assert_eq!(rows.start, joined.len() / 160, "pieces follow each other");
            p.start_at(rows.start).unwrap();
            let mut piece = vec![0.0f32; 160 * rows.len()];
            p.rows(&mut read, rows.start, &mut piece, &mut |_, _| {})
                .unwrap();
            joined.extend(piece);
        }
        assert_eq!(joined.as_slice(), whole.map.as_slice(), "{of} shards");
    }
    let p = TilePredictor::new(&net, (160, 160), m, &options, &device).unwrap();
    assert!(p.shard_rows(0, 0).is_err() && p.shard_rows(3, 3).is_err());
    assert!(p.shard_rows(0, 1000).is_err(), "more shards than tile rows");
}

#[test]
fn tiled_prediction_matches_untiled_away_from_borders_without_seams() {
    use energymap_model::{TileOptions, predict_tiled};
    let _turn = serial();
    let (device, net, sample) = tiny_net_and_scene(3);
    let (rgb, m) = (&sample.scene.rgb, &sample.measurements);
    let whole = TileOptions {
        tile: 160,
        ..TileOptions::default()
    };
    let tiled = TileOptions {
        tile: 96,
        overlap: 32,
        batch_size: 3,
        ..TileOptions::default()
    };
    let mut calls = Vec::new();
    let a = predict_tiled(&net, rgb, m, &whole, &device, &mut |_, _| {}).unwrap();
    let b = predict_tiled(&net, rgb, m, &tiled, &device, &mut |d, t| {
        calls.push((d, t))
    })
    .unwrap();
    assert_eq!((a.tiles, b.tiles), (1, 4));
    assert_eq!(calls.last(), Some(&(4, 4)));
    let (a, b) = (a.map, b.map);
    // Tiles start at 0 and 64: pixels below 64 in both axes are seen by the first tile only,
    // at least 32 px (more than the receptive radius) from its inner edges.
    let mut worst_inner = 0.0f32;
    for y in 0..64 {
        for x in 0..64 {
            worst_inner = worst_inner.max((*a.get(x, y) - *b.get(x, y)).abs());
        }
    }
    assert!(worst_inner < 1e-3, "interior differs by {worst_inner} J/m");
    // Across the blend zone, neighbouring pixels of the tiled map differ no more than those of
    // the untiled one (no seam), and both maps stay close.
    let step = |g: &energymap_grid::Grid<f32>, x: usize, y: usize| {
        let (p, q) = (*g.get(x, y), *g.get(x + 1, y));
        (p < 250.0 && q < 250.0).then(|| (p - q).abs())
    };
    let (mut jump_a, mut jump_b, mut diff) = (0.0f32, 0.0f32, 0.0f32);
    for y in 0..160 {
        for x in 56..104 {
            if let (Some(ja), Some(jb)) = (step(&a, x, y), step(&b, x, y)) {
                jump_a = jump_a.max(ja);
                jump_b = jump_b.max(jb);
            }
            if *a.get(x, y) < 250.0 && *b.get(x, y) < 250.0 {
                diff = diff.max((*a.get(x, y) - *b.get(x, y)).abs());
            }
        }
    }
    assert!(
        jump_b <= 1.5 * jump_a + 1.0,
        "seam: {jump_b} vs {jump_a} J/m"
    );
    assert!(
        diff < 0.2 * (*a.get(80, 80)).max(1.0),
        "blend zone differs by {diff} J/m"
    );
}

#[test]
fn a_run_stopped_mid_epoch_resumes_into_the_same_metrics_rows() {
    let _turn = serial();
    let device = Device::flex();
    let train = || TrainConfig {
        batch_size: 2,
        learning_rate: 3e-3,
        ..TrainConfig::default()
    };
    let schedule = |steps| energymap_model::Schedule {
        steps,
        steps_per_epoch: 2,
        checkpoint_every: 0,
        time_limit: None,
        seed: 5,
        notes: serde_json::Value::Null,
        decay: energymap_model::LrDecay::Constant,
        stop: Default::default(),
    };
    let go = |trainer: &mut Trainer, steps, dir: &std::path::Path| {
        energymap_model::run(
            trainer,
            &mut source(),
            &schedule(steps),
            energymap_model::RunEnv {
                examples: &[],
                untraversable_cost: 250.0,
                out_dir: Some(dir),
                device: &device,
            },
            &mut |_| {},
        )
        .unwrap()
    };
    let whole = tempfile::tempdir().unwrap();
    let net = EnergyNet::new(&tiny(Fusion::Early), &device, 8).unwrap();
    let mut t = Trainer::new(net, train(), &device);
    let straight = go(&mut t, 4, whole.path());

    // Stopped after 3 steps (a partial epoch, as a time limit does), then resumed to 4.
    let cut = tempfile::tempdir().unwrap();
    let net = EnergyNet::new(&tiny(Fusion::Early), &device, 8).unwrap();
    let mut t = Trainer::new(net, train(), &device);
    let partial = go(&mut t, 3, cut.path());
    assert_eq!(partial.last().map(|r| r.step), Some(3));
    let mut t = Trainer::resume(cut.path(), None, train(), &device).unwrap();
    let resumed = go(&mut t, 4, cut.path());
    let steps = |rs: &[energymap_model::EpochRecord]| {
        rs.iter().map(|r| (r.epoch, r.step)).collect::<Vec<_>>()
    };
    assert_eq!(
        steps(&resumed),
        vec![(1, 2), (2, 4)],
        "no repeated partial epoch"
    );
    assert_eq!(steps(&resumed), steps(&straight));
    for (a, b) in straight.iter().zip(&resumed) {
        // The resumed epoch averages its steps before and after the cut.
        assert!(
            (a.train_loss - b.train_loss).abs() <= 1e-4 * a.train_loss.abs().max(1e-6),
            "{} vs {}",
            a.train_loss,
            b.train_loss
        );
    }
}

/// Draws from [`source`], counting them, and fails the draw numbered `fail_at` (from 0).
struct Counted {
    draws: std::sync::Arc<std::sync::atomic::AtomicUsize>,
    fail_at: usize,
}

impl energymap_model::ExampleSource for Counted {
    fn draw(
        &mut self,
        count: usize,
        rng: &mut ChaCha8Rng,
    ) -> energymap_model::Result<Vec<energymap_model::Example>> {
        let k = self.draws.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        if k == self.fail_at {
            return Err(energymap_model::ModelError::BadBatch);
        }
        source().draw(count, rng)
    }
}

#[test]
fn a_run_draws_each_step_once_ahead_and_reports_a_failed_draw() {
    let _turn = serial();
    let device = Device::flex();
    let run = |steps, fail_at| {
        let draws = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let mut counted = Counted {
            draws: draws.clone(),
            fail_at,
        };
        let net = EnergyNet::new(&tiny(Fusion::Early), &device, 8).unwrap();
        let mut t = Trainer::new(
            net,
            TrainConfig {
                batch_size: 1,
                ..TrainConfig::default()
            },
            &device,
        );
        let out = energymap_model::run(
            &mut t,
            &mut counted,
            &energymap_model::Schedule {
                steps,
                steps_per_epoch: 1,
                checkpoint_every: 0,
                time_limit: None,
                seed: 3,
                notes: serde_json::Value::Null,
                decay: energymap_model::LrDecay::Constant,
                stop: Default::default(),
            },
            energymap_model::RunEnv::bare(250.0, &device),
            &mut |_| {},
        );
        (
            out,
            draws.load(std::sync::atomic::Ordering::SeqCst),
            t.steps(),
        )
    };
    // The next step is drawn while one trains, but never a step beyond the run.
    let (out, draws, steps) = run(3, usize::MAX);
    assert_eq!(out.unwrap().len(), 3);
    assert_eq!((draws, steps), (3, 3));
    // Step 2's draw fails while step 1 trains: step 1 still completes, then the error comes.
    let (out, draws, steps) = run(4, 2);
    assert!(matches!(out, Err(energymap_model::ModelError::BadBatch)));
    assert_eq!((draws, steps), (3, 2));
}

#[test]
fn a_save_cut_short_leaves_the_previous_checkpoint_whole() {
    let _turn = serial();
    let device = Device::flex();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let batch = source().draw(2, &mut rng).unwrap();
    let net = EnergyNet::new(&tiny(Fusion::Early), &device, 3).unwrap();
    let mut trainer = Trainer::new(net, TrainConfig::default(), &device);
    let dir = tempfile::tempdir().unwrap();
    trainer.step(&batch).unwrap();
    trainer.save(dir.path(), serde_json::Value::Null).unwrap();
    let first = trainer.snapshot();
    trainer.step(&batch).unwrap();
    trainer.save(dir.path(), serde_json::Value::Null).unwrap();
    let resume = || Trainer::resume(dir.path(), None, TrainConfig::default(), &device);
    assert_eq!(resume().unwrap().steps(), 2);

    // The new optimiser state was written, the weights and description not yet: the
    // checkpoint of step 1 (kept under `.prev` names) is the one that is whole.
    std::fs::write(dir.path().join("optimizer.bpk"), b"half a file").unwrap();
    let resumed = resume().unwrap();
    assert_eq!(resumed.steps(), 1);
    let ex = &batch[0];
    assert_eq!(
        resumed.snapshot().predict(&[ex], 250.0, &device).unwrap(),
        first.predict(&[ex], 250.0, &device).unwrap()
    );
    // Saving again from there gives a whole checkpoint at the usual names.
    resumed.save(dir.path(), serde_json::Value::Null).unwrap();
    assert_eq!(resume().unwrap().steps(), 1);
    let (_, meta) = EnergyNet::load(&dir.path().join("model.bpk"), None, &device).unwrap();
    assert_eq!(meta.step, 1);

    // Cut short right after the current set moved aside: only `.prev` names are left.
    for f in ["model.bpk", "model.bpk.json", "optimizer.bpk"] {
        let p = dir.path().join(f);
        std::fs::rename(&p, dir.path().join(format!("{f}.prev"))).unwrap();
    }
    assert!(energymap_model::checkpoint_exists(
        &dir.path().join("model.bpk")
    ));
    assert_eq!(resume().unwrap().steps(), 1);

    // A checkpoint written before checksums existed loads, and a save over it cut short after
    // moving it aside still finds it.
    let legacy = tempfile::tempdir().unwrap();
    first
        .save(&legacy.path().join("model.bpk"), 1, serde_json::Value::Null)
        .unwrap();
    let json = legacy.path().join("model.bpk.json");
    let mut meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    meta.as_object_mut().unwrap().remove("weights_crc32");
    std::fs::write(&json, meta.to_string()).unwrap();
    let load = || EnergyNet::load(&legacy.path().join("model.bpk"), None, &device);
    assert_eq!(load().unwrap().1.step, 1);
    for f in ["model.bpk", "model.bpk.json"] {
        let p = legacy.path().join(f);
        std::fs::rename(&p, legacy.path().join(format!("{f}.prev"))).unwrap();
    }
    std::fs::write(legacy.path().join("model.bpk"), b"new weights, no JSON yet").unwrap();
    assert_eq!(load().unwrap().1.step, 1);

    // Nothing whole left: a named error, not a panic.
    for f in ["model.bpk.json", "model.bpk.json.prev"] {
        std::fs::write(dir.path().join(f), b"{").unwrap();
    }
    assert!(matches!(resume(), Err(ModelError::Checkpoint { .. })));
}

#[test]
fn a_warmup_ramps_linearly_to_the_step_size_then_holds_it() {
    let d = energymap_model::LrDecay::Warmup { steps: 3 };
    let f: Vec<f64> = (0..6).map(|s| d.factor(s, 6)).collect();
    assert_eq!(f, [0.25, 0.5, 0.75, 1.0, 1.0, 1.0]);
    // The factor depends on the step alone, so a run continued look by look (the held-out
    // check) takes the same steps as one run.
    assert_eq!(d.factor(1, 2), d.factor(1, 600));
    let none = energymap_model::LrDecay::Warmup { steps: 0 };
    assert!((0..10).all(|s| none.factor(s, 10) == 1.0));
}

#[test]
fn cosine_decay_runs_from_the_step_size_to_its_floor() {
    let d = energymap_model::LrDecay::Cosine { floor: 0.05 };
    assert_eq!(d.factor(0, 100), 1.0);
    assert!((d.factor(99, 100) - 0.05).abs() < 1e-12);
    assert!(
        (d.factor(49, 99) - 0.525).abs() < 1e-12,
        "half way: the mean of 1 and the floor"
    );
    let f: Vec<f64> = (0..100).map(|s| d.factor(s, 100)).collect();
    assert!(f.windows(2).all(|w| w[1] <= w[0]), "never rises");
    assert_eq!(
        d.factor(500, 100),
        d.factor(99, 100),
        "past the end stays at the floor"
    );
    assert_eq!(
        d.factor(0, 1),
        1.0,
        "a one-step run takes the configured step"
    );
    assert_eq!(energymap_model::LrDecay::Constant.factor(7, 10), 1.0);
}

/// Data parallelism: with a batch of two identical examples, each of two shards sees the
/// batch's own batch-norm statistics, so a step over two devices is the single-device step,
/// running statistics included (the inference outputs agree too).
#[test]
fn a_data_parallel_step_is_the_single_device_step() {
    let _turn = serial();
    let device = Device::flex();
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let one = source().draw(1, &mut rng).unwrap().remove(0);
    let batch = vec![one.clone(), one];
    let net = EnergyNet::new(&tiny_with(Fusion::Early, Head::Pooled), &device, 7).unwrap();
    let train = TrainConfig {
        learning_rate: 1e-2,
        ..TrainConfig::default()
    };
    let mut single = Trainer::new(net.clone(), train.clone(), &device);
    let mut parallel =
        Trainer::new(net, train, &device).with_data_parallel(&[device.clone(), device.clone()]);
    assert_eq!((single.devices(), parallel.devices()), (1, 2));
    for _ in 0..3 {
        let a = single.step(&batch).unwrap().total;
        let b = parallel.step(&batch).unwrap().total;
        assert!((a - b).abs() <= 1e-4 * a.abs().max(1e-3), "loss {a} vs {b}");
    }
    let ex = example(32, 32, 4);
    let a = single.snapshot().predict(&[&ex], 250.0, &device).unwrap();
    let b = parallel.snapshot().predict(&[&ex], 250.0, &device).unwrap();
    // Measured pixels show e even where the logit says untraversable, and e is not trained
    // on untraversable ground: the two devices' rounding shows there, so they are left out.
    let measured = &ex.input[3 * 32 * 32..];
    for (i, (x, y)) in a[0].as_slice().iter().zip(b[0].as_slice()).enumerate() {
        if measured[i] == 0.0 {
            assert!(
                (x - y).abs() <= 1e-3 * x.abs().max(1.0),
                "{x} vs {y} at {i}"
            );
        }
    }
}

/// `steps` at a constant step size, seed 0, without a time limit.
fn constant_schedule(
    steps: u64,
    steps_per_epoch: u64,
    checkpoint_every: u64,
    stop: energymap_model::StopFlag,
) -> energymap_model::Schedule {
    energymap_model::Schedule {
        steps,
        steps_per_epoch,
        checkpoint_every,
        time_limit: None,
        seed: 0,
        notes: serde_json::Value::Null,
        decay: energymap_model::LrDecay::Constant,
        stop,
    }
}

#[test]
fn a_bad_step_size_or_diverged_weights_write_no_checkpoint() {
    let _turn = serial();
    let device = Device::flex();
    let schedule = constant_schedule(1, 1, 1, Default::default());
    for (lr, needle) in [(f64::NAN, "step size"), (1e38, "no longer finite")] {
        let dir = tempfile::tempdir().unwrap();
        let net = EnergyNet::new(&tiny(Fusion::Early), &device, 1).unwrap();
        let mut trainer = Trainer::new(
            net,
            TrainConfig {
                learning_rate: lr,
                ..TrainConfig::default()
            },
            &device,
        );
        let e = energymap_model::run(
            &mut trainer,
            &mut source(),
            &schedule,
            energymap_model::RunEnv {
                examples: &[],
                untraversable_cost: 250.0,
                out_dir: Some(dir.path()),
                device: &device,
            },
            &mut |_| {},
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains(needle), "lr {lr}: {e}");
        assert!(
            !dir.path().join("model.bpk").exists() && !dir.path().join("model.bpk.json").exists(),
            "lr {lr}: a checkpoint was written"
        );
    }
}

#[test]
fn a_stop_request_ends_the_run_after_the_step_with_a_checkpoint() {
    let _turn = serial();
    let device = Device::flex();
    let stop = energymap_model::StopFlag::default();
    let schedule = constant_schedule(50, 10, 0, stop.clone());
    let dir = tempfile::tempdir().unwrap();
    let net = EnergyNet::new(&tiny(Fusion::Early), &device, 1).unwrap();
    let mut trainer = Trainer::new(net, TrainConfig::default(), &device);
    energymap_model::run(
        &mut trainer,
        &mut source(),
        &schedule,
        energymap_model::RunEnv {
            examples: &[],
            untraversable_cost: 250.0,
            out_dir: Some(dir.path()),
            device: &device,
        },
        &mut |p| {
            if p.step == 3 {
                stop.request();
            }
        },
    )
    .unwrap();
    assert_eq!(trainer.steps(), 3);
    let meta = energymap_model::read_meta(&dir.path().join("model.bpk")).unwrap();
    assert_eq!(meta.step, 3);
}

/// Whatever a checkpoint's JSON or weights hold, loading is a value or an error naming the
/// checkpoint, never a panic (and never an allocation the JSON alone asks for).
#[test]
fn corrupt_checkpoints_are_errors_not_panics() {
    use proptest::prelude::*;
    let _turn = serial();
    let device = Device::flex();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("model.bpk");
    EnergyNet::new(&tiny(Fusion::Early), &device, 1)
        .unwrap()
        .save(&path, 3, serde_json::Value::Null)
        .unwrap();
    let json = std::fs::read(energymap_model::meta_path(&path)).unwrap();
    let weights = std::fs::read(&path).unwrap();
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(96);
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    });
    let edits = |n: usize| prop::collection::vec((0..n, any::<u8>()), 0..8);
    let strategy = (
        edits(json.len()),
        edits(weights.len()),
        0..=weights.len(),
        any::<bool>(),
    );
    runner
        .run(&strategy, |(json_edits, weight_edits, cut, fix_crc)| {
            let case = tempfile::tempdir().unwrap();
            let p = case.path().join("model.bpk");
            let mut w = weights.clone();
            for (i, v) in weight_edits {
                w[i] = v;
            }
            w.truncate(cut);
            let mut j = json.clone();
            if fix_crc {
                // Weights garbled behind a description that vouches for them.
                let mut meta: serde_json::Value = serde_json::from_slice(&json).unwrap();
                meta["weights_crc32"] = crc32fast::hash(&w).into();
                j = serde_json::to_vec(&meta).unwrap();
            } else {
                for (i, v) in json_edits {
                    j[i] = v;
                }
            }
            std::fs::write(&p, &w).unwrap();
            std::fs::write(energymap_model::meta_path(&p), &j).unwrap();
            if let Err(e) = EnergyNet::load(&p, None, &device) {
                let msg = e.to_string();
                prop_assert!(msg.contains("model.bpk"), "{msg}");
            }
            Ok(())
        })
        .unwrap();
}

/// Deterministic given a seed: two trainings from the same seed on the same batches take
/// the same losses and end at the same predictions, bit for bit. The patched kernels sum in
/// a fixed order whatever the thread count (vendor/README.md).
#[test]
fn training_repeats_exactly_from_a_seed() {
    let _serial = serial();
    let device = Device::flex();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let batch = source().draw(3, &mut rng).unwrap();
    let run = || {
        let net = EnergyNet::new(&tiny_with(Fusion::Early, Head::Pooled), &device, 7).unwrap();
        let mut trainer = Trainer::new(net, TrainConfig::default(), &device);
        let losses: Vec<f32> = (0..3)
            .map(|_| trainer.step(&batch).unwrap().total)
            .collect();
        let refs: Vec<&Example> = batch.iter().collect();
        let maps = trainer.snapshot().predict(&refs, 250.0, &device).unwrap();
        (losses, maps)
    };
    let (first, second) = (run(), run());
    assert!(first.0.iter().all(|l| l.is_finite()));
    assert_eq!(first.0, second.0, "losses differ between two runs");
    assert_eq!(first.1, second.1, "predictions differ between two runs");
}

/// The network's raw output on a batch, flattened (a tiny untrained network may call every
/// pixel untraversable, so the maps alone would hide changes).
fn predictions(net: &EnergyNet, batch: &[Example], device: &Device) -> Vec<f32> {
    let refs: Vec<&Example> = batch.iter().collect();
    net.forward(&refs, device)
        .unwrap()
        .into_data()
        .try_to_vec::<f32>()
        .unwrap()
}

/// At step size 0 the weights stay put, so what changes the predictions is batch norm's
/// running statistics: a training-mode step moves them, a frozen one leaves them.
#[test]
fn frozen_batch_norm_keeps_the_running_statistics() {
    let _turn = serial();
    let device = Device::flex();
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let batch = source().draw(2, &mut rng).unwrap();
    let net = EnergyNet::new(&tiny_with(Fusion::Early, Head::Pooled), &device, 9).unwrap();
    let start = predictions(&net, &batch, &device);
    for freeze in [false, true] {
        let train = TrainConfig {
            learning_rate: 0.0,
            freeze_batch_norm: freeze,
            ..TrainConfig::default()
        };
        let mut trainer = Trainer::new(net.clone(), train, &device);
        let loss = trainer.step(&batch).unwrap();
        assert!(loss.total.is_finite());
        let after = predictions(&trainer.snapshot(), &batch, &device);
        if freeze {
            assert_eq!(after, start, "a frozen step moved the running statistics");
        } else {
            assert_ne!(after, start, "a training-mode step left the statistics");
        }
    }
    // Frozen batch norm still learns through its scale and shift, and the convolutions.
    let train = TrainConfig {
        learning_rate: 1e-2,
        freeze_batch_norm: true,
        ..TrainConfig::default()
    };
    let mut trainer = Trainer::new(net.clone(), train, &device);
    trainer.step(&batch).unwrap();
    assert_ne!(predictions(&trainer.snapshot(), &batch, &device), start);
}

/// `Trainable::Decoder` and `Head` leave the encoders as they were; `All` moves them.
#[test]
fn restricted_training_leaves_the_frozen_parts() {
    use energymap_model::{Trainable, encoder_change};
    let _turn = serial();
    let device = Device::flex();
    let mut rng = ChaCha8Rng::seed_from_u64(29);
    let batch = source().draw(2, &mut rng).unwrap();
    for fusion in [Fusion::Early, Fusion::Late] {
        let net = EnergyNet::new(&tiny_with(fusion, Head::Pooled), &device, 3).unwrap();
        let start = predictions(&net, &batch, &device);
        for trainable in [Trainable::All, Trainable::Decoder, Trainable::Head] {
            let train = TrainConfig {
                learning_rate: 1e-2,
                freeze_batch_norm: true,
                trainable,
                ..TrainConfig::default()
            };
            let mut trainer = Trainer::new(net.clone(), train, &device);
            trainer.step(&batch).unwrap();
            trainer.step(&batch).unwrap();
            let tuned = trainer.snapshot();
            let (image, measurement) = encoder_change(&net, &tuned);
            if trainable == Trainable::All {
                assert!(image > 0.0, "{fusion:?} {trainable:?}");
                assert_eq!(measurement > 0.0, fusion == Fusion::Late, "{fusion:?}");
            } else {
                assert_eq!((image, measurement), (0.0, 0.0), "{fusion:?} {trainable:?}");
            }
            assert_ne!(predictions(&tuned, &batch, &device), start, "{trainable:?}");
        }
    }
    // A trainer after a restricted one trains everything again.
    let net = EnergyNet::new(&tiny(Fusion::Early), &device, 3).unwrap();
    let head_only = TrainConfig {
        trainable: energymap_model::Trainable::Head,
        ..TrainConfig::default()
    };
    let restricted = Trainer::new(net.clone(), head_only, &device).snapshot();
    let mut trainer = Trainer::new(restricted, TrainConfig::default(), &device);
    trainer.step(&batch).unwrap();
    assert!(encoder_change(&net, &trainer.snapshot()).0 > 0.0);
}

/// A full pull toward the starting weights undoes every step; a partial one keeps the weights
/// closer to them than no pull; out of range is an error.
#[test]
fn the_pull_toward_the_starting_weights_bounds_the_drift() {
    use energymap_model::encoder_change;
    let _turn = serial();
    let device = Device::flex();
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let batch = source().draw(2, &mut rng).unwrap();
    let net = EnergyNet::new(&tiny_with(Fusion::Early, Head::Pooled), &device, 4).unwrap();
    let drift = |pull: f64| {
        let train = TrainConfig {
            learning_rate: 1e-2,
            freeze_batch_norm: true,
            pull_to_start: pull,
            ..TrainConfig::default()
        };
        let mut trainer = Trainer::new(net.clone(), train, &device);
        for _ in 0..3 {
            trainer.step(&batch).unwrap();
        }
        let tuned = trainer.snapshot();
        (
            encoder_change(&net, &tuned).0,
            predictions(&tuned, &batch, &device),
        )
    };
    let (free, _) = drift(0.0);
    let (half, _) = drift(0.5);
    let (full, full_predictions) = drift(1.0);
    assert!(free > 0.0 && half > 0.0 && half < free, "{free} {half}");
    assert_eq!(full, 0.0);
    assert_eq!(full_predictions, predictions(&net, &batch, &device));
    let bad = TrainConfig {
        pull_to_start: 1.5,
        ..TrainConfig::default()
    };
    assert!(matches!(
        bad.validate(),
        Err(ModelError::InvalidTraining(m)) if m.contains("pull")
    ));
}

/// The held-out check: a step size that wrecks the network is caught and the pretrained
/// weights are kept (the test error unchanged); without folds it takes every step; fewer than
/// two images are an error.
#[test]
fn the_held_out_check_keeps_the_pretrained_network_when_no_step_helps() {
    use energymap_model::{FinetunePlan, choose_steps, finetune_checked};
    let _turn = serial();
    let device = Device::flex();
    let robot = RobotProfile::builtin("husky").unwrap();
    let sample = SampleConfig {
        size: 32,
        ..SampleConfig::default()
    };
    let images: Vec<Vec<energymap_data::Scene>> = (0..3)
        .map(|i| {
            vec![energymap_synthetic::generate(
                Environment::Garden,
                32,
                32,
                40 + i,
            )]
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(37);
    let test = source().draw(2, &mut rng).unwrap();
    let net = pretrained_a_little(&device, &mut rng);
    let plan = FinetunePlan {
        train: TrainConfig {
            learning_rate: 1.0,
            batch_size: 2,
            freeze_batch_norm: true,
            ..TrainConfig::default()
        },
        max_steps: 4,
        check_every: 2,
        folds: 3,
        holdout_draws: 1,
        costs: CostRandomisation::none(),
        warmup_steps: 1,
        min_gain: energymap_model::DEFAULT_MIN_GAIN,
        seed: 5,
        stop: Default::default(),
    };
    let dir = tempfile::tempdir().unwrap();
    let adapted = finetune_checked(
        net.clone(),
        energymap_model::NewSite {
            images: &images,
            robot: &robot,
            sample: &sample,
        },
        &plan,
        &test,
        Some(dir.path()),
        &device,
        &mut |_| {},
    )
    .unwrap();
    let steps: Vec<u64> = adapted.choice.curve.iter().map(|c| c.0).collect();
    assert_eq!(steps, [0, 2, 4]);
    assert!(adapted.choice.curve.iter().all(|c| c.1.is_finite()));
    // The curve is the mean of the folds' own curves, look by look.
    assert_eq!(adapted.choice.folds.len(), plan.folds);
    for (k, &(_, mean)) in adapted.choice.curve.iter().enumerate() {
        let folds: Vec<f64> = adapted.choice.folds.iter().map(|f| f[k]).collect();
        let expected = folds.iter().sum::<f64>() / folds.len() as f64;
        // Relative: a step size of 1 blows the network up, to errors of 1e7.
        assert!(
            (mean - expected).abs() <= 1e-12 * expected.abs().max(1.0),
            "{:?}",
            adapted.choice
        );
    }
    let best = adapted
        .choice
        .curve
        .iter()
        .map(|c| c.1)
        .fold(f64::INFINITY, f64::min);
    assert_eq!(best, adapted.choice.curve[0].1, "{:?}", adapted.choice);
    assert!(adapted.choice.kept_pretrained());
    assert_eq!(adapted.report.after, adapted.report.before);
    assert_eq!(
        predictions(&adapted.net, &test, &device),
        predictions(&net, &test, &device)
    );
    let (kept, _) = EnergyNet::load(&dir.path().join("model.bpk"), None, &device).unwrap();
    assert_eq!(
        predictions(&kept, &test, &device),
        predictions(&net, &test, &device)
    );
    // No folds: no check, every step.
    let unchecked = FinetunePlan {
        folds: 0,
        ..plan.clone()
    };
    let choice = choose_steps(
        &net,
        energymap_model::NewSite {
            images: &images,
            robot: &robot,
            sample: &sample,
        },
        &unchecked,
        &device,
        &mut |_| {},
    );
    assert_eq!(choice.unwrap().steps, 4);
    let one = choose_steps(
        &net,
        energymap_model::NewSite {
            images: &images[..1],
            robot: &robot,
            sample: &sample,
        },
        &plan,
        &device,
        &mut |_| {},
    );
    assert!(matches!(one, Err(ModelError::InvalidTraining(m)) if m.contains("two")));
}

/// A tiny network pretrained a little on the garden (10 steps), so that it is worth keeping.
fn pretrained_a_little(device: &Device, rng: &mut ChaCha8Rng) -> EnergyNet {
    let mut trainer = Trainer::new(
        EnergyNet::new(&tiny_with(Fusion::Early, Head::Pooled), device, 6).unwrap(),
        TrainConfig {
            learning_rate: 3e-3,
            ..TrainConfig::default()
        },
        device,
    );
    for _ in 0..10 {
        let batch = source().draw(2, rng).unwrap();
        trainer.step(&batch).unwrap();
    }
    trainer.snapshot()
}
