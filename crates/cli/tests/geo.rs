//! A field run in map coordinates, end to end, checked with GDAL's own tools where installed
//! (`.ci/run` installs gdal-bin): a GPS log on a UTM GeoTIFF orthophoto -> measurements -> a
//! map GeoTIFF placed like the orthophoto -> a GeoJSON path that `ogrinfo` opens.

use std::path::{Path, PathBuf};
use std::process::Command as Process;

use assert_cmd::Command;
use energymap_geo::{Crs, Projector, georef_of};

fn energymap() -> Command {
    Command::cargo_bin("energymap").unwrap()
}

fn ortho() -> PathBuf {
    manifest_dir().join("../geo/tests/data/ortho_utm40n.tif")
}

fn json_of(a: &assert_cmd::assert::Assert) -> serde_json::Value {
    serde_json::from_slice(&a.get_output().stdout).expect("one JSON object on stdout")
}

/// Output of a GDAL tool, or `None` where GDAL is not installed (a failure under CI).
fn gdal_tool(args: &[&str]) -> Option<String> {
    match Process::new(args[0]).args(&args[1..]).output() {
        Ok(out) => {
            assert!(
                out.status.success(),
                "{args:?}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            Some(String::from_utf8_lossy(&out.stdout).into_owned())
        }
        Err(_) if std::env::var_os("CI").is_none() => {
            eprintln!(
                "{} not found: GDAL checks skipped (apt-get install gdal-bin)",
                args[0]
            );
            None
        }
        Err(e) => panic!("{} (gdal-bin) is required under CI: {e}", args[0]),
    }
}

fn gdalinfo(p: &Path) -> Option<serde_json::Value> {
    let text = gdal_tool(&["gdalinfo", "-json", &p.display().to_string()])?;
    Some(serde_json::from_str(&text).unwrap())
}

/// A drive along image row 48 from column 10 to 80, logged as GPS longitude/latitude every
/// 100 ms at 0.3 m/s, drawing 150 J/m, with the battery manager's negative discharge current.
fn gps_log(dir: &Path) -> PathBuf {
    let g = georef_of(&ortho()).unwrap().unwrap();
    let p = Projector::from_wgs84(&Crs::epsg(32640).unwrap()).unwrap();
    let mut csv = String::from("t_ms,lon,lat,voltage,current\n");
    let (volts, speed) = (24.0, 0.3);
    let amps = 150.0 * speed / volts;
    for k in 0..=700 {
        let col = 10.0 + k as f64 * 0.1;
        let (e, n) = g.transform.apply(col, 48.5);
        let (lon, lat) = p.unproject(e, n).unwrap();
        csv.push_str(&format!(
            "{},{lon:.9},{lat:.9},{volts},{}\n",
            k * 100,
            -amps
        ));
    }
    let path = dir.join("gps.csv");
    std::fs::write(&path, csv).unwrap();
    path
}

#[test]
fn a_gps_log_on_a_utm_orthophoto_gives_a_placed_map_and_a_geojson_path() {
    let dir = tempfile::tempdir().unwrap();
    let measurements = ingest_gps_log(dir.path());
    let map = predict_placed_map(dir.path(), &measurements);
    plan_between_utm_points(dir.path(), &map);
    plan_refuses_points_outside_the_map(dir.path(), &map);
}

/// `ingest` of the GPS log: the drive's length, and one measurement per pixel of its row at
/// the drawn 150 J/m. Returns the measurements CSV.
fn ingest_gps_log(dir: &Path) -> PathBuf {
    let measurements = dir.join("m.csv");
    let a = energymap()
        .args([
            "ingest", "--json", "--units", "lonlat", "--x-col", "lon", "--y-col", "lat",
        ])
        .args([
            "--time-col",
            "t_ms",
            "--time-unit",
            "ms",
            "--current-sign",
            "draw-negative",
        ])
        .arg("--telemetry")
        .arg(gps_log(dir))
        .arg("--image")
        .arg(ortho())
        .arg("--out")
        .arg(&measurements)
        .assert()
        .success();
    let report = json_of(&a);
    assert!(
        (report["distance_m"].as_f64().unwrap() - 21.0).abs() < 0.05,
        "{report}"
    );
    // Columns 10 to 79 (the drive ends on the edge of column 80).
    assert_eq!(report["measured_pixels"], 70, "{report}");
    let csv = std::fs::read_to_string(&measurements).unwrap();
    for line in csv.lines().skip(1) {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        assert_eq!(v[1], 48.0, "{line}");
        assert!((v[2] - 150.0).abs() < 0.5, "{line}");
    }

    measurements
}

/// The map: GP from the measurements (no network needed), placed like the orthophoto.
/// Returns the map GeoTIFF.
fn predict_placed_map(dir: &Path, measurements: &Path) -> PathBuf {
    let map = dir.join("energy.tif");
    let a = energymap()
        .args(["predict", "--method", "gp", "--json", "--image"])
        .arg(ortho())
        .arg("--measurements")
        .arg(measurements)
        .arg("--out")
        .arg(&map)
        .assert()
        .success();
    let report = json_of(&a);
    assert_eq!(report["crs"], "EPSG:32640");
    assert!((report["gsd_m"].as_f64().unwrap() - 0.3).abs() < 1e-9);
    if let (Some(src), Some(out)) = (gdalinfo(&ortho()), gdalinfo(&map)) {
        assert_eq!(out["geoTransform"], src["geoTransform"]);
        assert_eq!(
            out["coordinateSystem"]["wkt"],
            src["coordinateSystem"]["wkt"]
        );
        assert_eq!(out["bands"][0]["noDataValue"], "NaN");
    }

    map
}

/// A path between two points given in UTM metres: its CSV, GeoJSON and waypoints.
fn plan_between_utm_points(dir: &Path, map: &Path) {
    let path = dir.join("path.csv");
    let a = energymap()
        .args(["plan", "--json", "--map"])
        .arg(map)
        .args([
            "--from",
            "325703.05,2788785.45",
            "--to",
            "325725.55,2788774.95",
        ])
        .args(["--waypoint-tolerance", "0.3", "--out"])
        .arg(&path)
        .assert()
        .success();
    let summary = json_of(&a);
    assert_eq!(summary["crs"], "EPSG:32640");
    let text = std::fs::read_to_string(&path).unwrap();
    let header = text.lines().next().unwrap();
    assert!(header.contains("x_map,y_map"), "{header}");
    let first: Vec<f64> = text
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    // --from falls in pixel (10, 48): its centre is 325703.15, 2788785.45.
    assert_eq!((first[0], first[1]), (10.0, 48.0));
    assert!((first[4] - 325_703.15).abs() < 1e-3 && (first[5] - 2_788_785.45).abs() < 1e-3);
    let geojson = dir.join("path.geojson");
    let fc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&geojson).unwrap()).unwrap();
    assert_eq!(
        fc["crs"]["properties"]["name"],
        "urn:ogc:def:crs:EPSG::32640"
    );
    let feature = &fc["features"][0];
    assert_eq!(feature["geometry"]["type"], "LineString");
    assert_eq!(feature["properties"]["energy_j"], summary["energy_j"]);
    let waypoints = std::fs::read_to_string(dir.join("path.waypoints.csv")).unwrap();
    assert_eq!(
        waypoints.lines().count() - 1,
        summary["waypoints"].as_u64().unwrap() as usize
    );
    if let Some(info) = gdal_tool(&[
        "ogrinfo",
        "-ro",
        "-al",
        "-so",
        &geojson.display().to_string(),
    ]) {
        assert!(info.contains("Feature Count: 3"), "{info}");
        assert!(info.contains("UTM zone 40N"), "{info}");
    }
}

