//! The ground sample distance, resolved one way by every subcommand that reads an image or a
//! map: a georeferenced file states its own (a `--gsd` that contradicts it is an error), a
//! plain one is at `--gsd`, or else at [`DEFAULT_GSD_M`], and the report says which.

use std::path::Path;

use anyhow::{Result, bail};
use energymap_geo::Georef;

/// The GSD a plain image or map is taken at without `--gsd`: the synthetic datasets' and the
/// networks' default (`train --gsd`), so a map predicted from a plain image plans at the scale
/// it was predicted at.
pub const DEFAULT_GSD_M: f64 = 0.1;

/// Where a GSD came from, for the reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    Georeferencing,
    Flag,
    Default,
}

impl Source {
    pub fn name(self) -> &'static str {
        match self {
            Source::Georeferencing => "georeferencing",
            Source::Flag => "--gsd",
            Source::Default => "default",
        }
    }
}

/// The GSD (m/px) of the `(w, h)` file at `path` and where it came from.
pub fn resolve(
    flag: Option<f64>,
    georef: Option<&Georef>,
    path: &Path,
    (w, h): (usize, usize),
) -> Result<(f64, Source)> {
    match (georef, flag) {
        (Some(g), Some(gsd)) => {
            let own = g.gsd_m(w, h);
            if (own - gsd).abs() > 0.01 * own {
                bail!(
                    "--gsd {gsd}: {} is georeferenced at {own:.4} m/px; leave --gsd out",
                    path.display()
                );
            }
            Ok((own, Source::Georeferencing))
        }
        (Some(g), None) => Ok((g.gsd_m(w, h), Source::Georeferencing)),
        (None, Some(gsd)) => Ok((gsd, Source::Flag)),
        (None, None) => Ok((DEFAULT_GSD_M, Source::Default)),
    }
}

/// The note a text report prints when the default was taken ("" otherwise).
pub fn note(source: Source) -> String {
    if source == Source::Default {
        format!(" (no georeferencing and no --gsd: taken at the default {DEFAULT_GSD_M} m/px)")
    } else {
        String::new()
    }
}
