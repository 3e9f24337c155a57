//! Errors of facecorpus.
//!
//! Every error that comes from a user's file names the file, the place in it
//! (line, byte offset or recipe key), what was expected and what to do. The
//! build reports such errors per face and carries on with the other faces.
//!
//! The library returns [`Error`], never a bare string: a caller matches on
//! the variant, or on [`Error::kind`], to tell a setting to fix (`setting`)
//! from an input to replace (`input`, `format`, `io`), a computation that
//! failed (`numerical`), an output the tool refused to touch (`output`) and
//! a program it runs (`external`). A face's build error also carries the
//! stage it stopped at ([`RejectCode`], `faces.parquet`'s `reason_code`).
//! Parameter checks (`validate`, `check_bounds`) return [`Error::Setting`];
//! the recipe reader places their message at the recipe key. Only the
//! binary and the Python module turn errors into text.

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
    /// A setting that is out of range or contradicts another: a recipe
    /// key, a command-line option, a parameter passed to the library.
    /// Fix the setting.
    #[error("{context}: {message}")]
    Setting {
        /// Which setting, or what was being set up.
        context: String,
        /// What is wrong and what to do.
        message: String,
    },
    /// Input that parsed but cannot be used: a scan with nothing left after
    /// cleaning, too few or degenerate landmarks, a face that is not a face,
    /// a model, reference, corpus, release or submission that does not fit
    /// what it is used with. Fix or replace the input.
    #[error("{context}: {message}")]
    Input {
        /// What was being processed (a file, a face id, a stage).
        context: String,
        /// What is wrong and what to do.
        message: String,
    },
    /// A computation that failed on input that passed every check: an
    /// eigensolver that did not converge, a singular system, a fit that
    /// diverged.
    #[error("{context}: {message}")]
    Numerical {
        /// The computation.
        context: String,
        /// What failed and what to try.
        message: String,
    },
    /// The output side refused or failed: a folder the tool does not own,
    /// a lock held by another process, a release version that exists, an
    /// interrupted publish, a cache entry that vanished, an output that
    /// could not be encoded or moved into place. Nothing of the user's was
    /// changed; the message says what to do.
    #[error("{context}: {message}")]
    Output {
        /// The file, folder or output concerned.
        context: String,
        /// What is wrong and what to do.
        message: String,
    },
    /// A program the tool runs (Slurm's `sbatch`, the Python peers) failed.
    #[error("{context}: {message}")]
    External {
        /// The command.
        context: String,
        /// What it said.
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

    /// A setting that is out of range or contradicts another ([`Error::Setting`]).
    pub fn setting(context: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Setting {
            context: context.into(),
            message: message.into(),
        }
    }

    /// Input that cannot be used ([`Error::Input`]).
    pub fn input(context: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Input {
            context: context.into(),
            message: message.into(),
        }
    }

    /// A computation that failed ([`Error::Numerical`]).
    pub fn numerical(context: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Numerical {
            context: context.into(),
            message: message.into(),
        }
    }

    /// The output side refused or failed ([`Error::Output`]).
    pub fn output(context: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Output {
            context: context.into(),
            message: message.into(),
        }
    }

    /// A program the tool runs failed ([`Error::External`]).
    pub fn external(context: impl Into<String>, message: impl Into<String>) -> Self {
        Error::External {
            context: context.into(),
            message: message.into(),
        }
    }

    /// What this error says without its context: the message of a
    /// setting, input, numerical, output or external error (the whole text
    /// of any other), for a caller that places it itself (a recipe key).
    pub fn into_message(self) -> String {
        match self {
            Error::Setting { message, .. }
            | Error::Input { message, .. }
            | Error::Numerical { message, .. }
            | Error::Output { message, .. }
            | Error::External { message, .. } => message,
            Error::Stage { source, .. } => source.into_message(),
            e => e.to_string(),
        }
    }

    /// This error, said of `context` (a file, a face): it reads
    /// `context: <this error>` and keeps its kind and stage; an I/O or
    /// format error becomes [`Error::Input`].
    pub fn within(self, context: impl Into<String>) -> Self {
        let context = context.into();
        let message = self.to_string();
        match self {
            Error::Stage { code, source } => Error::Stage {
                code,
                source: Box::new(source.within(context)),
            },
            Error::Setting { .. } => Error::Setting { context, message },
            Error::Numerical { .. } => Error::Numerical { context, message },
            Error::Output { .. } => Error::Output { context, message },
            Error::External { .. } => Error::External { context, message },
            Error::Io { .. } | Error::Format { .. } | Error::Input { .. } => {
                Error::Input { context, message }
            }
        }
    }

    /// The error's kind, a stable word: `io`, `format`, `setting`, `input`,
    /// `numerical`, `output` or `external` (a stage's error has the kind of
    /// the error it wraps).
    pub fn kind(&self) -> &'static str {
        match self {
            Error::Io { .. } => "io",
            Error::Format { .. } => "format",
            Error::Setting { .. } => "setting",
            Error::Input { .. } => "input",
            Error::Numerical { .. } => "numerical",
            Error::Output { .. } => "output",
            Error::External { .. } => "external",
            Error::Stage { source, .. } => source.kind(),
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
        let e = Error::input("scan.obj", "no triangles").at_stage(RejectCode::Clean);
        assert_eq!(e.stage(), Some(RejectCode::Clean));
        // The message is the wrapped error's, and the first stage stays.
        assert_eq!(e.to_string(), "scan.obj: no triangles");
        let e = e.at_stage(RejectCode::Read);
        assert_eq!(e.stage(), Some(RejectCode::Clean));
        assert_eq!(Error::input("a", "b").stage(), None);
    }

    #[test]
    fn an_error_said_of_a_file_keeps_its_kind_its_stage_and_its_words() {
        let kinds = [
            (Error::setting("smooth", "smooth.mu must be < 0"), "setting"),
            (Error::input("ref.off", "no vertices"), "input"),
            (
                Error::numerical("eigensolver", "did not converge"),
                "numerical",
            ),
            (Error::output("out", "not ours"), "output"),
            (Error::external("sbatch", "refused"), "external"),
            (
                Error::format(Path::new("a.off"), Location::Line(3), "3 numbers", "2", ""),
                "format",
            ),
            (
                Error::io(Path::new("a.off"), std::io::ErrorKind::NotFound.into()),
                "io",
            ),
        ];
        for (e, kind) in kinds {
            assert_eq!(e.kind(), kind);
            let text = e.to_string();
            let w = e.within("face_007.txt");
            assert_eq!(w.to_string(), format!("face_007.txt: {text}"));
            // A file's own defect becomes an input error of what read it.
            let want = if matches!(kind, "io" | "format") {
                "input"
            } else {
                kind
            };
            assert_eq!(w.kind(), want);
            assert_eq!(w.into_message(), text);
        }
        let e = Error::numerical("eigensolver", "did not converge")
            .at_stage(RejectCode::Features)
            .within("scan.ply");
        assert_eq!(e.stage(), Some(RejectCode::Features));
        assert_eq!(e.kind(), "numerical");
        assert_eq!(e.to_string(), "scan.ply: eigensolver: did not converge");
        assert_eq!(
            Error::setting("smooth", "smooth.mu must be < 0").into_message(),
            "smooth.mu must be < 0"
        );
    }
}
