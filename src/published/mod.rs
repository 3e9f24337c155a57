//! What a build and a release leave on disk, read back: the release
//! manifests ([`manifest`]) and a frozen corpus's tables and meshes
//! ([`read`]).
//!
//! These sit under both the release maker ([`crate::release`], which
//! re-exports them as `release::manifest` and `release::read`) and the
//! benchmark scorer ([`crate::score`]), which reads a release's public and
//! sealed parts without making releases.

pub mod manifest;
pub mod read;
