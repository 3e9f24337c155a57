//! From the recipe as written to the plan: reading the file, then one
//! resolver per section (paths made absolute, the inputs and their frame,
//! the stages' settings checked, the registration preset merged with its
//! overrides, the output and cache checked).

use super::paths::{check_cache, check_output};
use super::plan::Plan;
use super::raw::{
    default_registration_landmarks, is_semver, InputMode, PriorModel, RawInput, RawRecipe,
    RawRegister,
};
use crate::error::{Error, Location, Result};
use crate::frame::{FrameTransform, Orientation};
use crate::io::ReadOptions;
use crate::register::RegisterParams;
use std::path::{Path, PathBuf};

fn toml_error(path: &Path, text: &str, e: toml::de::Error) -> Error {
    let line = e
        .span()
        .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
    let at = line.map_or(Location::File, Location::Line);
    Error::format(
        path,
        at,
        "a valid recipe (see schemas/recipe.md)",
        e.message().trim().to_string(),
        "fix the key or value named here",
    )
}

fn merge(base: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        base.insert(k.clone(), v.clone());
    }
}

impl Plan {
    /// Reads and resolves the recipe at `path`.
    pub fn load(path: &Path) -> Result<Plan> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        Plan::from_bytes(&bytes, path)
    }

    /// Resolves the recipe whose file `path` holds `bytes` (paths in it are
    /// relative to the folder of `path`, which must exist).
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Plan> {
        let text = String::from_utf8(bytes.to_vec()).map_err(|e| {
            Error::format(
                path,
                Location::Byte(e.utf8_error().valid_up_to() as u64),
                "UTF-8 text",
                "invalid UTF-8",
                "save the recipe as UTF-8",
            )
        })?;
        let raw: RawRecipe = toml::from_str(&text).map_err(|e| toml_error(path, &text, e))?;
        resolve(path, raw, blake3::hash(bytes).to_hex().to_string())
    }
}

/// The model that `[register.prior] model` names (see
/// [`crate::shape_model::file::npz_path`]) with its hashes; refused when it
/// lies inside the recipe's own output, since a corpus guided by its own
/// model would change with every build.
fn prior_model_of(m: &Path, output: &Path) -> std::result::Result<PriorModel, String> {
    let npz = crate::shape_model::file::npz_path(m);
    if !npz.is_file() {
        return Err(format!(
            "{}: no shape model there (looked for {}); give a corpus folder built on this reference, its model/ or its shape-model.npz",
            m.display(),
            npz.display()
        ));
    }
    let real = std::fs::canonicalize(&npz).map_err(|e| format!("{}: {e}", npz.display()))?;
    if let Ok(out) = std::fs::canonicalize(output) {
        if real.starts_with(&out) {
            return Err(format!(
                "{} lies inside this recipe's output {}: a corpus guided by its own model would change with every build; copy the model out of it (a frozen copy) and name that",
                npz.display(),
                output.display()
            ));
        }
    }
    let hash = |p: &Path| -> std::result::Result<String, String> {
        let b = std::fs::read(p).map_err(|e| format!("{}: {e}", p.display()))?;
        Ok(blake3::hash(&b).to_hex().to_string())
    };
    let json = npz.with_file_name("model.json");
    Ok(PriorModel {
        blake3: (
            hash(&npz)?,
            if json.is_file() {
                hash(&json)?
            } else {
                String::new()
            },
        ),
        path: npz,
    })
}

