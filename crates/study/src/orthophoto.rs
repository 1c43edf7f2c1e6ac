//! An orthophoto too large to hold, predicted as `energymap predict` does: a tiled RGB GeoTIFF
//! read by windows, the map streamed band by band into a tiled GeoTIFF. Measures the wall time
//! and the peak memory (heap, counted by the xtask's allocator, and resident set, from the
//! kernel's high-water mark) of the prediction alone. `cargo xtask orthophoto` runs it on its
//! own (a 32,768 px square by default, with an untrained network: time and memory do not
//! depend on the weights); the `scaling` experiment runs it with the study's network.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use energymap_data::{Measurement, Measurements};
use energymap_geo::{Crs, GeoTransform, Georef, MapLayout, MemoryCap, Orthophoto};
use energymap_model::{EnergyNet, TileOptions, TilePredictor};
use energymap_synthetic::DatasetConfig;
use serde::Serialize;

use crate::alloc::{peak_since, reset_peak};

/// What one streamed prediction took.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Figures {
    /// The orthophoto's side (px, square).
    pub side_px: usize,
    /// Tiles predicted.
    pub tiles: usize,
    /// Measured pixels: the scene's transects repeated in every copy of the mosaic.
    pub measurements: usize,
    /// Wall time of the prediction, from opening the orthophoto to the map written (s).
    pub predict_seconds: f64,
    /// Tiles predicted per second of `predict_seconds`.
    pub tiles_per_second: f64,
    /// Heap held above what was held before the prediction.
    pub peak_heap_mib: f64,
    /// The process's resident-set high-water mark during the prediction, and its growth.
    pub peak_rss_mib: Option<f64>,
    /// How much the resident set grew over the prediction (MiB).
    pub rss_growth_mib: Option<f64>,
    /// The orthophoto's GeoTIFF on disk (MiB).
    pub orthophoto_mib: f64,
    /// The map's GeoTIFF on disk (MiB).
    pub map_mib: f64,
    /// Seconds to write the synthetic orthophoto (not part of the prediction).
    pub write_orthophoto_seconds: f64,
}

/// Writes a `side` px square orthophoto into `work` (a mosaic of a cornfield validation scene,
/// placed in UTM 40N at the study's GSD, with the scene's measurements in every copy) and
/// predicts its map from the file, band by band.
pub fn stream(
    net: &EnergyNet,
    side: usize,
    batch: usize,
    device: &energymap_model::Device,
    work: &Path,
) -> Result<Figures> {
    std::fs::create_dir_all(work).with_context(|| work.display().to_string())?;
    let data = DatasetConfig::quick(0);
    let base = data.sample("cornfield-val", 0)?;
    let gsd = data.sample.logging.gsd_m as f64;
    let georef = Georef::from_transform(
        GeoTransform::north_up(300_000.0, 2_800_000.0, gsd),
        Crs::epsg(32640)?,
    );
    let ortho_path = work.join("orthophoto.tif");
    let t = Instant::now();
    let rgb = &base.scene.rgb;
    let bw = rgb.width() as usize;
    energymap_geo::write_rgb(
        std::io::BufWriter::new(std::fs::File::create(&ortho_path)?),
        &ortho_path,
        (side, side),
        &MapLayout::placed(Some(georef.clone())),
        &mut |y0, rows: &mut [u8]| {
            for (i, px) in rows.chunks_mut(3).enumerate() {
                let (x, y) = (i % side, y0 + i / side);
                px.copy_from_slice(&rgb.get_pixel((x % bw) as u32, (y % bw) as u32).0);
            }
            Ok::<(), anyhow::Error>(())
        },
    )?;
    let write_orthophoto_seconds = t.elapsed().as_secs_f64();
    let measurements = mosaic_measurements(&base.measurements, bw, side)?;
    let map_path = work.join("map.tif");

    let rss_before = rss_reset();
    let heap_before = reset_peak();
    let t = Instant::now();
    let mut ortho = Orthophoto::open(&ortho_path, MemoryCap::default())?;
    let options = TileOptions {
        tile: 256,
        overlap: 32,
        batch_size: batch,
        untraversable_cost: f32::NAN,
        average_views: false,
    };
    let mut predictor = TilePredictor::new(net, ortho.size(), &measurements, &options, device)?;
    let placed = ortho.georef().cloned();
    let mut read = |x0, y0, w, h| Ok(ortho.window(x0, y0, w, h)?);
    energymap_geo::write_map(
        std::io::BufWriter::new(std::fs::File::create(&map_path)?),
        &map_path,
        (side, side),
        &MapLayout::placed(placed),
        &mut |y0, rows| {
            predictor.rows(&mut read, y0, rows, &mut |_, _| {})?;
            Ok::<(), anyhow::Error>(())
        },
    )?;
    let predict_seconds = t.elapsed().as_secs_f64();
    let peak_heap_mib = peak_since(heap_before) as f64 / 1048576.0;
    let peak_rss = rss_peak();
    let mib = |p: &Path| {
        std::fs::metadata(p)
            .map(|m| m.len() as f64 / 1048576.0)
            .unwrap_or(0.0)
    };
    let tiles = predictor.tiles();
    Ok(Figures {
        side_px: side,
        tiles,
        measurements: measurements.len(),
        predict_seconds,
        tiles_per_second: tiles as f64 / predict_seconds,
        peak_heap_mib,
        peak_rss_mib: peak_rss,
        rss_growth_mib: peak_rss.zip(rss_before).map(|(p, b)| p - b),
        orthophoto_mib: mib(&ortho_path),
        map_mib: mib(&map_path),
        write_orthophoto_seconds,
    })
}

/// A scene's measurements repeated in every copy of a `side` px mosaic of `tile` px copies.
pub fn mosaic_measurements(
    base: &Measurements,
    tile: usize,
    side: usize,
) -> energymap_data::Result<Measurements> {
    let mut points = Vec::new();
    for oy in (0..side).step_by(tile) {
        for ox in (0..side).step_by(tile) {
            for p in base.points() {
                if ox + p.x < side && oy + p.y < side {
                    points.push(Measurement {
                        x: ox + p.x,
                        y: oy + p.y,
                        ..*p
                    });
                }
            }
        }
    }
    Measurements::new(side, side, points)
}

/// Resets the kernel's resident-set high-water mark (Linux: `5` into clear_refs) and returns
/// the resident set now (MiB), where the kernel offers them.
fn rss_reset() -> Option<f64> {
    std::fs::write("/proc/self/clear_refs", "5").ok()?;
    status_mib("VmRSS:")
}

/// The resident-set high-water mark since [`rss_reset`] (MiB).
fn rss_peak() -> Option<f64> {
    status_mib("VmHWM:")
}

fn status_mib(key: &str) -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with(key))?;
    let kib: f64 = line[key.len()..]
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kib / 1024.0)
}
