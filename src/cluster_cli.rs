//! `build-corpus gc` and `build-corpus slurm`: the command-line ends of
//! [`facecorpus::cluster`] (what they print, their exit codes).

use facecorpus::cluster::{self, SlurmOptions};
use facecorpus::recipe::Plan;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Megabytes, for the reports.
fn mb(bytes: u64) -> f64 {
    bytes as f64 / 1e6
}

/// `build-corpus gc RECIPE... [--cache DIR] [--dry-run]`.
pub fn gc(plans: &[Plan], dry_run: bool) -> ExitCode {
    match cluster::gc(plans, dry_run) {
        Ok(r) => {
            let c = &r.collected;
            let verb = if dry_run { "would remove" } else { "removed" };
            println!(
                "cache {}: kept {} entries ({:.1} MB) of {} faces; {verb} {} ({:.1} MB)",
                r.cache.display(),
                c.kept,
                mb(c.kept_bytes),
                r.faces,
                c.removed,
                mb(c.removed_bytes)
            );
            if c.foreign > 0 {
                println!(
                    "  left alone: {} files or folders that are not cache entries",
                    c.foreign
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

/// `build-corpus slurm RECIPE --shards N ...`.
pub fn slurm(plan: &Plan, options: &SlurmOptions, dry_run: bool) -> ExitCode {
    let exe = match std::env::current_exe() {
        Ok(e) => e,
        Err(e) => {
            eprintln!("error: cannot tell where build-corpus itself is ({e}), which the jobs run");
            return ExitCode::from(1);
        }
    };
    let s = match cluster::scripts(plan, &exe, options) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    if dry_run {
        for (name, text) in [
            ("train.sbatch", &s.train),
            ("shards.sbatch", &s.shards),
            ("merge.sbatch", &s.merge),
        ] {
            println!("# ---- {} ----\n{text}", s.dir.join(name).display());
        }
        return ExitCode::SUCCESS;
    }
    let sbatch = std::env::var("FACECORPUS_SBATCH").unwrap_or_else(|_| "sbatch".into());
    match cluster::submit(plan, &s, &sbatch) {
        Ok(j) => {
            let logs: PathBuf = s.dir.join("logs");
            println!("train  {}", j.train);
            println!("shards {} (array 0-{})", j.shards, options.shards - 1);
            println!("merge  {}", j.merge);
            eprintln!(
                "submitted; follow with `squeue --jobs {},{},{}`; logs in {}",
                j.train,
                j.shards,
                j.merge,
                logs.display()
            );
            eprintln!(
                "a failed shard I: rerun it alone with `sbatch --array=I {}` (or `build-corpus {} --shard I/{}`), then `sbatch {}`",
                s.dir.join("shards.sbatch").display(),
                plan.recipe_path.display(),
                options.shards,
                s.dir.join("merge.sbatch").display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}

/// Loads every recipe of `gc`, each with its cache at `cache` when given.
pub fn plans(recipes: &[PathBuf], cache: Option<&Path>) -> Result<Vec<Plan>, ExitCode> {
    recipes
        .iter()
        .map(|r| super::load_plan_with(r, cache))
        .collect()
}
