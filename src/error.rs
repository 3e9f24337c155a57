//! Errors of facecorpus.
//!
//! Every error that comes from a user's file names the file, the place in it
//! (line, byte offset or recipe key), what was expected and what to do. The
//! build reports such errors per face and carries on with the other faces.

use std::fmt;
use std::path::{Path, PathBuf};

/// Where in a file an error was found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Location {
    /// A 1-based line number of a text file.
    Line(usize),
    /// A 0-based byte offset of a binary file.
    Byte(u64),
    /// A dotted key of a TOML or JSON document, such as `register.icp.alpha`.
    Key(String),
    /// The file as a whole (for example when it is empty).
    File,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::Line(n) => write!(f, "line {n}"),
            Location::Byte(b) => write!(f, "byte {b}"),
            Location::Key(k) => write!(f, "key `{k}`"),
            Location::File => write!(f, "whole file"),
        }
    }
}

/// The error type of the library.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be opened, read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A file's content does not match its format.
    #[error("{}: {at}: expected {expected}, found {found}{}", path.display(), hint_suffix(hint))]
    Format {
        /// The file.
        path: PathBuf,
        /// Where in the file.
        at: Location,
        /// What the reader expected there.
        expected: String,
        /// What it found instead.
        found: String,
        /// What the user can do about it (may be empty).
        hint: String,
    },
    /// Input that parsed but cannot be processed (too few landmarks, a
    /// degenerate configuration, a mesh with no triangles left after cleaning).
    #[error("{context}: {message}")]
    Invalid {
        /// What was being processed (a file, a face id, a stage).
        context: String,
        /// What is wrong and what to do.
        message: String,
    },
    /// An error of one stage of a face's build, with the stage's code;
    /// it reads as the error it wraps.
    #[error("{source}")]
    Stage {
        /// The stage.
        code: RejectCode,
        /// What went wrong.
        source: Box<Error>,
    },
}

fn hint_suffix(hint: &str) -> String {
    if hint.is_empty() {
        String::new()
    } else {
        format!(" ({hint})")
    }
}

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    /// A format error at `at` in `path`.
    pub fn format(
        path: &Path,
        at: Location,
        expected: impl Into<String>,
        found: impl Into<String>,
        hint: impl Into<String>,
    ) -> Self {
        Error::Format {
            path: path.to_path_buf(),
            at,
            expected: expected.into(),
            found: found.into(),
            hint: hint.into(),
        }
    }

    /// This error, marked as an error of the stage `code` (an error
    /// already marked keeps its stage).
    pub fn at_stage(self, code: RejectCode) -> Self {
        match self {
            Error::Stage { .. } => self,
            e => Error::Stage {
                code,
                source: Box::new(e),
            },
        }
    }

    /// The stage this error was marked with ([`Error::at_stage`]).
    pub fn stage(&self) -> Option<RejectCode> {
        match self {
            Error::Stage { code, .. } => Some(*code),
            _ => None,
        }
    }

    /// Input that cannot be processed.
    pub fn invalid(context: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Invalid {
            context: context.into(),
            message: message.into(),
        }
    }
}

/// Where a face's build stopped: the stable code of a rejected face
/// (`faces.parquet` column `reason_code`, `schemas/tables.md`). New codes
/// may be added; a code's meaning never changes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RejectCode {
    /// The scan could not be read (missing, unreadable, malformed).
    Read,
    /// Its landmark file is missing or malformed.
    LandmarkFile,
    /// Its dense-truth file is missing, malformed or of another topology.
    Truth,
    /// Nothing was left after cleaning.
    Clean,
    /// Its frame could not be found (`input.up = "auto"`).
    Frame,
    /// It is not a face, by the face check (`[face_check]`).
    FaceCheck,
    /// Its per-vertex features could not be computed.
    Features,
    /// Its landmarks could not be detected.
    Landmarks,
    /// Its detected landmarks fail the sanity check.
    LandmarkSanity,
    /// The registration failed.
    Registration,
    /// The registration was refused by the quality gates (`[gates]`).
    Gates,
    /// The stage cache could not be written.
    Cache,
}

impl RejectCode {
    /// Every code, in order.
    pub const ALL: [RejectCode; 12] = [
        RejectCode::Read,
        RejectCode::LandmarkFile,
        RejectCode::Truth,
        RejectCode::Clean,
        RejectCode::Frame,
        RejectCode::FaceCheck,
        RejectCode::Features,
        RejectCode::Landmarks,
        RejectCode::LandmarkSanity,
        RejectCode::Registration,
        RejectCode::Gates,
        RejectCode::Cache,
    ];

    /// The code as written in `faces.parquet`.
    pub fn as_str(self) -> &'static str {
        match self {
            RejectCode::Read => "read",
            RejectCode::LandmarkFile => "landmark_file",
            RejectCode::Truth => "truth",
            RejectCode::Clean => "clean",
            RejectCode::Frame => "frame",
            RejectCode::FaceCheck => "face_check",
            RejectCode::Features => "features",
            RejectCode::Landmarks => "landmarks",
            RejectCode::LandmarkSanity => "landmark_sanity",
            RejectCode::Registration => "registration",
            RejectCode::Gates => "gates",
            RejectCode::Cache => "cache",
        }
    }
}

impl fmt::Display for RejectCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The result type of the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reject_codes_are_distinct_and_a_stage_is_kept_through_rewrapping() {
        let codes: std::collections::BTreeSet<&str> =
            RejectCode::ALL.iter().map(|c| c.as_str()).collect();
        assert_eq!(codes.len(), RejectCode::ALL.len());
        assert!(codes
            .iter()
            .all(|c| c.bytes().all(|b| b.is_ascii_lowercase() || b == b'_')));
        for c in RejectCode::ALL {
            let json = serde_json::to_string(&c).unwrap();
            assert_eq!(json, format!("\"{}\"", c.as_str()));
        }
        let e = Error::invalid("scan.obj", "no triangles").at_stage(RejectCode::Clean);
        assert_eq!(e.stage(), Some(RejectCode::Clean));
        // The message is the wrapped error's, and the first stage stays.
        assert_eq!(e.to_string(), "scan.obj: no triangles");
        let e = e.at_stage(RejectCode::Read);
        assert_eq!(e.stage(), Some(RejectCode::Clean));
        assert_eq!(Error::invalid("a", "b").stage(), None);
    }
}
