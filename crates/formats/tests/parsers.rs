//! Every parser of user files, fed random and mutated input: each returns a value or an error,
//! never panics, and an error is one line. Bounded: a fixed number of cases per parser
//! (`PROPTEST_CASES` raises it for a longer local run).

use std::path::Path;

use energymap_data::{ClassTable, Measurements, RobotProfile};

use energymap_formats::MeasurementsCsv;
use energymap_formats::io::{read_npy, write_npy};
use energymap_formats::{Telemetry, TelemetryConfig};
use energymap_grid::Grid;
use proptest::prelude::*;

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(160),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// An error message on one line.
fn one_line<T>(r: Result<T, energymap_formats::Error>) -> Result<(), TestCaseError> {
    if let Err(e) = r {
        let msg = e.to_string();
        prop_assert!(!msg.contains('\n'), "multi-line error: {msg:?}");
    }
    Ok(())
}

/// Text that looks like a CSV of numbers, with the odd cells real files have.
fn csv_text(header: &'static str) -> impl Strategy<Value = String> {
    let cell = prop_oneof![
        4 => (-1e3f64..1e3).prop_map(|v| v.to_string()),
        2 => (0u32..64).prop_map(|v| v.to_string()),
        1 => Just(String::new()),
        1 => Just("NaN".to_string()),
        1 => Just("1e39".to_string()),
        1 => Just("-inf".to_string()),
        1 => Just("\"12\"".to_string()),
        1 => "[a-z ,;\"\\\\]{0,6}",
        1 => Just("18446744073709551616".to_string()),
    ];
    let row = prop::collection::vec(cell, 0..8).prop_map(|cells| cells.join(","));
    prop::collection::vec(row, 0..30).prop_map(move |rows| {
        let mut s = String::from(header);
        for r in rows {
            s.push('\n');
            s.push_str(&r);
        }
        s
    })
}

/// Bytes of a valid file with a few of them overwritten, cut short or extended.
fn mutated(valid: Vec<u8>) -> impl Strategy<Value = Vec<u8>> {
    let n = valid.len();
    (
        prop::collection::vec((0..n, any::<u8>()), 0..12),
        0..=n + 8,
        prop::collection::vec(any::<u8>(), 0..8),
    )
        .prop_map(move |(edits, cut, tail)| {
            let mut b = valid.clone();
            for (i, v) in edits {
                b[i] = v;
            }
            b.truncate(cut);
            if cut > n {
                b.extend(tail);
            }
            b
        })
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn valid_npy() -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("m.npy");
    write_npy(&p, &Grid::from_fn(6, 5, |x, y| (x + y) as f32)).unwrap();
    std::fs::read(p).unwrap()
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn measurements_csv(text in csv_text("x_px,y_px,e_j_per_m")) {
        let dir = tempfile::tempdir().unwrap();
        let p = write(dir.path(), "m.csv", text.as_bytes());
        let r = Measurements::read_csv(&p, 40, 30);
        if let Ok(m) = &r {
            prop_assert!(m.points().iter().all(|p| p.e.is_finite() && p.x < 40 && p.y < 30));
        }
        one_line(r)?;
    }

    #[test]
    fn measurements_csv_bytes(bytes in prop::collection::vec(any::<u8>(), 0..200)) {
        let dir = tempfile::tempdir().unwrap();
        let p = write(dir.path(), "m.csv", &bytes);
        one_line(Measurements::read_csv(&p, 40, 30))?;
    }

    #[test]
    fn telemetry_csv(text in csv_text("time,x,y,voltage,current")) {
        let dir = tempfile::tempdir().unwrap();
        let p = write(dir.path(), "log.csv", text.as_bytes());
        match Telemetry::read(&p, &TelemetryConfig::default()) {
            Ok(t) => one_line(t.to_measurements(64, 64))?,
            Err(e) => one_line::<()>(Err(e))?,
        }
    }

    #[test]
    fn telemetry_parquet(bytes in mutated(valid_parquet())) {
        let dir = tempfile::tempdir().unwrap();
        let p = write(dir.path(), "log.parquet", &bytes);
        match Telemetry::read(&p, &TelemetryConfig::default()) {
            Ok(t) => one_line(t.to_measurements(64, 64))?,
            Err(e) => one_line::<()>(Err(e))?,
        }
    }

    #[test]
    fn robot_toml(text in robot_text()) {
        let dir = tempfile::tempdir().unwrap();
        let p = write(dir.path(), "bot.toml", text.as_bytes());
        let r = RobotProfile::from_toml_file(&p);
        if let Ok(bot) = &r {
            prop_assert!(bot.validate().is_ok());
        }
        one_line(r.map_err(energymap_formats::Error::from))?;
    }

    #[test]
    fn classes_toml(text in classes_text()) {
        one_line(ClassTable::from_toml_str(&text).map_err(energymap_formats::Error::from))?;
    }

    #[test]
    fn npy(bytes in mutated(valid_npy())) {
        let dir = tempfile::tempdir().unwrap();
        let p = write(dir.path(), "m.npy", &bytes);
        one_line(read_npy(&p))?;
    }

    #[test]
    fn npy_header_shapes(h in any::<u64>(), w in any::<u64>(), f8 in any::<bool>(), data in 0usize..64) {
        let dir = tempfile::tempdir().unwrap();
        let dtype = if f8 { "<f8" } else { "<f4" };
        let mut header = format!("{{'descr': '{dtype}', 'fortran_order': False, 'shape': ({h}, {w}), }}");
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
        bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
        bytes.extend_from_slice(header.as_bytes());
        bytes.extend(std::iter::repeat_n(0u8, data));
        let p = write(dir.path(), "m.npy", &bytes);
        one_line(read_npy(&p))?;
    }
}

