//! `build-corpus`: the command line of facecorpus.
//!
//! `build-corpus RECIPE.toml` builds or updates the corpus a recipe
//! describes; `build-corpus synth` writes synthetic scans (the built-in
//! demo data); `build-corpus register` registers the reference onto one
//! scan, `build-corpus detect` finds one scan's landmarks, `build-corpus
//! train` trains the landmark detector and `build-corpus eval` reports its
//! accuracy; `build-corpus release` freezes a corpus into a versioned release
//! with a data card, and `build-corpus verify` checks one; `build-corpus
//! info` says what the readers make of one scan; `build-corpus slurm`
//! builds on a Slurm cluster (shards, then the merge) and `build-corpus
//! gc` trims the stage cache. See the README.

mod cluster_cli;
mod info;

use clap::{Args, Parser, Subcommand};
use facecorpus::pipeline::{self, BuildOptions, BuildSummary};
use facecorpus::recipe::Plan;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "build-corpus",
    version,
    about = "Build a dense-correspondence 3D face corpus from raw scans",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    build: BuildArgs,
}

#[derive(Args)]
struct BuildArgs {
    /// The recipe (TOML) describing the corpus.
    recipe: Option<PathBuf>,
    /// Worker threads, 1 to 1024 (default: all cores).
    #[arg(long, value_parser = threads_arg)]
    threads: Option<usize>,
    /// Exit non-zero when any scan is rejected.
    #[arg(long)]
    strict: bool,
    /// No progress output, only errors and the summary's last line.
    #[arg(long)]
    quiet: bool,
    /// Compute only shard I of N (counted from 0) into the stage cache and
    /// write no corpus; the plain build after all shards merges them
    /// (docs/scaling.md).
    #[arg(long, value_name = "I/N")]
    shard: Option<pipeline::Shard>,
    /// This build merges N shards: also report the faces each shard left
    /// for it to compute.
    #[arg(long, value_name = "N", conflicts_with = "shard",
          value_parser = clap::value_parser!(u32).range(1..=i64::from(facecorpus::limits::MAX_SHARDS)))]
    merge: Option<u32>,
    /// The stage cache folder (default: the recipe's corpus.cache, else
    /// <output>/.cache); it may be shared by every machine of a cluster.
    #[arg(long, value_name = "DIR")]
    cache: Option<PathBuf>,
}

/// The options `register` and `detect` share: the scan's frame and
/// units, the face checks, the worker threads.
#[derive(clap::Args, Clone)]
struct ScanArgs {
    /// The input axis that points up (as in the recipe), or `auto`: the
    /// frame is found by fitting an average face from every side
    /// (docs/pose.md); for `register`, the scan's and the reference's each.
    #[arg(long, default_value = "+z", allow_hyphen_values = true)]
    up: String,
    /// The input axis that points toward the viewer (default +y; not
    /// with --up auto, which finds it).
    #[arg(long, allow_hyphen_values = true)]
    front: Option<String>,
    /// Units of the scan (for `register`, of the reference too): mm, cm or m.
    #[arg(long, default_value = "mm")]
    units: String,
    /// Skip the face check and the frame checks (docs/face-check.md,
    /// docs/pose.md) that reject a mesh that does not look like a
    /// face, or looks upside down or on its side, in the given
    /// --up/--front (a tilted face is still turned upright).
    #[arg(long)]
    no_face_check: bool,
    /// Skip the face parts and the mirror test of the face check
    /// (docs/face-check.md#the-face-parts), which refuse a mesh on
    /// which an average face's nose, eyes or mouth, fitted one by one,
    /// do not fit, or which is not mirror-symmetric about the fitted
    /// face's middle (a sphere or a blob of a head's size); they
    /// refuse about 1 % of the held-out faces measured here.
    #[arg(long)]
    no_face_parts: bool,
    /// Worker threads, 1 to 1024 (default: all cores).
    #[arg(long, value_parser = threads_arg)]
    threads: Option<usize>,
}

impl ScanArgs {
    /// The frame and units `--up`, `--front` and `--units` give.
    fn frame(&self) -> Result<(facecorpus::frame::Orientation, facecorpus::frame::Units), String> {
        let units = self.units.parse().map_err(|e| format!("--{e}"))?;
        let orientation = facecorpus::frame::Orientation::parse(&self.up, self.front.as_deref())?;
        Ok((orientation, units))
    }

    /// Runs `f` on `--threads` worker threads and prints its error.
    fn run(&self, f: impl FnOnce() -> Result<(), String> + Send) -> ExitCode {
        match in_pool(self.threads, f).and_then(|r| r) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(1)
            }
        }
    }
}