/// Outside the map in UTM: named with the map's extent and the --pixels hint.
fn plan_refuses_points_outside_the_map(dir: &Path, map: &Path) {
    let out = energymap()
        .args(["plan", "--map"])
        .arg(map)
        .args(["--from", "10,48", "--to", "80,48", "--out"])
        .arg(dir.join("p2.csv"))
        .assert()
        .failure();
    let err = String::from_utf8_lossy(&out.get_output().stderr).into_owned();
    assert!(
        err.contains("outside the map") && err.contains("--pixels"),
        "{err}"
    );
}

#[test]
fn a_folder_of_images_gives_a_map_each_and_world_files_place_plain_images() {
    let dir = tempfile::tempdir().unwrap();
    let (images, meas, out) = (
        dir.path().join("img"),
        dir.path().join("m"),
        dir.path().join("out"),
    );
    std::fs::create_dir_all(&images).unwrap();
    std::fs::create_dir_all(&meas).unwrap();
    std::fs::copy(ortho(), images.join("a.tif")).unwrap();
    // b: the same pixels as a PNG placed by a world file and a .prj.
    let rgb = image::open(ortho()).unwrap().to_rgb8();
    rgb.save(images.join("b.png")).unwrap();
    std::fs::write(
        images.join("b.pgw"),
        "0.3\n0\n0\n-0.3\n325700.15\n2788799.85\n",
    )
    .unwrap();
    std::fs::write(images.join("b.prj"), crs_wkt()).unwrap();
    for stem in ["a", "b"] {
        std::fs::write(
            meas.join(format!("{stem}.csv")),
            "x_px,y_px,e_j_per_m\n10,10,120\n50,60,180\n",
        )
        .unwrap();
    }
    let a = energymap()
        .args(["predict", "--method", "gp", "--json", "--image"])
        .arg(&images)
        .arg("--measurements")
        .arg(&meas)
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    let maps = json_of(&a)["maps"].as_array().unwrap().clone();
    assert_eq!(maps.len(), 2);
    for m in &maps {
        assert_eq!(m["crs"], "EPSG:32640", "{m}");
    }
    assert!(out.join("a.tif").is_file() && out.join("b.png").is_file());
    let (ga, gb) = (
        georef_of(&out.join("a.tif")).unwrap().unwrap(),
        georef_of(&out.join("b.tif")).unwrap().unwrap(),
    );
    for (x, y) in ga.transform.0.iter().zip(gb.transform.0) {
        assert!(
            (x - y).abs() < 1e-6,
            "{:?} vs {:?}",
            ga.transform,
            gb.transform
        );
    }
    // a carries the orthophoto's own GeoKeys, b those written from the .prj's EPSG code:
    // GDAL spells the datum differently but names one CRS.
    if let (Some(ia), Some(ib)) = (gdalinfo(&out.join("a.tif")), gdalinfo(&out.join("b.tif"))) {
        for info in [&ia, &ib] {
            let wkt = info["coordinateSystem"]["wkt"].as_str().unwrap();
            assert!(wkt.ends_with("ID[\"EPSG\",32640]]"), "{wkt}");
        }
        let gt = |i: &serde_json::Value| -> Vec<f64> {
            serde_json::from_value(i["geoTransform"].clone()).unwrap()
        };
        for (x, y) in gt(&ia).iter().zip(gt(&ib)) {
            assert!((x - y).abs() < 1e-6, "{ia} vs {ib}");
        }
    }

    // A missing measurement file is named before any map is written.
    std::fs::remove_file(meas.join("b.csv")).unwrap();
    let fresh = dir.path().join("out2");
    let o = energymap()
        .args(["predict", "--method", "gp", "--image"])
        .arg(&images)
        .arg("--measurements")
        .arg(&meas)
        .arg("--out")
        .arg(&fresh)
        .assert()
        .failure();
    let err = String::from_utf8_lossy(&o.get_output().stderr).into_owned();
    assert!(err.contains("b.csv"), "{err}");
    assert!(!fresh.exists());
}

