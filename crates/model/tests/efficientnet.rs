//! The pretrained encoder against the original: EfficientNet-Lite0's ImageNet logits on fixed
//! images equal PyTorch's on the same checkpoint (`tests/data/efficientnet_lite0_logits.json`,
//! made by `experiments/efficientnet_torch.py reference`), and the U-Net on it starts from
//! the pretrained response.
//!
//! The weights come from the user's weights folder, fetched there once (CI fetches them; a
//! machine with neither the files nor the network skips, saying so).

use std::path::Path;
use std::sync::{Mutex, MutexGuard};

use burn::tensor::{Device, Tensor, TensorData};
use energymap_model::efficientnet::{EfficientNetLite0, IMAGENET_MEAN, IMAGENET_STD};
use energymap_model::{
    Backbone, EnergyNet, Example, Fusion, Head, ModelError, UNetConfig, pretrained,
};
use energymap_weights::{Network, WeightsError};
use serde::Deserialize;

#[derive(Deserialize)]
struct Reference {
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    image: String,
    top5: Vec<usize>,
    logits: Vec<f64>,
}

/// One test at a time on the device: burn's generator is the device's, shared by the tests'
/// threads, and a test that compares two networks built from one seed needs nothing else to
/// seed it or draw from it meanwhile.
fn serial() -> MutexGuard<'static, ()> {
    static DEVICE: Mutex<()> = Mutex::new(());
    DEVICE
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// EfficientNet-Lite0 from the converted checkpoint, or `None` (skip) off CI without network.
fn lite0(device: &Device) -> Option<EfficientNetLite0> {
    let dir = energymap_weights::default_dir();
    match pretrained::lite0(&dir, Network::Allowed, device) {
        Ok((net, _)) => Some(net),
        Err(ModelError::Weights(e @ WeightsError::Download { .. }))
            if std::env::var_os("CI").is_none() =>
        {
            eprintln!("skipped (no network, and not under CI): {e}");
            None
        }
        Err(e) => panic!("{e}"),
    }
}

#[test]
fn imagenet_logits_match_pytorch_on_the_same_checkpoint() {
    let _serial = serial();
    let device = Device::flex();
    let Some(net) = lite0(&device) else { return };
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let text = std::fs::read_to_string(data.join("efficientnet_lite0_logits.json")).unwrap();
    let reference: Reference = serde_json::from_str(&text).unwrap();
    assert_eq!(reference.cases.len(), 4);
    let mut worst = 0.0f64;
    for case in &reference.cases {
        let img = image::open(data.join(&case.image)).unwrap().to_rgb8();
        let (w, h) = img.dimensions();
        let (w, h) = (w as usize, h as usize);
        let mut input = vec![0.0f32; 3 * w * h];
        for (i, p) in img.pixels().enumerate() {
            for c in 0..3 {
                input[c * w * h + i] = (f32::from(p.0[c]) - IMAGENET_MEAN) / IMAGENET_STD;
            }
        }
        let x = Tensor::<4>::from_data(TensorData::new(input, [1, 3, h, w]), &device);
        let logits: Vec<f32> = net
            .logits(x)
            .expect("the converted network has its classifier")
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        assert_eq!(logits.len(), 1000);
        for (k, (&ours, &theirs)) in logits.iter().zip(&case.logits).enumerate() {
            let diff = (f64::from(ours) - theirs).abs();
            worst = worst.max(diff);
            assert!(
                diff <= 1e-4,
                "{}: logit {k} is {ours}, PyTorch {theirs}",
                case.image
            );
        }
        let mut order: Vec<usize> = (0..1000).collect();
        order.sort_by(|&a, &b| logits[b].total_cmp(&logits[a]));
        assert_eq!(order[..5], case.top5[..], "{}: top-5", case.image);
    }
    eprintln!("largest logit difference from PyTorch: {worst:.2e}");
}

/// The early-fusion U-Net's stem starts as the pretrained one with a zero filter for the
/// measurement channel, so at step 0 the encoder responds to RGB exactly as on ImageNet.
#[test]
fn the_measurement_channel_enters_the_pretrained_stem_with_zero_weights() {
    let _serial = serial();
    let device = Device::flex();
    let Some(reference) = lite0(&device) else {
        return;
    };
    let config = lite_config(Fusion::Early, Head::Pooled);
    let net = EnergyNet::new(&config, &device, 1).unwrap();
    let (stem, measurement) = net.unet().first_convolutions();
    assert!(measurement.is_none());
    assert_eq!(stem.dims(), [32, 4, 3, 3]);
    let values = |t: Tensor<4>| t.into_data().try_to_vec::<f32>().unwrap();
    let original = values(reference.stem_weight());
    let stem = values(stem);
    for o in 0..32 {
        for c in 0..4 {
            for k in 0..9 {
                let v = stem[(o * 4 + c) * 9 + k];
                if c == 3 {
                    assert_eq!(v, 0.0, "filter {o}, measurement tap {k}");
                } else {
                    assert_eq!(v, original[(o * 3 + c) * 9 + k], "filter {o}, channel {c}");
                }
            }
        }
    }
    // It predicts a whole map of an image whose sides are multiples of 32, and refuses others.
    let (rgb, measurements) = scene(64);
    let ex = Example::new(&rgb, &measurements).unwrap();
    let map = net.predict(&[&ex], 250.0, &device).unwrap().remove(0);
    assert_eq!((map.width(), map.height()), (64, 64));
    assert!(map.as_slice().iter().all(|v| v.is_finite() && *v >= 0.0));
    let (rgb, measurements) = scene(48);
    let ex = Example::new(&rgb, &measurements).unwrap();
    let err = net.predict(&[&ex], 250.0, &device).unwrap_err();
    assert!(err.to_string().contains("2^5 = 32"), "{err}");
}