/// The arguments of `build-corpus register`.
#[derive(clap::Args)]
struct RegisterArgs {
    /// The scan (BJUT text .txt, .off, .obj, .ply, .stl).
    scan: PathBuf,
    /// The reference mesh.
    #[arg(long)]
    reference: PathBuf,
    /// The reference's landmarks (default: REF with extension .landmarks.json).
    #[arg(long)]
    reference_landmarks: Option<PathBuf>,
    /// The scan's landmarks (schemas/landmarks.md); without it they are detected.
    #[arg(long)]
    landmarks: Option<PathBuf>,
    /// Without --landmarks: the trained landmark model for the eye
    /// corners and nostrils (without it, the expert rules' 10 only).
    #[arg(long)]
    model: Option<PathBuf>,
    /// A shape model of faces registered on this same reference (a
    /// corpus folder, its model/ or its shape-model.npz): it is fitted
    /// to the scan after the spline and before the ICP
    /// (docs/registration.md#model-guided-registration).
    #[arg(long)]
    model_prior: Option<PathBuf>,
    /// The registered face (.off, .obj, .ply).
    #[arg(long)]
    out: PathBuf,
    /// Registration preset: thesis or default.
    #[arg(long, default_value = "default")]
    preset: String,
    /// Write a JSON report (distances per step, ray fallbacks, time per stage).
    #[arg(long)]
    report: Option<PathBuf>,
    /// Taubin smoothing iterations applied to the scan (thesis: 10; 0 disables).
    #[arg(long, default_value_t = 10)]
    smooth_iterations: u32,
    /// Spike-removal rounds applied to the scan before smoothing (thesis: 5; 0 disables).
    #[arg(long, default_value_t = 5)]
    despike_iterations: usize,
    /// Write the face even when it fails the quality gates (their
    /// failures are printed as warnings); by default such a face is an
    /// error and nothing is written.
    #[arg(long)]
    no_gates: bool,
    #[command(flatten)]
    scan_args: ScanArgs,
}

/// The arguments of `build-corpus detect`.
#[derive(clap::Args)]
struct DetectArgs {
    /// The scan (BJUT text .txt, .off, .obj, .ply, .stl).
    scan: PathBuf,
    /// The trained landmark model (`build-corpus train`); without it,
    /// the expert rules' 10 landmarks only.
    #[arg(long)]
    model: Option<PathBuf>,
    /// The landmark file to write (schemas/landmarks.md), in the scan's frame and units.
    #[arg(long)]
    out: PathBuf,
    /// Write a JSON report (rules used, landmarks left out and why, sanity problems).
    #[arg(long)]
    report: Option<PathBuf>,
    #[command(flatten)]
    scan_args: ScanArgs,
}

#[derive(Subcommand)]
enum Command {
    /// Register a reference face onto one scan (no recipe, no cache).
    ///
    /// OUT has exactly the reference's vertex count and order, in the
    /// scan's frame and units; its extension picks the format.
    Register(RegisterArgs),
    /// Find the 16 landmarks of one scan (expert rules, and the trained
    /// detector with --model) and write them as a landmark file.
    Detect(DetectArgs),
    /// Train the landmark detector (eye corners, nostrils) on the recipe's
    /// train split and write it to landmarks.model, with its report.
    Train(TrainArgs),
    /// Build (or update) the corpus and report the landmark accuracy per
    /// landmark and split (landmark_accuracy.parquet and .md in the corpus).
    Eval(EvalArgs),
    /// Build (or update) the corpus and report its shape model: a PCA of
    /// the train split's registered faces (model/ in the corpus,
    /// docs/model.md) with its compactness, generalisation and specificity.
    Model(ModelArgs),
    /// Write synthetic face scans with landmarks and dense ground truth.
    Synth(SynthArgs),
    /// Freeze the built corpus into `<releases>/X.Y.Z/` with a data card,
    /// figures, a changelog and a manifest of hashes (schemas/release.md).
    Release(ReleaseArgs),
    /// Check a release folder against its manifest: names every missing,
    /// extra or changed file; non-zero exit on any mismatch.
    Verify(VerifyArgs),
    /// Score a method's output against a corpus or a release: meshes in
    /// the reference topology (correspondence), landmark files
    /// (landmarks) or meshes of any topology with their landmarks
    /// (reconstruction), one per face named by its id (docs/benchmark.md).
    /// Prints the Markdown report.
    Score(ScoreArgs),
    /// Remove the stage cache's entries that no current face of the
    /// recipes uses (give every recipe that shares the cache), and say how
    /// many bytes that freed.
    Gc(GcArgs),
    /// Build the corpus on a Slurm cluster: submit a training job, an
    /// array of N shard builds after it and the merge after them
    /// (`sbatch --dependency=afterok`); scripts and logs in
    /// <output>/.slurm (docs/scaling.md).
    Slurm(SlurmArgs),
    /// Read one scan and say what was read: format and variant, counts,
    /// colours, texture, normals, bounding box, what was dropped and why;
    /// non-zero exit when the reader refuses the file.
    Info(InfoArgs),
}

/// The arguments of `build-corpus train`.
#[derive(Args)]
struct TrainArgs {
    /// The recipe.
    recipe: PathBuf,
    /// Train only when the recipe detects with a model that is not
    /// there yet (and generate a generated input first); else do
    /// nothing. The first job of a sharded build.
    #[arg(long)]
    if_missing: bool,
    /// The stage cache folder (as for the build).
    #[arg(long, value_name = "DIR")]
    cache: Option<PathBuf>,
    /// Worker threads, 1 to 1024 (default: all cores).
    #[arg(long, value_parser = threads_arg)]
    threads: Option<usize>,
    /// No progress output.
    #[arg(long)]
    quiet: bool,
}