/// Resolves the recipe `raw` read from `path` (its blake3 `recipe_hash`)
/// into the plan the pipeline runs, checking every section; the first
/// problem is the error, naming its key.
pub(super) fn resolve(path: &Path, raw: RawRecipe, recipe_hash: String) -> Result<Plan> {
    let r = Resolver::new(path)?;
    let output = r.abs(&raw.corpus.output);
    if !is_semver(&raw.corpus.version) {
        return Err(r.key_err(
            "corpus.version",
            format!("a version X.Y.Z, not `{}`", raw.corpus.version),
        ));
    }
    let orientation = Orientation::new(raw.input.up, raw.input.front)
        .map_err(|e| r.key_err("input.up", e.into_message()))?;
    let frame = orientation
        .transform(raw.input.units.mm())
        .map_err(|e| r.key_err("input.up", e.into_message()))?;
    let (folder, reference_mesh, reference_landmarks, reference_frame) =
        r.inputs(&raw, &output, orientation)?;
    let mut sfm = raw.input.sfm.clone();
    if !sfm.model.as_os_str().is_empty() {
        sfm.model = r.abs(&sfm.model);
    }
    let mut stress = raw.input.stress.clone();
    if !stress.model.as_os_str().is_empty() {
        stress.model = r.abs(&stress.model);
    }
    r.check_reading(&raw.input)?;
    r.check_stages(&raw)?;
    let (preset, register, register_prior) = r.register(&raw.register, &output)?;
    raw.gates
        .validate()
        .map_err(|e| r.key_err("gates", e.into_message()))?;
    raw.model
        .validate()
        .map_err(|e| r.key_err("model", e.into_message()))?;
    check_output(
        path,
        &raw.corpus.output,
        &output,
        (raw.input.mode == InputMode::Folder).then_some(&folder),
        [
            ("reference.mesh", &reference_mesh),
            ("reference.landmarks", &reference_landmarks),
        ],
    )?;
    let model = raw
        .landmarks
        .model
        .as_ref()
        .map_or_else(|| output.join("landmark-model.json"), |m| r.abs(m));
    let scans = (raw.input.mode == InputMode::Folder).then_some(folder.as_path());
    let cache = r.cache(raw.corpus.cache.as_deref(), &output, scans)?;
    Ok(Plan {
        cache,
        recipe_path: path.to_path_buf(),
        recipe_hash,
        name: raw.corpus.name,
        version: raw.corpus.version,
        releases: raw
            .corpus
            .releases
            .as_ref()
            .map_or_else(|| output.join("releases"), |p| r.abs(p)),
        output,
        mode: raw.input.mode,
        folder,
        glob: raw.input.glob,
        format: raw.input.format,
        read: ReadOptions {
            index_base: raw.input.index_base,
            max_vertices: raw.input.max_vertices,
            max_triangles: raw.input.max_triangles,
        },
        frame,
        landmarks: raw.input.landmarks,
        truth: raw.input.truth,
        synth: raw.input.synth,
        sfm,
        stress,
        reference_mesh,
        reference_landmarks,
        reference_frame,
        frame_auto: orientation.is_auto(),
        clean: raw.clean,
        smooth: raw.smooth,
        despike: raw.despike,
        face_check: raw.face_check,
        landmark_source: raw.landmarks.source,
        trained: raw.landmarks.trained.unwrap_or(true),
        model,
        registration_landmarks: raw
            .landmarks
            .registration
            .clone()
            .unwrap_or_else(default_registration_landmarks),
        max_residual_mm: raw.landmarks.max_residual_mm.unwrap_or(20.0),
        expert: raw.landmarks.expert,
        train: raw.train,
        features: raw.features,
        preset,
        register,
        register_prior,
        split: raw.split,
        gates: raw.gates,
        shape_model: raw.model,
    })
}

/// The scan folder, the reference mesh, its landmarks and its frame.
type Inputs = (PathBuf, PathBuf, PathBuf, FrameTransform);

/// One recipe being resolved: its file and the folder its paths are
/// relative to.
struct Resolver<'a> {
    path: &'a Path,
    base: PathBuf,
}

impl<'a> Resolver<'a> {
    fn new(path: &'a Path) -> Result<Resolver<'a>> {
        let base = path
            .parent()
            .map(|p| {
                if p.as_os_str().is_empty() {
                    Path::new(".")
                } else {
                    p
                }
            })
            .unwrap_or(Path::new("."));
        let base = std::fs::canonicalize(base).map_err(|e| Error::io(base, e))?;
        Ok(Resolver { path, base })
    }

    /// The error for an invalid value of `key`: `msg` says what it must be.
    fn key_err(&self, key: &str, msg: String) -> Error {
        Error::format(
            self.path,
            Location::Key(key.into()),
            msg,
            "an invalid value",
            "see schemas/recipe.md",
        )
    }

    /// `p`, relative to the recipe's folder unless absolute.
    fn abs(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.base.join(p)
        }
    }

    /// Where the scans and the reference are: generated into the output
    /// folder (`synth`, `sfm`, `stress`, their settings checked) or given
    /// (`folder`).
    fn inputs(&self, raw: &RawRecipe, output: &Path, orientation: Orientation) -> Result<Inputs> {
        let name = match raw.input.mode {
            InputMode::Folder => return self.folder_inputs(raw, orientation),
            InputMode::Synth => "synth",
            InputMode::Sfm => "sfm",
            InputMode::Stress => "stress",
        };
        if raw.input.folder.is_some() || raw.reference.mesh.is_some() {
            return Err(self.key_err(
                "input.mode",
                format!("no input.folder or reference.mesh with mode = \"{name}\" (the generator writes both)"),
            ));
        }
        self.check_generator(&raw.input)?;
        let folder = output.join(name);
        Ok((
            folder.clone(),
            folder.join("reference.off"),
            folder.join("reference.landmarks.json"),
            FrameTransform::identity(),
        ))
    }

