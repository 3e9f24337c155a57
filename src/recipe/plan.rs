//! The resolved recipe the pipeline runs ([`Plan`]).

use super::paths::check_cache;
use super::raw::{FeaturesRecipe, InputMode, LandmarkSource, PriorModel, SplitParams, SynthInput};
use crate::anatomy::LandmarkName;
use crate::error::{Error, Result};
use crate::frame::FrameTransform;
use crate::geometry::smooth::TaubinParams;
use crate::geometry::spikes::DespikeParams;
use crate::io::{Format, ReadOptions};
use crate::landmarks::expert::ExpertParams;
use crate::landmarks::trained::{TrainParams, TrainedModel};
use crate::mesh::clean::CleanParams;
use crate::register::gates::GateParams;
use crate::register::RegisterParams;
use crate::synth::sfm::SfmDatasetOptions;
use crate::synth::stress::StressOptions;
use std::path::{Path, PathBuf};

/// The resolved recipe that the pipeline runs.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The recipe file.
    pub recipe_path: PathBuf,
    /// blake3 of the recipe file's bytes.
    pub recipe_hash: String,
    /// Corpus name.
    pub name: String,
    /// Corpus version.
    pub version: String,
    /// Absolute output folder.
    pub output: PathBuf,
    /// Absolute releases folder.
    pub releases: PathBuf,
    /// Absolute stage-cache folder (`<output>/.cache` unless the recipe's
    /// `corpus.cache` or `--cache` names another).
    pub cache: PathBuf,
    /// Input mode.
    pub mode: InputMode,
    /// The scan folder (for synth: `<output>/synth`).
    pub folder: PathBuf,
    /// Glob inside the folder.
    pub glob: String,
    /// Forced format, if any.
    pub format: Option<Format>,
    /// Reader options.
    pub read: ReadOptions,
    /// Input frame (with [`Plan::frame_auto`], the input's own axes in mm).
    pub frame: FrameTransform,
    /// `input.up = "auto"`: each scan's frame is found by the frame
    /// search in the `normalise` stage ([`crate::landmarks::pose::estimate_frame`]).
    pub frame_auto: bool,
    /// Landmark file pattern.
    pub landmarks: String,
    /// Truth file pattern.
    pub truth: Option<String>,
    /// Synthetic input.
    pub synth: SynthInput,
    /// Surrey-model input (the model path made absolute).
    pub sfm: SfmDatasetOptions,
    /// Stress benchmark input (the model path made absolute).
    pub stress: StressOptions,
    /// The reference mesh and landmark files.
    pub reference_mesh: PathBuf,
    /// The reference's landmark file.
    pub reference_landmarks: PathBuf,
    /// The reference's frame.
    pub reference_frame: FrameTransform,
    /// Cleaning parameters.
    pub clean: CleanParams,
    /// Smoothing parameters.
    pub smooth: TaubinParams,
    /// Spike-removal parameters.
    pub despike: DespikeParams,
    /// The face check before landmarking.
    pub face_check: crate::landmarks::face_check::FaceCheckParams,
    /// Feature parameters and export.
    pub features: FeaturesRecipe,
    /// Where landmarks come from.
    pub landmark_source: LandmarkSource,
    /// Whether the trained detector runs (with `detect`).
    pub trained: bool,
    /// The trained model file (absolute).
    pub model: PathBuf,
    /// The detected landmarks the registration uses.
    pub registration_landmarks: Vec<LandmarkName>,
    /// The shape check's largest residual (mm).
    pub max_residual_mm: f64,
    /// The expert rules' thresholds.
    pub expert: ExpertParams,
    /// The trained detector's settings.
    pub train: TrainParams,
    /// The preset name used.
    pub preset: String,
    /// Registration parameters (preset merged with overrides).
    pub register: RegisterParams,
    /// The shape model that guides the registration, if any.
    pub register_prior: Option<PriorModel>,
    /// Split parameters.
    pub split: SplitParams,
    /// The quality gates' thresholds.
    pub gates: GateParams,
    /// The shape model's settings (`[model]`).
    pub shape_model: crate::shape_model::ModelParams,
}

impl Plan {
    /// Whether the build detects landmarks (`landmarks.source = "detect"`).
    pub fn detects(&self) -> bool {
        self.landmark_source == LandmarkSource::Detect
    }

    /// Whether the build runs the `features` stage (to export them, or
    /// for detection).
    pub fn features_used(&self) -> bool {
        self.features.export || self.detects()
    }

    /// The heat-kernel steps the later stages use: all of them when the
    /// features are exported, else those detection reads (the expert
    /// rules', the recipe's `[train]` and the loaded `model`'s).
    pub fn hks_steps_used(&self, model: Option<&TrainedModel>) -> Vec<usize> {
        let steps = if self.features.hks.eigenpairs == 0 {
            0
        } else {
            self.features.hks.steps
        };
        if self.features.export {
            return (0..steps).collect();
        }
        if !self.detects() {
            return Vec::new();
        }
        let mut s = crate::landmarks::detect::hks_steps_used(&self.expert, model, steps);
        if self.trained {
            s.extend(self.train.hks_steps.iter().copied().filter(|&k| k < steps));
        }
        s.sort_unstable();
        s.dedup();
        s
    }

    /// Puts the stage cache in `dir` (the command line's `--cache`),
    /// refused as the recipe's `corpus.cache` would be.
    pub fn set_cache(&mut self, dir: &Path) -> Result<()> {
        let dir = std::path::absolute(dir).map_err(|e| Error::io(dir, e))?;
        let scans = (self.mode == InputMode::Folder).then_some(self.folder.as_path());
        check_cache(&dir, &self.output, scans)
            .map_err(|e| Error::setting(format!("--cache {}", dir.display()), e.into_message()))?;
        self.cache = dir;
        Ok(())
    }

    /// True when the cache is the default one inside the output folder.
    pub fn cache_in_output(&self) -> bool {
        self.cache == self.output.join(".cache")
    }
}