/// The arguments of `build-corpus eval`.
#[derive(Args)]
struct EvalArgs {
    /// The recipe.
    recipe: PathBuf,
    /// Worker threads, 1 to 1024 (default: all cores).
    #[arg(long, value_parser = threads_arg)]
    threads: Option<usize>,
    /// No progress output.
    #[arg(long)]
    quiet: bool,
}

/// The arguments of `build-corpus model`.
#[derive(Args)]
struct ModelArgs {
    /// The recipe.
    recipe: PathBuf,
    /// Worker threads, 1 to 1024 (default: all cores).
    #[arg(long, value_parser = threads_arg)]
    threads: Option<usize>,
    /// No progress output.
    #[arg(long)]
    quiet: bool,
}

/// The arguments of `build-corpus synth`.
#[derive(Args)]
struct SynthArgs {
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Number of faces.
    #[arg(long, default_value_t = 24)]
    faces: usize,
    /// Vertices per scan (BJUT scans have about 65,000).
    #[arg(long, default_value_t = 65_000)]
    vertices: usize,
    /// Vertices of the reference face.
    #[arg(long, default_value_t = 30_000)]
    reference_vertices: usize,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads, 1 to 1024 (default: all cores).
    #[arg(long, value_parser = threads_arg)]
    threads: Option<usize>,
}

/// The arguments of `build-corpus release`.
#[derive(Args)]
struct ReleaseArgs {
    /// The recipe of the corpus (build it first).
    recipe: PathBuf,
    /// The version to publish (default: the recipe's corpus.version).
    #[arg(long)]
    version: Option<String>,
    /// Publish the test split's scans but not its registered shapes
    /// and landmarks; those go to `<releases>/X.Y.Z.sealed/`, which
    /// `score` reads (docs/benchmark.md).
    #[arg(long)]
    withhold_test: bool,
    /// Leave out the baselines of the data card (they register the
    /// test scans again with the other preset).
    #[arg(long)]
    no_baselines: bool,
}

/// The arguments of `build-corpus verify`.
#[derive(Args)]
struct VerifyArgs {
    /// The release folder (`<releases>/X.Y.Z`).
    dir: PathBuf,
    /// The blake3 of the release's manifest.json as published (printed
    /// by `release` and `verify`); the release must have exactly it.
    #[arg(long)]
    manifest_blake3: Option<String>,
}

/// The arguments of `build-corpus score`.
#[derive(Args)]
struct ScoreArgs {
    /// The release folder (`<releases>/X.Y.Z`) or corpus folder.
    target: PathBuf,
    /// The folder of per-face files (`<face>.off`, `<face>.landmarks.json`).
    #[arg(long)]
    submission: PathBuf,
    /// correspondence, landmarks or reconstruction.
    #[arg(long, default_value = "correspondence")]
    task: facecorpus::score::Task,
    /// The faces scored: test, train or all (registered faces only).
    #[arg(long, default_value = "test")]
    split: facecorpus::score::Split,
    /// The submission's frame: corpus (canonical axes, mm, as
    /// shapes.parquet) or input (each scan's own axes and units).
    #[arg(long, default_value = "corpus")]
    frame: facecorpus::score::SubmissionFrame,
    /// Reconstruction: similarity or rigid alignment on the landmarks.
    #[arg(long, default_value = "similarity")]
    alignment: facecorpus::score::Alignment,
    /// A release whose test split is withheld: its sealed folder
    /// (default: X.Y.Z.sealed beside the release).
    #[arg(long)]
    sealed: Option<PathBuf>,
    /// Correspondence: score against the meshes of this folder (such
    /// as a synthetic corpus's dense truth, `<face>.off` in the
    /// reference's topology) instead of the corpus's registered faces.
    #[arg(long)]
    truth: Option<PathBuf>,
    /// Also write the score as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Also write the Markdown report here.
    #[arg(long)]
    markdown: Option<PathBuf>,
}

/// The arguments of `build-corpus gc`.
#[derive(Args)]
struct GcArgs {
    /// The recipes whose faces' entries are kept.
    #[arg(required = true)]
    recipes: Vec<PathBuf>,
    /// The stage cache folder (as for the build).
    #[arg(long, value_name = "DIR")]
    cache: Option<PathBuf>,
    /// Only say what would be removed.
    #[arg(long)]
    dry_run: bool,
}

/// The arguments of `build-corpus slurm`.
#[derive(Args)]
struct SlurmArgs {
    /// The recipe.
    recipe: PathBuf,
    /// Shards (array tasks).
    #[arg(long)]
    shards: u32,
    /// The partition to run in (default: the cluster's).
    #[arg(long)]
    partition: Option<String>,
    /// Each job's time limit, as Slurm writes it (30, 2:00:00, 1-00:00:00).
    #[arg(long)]
    time: Option<String>,
    /// Cores per job; the build runs that many threads.
    #[arg(long, default_value_t = 1)]
    cpus: u32,
    /// The stage cache folder every job uses (on a file system all nodes share).
    #[arg(long, value_name = "DIR")]
    cache: Option<PathBuf>,
    /// Print the scripts; write and submit nothing.
    #[arg(long)]
    dry_run: bool,
}

