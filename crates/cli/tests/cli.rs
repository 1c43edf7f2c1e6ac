//! End-to-end tests of the `energymap` binary on small inputs.

use assert_cmd::Command;
use predicates::prelude::*;

fn energymap() -> Command {
    Command::cargo_bin("energymap").unwrap()
}

#[test]
fn help_lists_every_subcommand() {
    let out = energymap().arg("--help").assert().success();
    let text = String::from_utf8(out.get_output().stdout.clone()).unwrap();
    for sub in [
        "dataset", "ingest", "train", "finetune", "predict", "plan", "eval",
    ] {
        assert!(text.contains(sub), "--help lacks {sub}");
    }
}

#[test]
fn later_subcommands_say_they_are_not_available() {
    energymap()
        .args(["predict", "--model", "m.mpk"])
        .assert()
        .failure()
        .stderr(predicate::str::contains("not yet available"));
}

#[test]
fn dataset_writes_the_splits() {
    let dir = tempfile::tempdir().unwrap();
    energymap()
        .args([
            "-q",
            "dataset",
            "--size",
            "64",
            "--counts",
            "2,1,1,1,1",
            "--seed",
            "4",
            "--out",
        ])
        .arg(dir.path())
        .assert()
        .success();
    for split in [
        "cornfield-train",
        "cornfield-val",
        "similar-area",
        "garden-train",
        "garden-test",
    ] {
        for sub in ["images", "masks", "measurements", "truth", "transects"] {
            let d = dir.path().join(split).join(sub);
            assert!(
                std::fs::read_dir(&d).unwrap().next().is_some(),
                "{} is empty",
                d.display()
            );
        }
        assert!(dir.path().join(split).join("classes.toml").is_file());
    }
    let m = std::fs::read_to_string(
        dir.path()
            .join("cornfield-train/measurements/cornfield-train_000.csv"),
    )
    .unwrap();
    assert!(m.starts_with("x_px,y_px,e_j_per_m\n"));
}

#[test]
fn ingest_turns_a_log_into_measurements_and_a_picture() {
    let dir = tempfile::tempdir().unwrap();
    let image = dir.path().join("img.png");
    image::RgbImage::from_pixel(40, 30, image::Rgb([90, 120, 60]))
        .save(&image)
        .unwrap();
    let log = dir.path().join("drive.csv");
    let mut csv = String::from("t,px,py,v,i\n");
    for k in 0..30 {
        // 20 V * 3 A = 60 W at 0.5 m/s: 120 J/m.
        csv.push_str(&format!(
            "{},{},1.0,20,3\n",
            k as f64 * 0.2,
            0.2 + k as f64 * 0.1
        ));
    }
    std::fs::write(&log, csv).unwrap();
    let out = dir.path().join("out/m.csv");
    let run = energymap()
        .args([
            "ingest",
            "--gsd",
            "0.1",
            "--json",
            "--time-col",
            "t",
            "--x-col",
            "px",
            "--y-col",
            "py",
        ])
        .args(["--voltage-col", "v", "--current-col", "i", "--telemetry"])
        .arg(&log)
        .arg("--image")
        .arg(&image)
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    let v: serde_json::Value = serde_json::from_slice(&run.get_output().stdout).unwrap();
    assert!(
        (v["energy_j"].as_f64().unwrap() / v["distance_m"].as_f64().unwrap() - 120.0).abs() < 1e-6
    );
    assert!(out.is_file() && out.with_extension("png").is_file());
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(
        text.lines()
            .skip(1)
            .all(|l| l.ends_with(",120.0") || l.ends_with(",120")),
        "{text}"
    );
}

#[test]
fn bad_inputs_fail_with_one_line_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let image = dir.path().join("img.png");
    image::RgbImage::from_pixel(8, 8, image::Rgb([0, 0, 0]))
        .save(&image)
        .unwrap();
    let log = dir.path().join("bad.csv");
    std::fs::write(&log, "time,x,y,voltage,current\n0,0,0,1,1\n0,0.1,0,1,1\n").unwrap();
    let out = dir.path().join("m.csv");
    let run = |log: &std::path::Path| {
        energymap()
            .args(["ingest", "--gsd", "0.1", "--telemetry"])
            .arg(log)
            .arg("--image")
            .arg(&image)
            .arg("--out")
            .arg(&out)
            .assert()
            .failure()
    };
    let r = run(&log);
    let err = String::from_utf8(r.get_output().stderr.clone()).unwrap();
    assert!(err.contains("bad.csv") && err.contains("row 2"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(!err.contains("panicked"));
    run(&dir.path().join("missing.csv")).stderr(predicate::str::contains("missing.csv"));
    assert!(!out.exists(), "nothing written on failure");
}
