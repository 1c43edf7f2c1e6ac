//! ROS 2 end to end, on recordings written by independent writers (`rosbags` and the `mcap`
//! Python library; `.ci/run` runs crates/ros/tests/fixtures/write_bags.py into
//! $ENERGYMAP_ROS_FIXTURES): a bag ingests to the measurements its CSV gives, in every
//! storage and chunk compression; `bag-info` lists it; `export nav2` writes a map and a path
//! that PyYAML, Pillow and `rosbags` read back as map_server and Nav2 do; `predict --shard`
//! over 4 processes joins to the single run bit for bit.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command as Process;

use assert_cmd::Command;

fn energymap() -> Command {
    Command::cargo_bin("energymap").unwrap()
}

/// The fixtures folder, or `None` outside CI where it was not made (a failure under CI).
fn fixtures() -> Option<PathBuf> {
    match std::env::var_os("ENERGYMAP_ROS_FIXTURES") {
        Some(d) => Some(PathBuf::from(d)),
        None if std::env::var_os("CI").is_none() => {
            eprintln!(
                "ENERGYMAP_ROS_FIXTURES not set: ROS checks skipped (python \
                 crates/ros/tests/fixtures/write_bags.py DIR, then set it to DIR)"
            );
            None
        }
        None => panic!("ENERGYMAP_ROS_FIXTURES is required under CI (.ci/run writes it)"),
    }
}

/// The Python with rosbags, PyYAML and Pillow ($ENERGYMAP_ROS_PYTHON).
fn python() -> Option<PathBuf> {
    match std::env::var_os("ENERGYMAP_ROS_PYTHON") {
        Some(p) => Some(PathBuf::from(p)),
        None if std::env::var_os("CI").is_none() => None,
        None => panic!("ENERGYMAP_ROS_PYTHON is required under CI (.ci/run sets it)"),
    }
}

/// Runs a GDAL tool: `false` where GDAL is not installed (a failure under CI).
fn gdal(args: &[String]) -> bool {
    match Process::new(&args[0]).args(&args[1..]).output() {
        Ok(o) => {
            assert!(
                o.status.success(),
                "{args:?}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            true
        }
        Err(_) if std::env::var_os("CI").is_none() => false,
        Err(e) => panic!("{} (gdal-bin) is required under CI: {e}", args[0]),
    }
}

fn json_of(out: &std::process::Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object on stdout")
}

/// A plain 96x64 image at 0.1 m/px: the drives run along y = 3.05 m, x from 1 to 7 m.
fn plain_image(dir: &Path) -> PathBuf {
    let p = dir.join("site.png");
    image::RgbImage::from_fn(96, 64, |x, y| {
        image::Rgb([(x * 2) as u8, (y * 3) as u8, 80])
    })
    .save(&p)
    .unwrap();
    p
}

fn utm_ortho() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../geo/tests/data/ortho_utm40n.tif")
}

/// Measurements CSV as pixel -> e.
fn measurements(p: &Path) -> BTreeMap<(u32, u32), f64> {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            (
                (v[0].parse().unwrap(), v[1].parse().unwrap()),
                v[2].parse().unwrap(),
            )
        })
        .collect()
}

fn ingest(args: &[&str], out: &Path) -> serde_json::Value {
    let o = energymap()
        .arg("ingest")
        .args(args)
        .args(["--json", "--out", &out.display().to_string()])
        .output()
        .unwrap();
    json_of(&o)
}

/// `ingest` of a fixture's CSV: times in ns since the first reading, discharge negative, as
/// write_bags.py writes them; `rest` names the image and its placement.
fn ingest_csv(csv: &Path, rest: &[&str], out: &Path) -> serde_json::Value {
    let csv = csv.display().to_string();
    let mut args = vec![
        "--telemetry",
        &csv,
        "--time-unit",
        "ns",
        "--current-sign",
        "draw-negative",
    ];
    args.extend_from_slice(rest);
    ingest(&args, out)
}

