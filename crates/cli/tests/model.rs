//! End-to-end tests of `train`, `finetune`, `predict` and `eval` on a tiny network and a
//! small synthetic dataset, including the bad inputs users make.

use std::path::{Path, PathBuf};

use assert_cmd::Command;

fn energymap() -> Command {
    Command::cargo_bin("energymap").unwrap()
}

/// A 64 px dataset: 3 cornfield training images, 2 validation, 5 garden training, 2 test.
fn dataset(root: &Path) -> PathBuf {
    let data = root.join("data");
    energymap()
        .args([
            "-q",
            "dataset",
            "--size",
            "64",
            "--counts",
            "3,2,1,5,2",
            "--out",
        ])
        .arg(&data)
        .assert()
        .success();
    data
}

fn train(data: &Path, out: &Path, extra: &[&str]) -> assert_cmd::assert::Assert {
    energymap()
        .args([
            "-q", "train", "--robot", "rover", "--width", "4", "--depth", "2",
        ])
        .args([
            "--size",
            "64",
            "--steps-per-epoch",
            "2",
            "--checkpoint-every",
            "2",
        ])
        .args(["--lr", "1e-3", "--data"])
        .arg(data.join("cornfield-train"))
        .arg("--val")
        .arg(data.join("cornfield-val"))
        .arg("--out")
        .arg(out)
        .args(extra)
        .assert()
}

/// `energymap predict` of one image with `run`'s network, 32 px tiles overlapping by 8, and
/// `extra` arguments.
fn predict_tiled(run: &Path, image: &Path, m: &Path, out: &Path, extra: &[&str]) -> Command {
    let mut cmd = energymap();
    cmd.arg("predict")
        .args(extra)
        .arg("--model")
        .arg(run)
        .arg("--image")
        .arg(image)
        .arg("--measurements")
        .arg(m)
        .arg("--out")
        .arg(out)
        .args(["--tile", "32", "--overlap", "8"]);
    cmd
}

fn json_of(a: &assert_cmd::assert::Assert) -> serde_json::Value {
    serde_json::from_slice(&a.get_output().stdout).expect("one JSON object on stdout")
}

fn fails_with(cmd: &mut Command, needle: &str) {
    let out = cmd.assert().failure();
    let err = String::from_utf8(out.get_output().stderr.clone()).unwrap();
    assert!(err.contains(needle), "stderr {err:?} lacks {needle:?}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err:?}");
}

#[test]
fn train_resume_predict_eval_and_finetune() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset(dir.path());
    let run = dir.path().join("run");
    train_and_resume(&data, &run);
    predict_both_methods(dir.path(), &data, &run);
    eval_both_methods(&data, &run);
    calibrate_and_predict_uncertainty(dir.path(), &data, &run);
    calibrate_with_a_variance_head(dir.path(), &data, &run);
    calibrate_the_gp(dir.path(), &data);
    finetune_on_garden(dir.path(), &data, &run);
}

/// `calibrate --method gp` writes the GP's calibration to a file of its own, which `predict
/// --method gp --uncertainty --calibration` applies; without --out, or with a file that is no
/// calibration, one line and nothing written.
fn calibrate_the_gp(dir: &Path, data: &Path) {
    let calibrate = |extra: &[&str]| {
        let mut c = energymap();
        c.args([
            "calibrate",
            "--method",
            "gp",
            "--robot",
            "rover",
            "--size",
            "64",
        ])
        .arg("--data")
        .arg(data.join("cornfield-val"))
        .args(extra);
        c
    };
    fails_with(&mut calibrate(&[]), "--out");
    let file = dir.join("gp-calibration.json");
    let file_arg = file.to_str().unwrap();
    let check = data.join("similar-area");
    let args = [
        "--json",
        "--check",
        check.to_str().unwrap(),
        "--out",
        file_arg,
    ];
    let v = json_of(&calibrate(&args).assert().success());
    assert!(
        v["calibration"]["interval"]["q90"].as_f64().unwrap() > 0.0,
        "{v}"
    );
    assert_eq!(v["stored_in"], file_arg, "{v}");
    assert!(v["check"]["inside_90_pct"].as_f64().is_some(), "{v}");
    let image = data.join("cornfield-val/images/cornfield-val_000.png");
    let m = data.join("cornfield-val/measurements/cornfield-val_000.csv");
    let predict = |calibration: &Path, out: &Path| {
        let mut c = energymap();
        c.args([
            "predict",
            "--method",
            "gp",
            "--uncertainty",
            "--json",
            "--calibration",
        ])
        .arg(calibration)
        .arg("--image")
        .arg(&image)
        .arg("--measurements")
        .arg(&m)
        .arg("--out")
        .arg(out);
        c
    };
    let out = dir.join("gp-calibrated.tif");
    let v = json_of(&predict(&file, &out).assert().success());
    assert_eq!(v["uncertainty"]["calibrated"], true, "{v}");
    assert!(dir.join("gp-calibrated.e90.tif").is_file());
    let corrupt = dir.join("not-a-calibration.json");
    std::fs::write(&corrupt, "{\"interval\": 3}").unwrap();
    let out = dir.join("gp-corrupt.tif");
    fails_with(&mut predict(&corrupt, &out), "not-a-calibration.json");
    assert!(!out.exists() && !dir.join("gp-corrupt.e90.tif").exists());
}