/// The arguments of `build-corpus info`.
#[derive(Args)]
struct InfoArgs {
    /// The scan (BJUT text .txt, .off, .obj, .ply, .stl).
    scan: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// The scan's units (mm, cm or m): also give the bounding box in mm.
    #[arg(long)]
    units: Option<String>,
    /// Also find the scan's frame as `up = "auto"` does (the axes to
    /// declare in a recipe; --units, mm by default, must be right).
    #[arg(long)]
    frame: bool,
}

fn print_summary(s: &BuildSummary, quiet: bool) {
    if !quiet {
        let kept = if s.shard.is_some() {
            "accepted (in the cache)"
        } else {
            "in the corpus"
        };
        eprintln!(
            "faces: {} computed, {} reused, {} rejected; {} {kept}",
            s.computed,
            s.reused,
            s.rejected.len(),
            s.faces_ok
        );
        for (id, why) in &s.rejected {
            eprintln!("  rejected {id}: {why}");
        }
        print_read_warnings(s);
        print_frames(s);
        if !s.stage_ms.is_empty() {
            eprintln!("stage time computed in this build (sum over faces):");
            for st in facecorpus::corpus::record::STAGES {
                if let Some(ms) = s.stage_ms.get(st) {
                    let n = s.stage_runs.get(st).copied().unwrap_or(0);
                    eprintln!(
                        "  {st:<10} {:>10.1} ms over {n} faces ({:.1} ms/face)",
                        ms,
                        ms / n.max(1) as f64
                    );
                }
            }
        }
    } else {
        for (id, why) in &s.rejected {
            eprintln!("rejected {id}: {why}");
        }
    }
    if let (Some(m), false) = (&s.model, quiet) {
        eprintln!("{m}");
    }
    let faces = s.computed + s.reused;
    if !quiet && faces > 0 {
        eprintln!(
            "cache: {:.1} MB for these {faces} faces ({:.1} MB per face)",
            s.cache_bytes as f64 / 1e6,
            s.cache_bytes as f64 / 1e6 / faces as f64
        );
    }
    if let Some(sh) = s.shard {
        eprintln!("shard {sh}: its faces are in the cache; no corpus was written (the plain build merges the shards)");
    }
    for (k, ids) in &s.missing {
        let mut named = ids.iter().take(10).cloned().collect::<Vec<_>>().join(", ");
        if ids.len() > 10 {
            named.push_str(", ...");
        }
        eprintln!(
            "merge: shard {k} left {} face(s) to compute here (it failed or did not run): {named}",
            ids.len()
        );
    }
    for w in &s.warnings {
        eprintln!("warning: {w}");
    }
    eprintln!("done in {:.1} s", s.seconds);
}

/// Loads a recipe, or prints why not and gives the exit code (1).
fn load_plan(recipe: &Path) -> Result<Plan, ExitCode> {
    load_plan_with(recipe, None)
}

/// Loads a recipe and puts its stage cache in `cache` (`--cache`) when
/// given, or prints why not and gives the exit code (1).
fn load_plan_with(recipe: &Path, cache: Option<&Path>) -> Result<Plan, ExitCode> {
    let mut plan = Plan::load(recipe).map_err(|e| {
        eprintln!("error: {e}");
        ExitCode::from(1)
    })?;
    if let Some(c) = cache {
        plan.set_cache(c).map_err(|e| {
            eprintln!("error: {e}");
            ExitCode::from(1)
        })?;
    }
    Ok(plan)
}

/// Parses `--threads`: a whole number from 1 to
/// [`pipeline::MAX_THREADS`] (more threads than that only exhaust the
/// system's thread limit, after minutes of trying).
fn threads_arg(s: &str) -> Result<usize, String> {
    let max = pipeline::MAX_THREADS;
    match s.parse::<usize>() {
        Ok(n) if (1..=max).contains(&n) => Ok(n),
        _ => Err(format!(
            "`{s}` is not a thread count: give a whole number from 1 to {max} (by default, one per core)"
        )),
    }
}

/// `p` with its folder resolved (symbolic links, `.` and `..`) when that
/// folder exists: two spellings of one path compare equal.
fn resolved(p: &Path) -> PathBuf {
    let name = p.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    let dir = p
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    match std::fs::canonicalize(dir) {
        Ok(d) => d.join(name),
        Err(_) => p.to_path_buf(),
    }
}

/// True when `a` and `b` are one file: the same path, or (both existing)
/// the same file under two names (a hard or symbolic link).
fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if let (Ok(x), Ok(y)) = (std::fs::metadata(a), std::fs::metadata(b)) {
            return x.dev() == y.dev() && x.ino() == y.ino();
        }
    }
    resolved(a) == resolved(b)
}

/// Refuses files to write that are one of the command's inputs, or one
/// another (`outputs` and `inputs`: the option and the path).
fn check_outputs(outputs: &[(&str, &Path)], inputs: &[(&str, &Path)]) -> Result<(), String> {
    for (k, (oname, out)) in outputs.iter().enumerate() {
        for (iname, input) in inputs {
            if same_file(out, input) {
                return Err(format!(
                    "{oname} {} is also an input ({iname} {}): writing it would replace that file; choose another file for {oname}",
                    out.display(),
                    input.display()
                ));
            }
        }
        for (other, o2) in &outputs[k + 1..] {
            if same_file(out, o2) {
                return Err(format!(
                    "{oname} and {other} name the same file {}: give each its own file",
                    out.display()
                ));
            }
        }
    }
    Ok(())
}

