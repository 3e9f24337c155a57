//! `build-corpus register` and `build-corpus detect`: one scan, no recipe,
//! no cache. Their shared scan options ([`ScanArgs`]: frame, units, face
//! checks, threads), their arguments, and the two commands, which refuse
//! to write over one of their inputs.

use crate::{in_pool, threads_arg};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The options `register` and `detect` share: the scan's frame and
/// units, the face checks, the worker threads.
#[derive(clap::Args, Clone)]
pub(crate) struct ScanArgs {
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
    pub(crate) fn frame(
        &self,
    ) -> Result<(facecorpus::frame::Orientation, facecorpus::frame::Units), String> {
        let units = self.units.parse().map_err(|e| format!("--{e}"))?;
        let orientation = facecorpus::frame::Orientation::parse(&self.up, self.front.as_deref())
            .map_err(|e| e.to_string())?;
        Ok((orientation, units))
    }

    /// Runs `f` on `--threads` worker threads and prints its error.
    pub(crate) fn run(&self, f: impl FnOnce() -> Result<(), String> + Send) -> ExitCode {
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
pub(crate) struct RegisterArgs {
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
    pub(crate) scan_args: ScanArgs,
}

/// The arguments of `build-corpus detect`.
#[derive(clap::Args)]
pub(crate) struct DetectArgs {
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
    pub(crate) scan_args: ScanArgs,
}

/// `p` with its folder resolved (symbolic links, `.` and `..`) when that
/// folder exists: two spellings of one path compare equal.
pub(crate) fn resolved(p: &Path) -> PathBuf {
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
pub(crate) fn same_file(a: &Path, b: &Path) -> bool {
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
pub(crate) fn check_outputs(
    outputs: &[(&str, &Path)],
    inputs: &[(&str, &Path)],
) -> Result<(), String> {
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

pub(crate) fn detect_command(args: DetectArgs) -> Result<(), String> {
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

pub(crate) fn register_command(args: RegisterArgs) -> Result<(), String> {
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
    )
    .map_err(|e| e.into_message())?;
    limits::count(
        "--despike-iterations",
        despike_iterations as u64,
        0,
        limits::DESPIKE_ITERATIONS,
    )
    .map_err(|e| e.into_message())?;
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
