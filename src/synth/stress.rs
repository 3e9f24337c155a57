//! The stress benchmark's test faces: held-out faces that differ from the
//! training faces in one controlled way each.
//!
//! The landmark detector is trained on faces from one generator and one
//! scanner setting (`recipes/sfm.toml`, `recipes/synth150.toml`). A
//! [`Variation`] changes one thing against those conditions: the scanner
//! (a frontal pinhole camera with the sides cut off, an orthographic one),
//! the head's pose, the density, the ray noise, holes, spikes or the
//! expression; [`Variation::Baseline`] changes nothing, so every other row
//! reads against it. The variations are *paired*: face `k` of every
//! variation is the same identity (with the same expression draw and the
//! same noise seed), so a difference between two rows comes from the
//! variation alone, not from other faces.
//!
//! The faces come from the Surrey Face Model ([`StressSource::Sfm`], the
//! default: the model that matters is `recipes/sfm.toml`'s) or from the
//! procedural generator ([`StressSource::Synth`], which has no
//! expressions). Their ground truth (the landmarks and the dense truth in
//! the reference's topology) follows the pose exactly: the face is posed
//! first, then scanned.
//!
//! Identities are held out from training: identity `k` is drawn from the
//! seed stream [`IDENTITY_STREAM`] of the benchmark's seed, which no
//! training data set uses (the Surrey data sets draw theirs from stream 11,
//! the synthetic ones from stream 1; see `face_seed` in `synth`), and
//! `tests/it/stress.rs` checks, for the seeds of `recipes/stress.toml`, that
//! none of its identities' seeds nor shapes is one of those of the faces of
//! `recipes/sfm.toml`, `recipes/synth150.toml` or `recipes/demo.toml`.
//!
//! [`write_dataset`] writes the faces (`<variation>_<kk>` with their
//! landmark and truth files), the reference and `variations.json` (what
//! each face was given); [`variation_of`] reads a face's variation back
//! from its id.

use super::face::{self, Identity};
use super::scanner::{self, Projection, ScanOptions};
use super::sfm::{SfmDatasetOptions, SurreyModel};
use crate::anatomy::{LandmarkName, Landmarks};
use crate::error::{Error, Result};
use crate::frame::Units;
use crate::mesh::{self, Mesh};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The seed stream of a stress face's identity (and its expression draw).
pub const IDENTITY_STREAM: u64 = 41;
/// The seed stream of a stress face's scanner noise and spikes.
const SCAN_STREAM: u64 = 42;
/// The seed stream of a stress face's pose.
const POSE_STREAM: u64 = 43;
/// The seed stream of a stress face's holes.
const HOLE_STREAM: u64 = 44;
/// The seed stream of a stress face's strong expression.
const EXPRESSION_STREAM: u64 = 45;

/// The largest rotation of [`Variation::Pose`] (degrees).
pub const POSE_MAX_DEG: f64 = 20.0;
/// The largest translation of [`Variation::Pose`] (mm).
pub const POSE_MAX_MM: f64 = 40.0;
/// The ray noise of [`Variation::Noise`] (mm; the training scans have 0.1).
pub const NOISE_MM: f64 = 0.3;
/// The pinhole camera of [`Variation::Pinhole`]: distance (mm) and share
/// of the face's width inside the frame.
pub const PINHOLE: Projection = Projection::Pinhole {
    distance_mm: 500.0,
    width_fraction: 0.8,
};
/// Vertex counts of [`Variation::Density8k`] and [`Variation::Density80k`].
pub const DENSITIES: (usize, usize) = (8_000, 80_000);
/// Radii (mm) of the holes of [`Variation::Holes`].
pub const HOLE_RADIUS_MM: (f64, f64) = (3.0, 6.0);
/// A hole's centre lies within this distance (mm) of its landmark.
pub const HOLE_OFFSET_MM: f64 = 3.0;
/// Spikes per centre of [`Variation::Spikes`] (eyes, nose tip, mouth corners).
pub const SPIKES_PER_CENTRE: usize = 12;
/// Spike heights (mm) of [`Variation::Spikes`] (the training scans: 3 to 8).
pub const SPIKE_HEIGHT_MM: (f64, f64) = (3.0, 12.0);
/// Expression weights of [`Variation::Expression`] (1 is the full blendshape).
pub const EXPRESSION_WEIGHT: (f64, f64) = (0.7, 1.0);