    /// Checks the settings of the generator `input.mode` names.
    fn check_generator(&self, input: &RawInput) -> Result<()> {
        match input.mode {
            InputMode::Folder => {}
            InputMode::Synth => {
                let s = &input.synth;
                crate::limits::generated(
                    "input.synth",
                    s.faces,
                    s.scan_vertices,
                    Some(s.reference_vertices),
                    0,
                )
                .map_err(|e| self.key_err("input.synth", e.into_message()))?;
            }
            InputMode::Sfm => {
                let s = &input.sfm;
                crate::limits::generated(
                    "input.sfm",
                    s.faces,
                    s.scan_vertices,
                    None,
                    s.spikes_per_eye,
                )
                .map_err(|e| self.key_err("input.sfm", e.into_message()))?;
                let (lo, hi) = s.expression_weight;
                let sane = (0.0..=1.0).contains(&s.expression_fraction)
                    && lo.is_finite()
                    && hi.is_finite()
                    && lo <= hi
                    && s.noise_mm.is_finite()
                    && (0.0..=10.0).contains(&s.noise_mm);
                if !sane {
                    return Err(self.key_err(
                        "input.sfm",
                        format!(
                            "expression_fraction in [0, 1] (not {}), expression_weight = [lo, hi] finite with lo <= hi (not [{lo}, {hi}]) and noise_mm in [0, 10] (not {})",
                            s.expression_fraction, s.noise_mm
                        ),
                    ));
                }
                if s.model.as_os_str().is_empty() {
                    return Err(self.key_err(
                        "input.sfm.model",
                        "the Surrey Face Model folder (required with mode = \"sfm\", e.g. ../shared/data/sfm)".into(),
                    ));
                }
            }
            InputMode::Stress => input
                .stress
                .validate()
                .map_err(|e| self.key_err("input.stress", e.into_message()))?,
        }
        Ok(())
    }

    /// The scan folder and the reference of `mode = "folder"`: the
    /// reference's frame from `reference.up`/`front`/`units`, else the
    /// scans' declared ones (required with `input.up = "auto"`).
    fn folder_inputs(&self, raw: &RawRecipe, orientation: Orientation) -> Result<Inputs> {
        let folder = raw.input.folder.as_ref().ok_or_else(|| {
            self.key_err(
                "input.folder",
                "the folder of scans (required with mode = \"folder\")".into(),
            )
        })?;
        let mesh = raw.reference.mesh.as_ref().ok_or_else(|| {
            self.key_err(
                "reference.mesh",
                "the reference mesh file (required)".into(),
            )
        })?;
        let mesh = self.abs(mesh);
        let lm = match &raw.reference.landmarks {
            Some(l) => self.abs(l),
            None => mesh.with_extension("landmarks.json"),
        };
        let (up, front) = match orientation {
            Orientation::Declared(u, f) => (
                raw.reference.up.unwrap_or(u),
                raw.reference.front.unwrap_or(f),
            ),
            Orientation::Auto => match (raw.reference.up, raw.reference.front) {
                (Some(u), Some(f)) => (u, f),
                _ => {
                    return Err(self.key_err(
                        "reference.up",
                        "the reference's own axes: input.up = \"auto\" finds each scan's frame, and the reference's is given with reference.up and reference.front (e.g. up = \"+y\", front = \"+z\")".into(),
                    ))
                }
            },
        };
        let rf = FrameTransform::new(
            up,
            front,
            raw.reference.units.unwrap_or(raw.input.units).mm(),
        )
        .map_err(|e| self.key_err("reference.up", e.into_message()))?;
        Ok((self.abs(folder), mesh, lm, rf))
    }

    /// Checks how scans are found and read: the glob, the landmark file
    /// pattern and the read limits.
    fn check_reading(&self, input: &RawInput) -> Result<()> {
        globset::Glob::new(&input.glob)
            .map_err(|e| self.key_err("input.glob", format!("a glob pattern ({e})")))?;
        if !input.landmarks.contains("{stem}") {
            return Err(self.key_err(
                "input.landmarks",
                format!("a pattern containing {{stem}}, not `{}`", input.landmarks),
            ));
        }
        crate::limits::read(input.max_vertices, input.max_triangles)
            .map_err(|e| self.key_err("input", e.into_message()))
    }

