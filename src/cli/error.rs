//! How a CLI command fails: wrong input (exit 2) or a failure of the work (exit 1); every
//! command, `quadsim batch` included, returns this one error.

/// A CLI failure and its exit code.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// The input is wrong: exit 2.
    #[error("{0}")]
    Usage(String),
    /// Something else failed: exit 1.
    #[error("{0}")]
    Failed(String),
}

impl CliError {
    /// The process exit code.
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::Usage(_) => 2,
            CliError::Failed(_) => 1,
        }
    }
}
