//! `energymap suggest` on a UTM orthophoto from a prediction written as `predict
//! --uncertainty` writes it: transects on ground the map calls traversable, within the
//! budget, as CSV, route CSV, picture and GeoJSON in the orthophoto's CRS; and bad input
//! refused with one line and nothing written.

use std::path::{Path, PathBuf};

use assert_cmd::Command;
use energymap_geo::{MemoryCap, Orthophoto, georef_of, write_energy_map};
use energymap_grid::Grid;

fn energymap() -> Command {
    Command::cargo_bin("energymap").unwrap()
}

fn ortho() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../geo/tests/data/ortho_utm40n.tif")
}

/// A wall (NaN, certainly untraversable) over columns 30..40 of every row but the last ten;
/// the map is unsure of the right half.
fn wall(x: usize, y: usize, h: usize) -> bool {
    (30..40).contains(&x) && y + 10 < h
}

/// The prediction files beside `dir/pred.tif`, and measurements along row 5.
fn prediction(dir: &Path) -> (PathBuf, PathBuf, (usize, usize)) {
    let (w, h) = Orthophoto::open(&ortho(), MemoryCap::default())
        .unwrap()
        .size();
    let g = georef_of(&ortho()).unwrap().unwrap();
    let map = Grid::from_fn(w, h, |x, y| if wall(x, y, h) { f32::NAN } else { 120.0 });
    let half = Grid::from_fn(w, h, |x, _| if x > w / 2 { 40.0 } else { 5.0 });
    let p = Grid::from_fn(w, h, |x, y| if wall(x, y, h) { 1.0 } else { 0.0 });
    let pred = dir.join("pred.tif");
    write_energy_map(&pred, &map, Some(&g)).unwrap();
    write_energy_map(&dir.join("pred.e90.tif"), &half, Some(&g)).unwrap();
    write_energy_map(&dir.join("pred.untraversable.tif"), &p, Some(&g)).unwrap();
    let m = dir.join("m.csv");
    let mut csv = String::from("x_px,y_px,e_j_per_m\n");
    for x in 0..20 {
        csv.push_str(&format!("{x},5,120\n"));
    }
    std::fs::write(&m, csv).unwrap();
    (pred, m, (w, h))
}

fn suggest(dir: &Path, pred: &Path, m: &Path, from: &str, extra: &[&str]) -> Command {
    let mut c = energymap();
    c.args(["suggest", "--prediction"])
        .arg(pred)
        .arg("--image")
        .arg(ortho())
        .arg("--measurements")
        .arg(m)
        .args([
            "--from",
            from,
            "--pixels",
            "--lengths",
            "12,20",
            "--stride",
            "2",
        ])
        .arg("--out")
        .arg(dir.join("next.csv"))
        .args(extra);
    c
}

fn outputs(dir: &Path) -> Vec<PathBuf> {
    ["next.csv", "next.route.csv", "next.png", "next.geojson"]
        .iter()
        .map(|f| dir.join(f))
        .collect()
}

#[test]
fn suggest_writes_transects_route_picture_and_geojson_within_the_budget() {
    let dir = tempfile::tempdir().unwrap();
    let (pred, m, (_, h)) = prediction(dir.path());
    let a = suggest(
        dir.path(),
        &pred,
        &m,
        "2,8",
        &["--budget-m", "25", "--count", "3", "--json"],
    )
    .assert()
    .success();
    let v: serde_json::Value = serde_json::from_slice(&a.get_output().stdout).unwrap();
    let legs = v["legs"].as_array().unwrap();
    assert!(!legs.is_empty() && legs.len() <= 3, "{v}");
    assert!(v["metres"].as_f64().unwrap() <= 25.0 + 1e-9, "{v}");
    for p in outputs(dir.path()) {
        assert!(p.is_file(), "{} written", p.display());
    }
    // Every transect cell on ground the map calls traversable.
    let csv = std::fs::read_to_string(dir.path().join("next.csv")).unwrap();
    assert!(csv.starts_with("order,orientation,x0_px"), "{csv}");
    assert!(csv.lines().next().unwrap().ends_with("y1_map"), "{csv}");
    let route = std::fs::read_to_string(dir.path().join("next.route.csv")).unwrap();
    for line in route.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let (x, y): (usize, usize) = (f[3].parse().unwrap(), f[4].parse().unwrap());
        assert!(!wall(x, y, h), "route crosses the wall at ({x}, {y})");
    }
    let gj: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("next.geojson")).unwrap())
            .unwrap();
    assert_eq!(
        gj["crs"]["properties"]["name"],
        "urn:ogc:def:crs:EPSG::32640"
    );
    let names: Vec<&str> = gj["features"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["properties"]["name"].as_str().unwrap())
        .collect();
    assert!(
        names.contains(&"route") && names.contains(&"waypoints"),
        "{names:?}"
    );
    assert_eq!(
        names.iter().filter(|n| n.starts_with("transect")).count(),
        legs.len()
    );
}

#[test]
fn suggest_refuses_bad_input_with_one_line_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let (pred, m, _) = prediction(dir.path());
    let fails = |c: &mut Command, needle: &str| {
        let out = c.assert().failure();
        let err = String::from_utf8(out.get_output().stderr.clone()).unwrap();
        assert!(err.contains(needle), "stderr {err:?} lacks {needle:?}");
        assert!(!err.contains("panicked"), "{err}");
        assert_eq!(err.trim_end().lines().count(), 1, "one line: {err:?}");
        for p in outputs(dir.path()) {
            assert!(!p.exists(), "{} written on failure", p.display());
        }
    };
    let budget = ["--budget-m", "25"];
    fails(&mut suggest(dir.path(), &pred, &m, "33,8", &budget), "wall");
    fails(
        &mut suggest(dir.path(), &pred, &m, "2,8", &["--budget-m", "0.5"]),
        "below the nearest transect",
    );
    let empty = dir.path().join("empty.csv");
    std::fs::write(&empty, "x_px,y_px,e_j_per_m\n").unwrap();
    fails(
        &mut suggest(dir.path(), &pred, &empty, "2,8", &budget),
        "no measurements",
    );
    fails(
        &mut suggest(dir.path(), &pred, &m, "2,8", &["--budget-m", "-3"]),
        "--budget-m",
    );
    fails(
        &mut suggest(dir.path(), &pred, &m, "9999,8", &budget),
        "outside",
    );
    std::fs::remove_file(dir.path().join("pred.e90.tif")).unwrap();
    fails(
        &mut suggest(dir.path(), &pred, &m, "2,8", &budget),
        "pred.e90.tif",
    );
}
