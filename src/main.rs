//! `build-corpus`: the command line of facecorpus.
//!
//! `build-corpus RECIPE.toml` builds or updates the corpus a recipe
//! describes; `build-corpus synth` writes synthetic scans (the built-in
//! demo data); `build-corpus register` registers the reference onto one
//! scan, `build-corpus detect` finds one scan's landmarks, `build-corpus
//! train` trains the landmark detector and `build-corpus eval` reports its
//! accuracy; `build-corpus release` freezes a corpus into a versioned release
//! with a data card, and `build-corpus verify` checks one. See the README.

use clap::{Args, Parser, Subcommand};
use facecorpus::pipeline::{self, BuildOptions, BuildSummary};
use facecorpus::recipe::Plan;
use std::path::PathBuf;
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
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Exit non-zero when any scan is rejected.
    #[arg(long)]
    strict: bool,
    /// No progress output, only errors and the summary's last line.
    #[arg(long)]
    quiet: bool,
}

#[derive(Subcommand)]
enum Command {
    /// Register a reference face onto one scan (no recipe, no cache).
    ///
    /// OUT has exactly the reference's vertex count and order, in the
    /// scan's frame and units; its extension picks the format.
    Register {
        /// The scan (BJUT text .txt, .off, .obj, .ply).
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
        /// The registered face (.off, .obj, .ply).
        #[arg(long)]
        out: PathBuf,
        /// Registration preset: thesis or default.
        #[arg(long, default_value = "default")]
        preset: String,
        /// Write a JSON report (distances per step, ray fallbacks, time per stage).
        #[arg(long)]
        report: Option<PathBuf>,
        /// The input axis that points up (as in the recipe).
        #[arg(long, default_value = "+z", allow_hyphen_values = true)]
        up: String,
        /// The input axis that points toward the viewer.
        #[arg(long, default_value = "+y", allow_hyphen_values = true)]
        front: String,
        /// Units of the scan and the reference: mm, cm or m.
        #[arg(long, default_value = "mm")]
        units: String,
        /// Taubin smoothing iterations applied to the scan (thesis: 10; 0 disables).
        #[arg(long, default_value_t = 10)]
        smooth_iterations: u32,
        /// Spike-removal rounds applied to the scan after smoothing (thesis: 5; 0 disables).
        #[arg(long, default_value_t = 5)]
        despike_iterations: usize,
        /// Write the face even when it fails the quality gates (their
        /// failures are printed as warnings); by default such a face is an
        /// error and nothing is written.
        #[arg(long)]
        no_gates: bool,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Find the 16 landmarks of one scan (expert rules, and the trained
    /// detector with --model) and write them as a landmark file.
    Detect {
        /// The scan (BJUT text .txt, .off, .obj, .ply).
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
        /// The input axis that points up.
        #[arg(long, default_value = "+z", allow_hyphen_values = true)]
        up: String,
        /// The input axis that points toward the viewer.
        #[arg(long, default_value = "+y", allow_hyphen_values = true)]
        front: String,
        /// Units of the scan: mm, cm or m.
        #[arg(long, default_value = "mm")]
        units: String,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Train the landmark detector (eye corners, nostrils) on the recipe's
    /// train split and write it to landmarks.model, with its report.
    Train {
        /// The recipe.
        recipe: PathBuf,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// No progress output.
        #[arg(long)]
        quiet: bool,
    },
    /// Build (or update) the corpus and report the landmark accuracy per
    /// landmark and split (landmark_accuracy.parquet and .md in the corpus).
    Eval {
        /// The recipe.
        recipe: PathBuf,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// No progress output.
        #[arg(long)]
        quiet: bool,
    },
    /// Write synthetic face scans with landmarks and dense ground truth.
    Synth {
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
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Freeze the built corpus into `<releases>/X.Y.Z/` with a data card,
    /// figures, a changelog and a manifest of hashes (schemas/release.md).
    Release {
        /// The recipe of the corpus (build it first).
        recipe: PathBuf,
        /// The version to publish (default: the recipe's corpus.version).
        #[arg(long)]
        version: Option<String>,
    },
    /// Check a release folder against its manifest: names every missing,
    /// extra or changed file; non-zero exit on any mismatch.
    Verify {
        /// The release folder (`<releases>/X.Y.Z`).
        dir: PathBuf,
        /// The blake3 of the release's manifest.json as published (printed
        /// by `release` and `verify`); the release must have exactly it.
        #[arg(long)]
        manifest_blake3: Option<String>,
    },
}

fn print_summary(s: &BuildSummary, quiet: bool) {
    if !quiet {
        eprintln!(
            "faces: {} computed, {} reused, {} rejected; {} in the corpus",
            s.computed,
            s.reused,
            s.rejected.len(),
            s.faces_ok
        );
        for (id, why) in &s.rejected {
            eprintln!("  rejected {id}: {why}");
        }
        if !s.stage_ms.is_empty() {
            eprintln!("stage time computed in this build (sum over faces):");
            for st in pipeline::STAGES {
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
    for w in &s.warnings {
        eprintln!("warning: {w}");
    }
    eprintln!("done in {:.1} s", s.seconds);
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

fn detect_command(
    scan: PathBuf,
    model: Option<PathBuf>,
    out: PathBuf,
    report: Option<PathBuf>,
    up: &str,
    front: &str,
    units: &str,
) -> Result<(), String> {
    let units: facecorpus::frame::Units =
        serde_json::from_value(serde_json::Value::String(units.into()))
            .map_err(|_| format!("--units must be mm, cm or m, not {units}"))?;
    let req = facecorpus::single::DetectRequest {
        scan,
        model,
        up: up.parse().map_err(|e| format!("--up: {e}"))?,
        front: front.parse().map_err(|e| format!("--front: {e}"))?,
        units,
        clean: Default::default(),
        smooth: Default::default(),
        despike: Default::default(),
        features: Default::default(),
        expert: Default::default(),
        max_residual_mm: 20.0,
    };
    let (lm, found) = facecorpus::single::detect_scan(&req).map_err(|e| e.to_string())?;
    facecorpus::io::landmarks::write(&out, units, &lm).map_err(|e| e.to_string())?;
    if let Some(r) = report {
        let text = serde_json::to_string_pretty(&found).map_err(|e| e.to_string())?;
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

#[allow(clippy::too_many_arguments)]
fn register_command(
    scan: PathBuf,
    reference: PathBuf,
    reference_landmarks: Option<PathBuf>,
    landmarks: Option<PathBuf>,
    model: Option<PathBuf>,
    out: PathBuf,
    preset: &str,
    report: Option<PathBuf>,
    up: &str,
    front: &str,
    units: &str,
    smooth_iterations: u32,
    despike_iterations: usize,
    no_gates: bool,
) -> Result<(), String> {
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
    let units: facecorpus::frame::Units =
        serde_json::from_value(serde_json::Value::String(units.into()))
            .map_err(|_| format!("--units must be mm, cm or m, not {units}"))?;
    let req = facecorpus::single::RegisterRequest {
        scan,
        landmarks,
        model,
        features: Default::default(),
        expert: Default::default(),
        max_residual_mm: 20.0,
        reference,
        reference_landmarks,
        up: up.parse().map_err(|e| format!("--up: {e}"))?,
        front: front.parse().map_err(|e| format!("--front: {e}"))?,
        units,
        params,
        clean: Default::default(),
        smooth: facecorpus::geometry::smooth::TaubinParams {
            iterations: smooth_iterations,
            ..Default::default()
        },
        despike: facecorpus::geometry::spikes::DespikeParams {
            iterations: despike_iterations,
            ..Default::default()
        },
        gates: facecorpus::register::gates::GateParams {
            enabled: !no_gates,
            ..Default::default()
        },
    };
    let (mesh, rep) = facecorpus::single::register_scan(&req).map_err(|e| e.to_string())?;
    for f in &rep.gates_failed {
        eprintln!("warning: --no-gates: the face fails a quality gate: {f}");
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
        Some(Command::Register {
            scan,
            reference,
            reference_landmarks,
            landmarks,
            model,
            out,
            preset,
            report,
            up,
            front,
            units,
            smooth_iterations,
            despike_iterations,
            no_gates,
            threads,
        }) => {
            let res = in_pool(threads, || {
                register_command(
                    scan,
                    reference,
                    reference_landmarks,
                    landmarks,
                    model,
                    out,
                    &preset,
                    report,
                    &up,
                    &front,
                    &units,
                    smooth_iterations,
                    despike_iterations,
                    no_gates,
                )
            })
            .and_then(|r| r);
            match res {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(1)
                }
            }
        }
        Some(Command::Detect {
            scan,
            model,
            out,
            report,
            up,
            front,
            units,
            threads,
        }) => {
            let res = in_pool(threads, || {
                detect_command(scan, model, out, report, &up, &front, &units)
            })
            .and_then(|r| r);
            match res {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(1)
                }
            }
        }
        Some(Command::Train {
            recipe,
            threads,
            quiet,
        }) => {
            let plan = match Plan::load(&recipe) {
                Ok(p) => p,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(1);
                }
            };
            let opts = BuildOptions {
                threads,
                strict: false,
                quiet,
            };
            match pipeline::train(&plan, &opts) {
                Ok(t) => {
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
        Some(Command::Eval {
            recipe,
            threads,
            quiet,
        }) => {
            let plan = match Plan::load(&recipe) {
                Ok(p) => p,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(1);
                }
            };
            if !pipeline::detects(&plan) {
                eprintln!("error: {}: eval compares detected landmarks with the landmark files; set [landmarks] source = \"detect\"", recipe.display());
                return ExitCode::from(1);
            }
            let opts = BuildOptions {
                threads,
                strict: false,
                quiet,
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
        Some(Command::Synth {
            out,
            faces,
            vertices,
            reference_vertices,
            seed,
            threads,
        }) => {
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
        Some(Command::Release { recipe, version }) => {
            let plan = match Plan::load(&recipe) {
                Ok(p) => p,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(1);
                }
            };
            match facecorpus::release::release(&plan, version.as_deref()) {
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
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(1)
                }
            }
        }
        Some(Command::Verify {
            dir,
            manifest_blake3,
        }) => match facecorpus::release::verify(&dir) {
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
        },
        None => {
            let Some(recipe) = cli.build.recipe else {
                eprintln!("error: give a recipe (build-corpus recipes/demo.toml) or a subcommand; see --help");
                return ExitCode::from(2);
            };
            let plan = match Plan::load(&recipe) {
                Ok(p) => p,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(1);
                }
            };
            let opts = BuildOptions {
                threads: cli.build.threads,
                strict: cli.build.strict,
                quiet: cli.build.quiet,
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
}
