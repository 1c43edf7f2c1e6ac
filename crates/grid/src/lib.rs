//! The raster types every energymap crate shares, and nothing else, so that a crate that only
//! needs a map (the planner) pulls no image codecs or table engines with it: [`Grid`], the
//! [`EnergyMap`] that flows from prediction to planning to evaluation, and the
//! georeferencing that places a map on the ground ([`Georef`]).

mod energy;
mod error;
pub mod georef;
pub mod raster;

pub use energy::{Cell, EnergyMap};
pub use error::{Error, Result};
pub use georef::{Crs, GeoTags, GeoTransform, Georef, epsg_of_wkt};
pub use raster::Grid;