/// Late fusion over the pretrained encoder: a measurement encoder of its own, every level
/// fused, and a checkpoint that reads back as the same network with no flag.
#[test]
fn a_late_fusion_pretrained_network_round_trips_through_a_checkpoint() {
    let _serial = serial();
    let device = Device::flex();
    if lite0(&device).is_none() {
        return;
    }
    let config = lite_config(Fusion::Late, Head::Direct);
    let net = EnergyNet::new(&config, &device, 2).unwrap();
    let (stem, measurement) = net.unet().first_convolutions();
    assert_eq!(stem.dims(), [32, 3, 3, 3]);
    assert_eq!(measurement.map(|m| m.dims()), Some([4, 1, 3, 3]));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("model.bpk");
    net.save(&path, 0, serde_json::Value::Null).unwrap();
    let (back, meta) = EnergyNet::load(&path, None, &device).unwrap();
    assert_eq!(meta.config, config);
    let (rgb, measurements) = scene(32);
    let ex = Example::new(&rgb, &measurements).unwrap();
    let a = net.predict(&[&ex], 250.0, &device).unwrap().remove(0);
    let b = back.predict(&[&ex], 250.0, &device).unwrap().remove(0);
    assert_eq!(a.as_slice(), b.as_slice());
    // A scratch configuration is refused for it, naming both.
    let scratch = UNetConfig {
        encoder: Backbone::Scratch,
        depth: 5,
        ..config.clone()
    };
    let err = EnergyNet::load(&path, Some(&scratch), &device).unwrap_err();
    assert!(err.to_string().contains("EfficientNet-Lite0"), "{err}");
}

/// A width-8 U-Net on the pretrained encoder.
fn lite_config(fusion: Fusion, head: Head) -> UNetConfig {
    UNetConfig {
        base_width: 8,
        depth: energymap_model::LITE0_DEPTH,
        fusion,
        head,
        encoder: Backbone::EfficientNetLite0,
    }
}

/// A measured `size` px cornfield scene (the Rover).
fn scene(size: usize) -> (image::RgbImage, energymap_data::Measurements) {
    let robot = energymap_data::RobotProfile::builtin("rover").unwrap();
    let config = energymap_data::SampleConfig {
        size,
        ..energymap_data::SampleConfig::default()
    };
    let sample = energymap_synthetic::generate_sample(
        energymap_data::Environment::Cornfield,
        &robot,
        &config,
        3,
    )
    .unwrap();
    (sample.scene.rgb, sample.measurements)
}

/// A first run converts the checkpoint and a later one reads the burnpack: both must build the
/// same network from the same seed, since the U-Net's new layers are initialised from the
/// device's generator after the encoder is loaded. They did not, and a first `reproduce`
/// trained other networks than every later one (quick profile: 4.09 % against 4.89 % synthetic
/// validation error on the pretrained encoder).
#[test]
fn a_first_run_that_converts_the_weights_builds_the_network_a_later_run_does() {
    let _serial = serial();
    let device = Device::flex();
    if lite0(&device).is_none() {
        return;
    }
    let cached = energymap_weights::default_dir();
    let wheel = energymap_weights::EFFICIENTNET_LITE0.wheel;
    let fresh = tempfile::tempdir().unwrap();
    std::fs::copy(cached.join(wheel), fresh.path().join(wheel)).unwrap();
    let config = lite_config(Fusion::Early, Head::Pooled);
    let (rgb, measurements) = scene(32);
    let example = Example::new(&rgb, &measurements).unwrap();
    let output = |weights: &Path| {
        let net = EnergyNet::with_weights_in(&config, &device, 7, weights).unwrap();
        net.forward(&[&example], &device)
            .unwrap()
            .into_data()
            .try_to_vec::<f32>()
            .unwrap()
    };
    let converting = output(fresh.path());
    assert!(
        pretrained::lite0_path(fresh.path()).is_file(),
        "the first run converts"
    );
    assert_eq!(converting, output(fresh.path()), "converting, then reading");
    assert_eq!(
        converting,
        output(&cached),
        "converting, then the user's folder"
    );
}