/// One controlled difference from the training conditions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum Variation {
    /// The training conditions (the source's training recipe).
    #[serde(rename = "baseline")]
    Baseline,
    /// A frontal pinhole camera 500 mm in front of the face, the frame
    /// holding the central 80 % of its width ([`PINHOLE`]).
    #[serde(rename = "pinhole")]
    Pinhole,
    /// Parallel rays from the front over the face's whole width.
    #[serde(rename = "orthographic")]
    Orthographic,
    /// The head turned by up to [`POSE_MAX_DEG`] about a random axis
    /// through the landmarks' centroid and shifted by up to [`POSE_MAX_MM`].
    #[serde(rename = "pose")]
    Pose,
    /// 8,000 scan vertices.
    #[serde(rename = "density_8k")]
    Density8k,
    /// 80,000 scan vertices.
    #[serde(rename = "density_80k")]
    Density80k,
    /// Ray noise of [`NOISE_MM`].
    #[serde(rename = "noise")]
    Noise,
    /// Three holes: near an eye corner, a nostril and a mouth corner.
    #[serde(rename = "holes")]
    Holes,
    /// Taller spikes ([`SPIKE_HEIGHT_MM`]), [`SPIKES_PER_CENTRE`] around each
    /// eye, the nose tip and each mouth corner.
    #[serde(rename = "spikes")]
    Spikes,
    /// Every face with a strong expression (Surrey faces only).
    #[serde(rename = "expression")]
    Expression,
}

impl Variation {
    /// Every variation, in table order.
    pub const ALL: [Variation; 10] = [
        Variation::Baseline,
        Variation::Pinhole,
        Variation::Orthographic,
        Variation::Pose,
        Variation::Density8k,
        Variation::Density80k,
        Variation::Noise,
        Variation::Holes,
        Variation::Spikes,
        Variation::Expression,
    ];

    /// The name used in face ids, recipes and tables.
    pub fn as_str(self) -> &'static str {
        match self {
            Variation::Baseline => "baseline",
            Variation::Pinhole => "pinhole",
            Variation::Orthographic => "orthographic",
            Variation::Pose => "pose",
            Variation::Density8k => "density_8k",
            Variation::Density80k => "density_80k",
            Variation::Noise => "noise",
            Variation::Holes => "holes",
            Variation::Spikes => "spikes",
            Variation::Expression => "expression",
        }
    }

    /// The variation named `s`.
    pub fn parse(s: &str) -> Option<Variation> {
        Variation::ALL.into_iter().find(|v| v.as_str() == s)
    }

    /// Whether `source` can make it (the procedural faces have no
    /// expressions).
    pub fn available(self, source: StressSource) -> bool {
        !(self == Variation::Expression && source == StressSource::Synth)
    }
}

/// The face generator of a stress benchmark.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum StressSource {
    /// Surrey Face Model faces, under `recipes/sfm.toml`'s conditions.
    #[default]
    Sfm,
    /// Procedural faces, under `recipes/synth150.toml`'s conditions.
    Synth,
}

/// Settings of a stress benchmark (`[input.stress]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StressOptions {
    /// The face generator.
    pub source: StressSource,
    /// The Surrey Face Model's folder (with `source = "sfm"`; in a recipe,
    /// relative to the recipe).
    pub model: PathBuf,
    /// Faces per variation (1 to 100).
    pub faces: usize,
    /// Seed of the benchmark's identities, poses, holes and noise.
    pub seed: u64,
    /// The variations made (default: every one the source has).
    pub variations: Option<Vec<Variation>>,
}

impl Default for StressOptions {
    fn default() -> Self {
        StressOptions {
            source: StressSource::Sfm,
            model: PathBuf::new(),
            faces: 10,
            seed: 15,
            variations: None,
        }
    }
}

