//! The integration tests, as one test binary (`cargo test --test it`):
//! one module per subject, sharing [`common`]. One binary links the crate
//! once instead of once per file. Run one subject with its module path as
//! the filter, e.g. `cargo test --release --test it readers::` or
//! `cargo test --release --test it -- --ignored pose::measure_pose`.

mod common;

mod build;
mod detect;
mod face_check;
mod frame_auto;
mod frame_check;
mod gates_property;
mod geometry_bad_input;
mod geometry_curvature;
mod geometry_features;
mod geometry_hks;
mod geometry_spectrum;
mod geometry_spikes;
mod landmarks_expert;
mod landmarks_trained;
mod learn;
mod pose;
mod readers;
mod register_cli;
mod registration_real;
mod release;
mod safety;
mod stress;
