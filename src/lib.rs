//! facecorpus: build dense-correspondence 3D face corpora from raw scans.
//!
//! The pipeline follows Rostami (2018), chapters 3 to 5: ingest a scan
//! ([`io`]), convert it to the canonical frame ([`frame`]), clean it
//! ([`mesh::clean`]), scale it to unit height and smooth it ([`geometry`]),
//! then warp a reference face onto it with a thin-plate spline and pull it
//! onto the surface with a normal-ray ICP ([`register`]). The [`pipeline`]
//! runs these stages per face with a content-addressed cache and writes the
//! corpus ([`corpus`]). Every module is usable on its own.

// Parameter checks are written `!(x > 0.0)` on purpose: a NaN must fail them.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Every public item is documented; a new one without a comment fails clippy -D warnings.
#![warn(missing_docs)]

pub mod anatomy;
pub mod cluster;
pub mod corpus;
pub mod error;
pub mod frame;
pub mod geometry;
pub mod io;
pub mod landmarks;
pub mod learn;
pub mod limits;
pub mod measure;
pub mod mesh;
pub mod pipeline;
pub mod published;
pub mod recipe;
pub mod register;
pub mod release;
pub mod score;
pub mod shape_model;
pub mod single;
pub mod stats;
pub mod synth;

pub use anatomy::{LandmarkName, Landmarks};
pub use error::{Error, Location, RejectCode, Result};
pub use mesh::Mesh;