/// `train` writes its checkpoint and metrics, refuses to overwrite a run without --resume,
/// continues with it, and refuses to resume into another architecture.
fn train_and_resume(data: &Path, run: &Path) {
    train(data, run, &["--steps", "4"]).success();
    for f in [
        "model.bpk",
        "model.bpk.json",
        "optimizer.bpk",
        "metrics.csv",
    ] {
        assert!(run.join(f).is_file(), "{f} missing");
    }
    let rows = |p: &Path| std::fs::read_to_string(p).unwrap().lines().count() - 1;
    assert_eq!(rows(&run.join("metrics.csv")), 2);
    // A second run into the same folder must say --resume; with it, training continues.
    fails_with(
        energymap()
            .args(["train", "--robot", "rover", "--size", "64", "--width", "4"])
            .args(["--depth", "2", "--data"])
            .arg(data.join("cornfield-train"))
            .arg("--out")
            .arg(run),
        "--resume",
    );
    let a = train(data, run, &["--steps", "6", "--resume", "--json"]).success();
    let v = json_of(&a);
    assert_eq!(v["steps"], 6);
    assert!(v["val"]["mare"].as_f64().unwrap().is_finite());
    assert_eq!(rows(&run.join("metrics.csv")), 3);
    // Resuming into another architecture is refused, naming both.
    let mut cmd = energymap();
    cmd.args([
        "train", "--robot", "rover", "--size", "64", "--width", "8", "--depth", "2",
    ])
    .args(["--steps", "8", "--resume", "--data"])
    .arg(data.join("cornfield-train"))
    .arg("--out")
    .arg(run);
    fails_with(&mut cmd, "base width 4");
}

/// `predict`: the network and the GP, each a float32 TIFF and a colour PNG; the network
/// again with test-time averaging (the same tiles, another map of the same kind).
fn predict_both_methods(dir: &Path, data: &Path, run: &Path) {
    let image = data.join("cornfield-val/images/cornfield-val_000.png");
    let m = data.join("cornfield-val/measurements/cornfield-val_000.csv");
    for (name, method) in [("unet", "unet"), ("gp", "gp"), ("averaged", "unet")] {
        let out = dir.join(format!("{name}.tif"));
        let mut cmd = predict_tiled(run, &image, &m, &out, &["--method", method, "--json"]);
        cmd.args(["--untraversable-cost", "250"]);
        if name == "averaged" {
            cmd.arg("--average-views");
        }
        let v = json_of(&cmd.assert().success());
        assert_eq!(
            (v["width"].as_u64(), v["height"].as_u64()),
            (Some(64), Some(64))
        );
        let map = energymap_geo::read_energy_map(&out, energymap_geo::MemoryCap::default())
            .unwrap()
            .map;
        // With a number for untraversable pixels (NaN otherwise), every pixel is a cost.
        assert!(map.as_slice().iter().all(|e| e.is_finite() && *e >= 0.0));
        assert!(out.with_extension("png").is_file());
        if method == "unet" {
            assert_eq!(v["detail"]["tiles"], 9);
        }
    }
    let read = |name: &str| {
        energymap_geo::read_energy_map(
            &dir.join(format!("{name}.tif")),
            energymap_geo::MemoryCap::default(),
        )
        .unwrap()
        .map
    };
    assert_ne!(read("unet").as_slice(), read("averaged").as_slice());
    predict_at_the_networks_gsd(dir, &image, &m, run);
}