/// With `input.up = "auto"`: how many scans were found in each frame, most
/// common first, naming the first few scans of the others (a scan found in
/// another frame than the rest of its folder is worth a look).
fn print_frames(s: &BuildSummary) {
    if s.frames.is_empty() {
        return;
    }
    let mut frames: Vec<(&String, &Vec<String>)> = s.frames.iter().collect();
    frames.sort_by(|a, b| b.1.len().cmp(&a.1.len()).then(a.0.cmp(b.0)));
    let parts: Vec<String> = frames
        .iter()
        .enumerate()
        .map(|(k, (axes, ids))| {
            let n = ids.len();
            let scans = if n == 1 { "scan" } else { "scans" };
            if k == 0 {
                format!("{axes} {n} {scans}")
            } else {
                let mut named = ids.iter().take(5).cloned().collect::<Vec<_>>().join(", ");
                if n > 5 {
                    named.push_str(", ...");
                }
                format!("{axes} {n} {scans} ({named})")
            }
        })
        .collect();
    eprintln!(
        "frames found (input.up = \"auto\"; faces.parquet, column frame): {}",
        parts.join("; ")
    );
}

/// The reader's warnings of the build's faces: every warning of the first
/// faces, then a count (all of them are in faces.parquet).
fn print_read_warnings(s: &BuildSummary) {
    const SHOWN: usize = 10;
    if s.read_warnings.is_empty() {
        return;
    }
    eprintln!(
        "{} scan(s) read with data dropped (faces.parquet, column read_warnings):",
        s.read_warnings.len()
    );
    for (id, warnings) in s.read_warnings.iter().take(SHOWN) {
        for w in warnings {
            eprintln!("  warning {id}: {w}");
        }
    }
    if s.read_warnings.len() > SHOWN {
        eprintln!("  ... and {} more scans", s.read_warnings.len() - SHOWN);
    }
}

fn in_pool<T>(threads: Option<usize>, f: impl FnOnce() -> T + Send) -> Result<T, String>
where
    T: Send,
{
    match threads {
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map(|pool| pool.install(f))
            .map_err(|e| e.to_string()),
        None => Ok(f()),
    }
}

fn detect_command(args: DetectArgs) -> Result<(), String> {
    let DetectArgs {
        scan,
        model,
        out,
        report,
        scan_args,
    } = args;
    let mut outputs = vec![("--out", out.as_path())];
    outputs.extend(report.as_deref().map(|r| ("--report", r)));
    let mut inputs = vec![("the scan", scan.as_path())];
    inputs.extend(model.as_deref().map(|m| ("--model", m)));
    check_outputs(&outputs, &inputs)?;
    let (orientation, units) = scan_args.frame()?;
    let req = facecorpus::single::DetectRequest {
        scan,
        settings: facecorpus::single::DetectSettings {
            model,
            orientation,
            units,
            ..facecorpus::single::DetectSettings::command_line(
                !scan_args.no_face_check,
                !scan_args.no_face_parts,
            )
        },
    };
    let facecorpus::single::Detected {
        landmarks: lm,
        found,
        read,
        frame,
    } = facecorpus::single::detect_scan_with_report(&req).map_err(|e| e.to_string())?;
    if let Some(f) = &frame {
        eprintln!(
            "  frame found: up {}, front {} (the face {:.0} degrees from that up)",
            f.up, f.front, f.up_off_deg
        );
    }
    for w in &read.warnings {
        eprintln!("  warning: {}: {w}", req.scan.display());
    }
    facecorpus::io::landmarks::write(&out, units, &lm).map_err(|e| e.to_string())?;
    if let Some(r) = report {
        let text = serde_json::to_string_pretty(&facecorpus::single::DetectReport {
            found: &found,
            read: &read,
            frame,
        })
        .map_err(|e| e.to_string())?;
        facecorpus::io::write_atomic(&r, format!("{text}\n").as_bytes())
            .map_err(|e| e.to_string())?;
    }
    for (n, why) in &found.missing {
        eprintln!("  left out {}: {why}", n.as_str());
    }
    for p in &found.problems {
        eprintln!("  warning: {p}");
    }
    eprintln!(
        "found {} landmarks on {} (mouth corners by {:?} rule); wrote {}",
        lm.len(),
        req.scan.display(),
        found.mouth,
        out.display()
    );
    Ok(())
}