impl StressOptions {
    /// The variations made, in the order given (default: [`Variation::ALL`]
    /// that the source has).
    pub fn variations(&self) -> Vec<Variation> {
        match &self.variations {
            Some(v) => v.clone(),
            None => Variation::ALL
                .into_iter()
                .filter(|v| v.available(self.source))
                .collect(),
        }
    }

    /// Checks the settings; the message says what is allowed.
    pub fn validate(&self) -> crate::Result<()> {
        if !(1..=100).contains(&self.faces) {
            return Err(Error::setting(
                "stress benchmark options",
                format!("faces (per variation) must be 1 to 100, not {}", self.faces),
            ));
        }
        let v = self.variations();
        if v.is_empty() {
            return Err(Error::setting(
                "stress benchmark options",
                "variations must name at least one variation",
            ));
        }
        for (i, a) in v.iter().enumerate() {
            if v[..i].contains(a) {
                return Err(Error::setting(
                    "stress benchmark options",
                    format!("variation \"{}\" is listed twice", a.as_str()),
                ));
            }
            if !a.available(self.source) {
                return Err(Error::setting("stress benchmark options", format!(
                    "variation \"{}\" needs source = \"sfm\" (the procedural faces have no expressions)",
                    a.as_str()
                )));
            }
        }
        if self.source == StressSource::Sfm && self.model.as_os_str().is_empty() {
            return Err(Error::setting(
                "stress benchmark options",
                "model: the Surrey Face Model folder (required with source = \"sfm\")",
            ));
        }
        Ok(())
    }

    /// The seed of identity `k` ([`IDENTITY_STREAM`]).
    pub fn identity_seed(&self, k: usize) -> u64 {
        super::face_seed(self.seed, k, IDENTITY_STREAM)
    }
}

/// The name of face `k` of `variation`: `pose_03` and so on.
pub fn face_name(variation: Variation, k: usize) -> String {
    format!("{}_{k:02}", variation.as_str())
}

/// The variation of a stress face from its id (`pose_03` is
/// [`Variation::Pose`]); `None` for an id of another form.
pub fn variation_of(id: &str) -> Option<Variation> {
    let (v, k) = id.rsplit_once('_')?;
    (k.len() == 2 && k.bytes().all(|b| b.is_ascii_digit()))
        .then(|| Variation::parse(v))
        .flatten()
}

/// A rigid motion `p -> R (p - centre) + centre + translation`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pose {
    /// The rotation (rows).
    pub rotation: [[f64; 3]; 3],
    /// The rotation's unit axis.
    pub axis: [f64; 3],
    /// The rotation's angle (degrees).
    pub angle_deg: f64,
    /// The point the rotation keeps (the landmarks' centroid).
    pub centre: [f64; 3],
    /// The translation after the rotation (mm).
    pub translation: [f64; 3],
}

impl Pose {
    /// The rotation by `angle_deg` about the unit `axis` through `centre`
    /// (Rodrigues), then `translation`.
    pub fn new(axis: [f64; 3], angle_deg: f64, centre: [f64; 3], translation: [f64; 3]) -> Pose {
        let (s, c) = angle_deg.to_radians().sin_cos();
        let [x, y, z] = axis;
        let t = 1.0 - c;
        let rotation = [
            [c + x * x * t, x * y * t - z * s, x * z * t + y * s],
            [y * x * t + z * s, c + y * y * t, y * z * t - x * s],
            [z * x * t - y * s, z * y * t + x * s, c + z * z * t],
        ];
        Pose {
            rotation,
            axis,
            angle_deg,
            centre,
            translation,
        }
    }

    /// A random pose: an axis uniform on the sphere, an angle uniform in
    /// [0, max_deg], a translation uniform in direction with a length
    /// uniform in [0, max_mm].
    pub fn random(rng: &mut impl Rng, centre: [f64; 3], max_deg: f64, max_mm: f64) -> Pose {
        let unit = |rng: &mut dyn rand::RngCore| {
            let z: f64 = rng.random_range(-1.0..=1.0);
            let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let r = (1.0 - z * z).max(0.0).sqrt();
            [r * phi.cos(), r * phi.sin(), z]
        };
        let axis = unit(rng);
        let angle = rng.random_range(0.0..=max_deg);
        let dir = unit(rng);
        let len = rng.random_range(0.0..=max_mm);
        Pose::new(axis, angle, centre, mesh::scale(dir, len))
    }

