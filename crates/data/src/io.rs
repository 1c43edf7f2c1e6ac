//! File formats every crate shares: atomic writes, float32 TIFF energy maps, PNG images.

use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::path::Path;

use crate::error::{Error, Result};
use crate::raster::Grid;

/// Writes `path` through a temporary file in the same folder and renames it into place, so an
/// interrupted run never leaves a half-written file. Creates missing parent folders.
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<&mut File>) -> Result<()>,
) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut tmp = tempfile::Builder::new()
        .prefix(".energymap-")
        .suffix(".tmp")
        .tempfile_in(dir)
        .map_err(|e| Error::io(dir, e))?;
    {
        let mut w = BufWriter::new(tmp.as_file_mut());
        write(&mut w)?;
        w.flush().map_err(|e| Error::io(path, e))?;
    }
    tmp.persist(path).map_err(|e| Error::io(path, e.error))?;
    Ok(())
}

/// Writes text atomically.
pub fn write_text(path: &Path, text: &str) -> Result<()> {
    write_atomic(path, |w| {
        w.write_all(text.as_bytes()).map_err(|e| Error::io(path, e))
    })
}

/// Saves an RGB image as PNG, atomically.
pub fn write_png(path: &Path, img: &image::RgbImage) -> Result<()> {
    write_atomic(path, |w| {
        img.write_to(w, image::ImageFormat::Png)
            .map_err(|source| Error::Image {
                path: path.to_path_buf(),
                source,
            })
    })
}

/// Reads any RGB image the `image` crate decodes (PNG, JPEG, TIFF; palette PNGs expanded).
pub fn read_rgb(path: &Path) -> Result<image::RgbImage> {
    let reader = image::ImageReader::open(path)
        .map_err(|e| Error::io(path, e))?
        .with_guessed_format()
        .map_err(|e| Error::io(path, e))?;
    let img = reader.decode().map_err(|source| Error::Image {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(img.to_rgb8())
}

/// Writes an energy map (J/m) as a single-band float32 TIFF, readable by GDAL, QGIS, rasterio
/// and tifffile; NaN marks pixels without a value.
pub fn write_f32_tiff(path: &Path, map: &Grid<f32>) -> Result<()> {
    let tiff_err = |e: tiff::TiffError| Error::Tiff {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    write_atomic(path, |w| {
        let mut enc = tiff::encoder::TiffEncoder::new(w).map_err(tiff_err)?;
        enc.write_image::<tiff::encoder::colortype::Gray32Float>(
            map.width() as u32,
            map.height() as u32,
            map.as_slice(),
        )
        .map_err(tiff_err)
    })
}

/// Reads a single-band float32 TIFF written by [`write_f32_tiff`] or a GIS tool.
pub fn read_f32_tiff(path: &Path) -> Result<Grid<f32>> {
    let tiff_err = |message: String| Error::Tiff {
        path: path.to_path_buf(),
        message,
    };
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    let mut dec = tiff::decoder::Decoder::new(BufReader::new(file))
        .map_err(|e| tiff_err(format!("not a readable TIFF: {e}")))?;
    let (w, h) = dec.dimensions().map_err(|e| tiff_err(e.to_string()))?;
    match dec.colortype().map_err(|e| tiff_err(e.to_string()))? {
        tiff::ColorType::Gray(32) => {}
        other => {
            return Err(tiff_err(format!(
                "expected a single-band float32 map, found colour type {other:?}"
            )));
        }
    }
    let data = match dec.read_image().map_err(|e| tiff_err(e.to_string()))? {
        tiff::decoder::DecodingResult::F32(v) => v,
        _ => return Err(tiff_err("expected float32 samples".into())),
    };
    Grid::from_vec(w as usize, h as usize, data)
        .ok_or_else(|| tiff_err("pixel count does not match the image size".into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiff_round_trip_keeps_nan_and_values() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sub/map.tif");
        let map = Grid::from_fn(7, 5, |x, y| {
            if x == 2 {
                f32::NAN
            } else {
                (x * 10 + y) as f32
            }
        });
        write_f32_tiff(&p, &map).unwrap();
        let back = read_f32_tiff(&p).unwrap();
        assert_eq!((back.width(), back.height()), (7, 5));
        for (a, b) in map.as_slice().iter().zip(back.as_slice()) {
            assert!(a == b || (a.is_nan() && b.is_nan()));
        }
        let leftovers: Vec<_> = std::fs::read_dir(p.parent().unwrap()).unwrap().collect();
        assert_eq!(leftovers.len(), 1, "no temporary file left behind");
    }

    #[test]
    fn corrupt_tiff_is_an_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.tif");
        std::fs::write(&p, b"II*\0garbage").unwrap();
        let e = read_f32_tiff(&p).unwrap_err().to_string();
        assert!(e.contains("bad.tif"), "{e}");
    }

    #[test]
    fn failed_write_keeps_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.txt");
        write_text(&p, "old").unwrap();
        let r = write_atomic(&p, |_| Err(Error::invalid("boom")));
        assert!(r.is_err());
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "old");
    }
}