fn register_command(args: RegisterArgs) -> Result<(), String> {
    let RegisterArgs {
        scan,
        reference,
        reference_landmarks,
        landmarks,
        model,
        model_prior,
        out,
        preset,
        report,
        smooth_iterations,
        despike_iterations,
        no_gates,
        scan_args,
    } = args;
    let preset = preset.as_str();
    let default_ref_lm = reference.with_extension("landmarks.json");
    let mut outputs = vec![("--out", out.as_path())];
    outputs.extend(report.as_deref().map(|r| ("--report", r)));
    let mut inputs = vec![
        ("the scan", scan.as_path()),
        ("--reference", reference.as_path()),
        (
            "--reference-landmarks",
            reference_landmarks
                .as_deref()
                .unwrap_or(default_ref_lm.as_path()),
        ),
    ];
    inputs.extend(landmarks.as_deref().map(|l| ("--landmarks", l)));
    inputs.extend(model.as_deref().map(|m| ("--model", m)));
    inputs.extend(model_prior.as_deref().map(|m| ("--model-prior", m)));
    check_outputs(&outputs, &inputs)?;
    let params = facecorpus::register::RegisterParams::preset(preset)
        .ok_or_else(|| format!("--preset must be thesis or default, not {preset}"))?;
    use facecorpus::limits;
    limits::count(
        "--smooth-iterations",
        smooth_iterations.into(),
        0,
        limits::SMOOTH_ITERATIONS,
    )?;
    limits::count(
        "--despike-iterations",
        despike_iterations as u64,
        0,
        limits::DESPIKE_ITERATIONS,
    )?;
    let (orientation, units) = scan_args.frame()?;
    let req = facecorpus::single::RegisterRequest {
        scan,
        landmarks,
        reference,
        reference_landmarks,
        settings: facecorpus::single::RegisterSettings {
            model,
            model_prior,
            orientation,
            units,
            params,
            ..facecorpus::single::RegisterSettings::command_line(
                smooth_iterations,
                despike_iterations,
                !scan_args.no_face_check,
                !scan_args.no_face_parts,
                !no_gates,
            )
        },
    };
    let (mesh, rep) = facecorpus::single::register_scan(&req).map_err(|e| e.to_string())?;
    for w in &rep.read.warnings {
        eprintln!("  warning: {}: {w}", req.scan.display());
    }
    for f in &rep.gates_failed {
        eprintln!("warning: --no-gates: the face fails a quality gate: {f}");
    }
    for w in &rep.warnings {
        eprintln!("warning: {w}");
    }
    facecorpus::io::write_mesh(&out, &mesh).map_err(|e| e.to_string())?;
    if let Some(r) = report {
        facecorpus::single::write_report(&r, &rep).map_err(|e| e.to_string())?;
    }
    eprintln!(
        "registered {} vertices onto {}: distance to the scan: {}; {} of the vertices found the scan; wrote {}",
        mesh.n_vertices(),
        req.scan.display(),
        rep.distance,
        rep.gates
            .shape
            .map_or("none".to_string(), |g| format!("{:.1} %", 100.0 * g.coverage)),
        out.display()
    );
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Some(Command::Register(args)) => {
            // Cloned for the pool: the command takes its arguments by value.
            let scan_args = args.scan_args.clone();
            scan_args.run(|| register_command(args))
        }
        Some(Command::Detect(args)) => {
            let scan_args = args.scan_args.clone();
            scan_args.run(|| detect_command(args))
        }
        Some(Command::Train(args)) => args.run(),
        Some(Command::Eval(args)) => args.run(),
        Some(Command::Model(args)) => args.run(),
        Some(Command::Synth(args)) => args.run(),
        Some(Command::Release(args)) => args.run(),
        Some(Command::Score(args)) => args.run(),
        Some(Command::Verify(args)) => args.run(),
        Some(Command::Gc(args)) => args.run(),
        Some(Command::Slurm(args)) => args.run(),
        Some(Command::Info(args)) => args.run(),
        None => cli.build.run(),
    }
}

impl TrainArgs {
    /// Runs `build-corpus train`.
    fn run(self) -> ExitCode {
        let TrainArgs {
            recipe,
            if_missing,
            cache,
            threads,
            quiet,
        } = self;
        let plan = match load_plan_with(&recipe, cache.as_deref()) {
            Ok(p) => p,
            Err(code) => return code,
        };
        let opts = BuildOptions {
            threads,
            quiet,
            ..Default::default()
        };
        let trained = if if_missing {
            pipeline::train_if_missing(&plan, &opts).map(|(generated, t)| {
                if let Some(g) = generated {
                    eprintln!("{g}");
                }
                if t.is_none() {
                    eprintln!(
                        "nothing to train: {}",
                        if plan.detects() && plan.trained {
                            format!("the landmark model {} is there", plan.model.display())
                        } else {
                            "the recipe detects with no trained model".to_string()
                        }
                    );
                }
                t
            })
        } else {
            pipeline::train(&plan, &opts).map(Some)
        };
        match trained {
            Ok(None) => ExitCode::SUCCESS,
            Ok(Some(t)) => {
                for (id, why) in &t.skipped {
                    eprintln!("  skipped {id}: {why}");
                }
                println!("{}", t.markdown);
                eprintln!("{}", t.summary());
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(1)
            }
        }
    }
}

