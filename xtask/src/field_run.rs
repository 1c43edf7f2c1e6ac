//! Makes the inputs of the field run in docs/cli.md in map coordinates, as a field team would bring them:
//! an orthophoto GeoTIFF in UTM zone 40N and GPS logs of a Rover's drives across it (WGS84
//! longitude/latitude, time in ms, the battery manager's current negative while driving).
//!
//! The orthophoto is a held-out Dubai image (CC0) placed at 0.5 m/px near Dubai; the logs are
//! simulated drives along rows and columns of it, each continuous stretch of traversable ground
//! one log, the power drawn that of the Rover's class costs in `classes.toml`.
//!
//! `cargo xtask field-run [--out DIR]` (default target/field-run).

use std::path::Path;

use anyhow::{Context, Result};
use energymap_data::RobotProfile;
use energymap_formats::LabelledFolder;
use energymap_geo::{Crs, GeoTransform, Georef, MapLayout, Projector};
use energymap_grid::Grid;

/// The image the walk uses, from the tiles the study never trains on.
const IMAGE: &str = "tile5_part007";
const GSD_M: f64 = 0.5;
const SPEED_M_PER_S: f64 = 0.5;
const RATE_HZ: f64 = 10.0;
const PACK_V: f64 = 24.0;

pub fn run(root: &Path, out: &Path) -> Result<()> {
    let out = root.join(out);
    let folder = LabelledFolder::open(&root.join("datasets/dubai-aerial"))?;
    let index = folder
        .entries()
        .iter()
        .position(|e| e.stem == IMAGE)
        .with_context(|| format!("{IMAGE} is not in datasets/dubai-aerial"))?;
    let image = folder.load(index)?;
    let rover = RobotProfile::resolve("rover", Some(folder.classes()))?;
    let truth = rover.energy_map(&image.labels, folder.classes())?;
    let traversable = image.labels.map(|&c| {
        folder
            .classes()
            .get(c)
            .is_some_and(|class| class.traversable)
    });

    let crs = Crs::epsg(32640)?;
    let georef = Georef::from_transform(GeoTransform::north_up(325_000.0, 2_789_000.0, GSD_M), crs);
    let (w, h) = (image.rgb.width() as usize, image.rgb.height() as usize);
    let ortho = out.join("ortho.tif");
    std::fs::create_dir_all(out.join("logs"))?;
    let rgb = &image.rgb;
    energymap_geo::write_rgb(
        std::io::BufWriter::new(std::fs::File::create(&ortho)?),
        &ortho,
        (w, h),
        &MapLayout::placed(Some(georef.clone())),
        &mut |y0, rows: &mut [u8]| {
            for (i, px) in rows.chunks_mut(3).enumerate() {
                px.copy_from_slice(&rgb.get_pixel((i % w) as u32, (y0 + i / w) as u32).0);
            }
            Ok::<(), energymap_geo::Error>(())
        },
    )?;

    // Drives along every 60th row and column: each stretch of 40 px or more of traversable
    // ground is one log.
    let gps = Projector::from_wgs84(&georef.crs)?;
    let mut logs = 0;
    let lines = (30..h)
        .step_by(60)
        .map(|y| (true, y))
        .chain((30..w).step_by(60).map(|x| (false, x)));
    for (horizontal, at) in lines {
        let len = if horizontal { w } else { h };
        let cell = |k: usize| if horizontal { (k, at) } else { (at, k) };
        let line = Line { horizontal, at };
        let mut k = 0;
        while k < len {
            let start = k;
            while k < len && *traversable.get(cell(k).0, cell(k).1) {
                k += 1;
            }
            if k - start >= 40 {
                write_log(&out, logs, &gps, &georef, &truth, &line, (start, k))?;
                logs += 1;
            }
            k += 1;
        }
    }
    println!(
        "wrote {} ({w}x{h} px, EPSG:32640, {GSD_M} m/px) and {logs} GPS logs in {}",
        ortho.display(),
        out.join("logs").display()
    );
    Ok(())
}

/// A row (`horizontal`) or column of the image.
struct Line {
    horizontal: bool,
    at: usize,
}

/// One drive over cells `from..to` of a line, sampled at [`RATE_HZ`] while driving at
/// [`SPEED_M_PER_S`]: time (ms), lon, lat, voltage, current (negative: discharge).
fn write_log(
    out: &Path,
    n: usize,
    gps: &Projector,
    georef: &Georef,
    truth: &Grid<f32>,
    line: &Line,
    (from, to): (usize, usize),
) -> Result<()> {
    let step_px = SPEED_M_PER_S / RATE_HZ / GSD_M;
    let samples = ((to - from - 1) as f64 / step_px) as usize;
    let mut csv = String::from("t_ms,lon,lat,voltage_v,current_a\n");
    for s in 0..=samples {
        let along = from as f64 + 0.5 + s as f64 * step_px;
        let across = line.at as f64 + 0.5;
        let ((cx, cy), (col, row)) = if line.horizontal {
            ((along as usize, line.at), (along, across))
        } else {
            ((line.at, along as usize), (across, along))
        };
        let (e, n_) = georef.transform.apply(col, row);
        let (lon, lat) = gps.unproject(e, n_)?;
        let power = f64::from(*truth.get(cx, cy)) * SPEED_M_PER_S;
        let t_ms = (s as f64 * 1000.0 / RATE_HZ).round() as u64;
        csv.push_str(&format!(
            "{t_ms},{lon:.9},{lat:.9},{PACK_V},{:.4}\n",
            -power / PACK_V
        ));
    }
    std::fs::write(out.join(format!("logs/drive_{n:02}.csv")), csv)?;
    Ok(())
}
