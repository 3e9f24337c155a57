//! A build split over machines: the Slurm batch scripts of
//! `build-corpus slurm` and the stage cache's garbage collection
//! (`build-corpus gc`).
//!
//! A sharded build is three jobs (`docs/scaling.md`): `train --if-missing`
//! (generates the recipe's input when it is generated, trains the landmark
//! model when the recipe needs one and it is not there), then an array of
//! `--shard I/N` builds that fill the stage cache, then the plain build,
//! which merges: it finds every face in the cache and publishes the same
//! bytes a build on one machine would. [`scripts`] writes the three
//! scripts; [`submit`] hands them to `sbatch`, chained with
//! `--dependency=afterok`.

use crate::corpus::cache::{Cache, Collected};
use crate::error::{Error, Result};
use crate::recipe::Plan;
use std::path::{Path, PathBuf};

/// How the jobs of a sharded build are asked for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SlurmOptions {
    /// Shards (array tasks).
    pub shards: u32,
    /// The partition (`--partition`), when not the cluster's default.
    pub partition: Option<String>,
    /// The time limit of each job (`--time`, Slurm's formats such as
    /// `30`, `2:00:00` or `1-00:00:00`), when not the partition's default.
    pub time: Option<String>,
    /// Cores per job (`--cpus-per-task`; the build runs that many threads).
    pub cpus: u32,
    /// The stage cache given on the command line (`--cache`), passed on to
    /// every job.
    pub cache: Option<PathBuf>,
}

