//! The energy-map reader fed mutated GeoTIFFs: each gives a map or an error, never a panic,
//! and an error is one line that names the file. Bounded: a fixed number of cases
//! (`PROPTEST_CASES` raises it for a longer local run).

use energymap_geo::{MemoryCap, read_energy_map, write_energy_map};
use energymap_grid::{Crs, GeoTransform, Georef, Grid};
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

/// A small placed GeoTIFF map, as `predict` writes them.
fn valid_geotiff() -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("m.tif");
    let georef = Georef::from_transform(
        GeoTransform::north_up(500_000.0, 2_800_000.0, 0.5),
        Crs::epsg(32640).unwrap(),
    );
    write_energy_map(
        &p,
        &Grid::from_fn(6, 5, |x, y| (x * y) as f32),
        Some(&georef),
    )
    .unwrap();
    std::fs::read(p).unwrap()
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn geotiff(bytes in mutated(valid_geotiff())) {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.tif");
        std::fs::write(&p, &bytes).unwrap();
        if let Err(e) = read_energy_map(&p, MemoryCap::default()) {
            let msg = e.to_string();
            prop_assert!(!msg.contains('\n'), "multi-line error: {msg:?}");
            prop_assert!(msg.contains("m.tif"), "the file is not named: {msg:?}");
        }
    }
}