impl EvalArgs {
    /// Runs `build-corpus eval`.
    fn run(self) -> ExitCode {
        let EvalArgs {
            recipe,
            threads,
            quiet,
        } = self;
        let plan = match load_plan(&recipe) {
            Ok(p) => p,
            Err(code) => return code,
        };
        if !plan.detects() {
            eprintln!("error: {}: eval compares detected landmarks with the landmark files; set [landmarks] source = \"detect\"", recipe.display());
            return ExitCode::from(1);
        }
        let opts = BuildOptions {
            threads,
            quiet,
            ..Default::default()
        };
        match pipeline::build(&plan, &opts) {
            Ok(s) => {
                print_summary(&s, quiet);
                let md = plan.output.join("landmark_accuracy.md");
                match std::fs::read_to_string(&md) {
                    Ok(t) => {
                        println!("{t}");
                        eprintln!("wrote {} and landmark_accuracy.parquet", md.display());
                        ExitCode::SUCCESS
                    }
                    Err(_) => {
                        eprintln!("error: no face has both detected landmarks and a landmark file, so there is nothing to evaluate");
                        ExitCode::from(1)
                    }
                }
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(1)
            }
        }
    }
}

impl ModelArgs {
    /// Runs `build-corpus model`.
    fn run(self) -> ExitCode {
        let ModelArgs {
            recipe,
            threads,
            quiet,
        } = self;
        let plan = match load_plan(&recipe) {
            Ok(p) => p,
            Err(code) => return code,
        };
        if !plan.shape_model.enabled {
            eprintln!(
                "error: {}: [model] enabled = false turns the shape model off; remove that line",
                recipe.display()
            );
            return ExitCode::from(1);
        }
        let opts = BuildOptions {
            threads,
            quiet,
            ..Default::default()
        };
        let s = match pipeline::build(&plan, &opts) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(1);
            }
        };
        print_summary(&s, quiet);
        match facecorpus::release::read::model(&plan.output) {
            Ok(Some((info, rows))) => {
                println!(
                    "# Shape model of {} {}\n\n{} components from {} train faces over {} vertices ({} alignment); generalisation: {}.\n\n{}",
                    plan.name,
                    plan.version,
                    info.components,
                    info.train_faces.len(),
                    info.vertices,
                    info.params.alignment.as_str(),
                    info.generalisation.method,
                    facecorpus::corpus::shape::markdown(
                        &rows,
                        &facecorpus::corpus::shape::table_counts(&info)
                    )
                );
                eprintln!("wrote {}", plan.output.join("model").display());
                ExitCode::SUCCESS
            }
            Ok(None) => {
                eprintln!(
                    "error: {}",
                    s.model.unwrap_or_else(|| "no shape model was built".into())
                );
                ExitCode::from(1)
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(1)
            }
        }
    }
}