#[test]
fn truth_maps_of_a_georeferenced_labelled_folder_are_placed_like_its_images() {
    let dir = tempfile::tempdir().unwrap();
    // Left half land (rover 117 J/m), right half building (untraversable).
    let data = ortho_site(dir.path(), 48, [60, 16, 152]);
    let out = dir.path().join("truth");
    energymap()
        .args(["-q", "truth", "--robot", "rover", "--data"])
        .arg(&data)
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    let placed =
        energymap_geo::read_map(&out.join("a.tif"), energymap_geo::MemoryCap::default()).unwrap();
    assert_eq!(placed.georef, georef_of(&ortho()).unwrap());
    assert_eq!(*placed.map.get(10, 10), 117.0);
    assert!(placed.map.get(60, 10).is_nan());
    if let (Some(src), Some(info)) = (gdalinfo(&ortho()), gdalinfo(&out.join("a.tif"))) {
        assert_eq!(info["geoTransform"], src["geoTransform"]);
        assert_eq!(
            info["coordinateSystem"]["wkt"],
            src["coordinateSystem"]["wkt"]
        );
    }
}

fn crs_wkt() -> &'static str {
    r#"PROJCS["WGS 84 / UTM zone 40N",GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563]],PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433]],PROJECTION["Transverse_Mercator"],PARAMETER["latitude_of_origin",0],PARAMETER["central_meridian",57],PARAMETER["scale_factor",0.9996],PARAMETER["false_easting",500000],PARAMETER["false_northing",0],UNIT["metre",1],AUTHORITY["EPSG","32640"]]"#
}