    /// The moved point.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let d = mesh::sub(p, self.centre);
        let r = [0, 1, 2].map(|i| mesh::dot(self.rotation[i], d));
        mesh::add(mesh::add(r, self.centre), self.translation)
    }

    fn apply_mesh(&self, m: &mut Mesh) {
        for p in &mut m.positions {
            *p = self.apply(*p);
        }
    }
}

/// What a stress face was given (one entry of `variations.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaceRecord {
    /// The face's name (its id in the corpus).
    pub face: String,
    /// Its variation.
    pub variation: Variation,
    /// The seed of its identity.
    pub identity_seed: u64,
    /// The expression blendshape and weight (Surrey faces).
    pub expression: Option<(usize, f64)>,
    /// The pose (with [`Variation::Pose`]).
    pub pose: Option<Pose>,
    /// The holes: centre and radius, mm (with [`Variation::Holes`]).
    pub holes: Vec<([f64; 3], f64)>,
    /// Scan vertices.
    pub scan_vertices: usize,
}

/// One stress face in memory (canonical frame, mm).
#[derive(Debug, Clone)]
pub struct StressFace {
    /// The scan.
    pub scan: Mesh,
    /// Its true landmarks (posed with the face).
    pub landmarks: Landmarks,
    /// The dense truth in the reference's topology (posed with the face).
    pub truth: Mesh,
    /// What it was given.
    pub record: FaceRecord,
}

/// Whatever a face needs from its generator.
enum Generator {
    Sfm(SurreyModel),
    Synth {
        reference: Mesh,
        reference_st: Vec<(f64, f64)>,
    },
}

/// The training conditions of the synthetic source (`recipes/synth150.toml`).
fn synth_baseline() -> super::SynthOptions {
    super::SynthOptions::default()
}

fn rng(opts: &StressOptions, k: usize, stream: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(super::face_seed(opts.seed, k, stream))
}

/// The holes of face `k`: one near a random eye corner, one near a random
/// nostril and one near a random mouth corner.
fn holes(opts: &StressOptions, k: usize, lm: &Landmarks) -> Vec<([f64; 3], f64)> {
    use LandmarkName::*;
    let mut r = rng(opts, k, HOLE_STREAM);
    let regions: [&[LandmarkName]; 3] = [
        &[
            ExocanthionRight,
            EndocanthionRight,
            EndocanthionLeft,
            ExocanthionLeft,
        ],
        &[AlareRight, AlareLeft],
        &[CheilionRight, CheilionLeft],
    ];
    let mut out = Vec::new();
    for names in regions {
        let name = names[r.random_range(0..names.len())];
        // A point uniform in the ball of HOLE_OFFSET_MM.
        let offset = loop {
            let p = [0; 3].map(|_| r.random_range(-1.0..=1.0));
            if mesh::dot(p, p) <= 1.0 {
                break mesh::scale(p, HOLE_OFFSET_MM);
            }
        };
        let radius = r.random_range(HOLE_RADIUS_MM.0..=HOLE_RADIUS_MM.1);
        if let Some(p) = lm.get(name) {
            out.push((mesh::add(p, offset), radius));
        }
    }
    out
}

/// The landmarks' centroid.
fn centroid(lm: &Landmarks) -> [f64; 3] {
    let n = lm.len().max(1) as f64;
    lm.0.values()
        .fold([0.0; 3], |a, p| mesh::add(a, mesh::scale(*p, 1.0 / n)))
}

