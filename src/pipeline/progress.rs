//! The build's progress bars (indicatif, on a terminal) and the
//! [`ProgressHook`] calls.

use super::options::{BuildOptions, ProgressHook};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;

/// The progress display: a bar over the faces and, under it, one line per
/// worker thread with the face and stage it is working on. Hidden when
/// `--quiet` or when stderr is not a terminal (plain lines are printed then).
pub(super) struct Progress {
    pub(super) faces: ProgressBar,
    pub(super) workers: Vec<ProgressBar>,
    /// The caller's hook, its phase, and the faces done.
    pub(super) hook: Option<(ProgressHook, &'static str, std::sync::atomic::AtomicU64)>,
    pub(super) total: u64,
}

impl Progress {
    pub(super) fn new(n: usize, opts: &BuildOptions, phase: &'static str) -> Progress {
        let quiet = opts.quiet;
        let shown = !quiet && std::io::stderr().is_terminal();
        let multi = MultiProgress::with_draw_target(if shown {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        });
        let faces = multi.add(ProgressBar::new(n as u64));
        faces.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} faces  {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        let style = ProgressStyle::with_template("  {prefix:>10} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_spinner());
        let workers = (0..rayon::current_num_threads())
            .map(|k| {
                let w = multi.add(ProgressBar::new_spinner());
                w.set_style(style.clone());
                w.set_prefix(format!("worker {k}"));
                w
            })
            .collect();
        Progress {
            faces,
            workers,
            hook: opts
                .progress
                .clone()
                .map(|h| (h, phase, std::sync::atomic::AtomicU64::new(0))),
            total: n as u64,
        }
    }

    /// Counts one face done, on the bar and to the hook.
    pub(super) fn face_done(&self) {
        self.faces.inc(1);
        if let Some((hook, phase, done)) = &self.hook {
            let k = done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
            (hook.0)(phase, k, self.total);
        }
    }

    /// Reports that the current worker runs `stage` on `face`.
    pub(super) fn stage(&self, face: &str, stage: &str) {
        if let Some(w) = rayon::current_thread_index().and_then(|k| self.workers.get(k)) {
            w.set_message(format!("{face}: {stage}"));
        }
    }

    pub(super) fn finish(&self) {
        for w in &self.workers {
            w.finish_and_clear();
        }
        self.faces.finish_and_clear();
    }
}
