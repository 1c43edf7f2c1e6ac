/// Why a map or its georeferencing is not what it claims to be.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// A CRS energymap cannot use: an EPSG code missing from the EPSG table, or a linear or
    /// angular unit it does not convert.
    #[error("coordinate reference system: {0}")]
    Crs(String),
    /// Values, a ground sample distance or GeoTIFF tags that break the rules of the type being
    /// built; the message names the pixel, value or tag at fault.
    #[error("{0}")]
    Invalid(String),
}

/// A `Result` whose error defaults to this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
