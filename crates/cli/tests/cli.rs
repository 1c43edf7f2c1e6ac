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
        "dataset", "ingest", "train", "finetune", "predict", "plan", "eval", "truth", "weights",
        "bag-info", "export", "mosaic",
    ] {
        assert!(text.contains(sub), "--help lacks {sub}");
    }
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

#[test]
fn plan_compares_energy_optimal_and_shortest_paths() {
    let dir = tempfile::tempdir().unwrap();
    // Costly band across the middle, cheap gap on the left: the energy path detours.
    let map = energymap_grid::Grid::from_fn(12, 11, |x, y| {
        if (4..=6).contains(&y) && x > 0 {
            1000.0f32
        } else {
            100.0
        }
    });
    let map_path = dir.path().join("map.tif");
    energymap_geo::write_energy_map(&map_path, &map, None).unwrap();
    let out = dir.path().join("path.csv");
    let run = energymap()
        .args([
            "plan", "--from", "11,0", "--to", "11,10", "--gsd", "0.5", "--json", "--map",
        ])
        .arg(&map_path)
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    let v: serde_json::Value = serde_json::from_slice(&run.get_output().stdout).unwrap();
    for key in [
        "length_m",
        "energy_j",
        "shortest_length_m",
        "shortest_energy_j",
        "savings_pct",
    ] {
        assert!(v[key].is_number(), "{key} missing in {v}");
    }
    assert!(v["savings_pct"].as_f64().unwrap() > 0.0);
    assert!((v["shortest_length_m"].as_f64().unwrap() - 5.0).abs() < 1e-9);
    let csv = std::fs::read_to_string(&out).unwrap();
    assert!(
        csv.starts_with("x_px,y_px,x_m,y_m,e_j_per_m,cumulative_j\n11,0,5.75,0.25,100,0\n"),
        "{csv}"
    );
    let last = csv.lines().last().unwrap();
    let total: f64 = last.rsplit(',').next().unwrap().parse().unwrap();
    assert!((total - v["energy_j"].as_f64().unwrap()).abs() < 1e-6);
    assert!(out.with_extension("png").is_file());

    // Budget and turn cost run too.
    energymap()
        .args([
            "plan", "--from", "11,0", "--to", "11,10", "--budget", "1e9", "--json", "--map",
        ])
        .arg(&map_path)
        .arg("--out")
        .arg(&out)
        .assert()
        .success()
        .stdout(predicate::str::contains("\"optimality_gap\":0.0"));
    energymap()
        .args([
            "plan",
            "--from",
            "11,0",
            "--to",
            "11,10",
            "--turn-cost",
            "50",
            "--map",
        ])
        .arg(&map_path)
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
}

/// A map in the project's convention (NaN walls) holding an infinite e is refused with the
/// pixel named; the same map from another tool, read with `--threshold`, has a wall there.
#[test]
fn plan_refuses_an_infinite_e_unless_a_threshold_prices_walls() {
    let dir = tempfile::tempdir().unwrap();
    // A wall of infinity across the middle but for the gap at x = 0.
    let map = energymap_grid::Grid::from_fn(5, 5, |x, y| {
        if y == 2 && x > 0 {
            f32::INFINITY
        } else {
            100.0
        }
    });
    let map_path = dir.path().join("map.tif");
    energymap_geo::write_energy_map(&map_path, &map, None).unwrap();
    let out = dir.path().join("path.csv");
    let plan = |extra: &[&str]| {
        energymap()
            .args(["plan", "--from", "4,0", "--to", "4,4", "--map"])
            .arg(&map_path)
            .arg("--out")
            .arg(&out)
            .args(extra)
            .assert()
    };
    let refused = plan(&[]).failure();
    let err = String::from_utf8(refused.get_output().stderr.clone()).unwrap();
    assert!(
        err.contains("map.tif") && err.contains("pixel (1, 2)"),
        "{err}"
    );
    assert!(!out.exists(), "nothing written on failure");
    plan(&["--threshold", "250"]).success();
    let csv = std::fs::read_to_string(&out).unwrap();
    assert!(
        csv.lines().any(|l| l.starts_with("0,2,")),
        "through the gap: {csv}"
    );
}

