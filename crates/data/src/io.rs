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
    let mut builder = tempfile::Builder::new();
    builder.prefix(".energymap-").suffix(".tmp");
    // Temporary files are private (0600); outputs are ordinary files others may read.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o644));
    }
    let mut tmp = builder.tempfile_in(dir).map_err(|e| Error::io(dir, e))?;
    {
        let mut w = BufWriter::new(tmp.as_file_mut());
        write(&mut w)?;
        w.flush().map_err(|e| Error::io(path, e))?;
    }
    tmp.persist(path).map_err(|e| Error::io(path, e.error))?;
    Ok(())
}

/// Writes bytes atomically.
pub fn write_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic(path, |w| w.write_all(bytes).map_err(|e| Error::io(path, e)))
}

/// Writes text atomically.
pub fn write_text(path: &Path, text: &str) -> Result<()> {
    write_bytes(path, text.as_bytes())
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

/// Reads an energy map by extension: `.tif`/`.tiff` (single-band float32) or `.npy`
/// (2-D float32 or float64, C order).
pub fn read_energy_map(path: &Path) -> Result<Grid<f32>> {
    match MapFormat::of(path)? {
        MapFormat::Tiff => read_f32_tiff(path),
        MapFormat::Npy => read_npy(path),
    }
}

/// Writes an energy map by extension (`.tif`/`.tiff` or `.npy`), atomically.
pub fn write_energy_map(path: &Path, map: &Grid<f32>) -> Result<()> {
    match MapFormat::of(path)? {
        MapFormat::Tiff => write_f32_tiff(path, map),
        MapFormat::Npy => write_npy(path, map),
    }
}

/// The lower-cased extension of a path ("" when it has none).
pub fn extension(path: &Path) -> String {
    path.extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase()
}

enum MapFormat {
    Tiff,
    Npy,
}

impl MapFormat {
    fn of(path: &Path) -> Result<Self> {
        match extension(path).as_str() {
            "tif" | "tiff" => Ok(Self::Tiff),
            "npy" => Ok(Self::Npy),
            other => Err(Error::invalid(format!(
                "{}: unknown energy-map format '.{other}' (use .tif or .npy)",
                path.display()
            ))),
        }
    }
}

/// Reads a 2-D float32 or float64 `.npy` array (rows = y) as a map.
pub fn read_npy(path: &Path) -> Result<Grid<f32>> {
    let npy_err = |message: String| Error::Npy {
        path: path.to_path_buf(),
        message,
    };
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let npy =
        npyz::NpyFile::new(&bytes[..]).map_err(|e| npy_err(format!("not a .npy file: {e}")))?;
    let shape = npy.shape().to_vec();
    if shape.len() != 2 {
        return Err(npy_err(format!(
            "expected a 2-D array, found shape {shape:?}"
        )));
    }
    if npy.order() != npyz::Order::C {
        return Err(npy_err("expected C (row-major) order".into()));
    }
    let (h, w) = (shape[0] as usize, shape[1] as usize);
    let data: Vec<f32> = match npy.dtype() {
        npyz::DType::Plain(t) if t.to_string().ends_with("f4") => {
            npy.into_vec::<f32>().map_err(|e| npy_err(e.to_string()))?
        }
        npyz::DType::Plain(t) if t.to_string().ends_with("f8") => npy
            .into_vec::<f64>()
            .map_err(|e| npy_err(e.to_string()))?
            .into_iter()
            .map(|v| v as f32)
            .collect(),
        other => {
            return Err(npy_err(format!(
                "expected float32 or float64, found {other:?}"
            )));
        }
    };
    Grid::from_vec(w, h, data).ok_or_else(|| npy_err("data does not match its shape".into()))
}

/// Writes a map as a 2-D float32 `.npy` array, atomically.
pub fn write_npy(path: &Path, map: &Grid<f32>) -> Result<()> {
    write_atomic(path, |w| {
        use npyz::WriterBuilder;
        let mut writer = npyz::WriteOptions::<f32>::new()
            .default_dtype()
            .shape(&[map.height() as u64, map.width() as u64])
            .writer(w)
            .begin_nd()
            .map_err(|e| Error::io(path, e))?;
        writer
            .extend(map.as_slice().iter().copied())
            .map_err(|e| Error::io(path, e))?;
        writer.finish().map_err(|e| Error::io(path, e))
    })
}

#[cfg(test)]
mod map_file_tests {
    use super::*;

    #[test]
    fn npy_and_tiff_maps_round_trip_by_extension() {
        let dir = tempfile::tempdir().unwrap();
        let map = Grid::from_fn(5, 3, |x, y| {
            if (x, y) == (1, 1) {
                f32::NAN
            } else {
                (x + 7 * y) as f32
            }
        });
        for name in ["m.npy", "m.tif"] {
            let p = dir.path().join(name);
            write_energy_map(&p, &map).unwrap();
            let back = read_energy_map(&p).unwrap();
            assert_eq!((back.width(), back.height()), (5, 3));
            assert_eq!(back.get(4, 2), map.get(4, 2));
            assert!(back.get(1, 1).is_nan());
        }
        let e = read_energy_map(&dir.path().join("m.png"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown energy-map format"), "{e}");
        let bad = dir.path().join("bad.npy");
        std::fs::write(&bad, b"\x93NUMPY garbage").unwrap();
        assert!(
            read_energy_map(&bad)
                .unwrap_err()
                .to_string()
                .contains("bad.npy")
        );
    }
}
