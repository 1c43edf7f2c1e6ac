//! Georeferencing for energymap, so its maps and paths lie on the orthophoto in QGIS or GDAL
//! rather than beside it at pixel coordinates:
//! - [`georef`]: pixel to map coordinates and the CRS, from GeoTIFF keys or a world file;
//! - [`geotiff`]: energy maps as tiled, Deflate-compressed GeoTIFF (BigTIFF past 4 GiB), written
//!   band by band, with the orthophoto's georeferencing and a GDAL_NODATA tag;
//! - [`map_file`]: the energy-map files every crate reads and writes (GeoTIFF or `.npy`);
//! - [`ortho`]: orthophotos of any size read by windows;
//! - [`project`]: WGS84 longitude/latitude to the map's CRS;
//! - [`geojson`]: planned paths and waypoints as GeoJSON in the map's CRS.

pub mod error;
pub mod geojson;
pub mod geotiff;
pub mod map_file;
pub mod ortho;
pub mod project;

pub use energymap_grid::georef;
pub use error::{Error, Result};
pub use georef::{Crs, GeoTransform, Georef};
pub use geotiff::{MapLayout, PlacedMap, georef_of, read_map, write_grid, write_map, write_rgb};
pub use map_file::{
    MapFormat, add_energy_map, add_energy_map_rows, read_energy_map, write_energy_map,
};
pub use ortho::Orthophoto;
pub use project::Projector;

use std::path::Path;

/// The most memory any one decoding may take (an image decoded whole, one TIFF chunk, a map
/// read back), replacing the decoders' own defaults (512 MiB for images, 256 MiB for TIFF),
/// which refuse ordinary orthophotos. 2 GiB unless set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MemoryCap(u64);

impl Default for MemoryCap {
    fn default() -> Self {
        Self::mib(2048)
    }
}

impl MemoryCap {
    /// A cap of `mib` MiB (2^20 bytes each).
    pub fn mib(mib: u64) -> Self {
        Self(mib << 20)
    }

    /// A cap of exactly `bytes` bytes.
    pub fn from_bytes(bytes: u64) -> Self {
        Self(bytes)
    }

    /// The cap in bytes.
    pub fn bytes(self) -> u64 {
        self.0
    }

    /// An error naming `path` when `what` would need more than the cap.
    pub fn check(self, path: &Path, what: &str, needed: u64, hint: &str) -> Result<()> {
        if needed <= self.0 {
            return Ok(());
        }
        Err(Error::OverMemoryCap {
            path: path.to_path_buf(),
            what: what.into(),
            needed_mib: needed.div_ceil(1 << 20),
            cap_mib: self.0.div_ceil(1 << 20),
            hint: hint.into(),
        })
    }
}