/// An image at 5 cm/px for a network trained at 10 cm/px is predicted at its own pixels;
/// with --at-network-gsd at the network's GSD (half the pixels each way), its map still
/// written at the image's pixels; without a stated GSD that flag is refused.
fn predict_at_the_networks_gsd(dir: &Path, image: &Path, m: &Path, run: &Path) {
    let predict = |name: &str, extra: &[&str]| {
        let out = dir.join(format!("{name}.tif"));
        let mut cmd = predict_tiled(run, image, m, &out, &["--json"]);
        cmd.args(extra);
        (cmd, out)
    };
    let read = |out: &Path| {
        energymap_geo::read_energy_map(out, energymap_geo::MemoryCap::default())
            .unwrap()
            .map
    };
    let (mut cmd, out) = predict("resampled", &["--gsd", "0.05", "--at-network-gsd"]);
    let v = json_of(&cmd.assert().success());
    assert!(
        (v["predicted_at_gsd_m"].as_f64().unwrap() - 0.1).abs() < 1e-6,
        "{v}"
    );
    assert_eq!(
        v["detail"]["resampled"]["network_size"],
        serde_json::json!([32, 32])
    );
    assert_eq!(v["detail"]["network"]["tiles"], 1);
    let map = read(&out);
    assert_eq!((map.width(), map.height()), (64, 64));
    let (mut cmd, out) = predict("native", &["--gsd", "0.05"]);
    let v = json_of(&cmd.assert().success());
    assert_eq!(v["predicted_at_gsd_m"], 0.05);
    assert_eq!(v["detail"]["tiles"], 9);
    assert_ne!(map.as_slice(), read(&out).as_slice());
    let (mut cmd, out) = predict("unstated", &["--at-network-gsd"]);
    fails_with(&mut cmd, "states no GSD");
    assert!(!out.exists());
}

/// `eval`: the same keys for both methods, on the same transects.
fn eval_both_methods(data: &Path, run: &Path) {
    let mut results = Vec::new();
    for method in ["unet", "gp"] {
        let a = energymap()
            .args([
                "eval", "--robot", "rover", "--size", "64", "--method", method, "--json",
            ])
            .arg("--model")
            .arg(run)
            .arg("--data")
            .arg(data.join("cornfield-val"))
            .assert()
            .success();
        let v = json_of(&a);
        for key in ["mare", "mae_j_per_m", "rmse_j_per_m"] {
            assert!(v[key].as_f64().unwrap() > 0.0, "{method} {key}: {v}");
        }
        assert_eq!(v["n_images"], 2);
        results.push(v);
    }
    assert_eq!(results[0]["pixels"], results[1]["pixels"]);
}

