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
mod scan_cli;
mod summary_cli;

use clap::{Args, Parser, Subcommand};
use facecorpus::pipeline::{self, BuildOptions};
use facecorpus::recipe::Plan;
use scan_cli::{detect_command, register_command, DetectArgs, RegisterArgs};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use summary_cli::print_summary;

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
            eprintln!("error: {}", e.into_message());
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
