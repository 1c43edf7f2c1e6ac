//! Energy-map files for `predict` and `plan`: GeoTIFF (placed like the orthophoto, written band
//! by band) or .npy, each with a colour PNG preview.

use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;

use anyhow::{Result, bail};
use energymap_eval::Calibration;
use energymap_formats::io::OutputSet;
use energymap_geo::{Georef, MapFormat, MemoryCap, PlacedMap};
use energymap_grid::Grid;
use energymap_plot::viz::{colour_map, value_range};

/// The longest side of a preview PNG: a 32,768 px map previews at 4,096 px.
const PREVIEW_SIDE: usize = 4096;

/// Reads an energy map (.tif/.tiff with its georeferencing, or .npy), NaN on untraversable or
/// nodata pixels.
pub fn read(path: &Path, cap: MemoryCap) -> Result<PlacedMap> {
    Ok(energymap_geo::read_energy_map(path, cap)?)
}

/// Checks an energy-map output name before any work.
pub fn check_out(out: &Path) -> Result<()> {
    if MapFormat::of(out).is_err() {
        bail!(
            "--out {}: the energy map is written as float32 GeoTIFF (.tif, .tiff) or .npy",
            out.display()
        );
    }
    Ok(())
}

/// What a written map held: its value range, for the report.
pub struct Written {
    pub range: Option<(f32, f32)>,
}

/// Writes the map `fill` produces band by band (rows in order) to `out`, and its preview to
/// `png`, as one set: both or neither. A .tif streams; a .npy is gathered first, within `cap`.
pub fn write(
    out: &Path,
    png: &Path,
    size: (usize, usize),
    georef: Option<Georef>,
    cap: MemoryCap,
    fill: &mut dyn FnMut(usize, &mut [f32]) -> Result<()>,
) -> Result<Written> {
    write_with(out, png, size, georef, cap, fill, None)
}

/// [`write`], with one more text file in the same set (a shard's manifest).
pub fn write_with(
    out: &Path,
    png: &Path,
    size: (usize, usize),
    georef: Option<Georef>,
    cap: MemoryCap,
    fill: &mut dyn FnMut(usize, &mut [f32]) -> Result<()>,
    extra: Option<(&Path, &str)>,
) -> Result<Written> {
    let (w, h) = size;
    let mut preview = Preview::new(w, h);
    let mut outputs = OutputSet::new();
    if let Some((path, text)) = extra {
        outputs.add_text(path, text)?;
    }
    energymap_geo::add_energy_map_rows(
        &mut outputs,
        out,
        size,
        georef.as_ref(),
        cap,
        &mut |y0, rows: &mut [f32]| -> Result<()> {
            fill(y0, rows)?;
            preview.add(y0, rows);
            Ok(())
        },
    )?;
    let range = preview.range();
    outputs.add_png(png, &preview.picture()?)?;
    outputs.commit()?;
    Ok(Written { range })
}

/// Where a map's uncertainty is written beside it: the half-width of the 90 % interval of e
/// (J/m) and the probability of being untraversable, as maps, and a picture of the first.
pub struct UncertaintyOut {
    pub half_width: std::path::PathBuf,
    pub untraversable: std::path::PathBuf,
    pub png: std::path::PathBuf,
}

impl UncertaintyOut {
    /// The names beside `out` (`<stem>.e90.<ext>`, `<stem>.untraversable.<ext>`,
    /// `<stem>.uncertainty.png`), checked before any work.
    pub fn beside(out: &Path) -> Result<Self> {
        let this = Self::named(out);
        OutputSet::check(&[&this.half_width, &this.untraversable, &this.png])?;
        Ok(this)
    }

    /// The names beside `out`, unchecked (to read them back).
    pub fn named(out: &Path) -> Self {
        let stem = out
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let ext = energymap_formats::io::extension(out);
        let named = |tail: &str| out.with_file_name(format!("{stem}.{tail}"));
        Self {
            half_width: named(&format!("e90.{ext}")),
            untraversable: named(&format!("untraversable.{ext}")),
            png: named("uncertainty.png"),
        }
    }
}

/// Fills rows of a map and of its two uncertainty planes together: `(y0, map, half_width,
/// untraversable)`.
pub type UncertainFill<'f> =
    dyn FnMut(usize, &mut [f32], &mut [f32], &mut [f32]) -> Result<()> + 'f;

