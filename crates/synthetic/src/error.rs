//! The synthesis' error type: what generating or writing a dataset can meet.

/// Everything that can go wrong generating or writing a synthetic dataset.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A robot, class table or measurement the data layer refuses.
    #[error(transparent)]
    Data(#[from] energymap_data::Error),
    /// Writing a picture, table or folder failed.
    #[error(transparent)]
    Format(#[from] energymap_formats::Error),
    /// Writing a ground-truth map failed.
    #[error(transparent)]
    Map(#[from] energymap_geo::Error),
    /// A split or image that the configuration does not have.
    #[error("{0}")]
    Invalid(String),
}

/// The synthesis' result.
pub type Result<T, E = Error> = std::result::Result<T, E>;