#[test]
fn plan_rejects_bad_endpoints_and_maps() {
    let dir = tempfile::tempdir().unwrap();
    let mut map = energymap_grid::Grid::filled(5, 5, 100.0f32);
    map.set(2, 2, f32::NAN);
    let map_path = dir.path().join("map.npy");
    energymap_geo::write_energy_map(&map_path, &map, None).unwrap();
    let out = dir.path().join("p.csv");
    let fail = |from: &str, to: &str, map: &std::path::Path| {
        let r = energymap()
            .args(["plan", "--from", from, "--to", to, "--map"])
            .arg(map)
            .arg("--out")
            .arg(&out)
            .assert()
            .failure();
        String::from_utf8(r.get_output().stderr.clone()).unwrap()
    };
    assert!(fail("2,2", "4,4", &map_path).contains("start (2, 2) is on an untraversable pixel"));
    assert!(fail("0,0", "9,4", &map_path).contains("--to 9,4 is outside the 5x5 px map"));
    let corrupt = dir.path().join("bad.tif");
    std::fs::write(&corrupt, b"not a tiff").unwrap();
    assert!(fail("0,0", "4,4", &corrupt).contains("bad.tif"));
    let mut walled = energymap_grid::Grid::filled(5, 5, 100.0f32);
    for y in 0..5 {
        walled.set(2, y, f32::NAN);
    }
    let walled_path = dir.path().join("walled.tif");
    energymap_geo::write_energy_map(&walled_path, &walled, None).unwrap();
    assert!(fail("0,0", "4,4", &walled_path).contains("unreachable"));
    assert!(!out.exists());
}

/// One JSON object from a successful run.
fn json_run(args: &[&str]) -> serde_json::Value {
    let out = energymap().args(args).assert().success();
    serde_json::from_slice(&out.get_output().stdout).expect("one JSON object")
}

#[test]
fn ingest_predict_and_plan_take_a_plain_image_at_one_default_gsd() {
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n).display().to_string();
    image::RgbImage::from_pixel(40, 30, image::Rgb([90, 120, 60]))
        .save(d("img.png"))
        .unwrap();
    // 2 m along row 10 at 0.2 m/s, 150 J/m: 30 J/s.
    let mut log = String::from("time,x,y,voltage,current\n");
    for k in 0..=20 {
        log.push_str(&format!(
            "{},{},1.05,24,1.25\n",
            k as f64 * 0.5,
            0.5 + k as f64 * 0.1
        ));
    }
    std::fs::write(d("log.csv"), log).unwrap();
    let i = json_run(&[
        "ingest",
        "--json",
        "--telemetry",
        &d("log.csv"),
        "--image",
        &d("img.png"),
        "--out",
        &d("m.csv"),
    ]);
    let p = json_run(&[
        "predict",
        "--json",
        "--method",
        "gp",
        "--image",
        &d("img.png"),
        "--measurements",
        &d("m.csv"),
        "--out",
        &d("e.tif"),
    ]);
    let q = json_run(&[
        "plan",
        "--json",
        "--map",
        &d("e.tif"),
        "--from",
        "1,1",
        "--to",
        "30,20",
        "--out",
        &d("p.csv"),
    ]);
    for (what, v) in [("ingest", &i), ("predict", &p), ("plan", &q)] {
        assert_eq!(v["gsd_m"], 0.1, "{what}: {v}");
        assert_eq!(v["gsd_source"], "default", "{what}");
    }
    // 2 m of drive at 0.1 m/px lie over 20 pixels of row 10 (columns 5 to 24).
    assert!(
        (i["distance_m"].as_f64().unwrap() - 2.0).abs() < 1e-9,
        "{i}"
    );
    assert_eq!(i["measured_pixels"], 20);
    let flagged = json_run(&[
        "plan",
        "--json",
        "--map",
        &d("e.tif"),
        "--gsd",
        "0.5",
        "--from",
        "1,1",
        "--to",
        "30,20",
        "--out",
        &d("p2.csv"),
    ]);
    assert_eq!(flagged["gsd_source"], "--gsd");
    let ratio = flagged["length_m"].as_f64().unwrap() / q["length_m"].as_f64().unwrap();
    assert!(
        (ratio - 5.0).abs() < 1e-9,
        "lengths scale with the GSD: {ratio}"
    );
}