    /// Checks the stages' sections: smoothing, spikes, expert rules,
    /// landmark residual, training, features and the split.
    fn check_stages(&self, raw: &RawRecipe) -> Result<()> {
        let key = |k: &'static str| move |e: Error| self.key_err(k, e.into_message());
        raw.smooth.validate().map_err(key("smooth"))?;
        raw.smooth.check_bounds().map_err(key("smooth"))?;
        raw.despike.validate().map_err(key("despike"))?;
        raw.despike.check_bounds().map_err(key("despike"))?;
        let expert = &raw.landmarks.expert;
        expert.check_bounds().map_err(key("landmarks.expert"))?;
        expert.validate().map_err(key("landmarks.expert"))?;
        if let Some(m) = raw.landmarks.max_residual_mm {
            if !(m > 0.0) {
                return Err(self.key_err(
                    "landmarks.max_residual_mm",
                    format!("a positive distance in mm, not {m}"),
                ));
            }
        }
        raw.train
            .validate()
            .map_err(|e| self.key_err("train", e.to_string()))?;
        let features = raw.features.params();
        features.validate().map_err(key("features"))?;
        features.check_bounds().map_err(key("features"))?;
        if !(0.0..=1.0).contains(&raw.split.test_fraction) {
            return Err(self.key_err(
                "split.test_fraction",
                format!("a share in [0, 1], not {}", raw.split.test_fraction),
            ));
        }
        Ok(())
    }

    /// The registration: the preset's name, its parameters with the
    /// recipe's `[register.*]` overrides merged in and checked, and the
    /// shape model that guides it, if any.
    fn register(
        &self,
        raw: &RawRegister,
        output: &Path,
    ) -> Result<(String, RegisterParams, Option<PriorModel>)> {
        let preset = raw.preset.clone().unwrap_or_else(|| "default".into());
        let base_params = RegisterParams::preset(&preset).ok_or_else(|| {
            self.key_err(
                "register.preset",
                format!("\"default\" or \"thesis\", not \"{preset}\""),
            )
        })?;
        let mut table = toml::Table::try_from(&base_params)
            .map_err(|e| Error::setting("recipe", format!("internal: {e}")))?;
        let mut prior_over = raw.prior.clone();
        let prior_model = match prior_over.as_mut().map(|t| t.remove("model")) {
            None => None,
            Some(Some(toml::Value::String(m))) => Some(self.abs(Path::new(&m))),
            Some(_) => {
                return Err(self.key_err(
                    "register.prior.model",
                    "the shape model that guides the registration: a corpus folder built on this reference, its model/ or its shape-model.npz (a string)".into(),
                ))
            }
        };
        if prior_over.is_some() {
            table
                .entry("prior")
                .or_insert_with(|| toml::Value::Table(Default::default()));
        }
        for (name, over) in [
            ("tps", &raw.tps),
            ("refit", &raw.refit),
            ("icp", &raw.icp),
            ("prior", &prior_over),
        ] {
            if let (Some(over), Some(toml::Value::Table(t))) = (over, table.get_mut(name)) {
                merge(t, over);
            }
        }
        let register: RegisterParams =
            toml::Value::Table(table)
                .try_into()
                .map_err(|e: toml::de::Error| {
                    Error::format(
                        self.path,
                        Location::Key("register".into()),
                        "valid registration overrides (see schemas/recipe.md)",
                        e.message().trim().to_string(),
                        "fix the key or value named here",
                    )
                })?;
        register
            .validate()
            .map_err(|e| self.key_err("register", e.into_message()))?;
        let register_prior = match prior_model {
            None => None,
            Some(m) => Some(
                prior_model_of(&m, output)
                    .map_err(|msg| self.key_err("register.prior.model", msg))?,
            ),
        };
        register
            .check_bounds()
            .map_err(|e| self.key_err("register", e.into_message()))?;
        Ok((preset, register, register_prior))
    }

    /// The stage cache: `corpus.cache` (`given`, a folder of its own) or
    /// `.cache` in the output folder.
    fn cache(&self, given: Option<&Path>, output: &Path, scans: Option<&Path>) -> Result<PathBuf> {
        let Some(c) = given else {
            return Ok(output.join(".cache"));
        };
        let dir = self.abs(c);
        if let Err(why) = check_cache(&dir, output, scans) {
            return Err(Error::format(
                self.path,
                Location::Key("corpus.cache".into()),
                "a folder of its own for the stage cache",
                format!("`{}`", c.display()),
                why.into_message(),
            ));
        }
        Ok(dir)
    }
}
