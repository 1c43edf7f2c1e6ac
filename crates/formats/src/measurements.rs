//! The measurements CSV (`x_px,y_px,e_j_per_m`) that every tool of the project reads and
//! writes, as methods of [`Measurements`] (bring [`MeasurementsCsv`] into scope).

use std::path::Path;

use crate::error::{Error, Result};
use energymap_data::measure::MEASUREMENT_COLUMNS;
use energymap_data::{Measurement, Measurements};
use polars::prelude::*;

/// Reading and writing [`Measurements`] as CSV.
///
/// ```
/// use energymap_data::{Measurement, Measurements};
/// use energymap_formats::MeasurementsCsv;
/// let dir = tempfile::tempdir().unwrap();
/// let path = dir.path().join("m.csv");
/// let m = Measurements::new(64, 64, vec![Measurement { x: 3, y: 5, e: 185.0, length_px: 1.0 }])
///     .unwrap();
/// m.write_csv(&path).unwrap();
/// assert!(std::fs::read_to_string(&path).unwrap().starts_with("x_px,y_px,e_j_per_m\n3,5,185"));
/// assert_eq!(Measurements::read_csv(&path, 64, 64).unwrap(), m);
/// // A row outside the image is an error naming the row.
/// let e = Measurements::read_csv(&path, 2, 2).unwrap_err().to_string();
/// assert!(e.contains("row 1"), "{e}");
/// ```
pub trait MeasurementsCsv: Sized {
    /// Writes `x_px,y_px,e_j_per_m`, one row per measured pixel, atomically.
    fn write_csv(&self, path: &Path) -> Result<()>;
    /// The CSV of [`write_csv`](Self::write_csv) into `w` (`path` names it in errors), for an
    /// [`crate::io::OutputSet`].
    fn write_csv_to(&self, w: &mut impl std::io::Write, path: &Path) -> Result<()>;
    /// Reads a measurements CSV for a `width` x `height` image. Coordinates may be fractional
    /// (they are floored to the pixel); errors name the row (1-based, header excluded). The
    /// format carries no driven lengths, so every row weighs one pixel in E/L sums.
    fn read_csv(path: &Path, width: usize, height: usize) -> Result<Self>;
}

impl MeasurementsCsv for Measurements {
    fn write_csv(&self, path: &Path) -> Result<()> {
        crate::io::write_atomic(path, |w| self.write_csv_to(w, path))
    }

    fn write_csv_to(&self, w: &mut impl std::io::Write, path: &Path) -> Result<()> {
        let table_err = |e: PolarsError| Error::Table {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let xs: Vec<u32> = self.points().iter().map(|p| p.x as u32).collect();
        let ys: Vec<u32> = self.points().iter().map(|p| p.y as u32).collect();
        let es: Vec<f32> = self.points().iter().map(|p| p.e).collect();
        let mut df = df!(
            MEASUREMENT_COLUMNS[0] => xs,
            MEASUREMENT_COLUMNS[1] => ys,
            MEASUREMENT_COLUMNS[2] => es,
        )
        .map_err(table_err)?;
        crate::table::encode_csv(w, path, &mut df)
    }

    fn read_csv(path: &Path, width: usize, height: usize) -> Result<Self> {
        let df = crate::table::read_table(path)?;
        let cols: Vec<Vec<f64>> = MEASUREMENT_COLUMNS
            .iter()
            .map(|c| crate::table::f64_column(&df, c, path))
            .collect::<Result<_>>()?;
        let mut points = Vec::with_capacity(df.height());
        let rows = cols[0].iter().zip(&cols[1]).zip(&cols[2]);
        for (row, ((&x, &y), &e)) in rows.enumerate() {
            let bad = |message: String| Error::BadRow {
                path: path.to_path_buf(),
                row: row + 1,
                message,
            };
            if !(x >= 0.0 && y >= 0.0 && x < width as f64 && y < height as f64) {
                return Err(bad(format!(
                    "pixel ({x}, {y}) lies outside the {width}x{height} image"
                )));
            }
            // Stored as f32: a value past f32's range would become infinite there.
            if !(e.is_finite() && e >= 0.0 && (e as f32).is_finite()) {
                return Err(bad(format!(
                    "e_j_per_m = {e} must be a finite, non-negative number of J/m (at most {:e})",
                    f32::MAX
                )));
            }
            points.push(Measurement {
                x: x as usize,
                y: y as usize,
                e: e as f32,
                length_px: 1.0,
            });
        }
        Ok(Measurements::new(width, height, points)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_round_trip_and_bad_rows() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.csv");
        let pts = vec![
            Measurement {
                x: 3,
                y: 1,
                e: 120.5,
                length_px: 1.0,
            },
            Measurement {
                x: 0,
                y: 0,
                e: 99.0,
                length_px: 1.0,
            },
        ];
        let m = Measurements::new(10, 5, pts).unwrap();
        m.write_csv(&p).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.starts_with("x_px,y_px,e_j_per_m\n"), "{text}");
        assert_eq!(Measurements::read_csv(&p, 10, 5).unwrap(), m);
        let e = Measurements::read_csv(&p, 3, 5).unwrap_err().to_string();
        assert!(e.contains("row 2") && e.contains("outside"), "{e}");
        std::fs::write(&p, "x_px,y_px,e_j_per_m\n1,1,NaN\n").unwrap();
        let e = Measurements::read_csv(&p, 10, 5).unwrap_err().to_string();
        assert!(e.contains("row 1"), "{e}");
        std::fs::write(&p, "x,y,e\n1,1,3\n").unwrap();
        let e = Measurements::read_csv(&p, 10, 5).unwrap_err().to_string();
        assert!(e.contains("x_px"), "{e}");
    }
}