/// Applies `variation` to the baseline scanner settings `base` of face
/// `k` with (posed) landmarks `lm` and eye centres `eyes`.
fn scan_settings(
    variation: Variation,
    mut base: ScanOptions,
    opts: &StressOptions,
    k: usize,
    lm: &Landmarks,
    eyes: Vec<[f64; 3]>,
) -> ScanOptions {
    match variation {
        Variation::Pinhole => base.projection = PINHOLE,
        Variation::Orthographic => {
            base.projection = Projection::Orthographic {
                width_fraction: 1.0,
            }
        }
        Variation::Density8k => base.target_vertices = DENSITIES.0,
        Variation::Density80k => base.target_vertices = DENSITIES.1,
        Variation::Noise => base.noise_sigma = NOISE_MM,
        Variation::Holes => base.holes = holes(opts, k, lm),
        Variation::Spikes => {
            let mut centres = eyes;
            for n in [
                LandmarkName::Pronasal,
                LandmarkName::CheilionRight,
                LandmarkName::CheilionLeft,
            ] {
                centres.extend(lm.get(n));
            }
            base.spike_centres = centres;
            base.spikes_per_centre = SPIKES_PER_CENTRE;
            base.spike_height = SPIKE_HEIGHT_MM;
        }
        Variation::Baseline | Variation::Pose | Variation::Expression => {}
    }
    base
}

impl Generator {
    fn new(opts: &StressOptions) -> Result<Generator> {
        Ok(match opts.source {
            StressSource::Sfm => Generator::Sfm(SurreyModel::load(&opts.model)?),
            StressSource::Synth => {
                let (reference, reference_st) =
                    face::sample_grid(&Identity::mean(), synth_baseline().reference_vertices);
                Generator::Synth {
                    reference,
                    reference_st,
                }
            }
        })
    }

    /// The reference (the mean face) and its landmarks.
    fn reference(&self) -> (Mesh, Landmarks) {
        match self {
            Generator::Sfm(model) => {
                let m = model.mean_face();
                let l = model.landmarks(&m);
                (m, l)
            }
            Generator::Synth { reference, .. } => {
                (reference.clone(), face::landmarks(&Identity::mean()))
            }
        }
    }

    fn face(&self, opts: &StressOptions, variation: Variation, k: usize) -> Result<StressFace> {
        let identity_seed = opts.identity_seed(k);
        let name = face_name(variation, k);
        let scan_seed = super::face_seed(opts.seed, k, SCAN_STREAM);
        let pose_of = |lm: &Landmarks| {
            (variation == Variation::Pose).then(|| {
                Pose::random(
                    &mut rng(opts, k, POSE_STREAM),
                    centroid(lm),
                    POSE_MAX_DEG,
                    POSE_MAX_MM,
                )
            })
        };
        match self {
            Generator::Sfm(model) => {
                let base = SfmDatasetOptions::default();
                let mut r = ChaCha8Rng::seed_from_u64(identity_seed);
                let (c, mut expression) = super::sfm::draw_identity(
                    model,
                    &mut r,
                    base.expression_fraction,
                    base.expression_weight,
                );
                if variation == Variation::Expression && model.expressions() > 0 {
                    let mut r = rng(opts, k, EXPRESSION_STREAM);
                    let e = r.random_range(0..model.expressions());
                    let w = r.random_range(EXPRESSION_WEIGHT.0..=EXPRESSION_WEIGHT.1);
                    expression = Some((e, w));
                }
                let mut truth = model.face(&c, expression.as_slice());
                let pose = pose_of(&model.landmarks(&truth));
                if let Some(p) = &pose {
                    p.apply_mesh(&mut truth);
                }
                let landmarks = model.landmarks(&truth);
                let eyes = super::sfm::eye_centres(&landmarks);
                let scan_opts = scan_settings(
                    variation,
                    super::sfm::scan_options(&base, scan_seed, eyes.clone()),
                    opts,
                    k,
                    &landmarks,
                    eyes,
                );
                let scan = scanner::scan(&truth, &scan_opts)?.mesh;
                Ok(StressFace {
                    record: FaceRecord {
                        face: name,
                        variation,
                        identity_seed,
                        expression,
                        pose,
                        holes: scan_opts.holes.clone(),
                        scan_vertices: scan.n_vertices(),
                    },
                    scan,
                    landmarks,
                    truth,
                })
            }
            Generator::Synth {
                reference,
                reference_st,
            } => {
                let base = synth_baseline();
                let id = Identity::random(identity_seed);
                let mut landmarks = face::landmarks(&id);
                let pose = pose_of(&landmarks);
                let mut truth = super::truth(&id, reference, reference_st);
                let mut scan_opts = base.clone();
                scan_opts.scan_vertices = match variation {
                    Variation::Density8k => DENSITIES.0,
                    Variation::Density80k => DENSITIES.1,
                    _ => base.scan_vertices,
                };
                let (mut dense, dense_st) =
                    face::sample_grid(&id, super::dense_vertices(scan_opts.scan_vertices));
                let mut eyes: Vec<[f64; 3]> = face::eye_centres_st()
                    .map(|(s, t)| face::position(&id, s, t))
                    .to_vec();
                if let Some(p) = &pose {
                    p.apply_mesh(&mut dense);
                    p.apply_mesh(&mut truth);
                    landmarks = landmarks.map(|q| p.apply(q));
                    eyes = eyes.into_iter().map(|q| p.apply(q)).collect();
                }
                let settings = scan_settings(
                    variation,
                    super::scan_options(&base, scan_seed, eyes.clone()),
                    opts,
                    k,
                    &landmarks,
                    eyes,
                );
                let scan = super::scan_dense(&dense, &dense_st, &settings)?.scan.mesh;
                Ok(StressFace {
                    record: FaceRecord {
                        face: name,
                        variation,
                        identity_seed,
                        expression: None,
                        pose,
                        holes: settings.holes.clone(),
                        scan_vertices: scan.n_vertices(),
                    },
                    scan,
                    landmarks,
                    truth,
                })
            }
        }
    }
}

