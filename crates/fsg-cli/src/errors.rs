//! Errors as the user sees them: the text of an error with its causes (for the fields of the
//! outputs that hold one), and the log errors of `fsg_io` without their wrapper.

pub use fsg_core::error_with_causes as with_causes;

/// A log error as its cause: `LogError` only wraps the reader's error and prints it as its
/// own message, which a chain would then say twice.
pub fn log_error(e: fsg_io::LogError) -> anyhow::Error {
    match e {
        fsg_io::LogError::Carmen(e) => e.into(),
        fsg_io::LogError::Mcap(e) => e.into(),
        fsg_io::LogError::Input(e) => e.into(),
    }
}