fn valid_parquet() -> Vec<u8> {
    use polars::prelude::*;
    let mut df = df!(
        "time" => [0.0f64, 0.2, 0.4, 0.6],
        "x" => [0.0f64, 0.1, 0.2, 0.3],
        "y" => [1.0f64, 1.0, 1.0, 1.0],
        "voltage" => [24.0f64, 24.0, 24.0, 24.0],
        "current" => [2.0f64, 2.0, 2.0, 2.0],
    )
    .unwrap();
    let mut bytes = Vec::new();
    ParquetWriter::new(&mut bytes).finish(&mut df).unwrap();
    bytes
}

fn toml_value() -> impl Strategy<Value = String> {
    prop_oneof![
        (-1e4f64..1e4).prop_map(|v| format!("{v:?}")),
        (-5i64..300).prop_map(|v| v.to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("true".to_string()),
        Just("\"text\"".to_string()),
        Just("[1, 2, 3]".to_string()),
        Just("[1, 2, 300]".to_string()),
        Just("{ a = 1 }".to_string()),
        "[a-z\"\\[\\]={} ]{0,8}",
    ]
}

fn robot_text() -> impl Strategy<Value = String> {
    let key = prop_oneof![
        Just("name"),
        Just("noise_std"),
        Just("untraversable_cost"),
        Just("nois_std"),
        Just("dirt"),
    ];
    (
        prop::collection::vec((key, toml_value()), 0..4),
        prop::collection::vec(("[a-z]{1,6}", toml_value()), 0..4),
        any::<bool>(),
    )
        .prop_map(|(top, costs, with_costs)| {
            let mut s = String::new();
            for (k, v) in top {
                s.push_str(&format!("{k} = {v}\n"));
            }
            if with_costs {
                s.push_str("[costs]\n");
            }
            for (k, v) in costs {
                s.push_str(&format!("{k} = {v}\n"));
            }
            s
        })
}

fn classes_text() -> impl Strategy<Value = String> {
    let key = prop_oneof![
        Just("name".to_string()),
        Just("rgb".to_string()),
        Just("traversable".to_string()),
        Just("ignore".to_string()),
        "[a-z]{1,6}",
    ];
    let class = prop::collection::vec((key, toml_value()), 0..6);
    (prop::collection::vec(class, 0..4), any::<bool>()).prop_map(|(classes, stray)| {
        let mut s = String::new();
        if stray {
            s.push_str("version = 2\n");
        }
        for c in classes {
            s.push_str("[[class]]\n");
            for (k, v) in c {
                s.push_str(&format!("{k} = {v}\n"));
            }
        }
        s
    })
}