impl SlurmOptions {
    /// Refuses values Slurm would refuse later, or that a script cannot
    /// carry safely (spaces, quotes, a line break).
    pub fn validate(&self) -> crate::Result<()> {
        if self.shards == 0 || self.shards > crate::limits::MAX_SHARDS {
            return Err(Error::setting(
                "build-corpus slurm",
                format!(
                    "--shards {} is not a shard count: give 1 to {}",
                    self.shards,
                    crate::limits::MAX_SHARDS
                ),
            ));
        }
        if self.cpus == 0 || self.cpus > crate::pipeline::MAX_THREADS as u32 {
            return Err(Error::setting(
                "build-corpus slurm",
                format!(
                    "--cpus {} is not a core count: give 1 to {}",
                    self.cpus,
                    crate::pipeline::MAX_THREADS
                ),
            ));
        }
        if let Some(p) = &self.partition {
            if p.is_empty()
                || !p
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_.,".contains(c))
            {
                return Err(Error::setting(
                    "build-corpus slurm",
                    format!(
                    "--partition `{p}` is not a partition name (letters, digits, `-`, `_`, `.`, \
                     and `,` between several)"
                ),
                ));
            }
        }
        if let Some(t) = &self.time {
            if t.is_empty()
                || !t
                    .chars()
                    .all(|c| c.is_ascii_digit() || c == ':' || c == '-')
            {
                return Err(Error::setting(
                    "build-corpus slurm",
                    format!(
                        "--time `{t}` is not a Slurm time limit: give minutes (30), \
                     hours:minutes:seconds (2:00:00) or days-hours:minutes:seconds (1-00:00:00)"
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// The three batch scripts of a sharded build.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Scripts {
    /// Where they are (and their logs, under `logs/`) when written.
    pub dir: PathBuf,
    /// `train.sbatch`: generates the input and trains the model, when needed.
    pub train: String,
    /// `shards.sbatch`: the array of shard builds.
    pub shards: String,
    /// `merge.sbatch`: the plain build that merges and publishes.
    pub merge: String,
}

/// The folder of a recipe's scripts and logs: `<output>/.slurm`.
pub fn scripts_dir(plan: &Plan) -> PathBuf {
    plan.output.join(".slurm")
}

/// `s` quoted for a POSIX shell.
fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// The scripts that run `exe` (this build-corpus) on `plan`'s recipe.
pub fn scripts(plan: &Plan, exe: &Path, o: &SlurmOptions) -> Result<Scripts> {
    o.validate()
        .map_err(|e| Error::setting("build-corpus slurm", e.into_message()))?;
    let dir = scripts_dir(plan);
    let recipe =
        std::path::absolute(&plan.recipe_path).map_err(|e| Error::io(&plan.recipe_path, e))?;
    let text = |p: &Path| quote(&p.display().to_string());
    let cache = o
        .cache
        .as_ref()
        .map(|c| format!(" --cache {}", text(c)))
        .unwrap_or_default();
    let logs = dir.join("logs");
    let shown = logs.display().to_string();
    if shown
        .chars()
        .any(|c| c.is_whitespace() || c.is_control() || c == '"' || c == '\'')
    {
        return Err(Error::setting(
            plan.output.display().to_string(),
            "the logs' folder goes on an #SBATCH line, which cannot carry spaces or quotes: \
             choose an output folder (corpus.output) whose path has none",
        ));
    }
    // The recipe's name and version go into a comment: no line break (or
    // other control character) may start a directive of its own.
    let printable = |t: &str| -> String {
        t.chars()
            .map(|c| if c.is_control() { ' ' } else { c })
            .collect()
    };
    let head = |job: &str, log: &str, extra: &str| {
        let mut h = format!(
            "#!/bin/bash\n\
             # {job} of the sharded build of {name} {version} (build-corpus slurm; docs/scaling.md).\n\
             #SBATCH --job-name=facecorpus-{job}\n\
             #SBATCH --output={log}\n\
             #SBATCH --cpus-per-task={cpus}\n",
            name = printable(&plan.name),
            version = printable(&plan.version),
            log = logs.join(log).display(),
            cpus = o.cpus,
        );
        if let Some(p) = &o.partition {
            h.push_str(&format!("#SBATCH --partition={p}\n"));
        }
        if let Some(t) = &o.time {
            h.push_str(&format!("#SBATCH --time={t}\n"));
        }
        h.push_str(extra);
        h.push_str("set -euo pipefail\n");
        h
    };
    let threads = "--threads \"${SLURM_CPUS_PER_TASK:-1}\"";
    let exe = text(exe);
    let recipe = text(&recipe);
    let n = o.shards;
    Ok(Scripts {
        train: format!(
            "{}exec {exe} train {recipe} --if-missing {threads}{cache}\n",
            head("train", "train-%j.out", "")
        ),
        shards: format!(
            "{}exec {exe} {recipe} --shard \"${{SLURM_ARRAY_TASK_ID}}/{n}\" {threads}{cache}\n",
            head(
                "shards",
                "shard-%a.out",
                &format!(
                    "#SBATCH --array=0-{}\n#SBATCH --kill-on-invalid-dep=yes\n",
                    n - 1
                )
            )
        ),
        merge: format!(
            "{}exec {exe} {recipe} --merge {n} {threads}{cache}\n",
            head(
                "merge",
                "merge-%j.out",
                "#SBATCH --kill-on-invalid-dep=yes\n"
            )
        ),
        dir,
    })
}

/// The jobs [`submit`] queued.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Submitted {
    /// The training job.
    pub train: String,
    /// The array of shards.
    pub shards: String,
    /// The merge.
    pub merge: String,
}

/// Writes `s` into its folder (claiming the output folder first) and
/// submits train, then the shards after it, then the merge after them,
/// with `sbatch` (`sbatch`: the program, normally `"sbatch"`).
pub fn submit(plan: &Plan, s: &Scripts, sbatch: &str) -> Result<Submitted> {
    crate::corpus::own::claim(&plan.output, "corpus.output")?;
    std::fs::create_dir_all(s.dir.join("logs")).map_err(|e| Error::io(&s.dir, e))?;
    let write = |name: &str, text: &str| -> Result<PathBuf> {
        let p = s.dir.join(name);
        crate::io::write_atomic(&p, text.as_bytes())?;
        Ok(p)
    };
    let train = write("train.sbatch", &s.train)?;
    let shards = write("shards.sbatch", &s.shards)?;
    let merge = write("merge.sbatch", &s.merge)?;
    let run = |script: &Path, after: Option<&str>| -> Result<String> {
        let mut cmd = std::process::Command::new(sbatch);
        cmd.arg("--parsable");
        if let Some(id) = after {
            cmd.arg(format!("--dependency=afterok:{id}"));
        }
        cmd.arg(script);
        let out = cmd.output().map_err(|e| {
            Error::external(
                sbatch,
                format!(
                    "cannot run it ({e}): run `build-corpus slurm` on a Slurm login node, or \
                     give --dry-run to print the scripts"
                ),
            )
        })?;
        if !out.status.success() {
            return Err(Error::external(
                format!("{sbatch} {}", script.display()),
                format!(
                    "refused the job ({}): {}",
                    out.status,
                    String::from_utf8_lossy(&out.stderr).trim()
                ),
            ));
        }
        let id = String::from_utf8_lossy(&out.stdout)
            .trim()
            .split(';')
            .next()
            .unwrap_or_default()
            .to_string();
        if id.is_empty() || !id.bytes().all(|b| b.is_ascii_digit()) {
            return Err(Error::external(
                format!("{sbatch} --parsable {}", script.display()),
                format!("printed `{id}`, not a job id"),
            ));
        }
        Ok(id)
    };
    let t = run(&train, None)?;
    let a = run(&shards, Some(&t))?;
    let m = run(&merge, Some(&a))?;
    Ok(Submitted {
        train: t,
        shards: a,
        merge: m,
    })
}

/// What [`gc`] found and did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GcReport {
    /// The cache folder.
    pub cache: PathBuf,
    /// The faces of the recipes (whose entries were kept).
    pub faces: usize,
    /// What was kept and removed.
    pub collected: Collected,
}

/// Removes the entries of the stage cache that no current face of any of
/// `plans` uses (they must share one cache), holding each output folder's
/// lock so that no build of theirs runs meanwhile. A cache outside the
/// output folder must carry the marker a build leaves
/// ([`crate::corpus::own::CACHE_MARKER`]). With `dry_run`, counts only.
pub fn gc(plans: &[Plan], dry_run: bool) -> Result<GcReport> {
    let Some(first) = plans.first() else {
        return Err(Error::setting(
            "build-corpus gc",
            "give at least one recipe",
        ));
    };
    let cache = first.cache.clone();
    if let Some(other) = plans.iter().find(|p| p.cache != cache) {
        return Err(Error::setting(
            other.recipe_path.display().to_string(),
            format!(
                "its cache {} is not {}'s ({}): gc one cache at a time, with every recipe that uses it",
                other.cache.display(),
                first.recipe_path.display(),
                cache.display()
            ),
        ));
    }
    if !cache.is_dir() {
        return Ok(GcReport {
            cache,
            faces: 0,
            collected: Collected::default(),
        });
    }
    let inside = plans.iter().any(|p| cache.starts_with(&p.output));
    if !inside && !cache.join(crate::corpus::own::CACHE_MARKER).is_file() {
        return Err(Error::output(
            cache.display().to_string(),
            format!(
                "this folder has no {} marker, so it is not a cache a build made: gc leaves it alone",
                crate::corpus::own::CACHE_MARKER
            ),
        ));
    }
    let mut locks = Vec::new();
    for p in plans.iter().filter(|p| p.output.is_dir()) {
        if !locks.iter().any(|(o, _)| o == &p.output) {
            let lock = crate::corpus::own::Lock::acquire(&p.output, "gc")?;
            locks.push((p.output.clone(), lock));
        }
    }
    let started = std::time::SystemTime::now();
    let mut keep = std::collections::BTreeSet::new();
    let mut faces = 0;
    for p in plans {
        let (k, n) = crate::pipeline::cache_entries(p)?;
        keep.extend(k);
        faces += n;
    }
    // Temporary files older than a day are unfinished writes of a process
    // long gone (no write takes that long).
    let day_ago = started - std::time::Duration::from_secs(86_400);
    let collected = Cache::at(&cache).collect(&keep, day_ago, dry_run)?;
    drop(locks);
    Ok(GcReport {
        cache,
        faces,
        collected,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoting_survives_quotes_and_spaces() {
        assert_eq!(quote("a b"), "'a b'");
        assert_eq!(quote("it's"), r"'it'\''s'");
    }

    #[test]
    fn options_are_validated() {
        let ok = SlurmOptions {
            shards: 3,
            partition: Some("debug".into()),
            time: Some("1-02:00:00".into()),
            cpus: 2,
            cache: None,
        };
        assert!(ok.validate().is_ok());
        for bad in [
            SlurmOptions {
                shards: 0,
                ..ok.clone()
            },
            SlurmOptions {
                cpus: 0,
                ..ok.clone()
            },
            SlurmOptions {
                partition: Some("a b".into()),
                ..ok.clone()
            },
            SlurmOptions {
                partition: Some("x\n#SBATCH --mem=1".into()),
                ..ok.clone()
            },
            SlurmOptions {
                time: Some("2h".into()),
                ..ok.clone()
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
    }
}
