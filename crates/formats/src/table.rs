//! Reading tables (CSV or Parquet) with polars, with errors that name the file and column.

use std::fs::File;
use std::path::Path;

use polars::prelude::*;

use crate::error::{Error, Result};

/// Reads a CSV (with header) or, by extension `.parquet`/`.pq`, a Parquet file. CSV cells are
/// read as text and parsed by [`f64_column`], so a bad cell anywhere in the file is reported
/// with its row and column rather than as a clash with a schema polars inferred from the
/// first rows.
pub fn read_table(path: &Path) -> Result<DataFrame> {
    let table_err = |e: PolarsError| Error::Table {
        path: path.to_path_buf(),
        message: one_line(&e.to_string()),
    };
    if !path.is_file() {
        return Err(Error::io(
            path,
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"),
        ));
    }
    if matches!(crate::io::extension(path).as_str(), "parquet" | "pq") {
        let file = File::open(path).map_err(|e| Error::io(path, e))?;
        ParquetReader::new(file).finish().map_err(table_err)
    } else {
        CsvReadOptions::default()
            .with_has_header(true)
            .with_infer_schema_length(Some(0))
            .try_into_reader_with_file_path(Some(path.to_path_buf()))
            .map_err(table_err)?
            .finish()
            .map_err(|e| ragged_row(path).unwrap_or_else(|| table_err(e)))
    }
}

/// The first row with more fields than the header, as an error naming it (polars reports
/// only that some row has them).
fn ragged_row(path: &Path) -> Option<Error> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut lines = text.lines();
    let header = fields(lines.next()?);
    lines.enumerate().find_map(|(row, line)| {
        let n = fields(line);
        (n > header).then(|| Error::BadRow {
            path: path.to_path_buf(),
            row: row + 1,
            message: format!("{n} fields, but the header has {header}"),
        })
    })
}

/// Fields of one CSV line (commas outside double quotes, plus one).
fn fields(line: &str) -> usize {
    let mut quoted = false;
    1 + line
        .chars()
        .filter(|&c| {
            if c == '"' {
                quoted = !quoted;
            }
            c == ',' && !quoted
        })
        .count()
}

/// Writes a table as CSV with a header, atomically.
pub fn write_csv(path: &Path, df: &mut DataFrame) -> Result<()> {
    crate::io::write_atomic(path, |w| encode_csv(w, path, df))
}

/// One named column of [`write_columns`]: enough for a crate that writes a small table of
/// figures (a training run's metrics) without depending on the table engine itself.
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    /// Counts (epochs, steps).
    U64(Vec<u64>),
    /// Measured values.
    F64(Vec<f64>),
    /// Values that some rows lack: an empty cell there.
    OptionalF64(Vec<Option<f64>>),
}

/// Writes named columns of equal length as CSV with a header, atomically.
pub fn write_columns(path: &Path, columns: Vec<(&str, Column)>) -> Result<()> {
    let columns = columns
        .into_iter()
        .map(|(name, c)| match c {
            Column::U64(v) => Series::new(name.into(), v).into(),
            Column::F64(v) => Series::new(name.into(), v).into(),
            Column::OptionalF64(v) => Series::new(name.into(), v).into(),
        })
        .collect();
    let mut df = DataFrame::new_infer_height(columns).map_err(|e| Error::Table {
        path: path.to_path_buf(),
        message: one_line(&e.to_string()),
    })?;
    write_csv(path, &mut df)
}

/// A column as optional `f64` values: `None` for an empty or non-numeric cell, and for every
/// row when the column is absent (a file from before the column existed).
pub fn optional_f64_column(df: &DataFrame, name: &str) -> Vec<Option<f64>> {
    df.column(name)
        .ok()
        .and_then(|c| c.cast(&DataType::Float64).ok())
        .and_then(|c| c.f64().ok().map(|ca| ca.iter().collect()))
        .unwrap_or_else(|| vec![None; df.height()])
}

/// Encodes a table as CSV with a header into `w` (`path` names it in errors).
pub fn encode_csv(w: &mut impl std::io::Write, path: &Path, df: &mut DataFrame) -> Result<()> {
    CsvWriter::new(w)
        .include_header(true)
        .finish(df)
        .map_err(|e| Error::Table {
            path: path.to_path_buf(),
            message: one_line(&e.to_string()),
        })
}

/// A column as `f64` values; a missing column, non-numeric text or an empty cell is an error
/// naming the column (and the row, 1-based, header excluded).
pub fn f64_column(df: &DataFrame, name: &str, path: &Path) -> Result<Vec<f64>> {
    let col = df.column(name).map_err(|_| Error::MissingColumn {
        path: path.to_path_buf(),
        column: name.to_string(),
        present: df
            .get_column_names()
            .iter()
            .map(|s| format!("{:?}", s.as_str()))
            .collect::<Vec<_>>()
            .join(", "),
    })?;
    if let Ok(text) = col.str() {
        return text
            .iter()
            .enumerate()
            .map(|(row, cell)| {
                let bad = |message: String| Error::BadRow {
                    path: path.to_path_buf(),
                    row: row + 1,
                    message,
                };
                match cell.map(str::trim) {
                    None | Some("") => Err(bad(format!("column '{name}' is empty"))),
                    Some(v) => v.parse::<f64>().map_err(|_| {
                        bad(format!(
                            "column '{name}' is {:?}, not a number",
                            v.chars().take(40).collect::<String>()
                        ))
                    }),
                }
            })
            .collect();
    }
    let cast = col.cast(&DataType::Float64).map_err(|e| Error::Table {
        path: path.to_path_buf(),
        message: one_line(&format!("column '{name}' is not numeric: {e}")),
    })?;
    let ca = cast.f64().map_err(|e| Error::Table {
        path: path.to_path_buf(),
        message: one_line(&format!("column '{name}': {e}")),
    })?;
    let original_nulls = col.null_count();
    ca.iter()
        .enumerate()
        .map(|(row, v)| {
            v.ok_or_else(|| Error::BadRow {
                path: path.to_path_buf(),
                row: row + 1,
                message: if original_nulls > 0 {
                    format!("column '{name}' is empty")
                } else {
                    format!("column '{name}' is not a number")
                },
            })
        })
        .collect()
}

pub use energymap_data::one_line;
