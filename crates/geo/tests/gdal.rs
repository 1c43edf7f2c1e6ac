//! The geo crate's files read by the field's own tool: GDAL (`gdalinfo -json`, from Debian's
//! gdal-bin, which `.ci/run` installs) must see in every map the orthophoto's geotransform and
//! CRS, and its nodata. Without GDAL these tests say so and pass, except under CI, where GDAL
//! missing is a failure.

use std::path::{Path, PathBuf};
use std::process::Command;

use energymap_geo::{MapLayout, MemoryCap, Orthophoto, georef_of, read_map, write_grid};
use energymap_grid::Grid;

fn fixture() -> PathBuf {
    manifest_dir().join("tests/data/ortho_utm40n.tif")
}

/// `gdalinfo -json` of a file, or `None` (with a note) where GDAL is not installed.
fn gdalinfo(path: &Path) -> Option<serde_json::Value> {
    let out = match Command::new("gdalinfo").arg("-json").arg(path).output() {
        Ok(out) => out,
        Err(_) if std::env::var_os("CI").is_none() => {
            eprintln!("gdalinfo not found: GDAL checks skipped (apt-get install gdal-bin)");
            return None;
        }
        Err(e) => panic!("gdalinfo (gdal-bin) is required under CI: {e}"),
    };
    assert!(
        out.status.success(),
        "gdalinfo {}: {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    Some(serde_json::from_slice(&out.stdout).expect("gdalinfo writes JSON"))
}

fn gdal(args: &[&str]) -> bool {
    match Command::new(args[0]).args(&args[1..]).output() {
        Ok(out) => {
            assert!(
                out.status.success(),
                "{args:?}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            true
        }
        Err(_) if std::env::var_os("CI").is_none() => false,
        Err(e) => panic!("{} (gdal-bin) is required under CI: {e}", args[0]),
    }
}

#[test]
fn the_fixture_is_read_as_gdal_reads_it() {
    let g = georef_of(&fixture())
        .unwrap()
        .expect("the fixture is georeferenced");
    assert_eq!(g.crs.epsg, Some(32640));
    assert!((g.gsd_m(96, 96) - 0.3).abs() < 1e-9);
    let Some(info) = gdalinfo(&fixture()) else {
        return;
    };
    let gt: Vec<f64> = serde_json::from_value(info["geoTransform"].clone()).unwrap();
    for (a, b) in g.transform.0.iter().zip(&gt) {
        assert!((a - b).abs() < 1e-9, "{:?} vs GDAL {gt:?}", g.transform.0);
    }
}

#[test]
fn maps_carry_the_orthophotos_geotransform_crs_and_nodata_in_gdal() {
    let dir = tempfile::tempdir().unwrap();
    let ortho = Orthophoto::open(&fixture(), MemoryCap::default()).unwrap();
    let georef = ortho.georef().cloned();
    let map = Grid::from_fn(
        96,
        96,
        |x, y| if x > 80 { f32::NAN } else { (x + y) as f32 },
    );
    for (name, big) in [("map.tif", false), ("map-big.tif", true)] {
        let p = dir.path().join(name);
        let layout = MapLayout {
            big: Some(big),
            tile: 32,
            ..MapLayout::placed(georef.clone())
        };
        write_grid(std::fs::File::create(&p).unwrap(), &p, &map, &layout).unwrap();
        let back = read_map(&p, MemoryCap::default()).unwrap();
        assert_eq!(back.georef, georef);
        let (Some(src), Some(out)) = (gdalinfo(&fixture()), gdalinfo(&p)) else {
            return;
        };
        assert_eq!(out["geoTransform"], src["geoTransform"], "{name}");
        assert_eq!(
            out["coordinateSystem"]["wkt"], src["coordinateSystem"]["wkt"],
            "{name}"
        );
        let band = &out["bands"][0];
        assert_eq!(band["type"], "Float32");
        assert_eq!(band["noDataValue"], "NaN", "{name}: {band}");
        assert_eq!(out["metadata"]["IMAGE_STRUCTURE"]["COMPRESSION"], "DEFLATE");
        assert_eq!(band["block"], serde_json::json!([32, 32]));
    }
}

#[test]
fn tiled_and_striped_orthophotos_read_by_windows_as_whole() {
    let whole = image::open(fixture()).unwrap().to_rgb8();
    let mut ortho = Orthophoto::open(&fixture(), MemoryCap::default()).unwrap();
    assert_eq!(ortho.size(), (96, 96));
    let check = |o: &mut Orthophoto| {
        for (x0, y0, w, h) in [
            (0, 0, 96, 96),
            (5, 31, 40, 3),
            (64, 90, 32, 6),
            (33, 0, 1, 96),
        ] {
            let win = o.window(x0, y0, w, h).unwrap();
            let want = image::imageops::crop_imm(&whole, x0 as u32, y0 as u32, w as u32, h as u32)
                .to_image();
            assert_eq!(win, want, "window {w}x{h} at ({x0}, {y0})");
        }
        assert!(o.window(90, 0, 10, 1).is_err());
    };
    check(&mut ortho);
    // A shrunk picture, read band by band: every third pixel of every third row.
    let (small, step) = ortho.preview(40).unwrap();
    assert_eq!((small.dimensions(), step), ((32, 32), 3));
    for (x, y, p) in small.enumerate_pixels() {
        assert_eq!(p, whole.get_pixel(3 * x, 3 * y));
    }
    let dir = tempfile::tempdir().unwrap();
    let striped = dir.path().join("striped.tif");
    let (src, dst) = (
        fixture().display().to_string(),
        striped.display().to_string(),
    );
    if gdal(&[
        "gdal_translate",
        "-q",
        "-co",
        "BLOCKYSIZE=7",
        "-co",
        "COMPRESS=LZW",
        &src,
        &dst,
    ]) {
        let mut o = Orthophoto::open(&striped, MemoryCap::default()).unwrap();
        assert_eq!(o.georef(), ortho.georef());
        check(&mut o);
    }
    // A strip larger than the cap is refused by name, not decoded.
    let one_strip = dir.path().join("one-strip.tif");
    let dst = one_strip.display().to_string();
    if gdal(&["gdal_translate", "-q", "-co", "BLOCKYSIZE=96", &src, &dst]) {
        let e = Orthophoto::open(&one_strip, MemoryCap::from_bytes(10_000))
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("one-strip.tif") && e.contains("memory cap"),
            "{e}"
        );
    }
}

// The package's directory as cargo gives it at run time (a test binary built in one checkout
// and reused by a target folder shared with another must read this checkout's files), else
// where it was built.
fn manifest_dir() -> std::path::PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")))
}
