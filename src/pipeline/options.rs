//! What every part of the build shares: its options (and the shard it
//! computes), the progress hook it calls, and its thread pool.

use crate::error::{Error, Result};
use serde::Serialize;

/// How the build runs.
#[derive(Debug, Clone, Default)]
pub struct BuildOptions {
    /// Worker threads (None: rayon's default).
    pub threads: Option<usize>,
    /// Any rejected scan makes the build fail.
    pub strict: bool,
    /// No progress output.
    pub quiet: bool,
    /// Compute only this shard's faces into the cache, and write no
    /// corpus ([`build_shard`](super::build_shard)).
    pub shard: Option<Shard>,
    /// This build merges `N` shards: report, per shard, the faces it had
    /// to compute ([`BuildSummary::missing`](super::BuildSummary::missing)).
    pub merge: Option<u32>,
    /// Called after every face, whatever `quiet` says (the Python
    /// package's progress bar).
    pub progress: Option<ProgressHook>,
}

/// A function the build calls after every face it finishes, from the
/// worker thread that finished it: the phase (`train`: the training
/// faces' features, before a model is trained; `faces`: the build's
/// faces), the faces done in that phase and the faces in it.
#[derive(Clone)]
pub struct ProgressHook(pub std::sync::Arc<ProgressFn>);

/// The function a [`ProgressHook`] holds: `(phase, done, total)`.
pub type ProgressFn = dyn Fn(&str, u64, u64) + Send + Sync;

impl std::fmt::Debug for ProgressHook {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ProgressHook")
    }
}

/// The most worker threads a build, a training run or a one-scan command
/// accepts (`--threads`, [`BuildOptions::threads`]).
pub const MAX_THREADS: usize = 1024;

/// A pool of `threads` workers (default: one per core) for a build or a
/// training run; from 1 to [`MAX_THREADS`].
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        if !(1..=MAX_THREADS).contains(&n) {
            return Err(Error::setting(
                "threads",
                format!("{n} worker threads: give 1 to {MAX_THREADS}"),
            ));
        }
        builder = builder.num_threads(n);
    }
    builder
        .build()
        .map_err(|e| Error::setting("threads", e.to_string()))
}

/// One shard of a build split over machines: shard `index` of `count`
/// (`--shard I/N`, counted from 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Shard {
    /// Which shard, `0..count`.
    pub index: u32,
    /// How many shards.
    pub count: u32,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let bad = || {
            format!(
                "`{s}` is not a shard: give I/N, shard I of N counted from 0 (0/3, 1/3, 2/3), with N from 1 to {}",
                crate::limits::MAX_SHARDS
            )
        };
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: u32 = i.trim().parse().map_err(|_| bad())?;
        let count: u32 = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || count > crate::limits::MAX_SHARDS || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The shard of `count` that face `id` belongs to: the first eight bytes
/// of blake3(`id`) as a little-endian number, modulo `count`. It depends on
/// the face's id alone, so adding scans (or editing one) moves no other
/// face to another shard.
pub fn shard_of(id: &str, count: u32) -> u32 {
    let h = blake3::hash(id.as_bytes());
    let mut b = [0u8; 8];
    b.copy_from_slice(&h.as_bytes()[..8]);
    (u64::from_le_bytes(b) % u64::from(count.max(1))) as u32
}