fn assert_same(a: &BTreeMap<(u32, u32), f64>, b: &BTreeMap<(u32, u32), f64>, what: &str) {
    assert_eq!(
        a.keys().collect::<Vec<_>>(),
        b.keys().collect::<Vec<_>>(),
        "{what}: measured pixels"
    );
    for (k, v) in a {
        assert!(
            (v - b[k]).abs() <= 1e-9,
            "{what}: pixel {k:?}: {v} vs {}",
            b[k]
        );
    }
}

#[test]
fn a_bag_ingests_to_the_measurements_of_its_csv_in_every_storage() {
    let Some(fx) = fixtures() else { return };
    let dir = tempfile::tempdir().unwrap();
    let img = plain_image(dir.path());
    let img = img.display().to_string();
    let csv_out = dir.path().join("csv.csv");
    let csv = fx.join("drive.csv");
    let from_csv = ingest_csv(&csv, &["--image", &img, "--gsd", "0.1"], &csv_out);
    let want = measurements(&csv_out);
    assert!(want.len() > 50, "{} pixels", want.len());
    for bag in [
        "drive_mcap",
        "drive_sqlite3",
        "drive_zstd.mcap",
        "drive_lz4.mcap",
    ] {
        let out = dir.path().join(format!("{bag}.csv"));
        let b = fx.join(bag).display().to_string();
        let r = ingest(&["--bag", &b, "--image", &img, "--gsd", "0.1"], &out);
        assert_same(&measurements(&out), &want, bag);
        assert_eq!(r["bag"]["times"], "header stamps");
        assert_eq!(r["bag"]["power_topic"], "/battery");
        let pose = r["bag"]["pose_topic"].as_str().unwrap();
        assert!(
            ["/odom", "/pose", "/amcl_pose"].contains(&pose),
            "{bag}: {pose}"
        );
        assert_eq!(r["bag"]["samples"], 1000);
        assert_eq!(r["samples"], from_csv["samples"], "{bag}");
        let (e_bag, e_csv) = (
            r["energy_j"].as_f64().unwrap(),
            from_csv["energy_j"].as_f64().unwrap(),
        );
        assert!(
            (e_bag - e_csv).abs() <= 1e-9 * e_csv,
            "{bag}: {e_bag} J vs {e_csv} J"
        );
    }
}

#[test]
fn positions_are_interpolated_at_the_battery_stamps_and_gps_fixes_placed() {
    let Some(fx) = fixtures() else { return };
    let dir = tempfile::tempdir().unwrap();
    let img = plain_image(dir.path()).display().to_string();
    // Odometry at 20 Hz, 7 ms after the battery's 50 Hz: numpy interpolated the CSV.
    let (a, b) = (dir.path().join("a.csv"), dir.path().join("b.csv"));
    let csv = fx.join("offset.csv");
    ingest_csv(&csv, &["--image", &img, "--gsd", "0.1"], &a);
    let bag = fx.join("offset_mcap").display().to_string();
    let r = ingest(&["--bag", &bag, "--image", &img, "--gsd", "0.1"], &b);
    assert_same(&measurements(&b), &measurements(&a), "offset");
    // The battery's first reading precedes the first odometry; its last ones follow the last.
    assert_eq!(r["bag"]["before_first_pose"], 1);
    assert!(r["bag"]["after_last_pose"].as_u64().unwrap() > 0);
    // GPS fixes (one without a position) on the UTM orthophoto.
    let ortho = utm_ortho().display().to_string();
    let csv = fx.join("gps.csv");
    ingest_csv(
        &csv,
        &[
            "--image", &ortho, "--units", "lonlat", "--x-col", "lon", "--y-col", "lat",
        ],
        &a,
    );
    let bag = fx.join("gps_mcap").display().to_string();
    let r = ingest(&["--bag", &bag, "--image", &ortho, "--units", "lonlat"], &b);
    assert_same(&measurements(&b), &measurements(&a), "gps");
    assert_eq!(r["bag"]["fixes_without_position"], 1);
    assert_eq!(r["bag"]["pose_type"], "sensor_msgs/msg/NavSatFix");
}

