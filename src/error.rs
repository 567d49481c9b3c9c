//! Errors as values. Everything a user can type or feed in ends here, never in a panic: the
//! message names the file, the line and the key where there is one, and says what was expected.
//! The command line prints it on one line and exits with status 2.

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A scene file (or one of its values) is not what the format expects.
    #[error("{file}{}: {msg}", line.map(|l| format!(":{l}")).unwrap_or_default())]
    Scene {
        file: String,
        line: Option<usize>,
        msg: String,
    },
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// An option or argument on the command line that parsed but makes no sense.
    #[error("{0}")]
    Usage(String),
    /// The scene is valid but does not fit what this build can represent.
    #[error("{0}")]
    Limit(String),
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub fn scene(file: &str, line: Option<usize>, msg: impl Into<String>) -> Self {
        Error::Scene {
            file: file.to_string(),
            line,
            msg: msg.into(),
        }
    }
}

/// The names a registry knows, for the message about a name it does not: "a, b, c".
pub fn known<'a>(names: impl IntoIterator<Item = &'a str>) -> String {
    names.into_iter().collect::<Vec<_>>().join(", ")
}

/// Fails now, not after a long run, where the output file `path` cannot be written. A file
/// that is there is left as it is until the run writes it; one the check makes is removed
/// again, so that a run failing later leaves nothing behind.
pub fn check_writable(path: &Path) -> Result<()> {
    if path.is_dir() {
        return Err(Error::Usage(format!(
            "{}: is a directory, expected a file to write",
            path.display()
        )));
    }
    let existed = path.exists();
    std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(|e| Error::io(path, e))?;
    if !existed {
        let _ = std::fs::remove_file(path);
    }
    Ok(())
}
