//! Typed errors, one variant per subsystem. Errors caused by the user's input (a config, an
//! initial-conditions file, a command-line value) map to exit code 2, internal failures to 1.
//! Every message is one line that names the file, key or field at fault.

use std::path::Path;

/// Every error galforge reports.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A configuration file or override is wrong: names the file and key.
    #[error("{file}: {msg}")]
    Config { file: String, msg: String },
    /// An input file (initial conditions, snapshot, restart, table) is wrong: names the file and field.
    #[error("{file}: {msg}")]
    Input { file: String, msg: String },
    /// A command-line value is wrong.
    #[error("{0}")]
    Usage(String),
    /// Writing output failed.
    #[error("{file}: cannot write: {msg}")]
    Output { file: String, msg: String },
    /// A physics module met a state it cannot handle.
    #[error("{stage}: {msg}")]
    Physics { stage: &'static str, msg: String },
    /// A guard stopped the run on purpose after writing a snapshot and a checkpoint
    /// (`jeans.action = "abort"`): exit code 3.
    #[error("{stage}: {msg}")]
    Stopped { stage: &'static str, msg: String },
}

impl SimError {
    /// Process exit code: 2 for bad input, 1 for internal failures, 3 for a guard's stop.
    pub fn exit_code(&self) -> i32 {
        match self {
            SimError::Config { .. } | SimError::Input { .. } | SimError::Usage(_) => 2,
            SimError::Output { .. } | SimError::Physics { .. } => 1,
            SimError::Stopped { .. } => 3,
        }
    }

    /// An error in input file `file`.
    pub fn input(file: impl AsRef<Path>, msg: impl Into<String>) -> Self {
        SimError::Input { file: file.as_ref().display().to_string(), msg: one_line(msg.into()) }
    }

    /// An error in configuration `file`.
    pub fn config(file: impl AsRef<Path>, msg: impl Into<String>) -> Self {
        SimError::Config { file: file.as_ref().display().to_string(), msg: one_line(msg.into()) }
    }

    /// A failure to write `file`.
    pub fn output(file: impl AsRef<Path>, msg: impl std::fmt::Display) -> Self {
        SimError::Output { file: file.as_ref().display().to_string(), msg: one_line(msg.to_string()) }
    }
}

/// Collapse a multi-line message into one line.
pub fn one_line(s: String) -> String {
    if !s.contains('\n') {
        return s;
    }
    s.split('\n').map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join("; ")
}

/// Result alias used throughout galforge.
pub type Result<T> = std::result::Result<T, SimError>;