#[test]
fn bag_info_lists_topics_types_counts_and_span() {
    let Some(fx) = fixtures() else { return };
    for bag in ["drive_mcap", "drive_sqlite3", "drive_zstd.mcap"] {
        let o = energymap()
            .args(["bag-info", "--json", &fx.join(bag).display().to_string()])
            .output()
            .unwrap();
        let v = json_of(&o);
        let counts: BTreeMap<String, (String, u64)> = v["topics"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| {
                (
                    t["name"].as_str().unwrap().to_string(),
                    (
                        t["type"].as_str().unwrap().to_string(),
                        t["count"].as_u64().unwrap(),
                    ),
                )
            })
            .collect();
        assert_eq!(
            counts["/battery"],
            ("sensor_msgs/msg/BatteryState".into(), 1000),
            "{bag}"
        );
        assert_eq!(
            counts["/odom"],
            ("nav_msgs/msg/Odometry".into(), 1000),
            "{bag}"
        );
        assert_eq!(counts["/chatter"].1, 5, "{bag}");
        assert_eq!(v["messages"], 2005);
        // 1000 readings at 50 Hz, the chatter at 1 Hz over 4 s: 19.98 s of receive times.
        assert!(
            (v["duration_s"].as_f64().unwrap() - 19.98).abs() < 1e-6,
            "{bag}: {v}"
        );
        let text = energymap()
            .args(["bag-info", &fx.join(bag).display().to_string()])
            .output()
            .unwrap();
        let text = String::from_utf8(text.stdout).unwrap();
        assert!(
            text.contains("Topic: /battery") && text.contains("energymap: power"),
            "{text}"
        );
    }
}

/// A 40x30 georeferenced energy map (UTM 40N, 0.5 m): 100 J/m, a wall in column 20 but
/// for rows 10..12, 200 J/m in the lower half.
fn placed_map(dir: &Path) -> PathBuf {
    let p = dir.join("energy.tif");
    let map = energymap_grid::Grid::from_fn(40, 30, |x, y| {
        if x == 20 && !(10..12).contains(&y) {
            f32::NAN
        } else if y >= 15 {
            200.0
        } else {
            100.0
        }
    });
    let g = energymap_geo::Georef::from_transform(
        energymap_geo::GeoTransform::north_up(325_700.0, 2_788_800.0, 0.5),
        energymap_geo::Crs::epsg(32640).unwrap(),
    );
    let file = std::fs::File::create(&p).unwrap();
    energymap_geo::write_grid(file, &p, &map, &energymap_geo::MapLayout::placed(Some(g))).unwrap();
    p
}