/// Face `k` of `variation` in the benchmark `opts`, in memory (loads the
/// Surrey model for each call: to make many, use [`write_dataset`]).
pub fn stress_face(opts: &StressOptions, variation: Variation, k: usize) -> Result<StressFace> {
    check(opts)?;
    Generator::new(opts)?.face(opts, variation, k)
}

fn check(opts: &StressOptions) -> Result<()> {
    opts.validate()
        .map_err(|e| Error::setting("stress benchmark options", e.into_message()))
}

/// The scan's file extension: OFF for Surrey faces (as `recipes/sfm.toml`'s
/// input), BJUT text for procedural ones (as `recipes/synth150.toml`'s).
pub fn scan_extension(source: StressSource) -> &'static str {
    match source {
        StressSource::Sfm => "off",
        StressSource::Synth => "txt",
    }
}

/// Writes the benchmark to `dir` (created if missing): `reference.off`
/// with `reference.landmarks.json`; per variation and face `<name>.off`
/// (Surrey) or `<name>.txt` (procedural), `<name>.landmarks.json` and
/// `<name>.truth.off` (names from [`face_name`]); and `variations.json`,
/// one [`FaceRecord`] per face. Canonical frame, mm; the bytes do not
/// depend on the thread count. Returns the number of faces.
pub fn write_dataset(dir: &Path, opts: &StressOptions) -> Result<usize> {
    use rayon::prelude::*;
    check(opts)?;
    let generator = Generator::new(opts)?;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let (reference, reference_lm) = generator.reference();
    crate::io::write_mesh(&dir.join("reference.off"), &reference)?;
    crate::io::landmarks::write(
        &dir.join("reference.landmarks.json"),
        Units::Mm,
        &reference_lm,
    )?;
    let jobs: Vec<(Variation, usize)> = opts
        .variations()
        .into_iter()
        .flat_map(|v| (0..opts.faces).map(move |k| (v, k)))
        .collect();
    let ext = scan_extension(opts.source);
    let records = jobs
        .par_iter()
        .map(|&(v, k)| {
            let f = generator.face(opts, v, k)?;
            let name = &f.record.face;
            crate::io::write_mesh(&dir.join(format!("{name}.{ext}")), &f.scan)?;
            crate::io::landmarks::write(
                &dir.join(format!("{name}.landmarks.json")),
                Units::Mm,
                &f.landmarks,
            )?;
            crate::io::write_mesh(&dir.join(format!("{name}.truth.off")), &f.truth)?;
            Ok(f.record)
        })
        .collect::<Result<Vec<FaceRecord>>>()?;
    let json = serde_json::to_string_pretty(&records)
        .map_err(|e| Error::output("variations.json", e.to_string()))?;
    crate::io::write_atomic(&dir.join("variations.json"), format!("{json}\n").as_bytes())?;
    Ok(records.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_other_ids_have_no_variation() {
        for v in Variation::ALL {
            assert_eq!(Variation::parse(v.as_str()), Some(v));
            assert_eq!(variation_of(&face_name(v, 7)), Some(v));
            let json = serde_json::to_string(&v).unwrap();
            assert_eq!(json, format!("\"{}\"", v.as_str()));
        }
        assert_eq!(variation_of("density_80k_03"), Some(Variation::Density80k));
        for id in [
            "sfm_003", "face_000", "pose", "pose_3", "pose_003", "tilt_03",
        ] {
            assert_eq!(variation_of(id), None, "{id}");
        }
    }

    #[test]
    fn a_pose_is_a_rigid_motion_with_its_angle() {
        let mut r = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..20 {
            let c = [1.0, -2.0, 30.0];
            let p = Pose::random(&mut r, c, POSE_MAX_DEG, POSE_MAX_MM);
            assert!((mesh::norm(p.axis) - 1.0).abs() < 1e-12);
            assert!((0.0..=POSE_MAX_DEG).contains(&p.angle_deg));
            assert!(mesh::norm(p.translation) <= POSE_MAX_MM + 1e-9);
            // Orthonormal, determinant 1, the axis kept, the angle exact.
            let m = p.rotation;
            for i in 0..3 {
                for j in 0..3 {
                    let d = mesh::dot(m[i], m[j]);
                    assert!((d - f64::from(u8::from(i == j))).abs() < 1e-12);
                }
            }
            assert!((mesh::dot(m[0], mesh::cross(m[1], m[2])) - 1.0).abs() < 1e-12);
            let ax = [0, 1, 2].map(|i| mesh::dot(m[i], p.axis));
            assert!(mesh::dist(ax, p.axis) < 1e-12);
            let trace = m[0][0] + m[1][1] + m[2][2];
            let angle = ((trace - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees();
            assert!(
                (angle - p.angle_deg).abs() < 1e-6,
                "{angle} {}",
                p.angle_deg
            );
            // The centre moves by the translation alone.
            assert!(mesh::dist(p.apply(c), mesh::add(c, p.translation)) < 1e-12);
        }
        // A quarter turn about +z takes +x to +y.
        let q = Pose::new([0.0, 0.0, 1.0], 90.0, [0.0; 3], [0.0; 3]);
        assert!(mesh::dist(q.apply([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0]) < 1e-12);
    }

    #[test]
    fn bad_options_say_what_is_allowed() {
        let synth = StressOptions {
            source: StressSource::Synth,
            ..Default::default()
        };
        assert!(synth.validate().is_ok());
        assert!(!synth.variations().contains(&Variation::Expression));
        let e = StressOptions {
            variations: Some(vec![Variation::Expression]),
            ..synth.clone()
        }
        .validate()
        .unwrap_err()
        .to_string();
        assert!(e.contains("expression") && e.contains("sfm"), "{e}");
        let e = StressOptions::default().validate().unwrap_err().to_string();
        assert!(e.contains("model"), "{e}");
        let e = StressOptions {
            faces: 0,
            ..synth.clone()
        }
        .validate()
        .unwrap_err()
        .to_string();
        assert!(e.contains("1 to 100"), "{e}");
        let e = StressOptions {
            variations: Some(vec![Variation::Pose, Variation::Pose]),
            ..synth
        }
        .validate()
        .unwrap_err()
        .to_string();
        assert!(e.contains("twice"), "{e}");
    }
}