/// `calibrate` stores the intervals in the checkpoint; `predict --uncertainty` then writes
/// calibrated 90 % half-widths and probabilities beside the map (the GP its posterior sd, read
/// as a Gaussian).
fn calibrate_and_predict_uncertainty(dir: &Path, data: &Path, run: &Path) {
    let a = energymap()
        .args([
            "calibrate",
            "--robot",
            "rover",
            "--size",
            "64",
            "--json",
            "--model",
        ])
        .arg(run)
        .arg("--data")
        .arg(data.join("cornfield-val"))
        .arg("--check")
        .arg(data.join("similar-area"))
        .assert()
        .success();
    let v = json_of(&a);
    assert!(
        v["calibration"]["interval"]["q90"].as_f64().unwrap() > 0.0,
        "{v}"
    );
    assert!(v["check"]["inside_90_pct"].as_f64().is_some(), "{v}");
    let meta = std::fs::read_to_string(run.join("model.bpk.json")).unwrap();
    assert!(meta.contains("\"calibration\""), "stored: {meta}");
    let image = data.join("cornfield-val/images/cornfield-val_000.png");
    let m = data.join("cornfield-val/measurements/cornfield-val_000.csv");
    for method in ["unet", "gp"] {
        let out = dir.join(format!("unc-{method}.tif"));
        let extra = ["--uncertainty", "--method", method, "--json"];
        let a = predict_tiled(run, &image, &m, &out, &extra)
            .assert()
            .success();
        let v = json_of(&a);
        assert_eq!(v["uncertainty"]["calibrated"], method == "unet", "{v}");
        let read = |name: &str| {
            let p = dir.join(format!("unc-{method}.{name}.tif"));
            energymap_geo::read_energy_map(&p, energymap_geo::MemoryCap::default())
                .unwrap()
                .map
        };
        let half = read("e90");
        let p = read("untraversable");
        assert_eq!((half.width(), half.height()), (64, 64));
        assert!(half.as_slice().iter().all(|h| h.is_finite() && *h >= 0.0));
        assert!(half.as_slice().iter().any(|h| *h > 0.0));
        assert!(p.as_slice().iter().all(|p| (0.0..=1.0).contains(p)));
        assert!(dir.join(format!("unc-{method}.uncertainty.png")).is_file());
    }
    // `suggest` predicts the map and its uncertainty with the network itself, from where the
    // robot measured last. A network of 4 steps may call every run of ground untraversable:
    // then the answer is that one line, and nothing is written.
    let out = dir.join("next.csv");
    let csv = std::fs::read_to_string(&m).unwrap();
    let last: Vec<&str> = csv.lines().last().unwrap().split(',').collect();
    let from = format!("{},{}", last[0], last[1]);
    let output = energymap()
        .args(["suggest", "--json", "--model"])
        .arg(run)
        .arg("--image")
        .arg(&image)
        .arg("--measurements")
        .arg(&m)
        .args([
            "--from",
            &from,
            "--pixels",
            "--budget-m",
            "15",
            "--count",
            "2",
        ])
        .args(["--lengths", "8,12", "--stride", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    if output.status.success() {
        let v: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
        assert_eq!(v["calibrated"], true, "{v}");
        assert!(v["metres"].as_f64().unwrap() <= 15.0 + 1e-9, "{v}");
        assert!(out.is_file() && out.with_extension("png").is_file());
    } else {
        let err = String::from_utf8_lossy(&output.stderr);
        assert!(err.contains("no candidate transect"), "{err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(!out.exists() && !out.with_extension("png").exists());
    }
}

/// With a variance head, the calibration says so and `predict --uncertainty` takes its spread
/// from it, one pass per tile.
fn calibrate_with_a_variance_head(dir: &Path, data: &Path, run: &Path) {
    let image = data.join("cornfield-val/images/cornfield-val_000.png");
    let m = data.join("cornfield-val/measurements/cornfield-val_000.csv");
    let a = energymap()
        .args(["calibrate", "--robot", "rover", "--size", "64", "--json"])
        .args(["--spread", "head", "--model"])
        .arg(run)
        .arg("--data")
        .arg(data.join("cornfield-val"))
        .assert()
        .success();
    let v = json_of(&a);
    assert_eq!(v["calibration"]["spread"]["kind"], "head", "{v}");
    let out = dir.join("unc-head.tif");
    let a = predict_tiled(run, &image, &m, &out, &["--uncertainty", "--json"])
        .assert()
        .success();
    let v = json_of(&a);
    assert_eq!(
        v["uncertainty"]["calibration"]["spread"]["kind"], "head",
        "{v}"
    );
    let p = dir.join("unc-head.e90.tif");
    let half = energymap_geo::read_energy_map(&p, energymap_geo::MemoryCap::default())
        .unwrap()
        .map;
    assert!(half.as_slice().iter().all(|h| h.is_finite() && *h >= 0.0));
    assert!(half.as_slice().iter().any(|h| *h > 0.0));
}

/// `finetune`: 4 garden images with the Husky, tested on the fifth.
fn finetune_on_garden(dir: &Path, data: &Path, run: &Path) {
    let tuned = dir.join("tuned");
    let a = energymap()
        .args([
            "finetune", "--robot", "husky", "--size", "64", "--steps", "4", "--json",
        ])
        .arg("--model")
        .arg(run.join("model.bpk"))
        .arg("--data")
        .arg(data.join("garden-train"))
        .arg("--out")
        .arg(&tuned)
        .assert()
        .success();
    let v = json_of(&a);
    assert!(v["before"]["mare"].as_f64().unwrap() > 0.0);
    assert!(v["after"]["mare"].as_f64().unwrap() > 0.0);
    assert!(v["seconds"].as_f64().unwrap() > 0.0);
    // The held-out check (2 folds of 2 images, looks at steps 0 and 4) chose the steps, or
    // none (a gain under --min-gain's default 1 % is none); the result is written either way
    // and says which.
    let curve = v["check"]["curve"].as_array().unwrap();
    assert_eq!(curve.len(), 2, "{v}");
    let (at0, at4) = (curve[0][1].as_f64().unwrap(), curve[1][1].as_f64().unwrap());
    let expected = if at4 < 0.99 * at0 { 4 } else { 0 };
    assert_eq!(v["steps"], expected, "{v}");
    assert_eq!(v["check"]["steps"], expected, "{v}");
    assert_eq!(v["kept_pretrained"], expected == 0, "{v}");
    if expected == 0 {
        assert_eq!(v["after"], v["before"], "{v}");
    }
    assert!(tuned.join("model.bpk").is_file());
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tuned.join("model.bpk.json")).unwrap())
            .unwrap();
    assert_eq!(meta["notes"]["run"]["robot"], "husky");
}

#[test]
fn bad_model_inputs_fail_with_one_line_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let data = dataset(dir.path());
    let image = data.join("cornfield-val/images/cornfield-val_000.png");
    let m = data.join("cornfield-val/measurements/cornfield-val_000.csv");
    let predict = |model: &Path, image: &Path, m: &Path| {
        let mut c = energymap();
        c.arg("predict")
            .arg("--model")
            .arg(model)
            .arg("--image")
            .arg(image)
            .arg("--measurements")
            .arg(m)
            .arg("--out")
            .arg(dir.path().join("out.tif"));
        c
    };
    let missing = dir.path().join("nothing/model.bpk");
    fails_with(&mut predict(&missing, &image, &m), "nothing/model.bpk");

    // A corrupt checkpoint: valid JSON beside garbage weights.
    let run = dir.path().join("run");
    train(&data, &run, &["--steps", "1"]).success();
    std::fs::write(run.join("model.bpk"), b"not a burnpack").unwrap();
    fails_with(&mut predict(&run, &image, &m), "model.bpk");

    let run = dir.path().join("run2");
    train(&data, &run, &["--steps", "1"]).success();
    fails_with(
        &mut predict(&run, &dir.path().join("absent.png"), &m),
        "absent.png",
    );
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "x_px,y_px,e_j_per_m\n3,4,120\n5,6,NaN\n").unwrap();
    fails_with(&mut predict(&run, &image, &bad), "bad.csv");
    std::fs::write(&bad, "x_px,y_px,e_j_per_m\n300,4,120\n").unwrap();
    fails_with(&mut predict(&run, &image, &bad), "bad.csv");
    assert!(!dir.path().join("out.tif").exists(), "no output on failure");

    fails_with(
        predict(&run, &image, &m).args(["--device", "tpu"]),
        "device \"tpu\"",
    );
    fails_with(
        energymap()
            .args(["eval", "--robot", "segway", "--data"])
            .arg(data.join("cornfield-val"))
            .arg("--model")
            .arg(&run),
        "segway",
    );
    fails_with(
        energymap()
            .args([
                "finetune", "--robot", "husky", "--size", "64", "--images", "9",
            ])
            .arg("--model")
            .arg(&run)
            .arg("--data")
            .arg(data.join("garden-train"))
            .arg("--out")
            .arg(dir.path().join("t")),
        "--images 9",
    );
    fails_with(
        energymap()
            .args(["eval", "--robot", "rover", "--size", "128", "--data"])
            .arg(data.join("cornfield-val"))
            .arg("--model")
            .arg(&run),
        "smaller than the 128x128 tile",
    );
}
