//! The error type of training and evaluation.

/// What can go wrong while training or evaluating.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The config has bad values (every issue, with its key).
    #[error("{0}")]
    Config(#[from] dlc_core::ConfigIssues),
    /// A model failed to fit, predict, save or load.
    #[error(transparent)]
    Model(#[from] dlc_models::ModelError),
    /// The features store could not be read.
    #[error("load features (run `dlc features` first): {0}")]
    Features(#[from] dlc_features::FeaturesError),
    /// The store could not be read or written.
    #[error(transparent)]
    Store(#[from] dlc_store::StoreError),
    /// A file or folder could not be written or removed.
    #[error(transparent)]
    Io(#[from] dlc_core::IoError),
    /// The data do not allow the requested run (empty split side, no model folders, ...).
    #[error("{0}")]
    Data(String),
    /// One model failed: which.
    #[error("{model}: {source}")]
    InModel {
        /// The model (or model folder).
        model: String,
        /// What failed.
        #[source]
        source: Box<TrainError>,
    },
}

/// Result with [`TrainError`].
pub type Result<T> = std::result::Result<T, TrainError>;

impl TrainError {
    /// This error, attributed to `model`.
    pub fn in_model(self, model: &str) -> TrainError {
        TrainError::InModel { model: model.to_string(), source: Box::new(self) }
    }
}
