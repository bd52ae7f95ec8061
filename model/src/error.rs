//! Error type of the model crate.

/// Everything that can go wrong in `lanecast-model`.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A candle tensor operation failed.
    #[error("tensor operation failed: {0}")]
    Candle(#[from] candle_core::Error),
    /// The configuration is inconsistent.
    #[error("invalid config: {0}")]
    Config(String),
    /// Caller input has the wrong shape or values.
    #[error("invalid input: {0}")]
    Input(String),
    /// A weights file is malformed or does not match the config.
    #[error("weights: {0}")]
    Weights(String),
    /// Reading or writing a file failed. The cause is in the message and not a `source`, so
    /// an error chain (`{:#}`) does not print it twice.
    #[error("io error on {path}: {error}")]
    Io {
        /// The file involved.
        path: String,
        /// The underlying error.
        error: std::io::Error,
    },
}

/// Result alias of the crate.
pub type Result<T> = std::result::Result<T, ModelError>;