// The package's directory as cargo gives it at run time (a test binary built in one checkout
// and reused by a target folder shared with another must read this checkout's files), else
// where it was built.
fn manifest_dir() -> std::path::PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")))
}

/// `train --gsd` is the scale the network works at: a georeferenced image at another GSD is
/// resampled to it before cropping (the 96 px test orthophoto is at 0.3 m/px).
#[test]
fn train_puts_a_georeferenced_folder_at_its_gsd() {
    let dir = tempfile::tempdir().unwrap();
    // Land left, road right: both traversable, so every crop is measured.
    let data = ortho_site(dir.path(), 60, [110, 193, 228]);
    let train = |gsd: &str| {
        let mut cmd = energymap();
        cmd.args([
            "-q", "train", "--robot", "rover", "--width", "4", "--depth", "2",
        ])
        .args(["--size", "64", "--steps", "1", "--gsd", gsd, "--data"])
        .arg(&data)
        .arg("--out")
        .arg(dir.path().join(format!("model-{gsd}")));
        cmd
    };
    // At 0.9 m/px the image is 32 px across: too small for a 64 px crop, and the error says so.
    let o = train("0.9").assert().failure();
    let err = String::from_utf8_lossy(&o.get_output().stderr).into_owned();
    assert!(err.contains("a.tif") && err.contains("(32, 32)"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    // At 0.45 m/px it is 64 px, one crop; at its own 0.3 m/px, 96 px.
    train("0.45").assert().success();
    train("0.3").assert().success();
}

/// A labelled folder `site/` under `root` holding the 96 px test orthophoto (`a.tif`) with
/// the Dubai classes: land left of column `split`, the class of colour `right` from there.
fn ortho_site(root: &Path, split: u32, right: [u8; 3]) -> PathBuf {
    let data = root.join("site");
    std::fs::create_dir_all(data.join("images")).unwrap();
    std::fs::create_dir_all(data.join("masks")).unwrap();
    let dubai = manifest_dir().join("../../datasets/dubai-aerial");
    std::fs::copy(dubai.join("classes.toml"), data.join("classes.toml")).unwrap();
    std::fs::copy(ortho(), data.join("images/a.tif")).unwrap();
    let mask = image::RgbImage::from_fn(96, 96, |x, _| {
        image::Rgb(if x < split { [132, 41, 246] } else { right })
    });
    mask.save(data.join("masks/a.png")).unwrap();
    data
}