#[test]
fn a_nav2_export_reads_back_as_map_server_and_rosbags_read_it() {
    let dir = tempfile::tempdir().unwrap();
    let map = placed_map(dir.path());
    let path_csv = dir.path().join("path.csv");
    let plan = energymap()
        .args([
            "plan", "--json", "--pixels", "--from", "5,5", "--to", "35,5",
        ])
        .args([
            "--map",
            &map.display().to_string(),
            "--out",
            &path_csv.display().to_string(),
        ])
        .output()
        .unwrap();
    json_of(&plan);
    let prefix = dir.path().join("nav2/site");
    std::fs::create_dir_all(prefix.parent().unwrap()).unwrap();
    let o = energymap()
        .args([
            "export",
            "nav2",
            "--json",
            "--map",
            &map.display().to_string(),
        ])
        .args([
            "--path",
            &path_csv.display().to_string(),
            "--out",
            &prefix.display().to_string(),
        ])
        .output()
        .unwrap();
    let v = json_of(&o);
    assert_eq!(v["occupied_cells"], 28);
    assert_eq!(
        v["origin"],
        serde_json::json!([325_700.0, 2_788_785.0, 0.0])
    );
    // Our own reading of the PGM: 100 J/m -> 50, 200 -> 99, the wall occupied.
    let pgm = std::fs::read(dir.path().join("nav2/site.pgm")).unwrap();
    let cells = &pgm[pgm.len() - 1200..];
    assert_eq!((cells[0], cells[15 * 40], cells[20]), (50, 99, 100));
    let Some(py) = python() else {
        eprintln!("ENERGYMAP_ROS_PYTHON not set: the independent readers are skipped");
        return;
    };
    // The map's values for the reader to check the cells against (null: NaN).
    let placed = energymap_geo::read_map(&map, energymap_geo::MemoryCap::default()).unwrap();
    let rows: Vec<Vec<Option<f32>>> = (0..30)
        .map(|y| {
            (0..40)
                .map(|x| Some(*placed.map.get(x, y)).filter(|v| !v.is_nan()))
                .collect()
        })
        .collect();
    std::fs::write(
        dir.path().join("nav2/site.expected.json"),
        serde_json::to_string(&rows).unwrap(),
    )
    .unwrap();
    let script =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../ros/tests/fixtures/read_nav2.py");
    let out = Process::new(py)
        .arg(script)
        .arg(&prefix)
        .arg(&path_csv)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "read_nav2.py: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn four_shards_join_to_the_single_run_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n).display().to_string();
    let ortho = utm_ortho().display().to_string();
    // A tiny network, trained for two steps: the weights do not matter, the tiling does.
    let data = d("data");
    energymap()
        .args([
            "dataset",
            "--quick",
            "--size",
            "64",
            "--counts",
            "2,1,0,0,0",
            "--out",
            &data,
        ])
        .assert()
        .success();
    energymap()
        .args([
            "train",
            "--data",
            &format!("{data}/cornfield-train"),
            "--robot",
            "rover",
            "--out",
            &d("run"),
            "--size",
            "64",
            "--steps",
            "2",
            "--width",
            "4",
            "--depth",
            "2",
            "--quiet",
        ])
        .assert()
        .success();
    let m = d("m.csv");
    std::fs::write(&m, "x_px,y_px,e_j_per_m\n10,48,150\n11,48,150\n70,20,210\n").unwrap();
    let predict = |out: &str, shard: Option<&str>| {
        let mut c = energymap();
        c.args([
            "predict",
            "--model",
            &d("run"),
            "--image",
            &ortho,
            "--measurements",
            &m,
        ])
        .args(["--tile", "32", "--overlap", "8", "--out", out, "--quiet"]);
        if let Some(s) = shard {
            c.args(["--shard", s]);
        }
        c.assert().success();
    };
    predict(&d("single.tif"), None);
    let pieces: Vec<String> = (0..4).map(|i| d(&format!("piece{i}.tif"))).collect();
    std::thread::scope(|s| {
        for (i, p) in pieces.iter().enumerate() {
            let predict = &predict;
            s.spawn(move || predict(p, Some(&format!("{i}/4"))));
        }
    });
    let mut args = vec!["mosaic".to_string(), "--out".into(), d("joined.tif")];
    args.extend(pieces.iter().rev().cloned());
    energymap().args(&args).assert().success();
    let read = |p: &str| {
        energymap_geo::read_map(Path::new(p), energymap_geo::MemoryCap::default()).unwrap()
    };
    let (single, joined) = (read(&d("single.tif")), read(&d("joined.tif")));
    let bits = |m: &energymap_geo::PlacedMap| {
        m.map
            .as_slice()
            .iter()
            .map(|v| v.to_bits())
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&single), bits(&joined));
    assert_eq!(single.georef, joined.georef);
    // GDAL puts the pieces together by their own placement, to the same map.
    let vrt = d("pieces.vrt");
    let mut build = vec!["gdalbuildvrt".to_string(), "-q".into(), vrt.clone()];
    build.extend(pieces.iter().cloned());
    if gdal(&build) {
        assert!(gdal(&[
            "gdal_translate".into(),
            "-q".into(),
            vrt,
            d("vrt.tif")
        ]));
        assert_eq!(bits(&read(&d("vrt.tif"))), bits(&single));
    }
    // A missing piece is named.
    let o = energymap()
        .args([
            "mosaic",
            "--out",
            &d("bad.tif"),
            &pieces[0],
            &pieces[1],
            &pieces[3],
        ])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&o.stderr).contains("2/4"));
    assert!(!dir.path().join("bad.tif").exists());
}