impl SynthArgs {
    /// Runs `build-corpus synth`.
    fn run(self) -> ExitCode {
        let SynthArgs {
            out,
            faces,
            vertices,
            reference_vertices,
            seed,
            threads,
        } = self;
        if let Err(e) =
            facecorpus::limits::generated("synth", faces, vertices, Some(reference_vertices), 0)
        {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
        let opts = facecorpus::synth::SynthOptions {
            faces,
            scan_vertices: vertices,
            reference_vertices,
            seed,
            ..Default::default()
        };
        let res = in_pool(threads, || facecorpus::synth::write_dataset(&out, &opts))
            .and_then(|r| r.map_err(|e| e.to_string()));
        match res {
            Ok(_) => {
                eprintln!(
                    "wrote {faces} synthetic scans and the reference to {}",
                    out.display()
                );
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(1)
            }
        }
    }
}

impl ReleaseArgs {
    /// Runs `build-corpus release`.
    fn run(self) -> ExitCode {
        let ReleaseArgs {
            recipe,
            version,
            withhold_test,
            no_baselines,
        } = self;
        let plan = match load_plan(&recipe) {
            Ok(p) => p,
            Err(code) => return code,
        };
        let opts = facecorpus::release::ReleaseOptions {
            version,
            withhold_test,
            no_baselines,
        };
        match facecorpus::release::release_with(&plan, &opts) {
            Ok(s) => {
                for w in &s.warnings {
                    eprintln!("warning: {w}");
                }
                eprintln!(
                    "released {} {} to {} ({} files and manifest.json, {:.1} MB; {})",
                    plan.name,
                    s.version,
                    s.dir.display(),
                    s.files,
                    s.bytes as f64 / 1e6,
                    s.changelog.one_line()
                );
                eprintln!(
                    "manifest blake3 {} (cite it; `build-corpus verify {} --manifest-blake3 {}` checks it)",
                    s.manifest_blake3,
                    s.dir.display(),
                    s.manifest_blake3
                );
                if let Some((dir, h)) = &s.sealed {
                    eprintln!(
                        "the test split's answers are sealed in {} (manifest blake3 {h}); keep that folder private: `build-corpus score {} --submission DIR` reads it",
                        dir.display(),
                        s.dir.display()
                    );
                }
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(1)
            }
        }
    }
}

impl VerifyArgs {
    /// Runs `build-corpus verify`.
    fn run(self) -> ExitCode {
        let VerifyArgs {
            dir,
            manifest_blake3,
        } = self;
        match facecorpus::release::verify(&dir) {
            Ok(mut r) => {
                if let Some(want) = manifest_blake3 {
                    if want.trim().to_ascii_lowercase() != r.manifest_blake3 {
                        r.problems.push(format!(
                            "manifest.json has blake3 {}, not the {} given with --manifest-blake3",
                            r.manifest_blake3,
                            want.trim()
                        ));
                    }
                }
                for m in &r.missing {
                    eprintln!("missing: {m}");
                }
                for c in &r.changed {
                    eprintln!(
                        "changed: {} ({} bytes, blake3 {}; the manifest says {} bytes, blake3 {})",
                        c.path, c.size, c.blake3, c.expected_size, c.expected_blake3
                    );
                }
                for x in &r.extra {
                    eprintln!("extra: {x} (not in the manifest)");
                }
                for p in &r.problems {
                    eprintln!("problem: {p}");
                }
                if r.ok() {
                    eprintln!(
                        "ok: the {} files listed in {} match; manifest blake3 {}",
                        r.files,
                        dir.join("manifest.json").display(),
                        r.manifest_blake3
                    );
                    if let Some(sealed) = &r.sealed {
                        eprintln!(
                            "ok: the sealed part {} matches the hash the release recorded",
                            sealed.display()
                        );
                    }
                    ExitCode::SUCCESS
                } else {
                    eprintln!(
                        "error: {} does not match its manifest: {} missing, {} changed, {} extra, {} other problems",
                        dir.display(),
                        r.missing.len(),
                        r.changed.len(),
                        r.extra.len(),
                        r.problems.len()
                    );
                    ExitCode::from(1)
                }
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(1)
            }
        }
    }
}

impl ScoreArgs {
    /// Runs `build-corpus score`.
    fn run(self) -> ExitCode {
        let ScoreArgs {
            target,
            submission,
            task,
            split,
            frame,
            alignment,
            sealed,
            truth,
            json,
            markdown,
        } = self;
        let req = facecorpus::score::Request {
            target,
            submission,
            task,
            split,
            frame,
            alignment,
            sealed,
            truth,
        };
        let written = facecorpus::score::score(&req).and_then(|score| {
            let md = score.markdown();
            if let Some(p) = &json {
                facecorpus::io::write_atomic(p, score.json().as_bytes())?;
            }
            if let Some(p) = &markdown {
                facecorpus::io::write_atomic(p, md.as_bytes())?;
            }
            Ok(md)
        });
        match written {
            Ok(md) => {
                print!("{md}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(1)
            }
        }
    }
}

impl GcArgs {
    /// Runs `build-corpus gc`.
    fn run(self) -> ExitCode {
        let GcArgs {
            recipes,
            cache,
            dry_run,
        } = self;
        match cluster_cli::plans(&recipes, cache.as_deref()) {
            Ok(plans) => cluster_cli::gc(&plans, dry_run),
            Err(code) => code,
        }
    }
}

impl SlurmArgs {
    /// Runs `build-corpus slurm`.
    fn run(self) -> ExitCode {
        let SlurmArgs {
            recipe,
            shards,
            partition,
            time,
            cpus,
            cache,
            dry_run,
        } = self;
        match load_plan_with(&recipe, cache.as_deref()) {
            Ok(plan) => {
                let o = facecorpus::cluster::SlurmOptions {
                    shards,
                    partition,
                    time,
                    cpus,
                    cache: cache.map(|_| plan.cache.clone()),
                };
                cluster_cli::slurm(&plan, &o, dry_run)
            }
            Err(code) => code,
        }
    }
}

impl InfoArgs {
    /// Runs `build-corpus info`.
    fn run(self) -> ExitCode {
        let InfoArgs {
            scan,
            json,
            units,
            frame,
        } = self;
        let units = match units
            .map(|u| {
                u.parse::<facecorpus::frame::Units>()
                    .map_err(|e| format!("--{e}"))
            })
            .transpose()
        {
            Ok(u) => u,
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(2);
            }
        };
        match info::info(&scan, units, frame) {
            Ok(i) => {
                if json {
                    match serde_json::to_string_pretty(&i) {
                        Ok(t) => println!("{t}"),
                        Err(e) => {
                            eprintln!("error: {e}");
                            return ExitCode::from(1);
                        }
                    }
                } else {
                    print!("{}", info::text(&i));
                }
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(1)
            }
        }
    }
}

impl BuildArgs {
    /// Runs the build of a recipe (`build-corpus RECIPE`).
    fn run(self) -> ExitCode {
        let Some(recipe) = self.recipe else {
            eprintln!(
                "error: give a recipe (build-corpus recipes/demo.toml) or a subcommand; see --help"
            );
            return ExitCode::from(2);
        };
        let plan = match load_plan_with(&recipe, self.cache.as_deref()) {
            Ok(p) => p,
            Err(code) => return code,
        };
        let opts = BuildOptions {
            threads: self.threads,
            strict: self.strict,
            quiet: self.quiet,
            shard: self.shard,
            merge: self.merge,
            progress: None,
        };
        match pipeline::build(&plan, &opts) {
            Ok(s) => {
                print_summary(&s, opts.quiet);
                if opts.strict && !s.rejected.is_empty() {
                    eprintln!(
                        "error: {} scan(s) rejected and --strict is set",
                        s.rejected.len()
                    );
                    return ExitCode::from(3);
                }
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(1)
            }
        }
    }
}