/// [`write_with`] for a map with its uncertainty: the map streams to its file while the two
/// uncertainty planes spool to anonymous temporary files (memory stays one band), which are
/// then written as maps of their own; all files land together or none.
pub fn write_uncertain(
    out: &Path,
    png: &Path,
    unc: &UncertaintyOut,
    size: (usize, usize),
    georef: Option<Georef>,
    cap: MemoryCap,
    fill: &mut UncertainFill<'_>,
) -> Result<(Written, Written)> {
    let (w, h) = size;
    let mut preview = Preview::new(w, h);
    let mut half_preview = Preview::new(w, h);
    let mut spools = [tempfile::tempfile()?, tempfile::tempfile()?];
    let mut outputs = OutputSet::new();
    energymap_geo::add_energy_map_rows(
        &mut outputs,
        out,
        size,
        georef.as_ref(),
        cap,
        &mut |y0, rows: &mut [f32]| -> Result<()> {
            let (mut half, mut p) = (vec![0.0f32; rows.len()], vec![0.0f32; rows.len()]);
            fill(y0, rows, &mut half, &mut p)?;
            preview.add(y0, rows);
            half_preview.add(y0, &half);
            for (spool, plane) in spools.iter_mut().zip([&half, &p]) {
                spool.write_all(&f32_bytes(plane))?;
            }
            Ok(())
        },
    )?;
    let range = preview.range();
    outputs.add_png(png, &preview.picture()?)?;
    for (spool, path) in spools.iter_mut().zip([&unc.half_width, &unc.untraversable]) {
        spool.seek(SeekFrom::Start(0))?;
        let mut reader = std::io::BufReader::new(&*spool);
        energymap_geo::add_energy_map_rows(
            &mut outputs,
            path,
            size,
            georef.as_ref(),
            cap,
            &mut |_, rows: &mut [f32]| -> Result<()> {
                let mut bytes = vec![0u8; rows.len() * 4];
                reader.read_exact(&mut bytes)?;
                for (v, b) in rows.iter_mut().zip(bytes.chunks_exact(4)) {
                    *v = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                }
                Ok(())
            },
        )?;
    }
    let half_range = half_preview.range();
    outputs.add_png(
        &unc.png,
        &half_preview.picture_labelled("90 % half-width of e (J/m)")?,
    )?;
    outputs.commit()?;
    Ok((Written { range }, Written { range: half_range }))
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// The spread rows as the 90 % half-width, and the probability tempered, by the method's
/// calibration; without one the spread is read as a Gaussian standard deviation.
pub fn calibrate_rows(calibration: Option<&Calibration>, half: &mut [f32], p: &mut [f32]) {
    match calibration {
        Some(c) => {
            half.iter_mut().for_each(|s| *s = c.half_width_90(*s));
            p.iter_mut().for_each(|v| *v = c.probability(*v));
        }
        None => half.iter_mut().for_each(|s| *s *= GAUSSIAN_Z90),
    }
}

/// The 95th percentile of the standard normal: a Gaussian's 90 % interval is ± this many sd.
const GAUSSIAN_Z90: f32 = 1.644_854;

/// A map's preview gathered while it streams past: every k-th pixel of every k-th row, so the
/// longest side stays within [`PREVIEW_SIDE`], and the value range over every pixel.
struct Preview {
    width: usize,
    step: usize,
    grid: Grid<f32>,
    range: Option<(f32, f32)>,
}

impl Preview {
    fn new(width: usize, height: usize) -> Self {
        let step = width.max(height).div_ceil(PREVIEW_SIDE).max(1);
        Self {
            width,
            step,
            grid: Grid::filled(width.div_ceil(step), height.div_ceil(step), f32::NAN),
            range: None,
        }
    }

    fn add(&mut self, y0: usize, rows: &[f32]) {
        if let Some((lo, hi)) = value_range(rows.iter().copied()) {
            self.range = Some(match self.range {
                Some((a, b)) => (a.min(lo), b.max(hi)),
                None => (lo, hi),
            });
        }
        for (dy, row) in rows.chunks(self.width).enumerate() {
            let y = y0 + dy;
            if y.is_multiple_of(self.step) {
                for (px, &v) in row.iter().step_by(self.step).enumerate() {
                    self.grid.set(px, y / self.step, v);
                }
            }
        }
    }

    fn range(&self) -> Option<(f32, f32)> {
        self.range
    }

    fn picture(&self) -> Result<image::RgbImage> {
        self.picture_labelled("e (J/m)")
    }

    fn picture_labelled(&self, label: &str) -> Result<image::RgbImage> {
        let (lo, hi) = self.range.unwrap_or((0.0, 1.0));
        Ok(energymap_plot::with_colour_bar(
            &colour_map(&self.grid, lo, hi),
            lo,
            hi,
            label,
        )?)
    }
}
