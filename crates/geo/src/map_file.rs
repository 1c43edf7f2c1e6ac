//! Energy-map files, the one way every crate reads and writes them: float32 GeoTIFF (tiled,
//! Deflate, placed when the map has georeferencing, NaN as GDAL_NODATA) or `.npy` (2-D, C
//! order), chosen by extension. Every write is atomic, alone or as one member of an
//! [`OutputSet`] that lands whole or not at all.

use std::path::Path;

use energymap_formats::io::{OutputSet, encode_npy, extension, read_npy};
use energymap_grid::{Georef, Grid};

use crate::MemoryCap;
use crate::error::{Error, Result};
use crate::geotiff::{FillRows, MapLayout, PlacedMap, read_map, write_map};

/// The two energy-map formats, by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapFormat {
    /// `.tif` / `.tiff`: float32 GeoTIFF, which GDAL, QGIS and rasterio read.
    GeoTiff,
    /// `.npy`: NumPy's array file, for Python users.
    Npy,
}

impl MapFormat {
    /// The format `path`'s extension names; an error naming the path for any other.
    pub fn of(path: &Path) -> Result<Self> {
        match extension(path).as_str() {
            "tif" | "tiff" => Ok(Self::GeoTiff),
            "npy" => Ok(Self::Npy),
            other => Err(Error::Invalid(format!(
                "{}: unknown energy-map format '.{other}' (use .tif, .tiff or .npy)",
                path.display()
            ))),
        }
    }
}

/// Reads an energy map (J/m), NaN where the file has no value, with its georeferencing when
/// it is a GeoTIFF that carries some. A GeoTIFF decodes at most `cap` bytes; a `.npy` is read
/// whole.
pub fn read_energy_map(path: &Path, cap: MemoryCap) -> Result<PlacedMap> {
    match MapFormat::of(path)? {
        MapFormat::GeoTiff => read_map(path, cap),
        MapFormat::Npy => Ok(PlacedMap {
            map: read_npy(path)?,
            georef: None,
        }),
    }
}

/// Writes an in-memory energy map, placed like `georef` when the format can carry it,
/// atomically.
///
/// ```
/// use energymap_geo::{Crs, GeoTransform, Georef, MemoryCap, read_energy_map, write_energy_map};
/// use energymap_grid::Grid;
/// let dir = tempfile::tempdir().unwrap();
/// let path = dir.path().join("map.tif");
/// // 0.5 m pixels in UTM zone 40N; NaN where the robot cannot drive.
/// let georef = Georef::from_transform(
///     GeoTransform::north_up(500_000.0, 2_800_000.0, 0.5),
///     Crs::epsg(32640).unwrap(),
/// );
/// let map = Grid::from_fn(64, 32, |x, _| if x < 8 { f32::NAN } else { 150.0 });
/// write_energy_map(&path, &map, Some(&georef)).unwrap();
/// let back = read_energy_map(&path, MemoryCap::default()).unwrap();
/// assert!(back.map.get(0, 0).is_nan());
/// assert_eq!(*back.map.get(10, 0), 150.0);
/// assert_eq!(back.georef.unwrap().crs.epsg, Some(32640));
/// ```
pub fn write_energy_map(path: &Path, map: &Grid<f32>, georef: Option<&Georef>) -> Result<()> {
    let mut set = OutputSet::new();
    add_energy_map(&mut set, path, map, georef)?;
    Ok(set.commit()?)
}

/// Adds an in-memory energy map to `set`.
pub fn add_energy_map(
    set: &mut OutputSet,
    path: &Path,
    map: &Grid<f32>,
    georef: Option<&Georef>,
) -> Result<()> {
    let width = map.width();
    add_energy_map_rows(
        set,
        path,
        (width, map.height()),
        georef,
        MemoryCap::default(),
        &mut |y0, rows: &mut [f32]| -> Result<()> {
            rows.copy_from_slice(&map.as_slice()[y0 * width..y0 * width + rows.len()]);
            Ok(())
        },
    )
}

/// Adds to `set` the `width` x `height` map that `fill(y0, rows)` produces band by band, in
/// order: a GeoTIFF streams to disk, so a map larger than memory can be written; a `.npy` is
/// gathered first, within `cap`.
pub fn add_energy_map_rows<E: From<Error> + From<energymap_formats::Error>>(
    set: &mut OutputSet,
    path: &Path,
    (width, height): (usize, usize),
    georef: Option<&Georef>,
    cap: MemoryCap,
    fill: &mut FillRows<'_, f32, E>,
) -> std::result::Result<(), E> {
    match MapFormat::of(path)? {
        MapFormat::Npy => {
            cap.check(
                path,
                "a .npy map",
                (width * height * 4) as u64,
                "write a .tif, which streams",
            )?;
            let mut data = vec![0.0f32; width * height];
            for y0 in (0..height).step_by(256) {
                fill(y0, &mut data[y0 * width..(y0 + 256).min(height) * width])?;
            }
            let grid = Grid::from_vec(width, height, data).expect("one value per pixel");
            set.add(path, |w| encode_npy(w, path, &grid))?;
        }
        MapFormat::GeoTiff => {
            let layout = MapLayout::placed(georef.cloned());
            set.add_with(path, |file| {
                write_map(file, path, (width, height), &layout, fill)
            })?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_and_geotiff_maps_round_trip_by_extension() {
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
            write_energy_map(&p, &map, None).unwrap();
            let back = read_energy_map(&p, MemoryCap::default()).unwrap().map;
            assert_eq!((back.width(), back.height()), (5, 3));
            assert_eq!(back.get(4, 2), map.get(4, 2));
            assert!(back.get(1, 1).is_nan());
        }
        let e = read_energy_map(&dir.path().join("m.png"), MemoryCap::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown energy-map format"), "{e}");
        let bad = dir.path().join("bad.npy");
        std::fs::write(&bad, b"\x93NUMPY garbage").unwrap();
        let e = read_energy_map(&bad, MemoryCap::default()).unwrap_err();
        assert!(e.to_string().contains("bad.npy"), "{e}");
        let bad = dir.path().join("bad.tif");
        std::fs::write(&bad, b"II*\0garbage").unwrap();
        let e = read_energy_map(&bad, MemoryCap::default()).unwrap_err();
        assert!(e.to_string().contains("bad.tif"), "{e}");
        let leftovers = std::fs::read_dir(dir.path()).unwrap().count();
        assert_eq!(leftovers, 4, "no temporary file left behind");
    }
}
