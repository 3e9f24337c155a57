//! Which folders a build may write into, and one writer at a time.
//!
//! A build owns only the output folder it made: [`claim`] accepts a new or
//! empty folder (and marks it with [`MARKER`]), a folder that holds the
//! marker, or one that holds a facecorpus `manifest.json` (a corpus built
//! before the marker existed); it refuses any other non-empty folder, so
//! the build never mixes a corpus into a user's files. What it may delete
//! inside its folder is decided when it publishes (`publish.rs`): only the
//! files its own last manifest lists.
//!
//! [`Lock`] is an exclusive lock file per folder (`.facecorpus.lock`,
//! created only if absent), held for the whole build, training run or
//! release; a second writer is refused with the holder's pid, host, start
//! time and command. A lock file left by a process that is gone (its pid no
//! longer runs on this host) is taken over, with a note; one from another
//! host is never taken over (the message says to delete it if its process
//! is gone).
//!
//! [`remove_stale_tmp`] clears the `.<name>.tmp<pid>` files of writes that
//! a dead process never finished (`crate::io::write_atomic`).

use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The file that marks a folder as a facecorpus output folder.
pub const MARKER: &str = ".facecorpus";

/// The file that marks a folder as a facecorpus stage cache.
pub const CACHE_MARKER: &str = ".facecorpus-cache";

const CACHE_MARKER_TEXT: &str = "This folder is a stage cache of build-corpus (facecorpus).\n\
`build-corpus gc` deletes only its entries (<stage>/<key>.bin); your other files are left alone.\n";

/// The lock file of a folder.
pub const LOCK_FILE: &str = ".facecorpus.lock";

const MARKER_TEXT: &str = "This folder is a corpus written by build-corpus (facecorpus).\n\
It deletes and replaces only the files its manifest.json lists; your other files are left alone.\n";

/// Accepts `dir` as the output folder of a build, creating it when it does
/// not exist. Refuses a non-empty folder that build-corpus did not make;
/// `key` names the recipe key that chose the folder (for the message).
pub fn claim(dir: &Path, key: &str) -> Result<()> {
    let marker = dir.join(MARKER);
    if marker.is_file() {
        return Ok(());
    }
    let empty = match std::fs::read_dir(dir) {
        Ok(mut rd) => rd.next().is_none(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
            true
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotADirectory => {
            return Err(Error::output(
                dir.display().to_string(),
                format!("{key} names a file, not a folder: choose a new or empty folder"),
            ))
        }
        Err(e) => return Err(Error::io(dir, e)),
    };
    if !empty && !holds_corpus_manifest(dir) {
        return Err(Error::output(
            dir.display().to_string(),
            format!(
                "this folder is not empty and was not made by build-corpus (it has no {MARKER} \
                 marker and no facecorpus manifest.json), so the build will not write into it: \
                 set {key} to a new or empty folder, or move the files in it elsewhere"
            ),
        ));
    }
    crate::io::write_atomic(&marker, MARKER_TEXT.as_bytes())
}

/// True when `dir/manifest.json` is a corpus manifest written by facecorpus.
fn holds_corpus_manifest(dir: &Path) -> bool {
    std::fs::read_to_string(dir.join("manifest.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .is_some_and(|m| m["tool"] == "facecorpus")
}

/// The host name, as well as it can be told (for lock files).
fn host() -> String {
    ["/proc/sys/kernel/hostname", "/etc/hostname"]
        .iter()
        .find_map(|p| std::fs::read_to_string(p).ok())
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok().filter(|s| !s.is_empty()))
        .unwrap_or_else(|| "an unknown host".into())
}

/// True when process `pid` runs on this machine. Without `/proc` it cannot
/// be told, and the process is taken to be running.
pub fn pid_alive(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    let proc = Path::new("/proc");
    !proc.join("self").exists() || proc.join(pid.to_string()).exists()
}

/// `t` as `YYYY-MM-DD HH:MM:SS UTC`.
pub fn utc(t: std::time::SystemTime) -> String {
    let s = t
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (days, rest) = ((s / 86_400) as i64, s % 86_400);
    // Civil date from days since 1970-01-01 (proleptic Gregorian).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1_460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02} UTC",
        rest / 3600,
        rest / 60 % 60,
        rest % 60
    )
}

/// Who holds (or held) a lock, as written in the lock file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Holder {
    /// Process id.
    pub pid: u32,
    /// Host name.
    pub host: String,
    /// When the lock was taken (`YYYY-MM-DD HH:MM:SS UTC`).
    pub started: String,
    /// What the holder was doing (`build`, `train`, `release`).
    pub command: String,
}

impl Holder {
    fn parse(text: &str) -> Option<Holder> {
        let field = |k: &str| {
            text.lines()
                .find_map(|l| l.strip_prefix(k).map(|v| v.trim().to_string()))
        };
        Some(Holder {
            pid: field("pid ")?.parse().ok()?,
            host: field("host ")?,
            started: field("started ").unwrap_or_default(),
            command: field("command ").unwrap_or_default(),
        })
    }

    fn text(&self) -> String {
        format!(
            "pid {}\nhost {}\nstarted {}\ncommand {}\n",
            self.pid, self.host, self.started, self.command
        )
    }

    fn describe(&self) -> String {
        format!(
            "`{}` by process {} on {} since {}",
            self.command, self.pid, self.host, self.started
        )
    }
}

/// An exclusive lock on a folder, released (its file removed) when dropped.
#[derive(Debug)]
pub struct Lock {
    path: PathBuf,
    /// A note for the user when a lock left by a process that is gone was
    /// taken over.
    pub note: Option<String>,
}

/// A lock file that names no holder and is older than this is a leftover
/// (a holder writes its details right after creating the file).
const UNNAMED_STALE: std::time::Duration = std::time::Duration::from_secs(60);

impl Lock {
    /// Takes the lock of `dir` (creating the folder) for `command`, or says
    /// who holds it.
    pub fn acquire(dir: &Path, command: &str) -> Result<Lock> {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        let path = dir.join(LOCK_FILE);
        let me = Holder {
            pid: std::process::id(),
            host: host(),
            started: utc(std::time::SystemTime::now()),
            command: command.to_string(),
        };
        let mut note = None;
        for _ in 0..100 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    f.write_all(me.text().as_bytes())
                        .and_then(|()| f.sync_all())
                        .map_err(|e| Error::io(&path, e))?;
                    return Ok(Lock { path, note });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                Err(e) => return Err(Error::io(&path, e)),
            }
            let Ok(old) = std::fs::read_to_string(&path) else {
                continue; // released meanwhile
            };
            let holder = Holder::parse(&old);
            let stale = match &holder {
                Some(h) => h.host == me.host && !pid_alive(h.pid),
                None => std::fs::metadata(&path)
                    .and_then(|m| m.modified())
                    .ok()
                    .and_then(|t| t.elapsed().ok())
                    .is_some_and(|age| age > UNNAMED_STALE),
            };
            if !stale {
                let who = holder.as_ref().map_or_else(
                    || "another process (its lock file names no holder yet)".to_string(),
                    |h| h.describe(),
                );
                let other_host = holder.as_ref().is_some_and(|h| h.host != me.host);
                return Err(Error::output(
                    dir.display().to_string(),
                    format!(
                        "this folder is in use: {who} holds its lock {}; wait until it ends (or                          stop it) and run this command again{}",
                        path.display(),
                        if other_host {
                            " (from this host it cannot be told whether that process still runs: if it does not, delete the lock file)"
                        } else {
                            ""
                        }
                    ),
                ));
            }
            // Take the stale file aside (one taker wins the rename); if what
            // was taken is not the file judged stale, put it back.
            let aside = dir.join(format!("{LOCK_FILE}.stale{}", me.pid));
            if std::fs::rename(&path, &aside).is_err() {
                continue;
            }
            let taken = std::fs::read_to_string(&aside).unwrap_or_default();
            if taken != old {
                let _ = std::fs::rename(&aside, &path);
                continue;
            }
            let _ = std::fs::remove_file(&aside);
            note = Some(match &holder {
                Some(h) => format!(
                    "took over the lock {} left by {} (that process is no longer running)",
                    path.display(),
                    h.describe()
                ),
                None => format!(
                    "took over the lock {}, which named no holder and was older than {} s",
                    path.display(),
                    UNNAMED_STALE.as_secs()
                ),
            });
        }
        Err(Error::output(
            path.display().to_string(),
            "the lock file keeps changing hands between other processes; try again",
        ))
    }
}

impl Drop for Lock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Removes, under `dir` (recursively), the temporary files
/// `.<name>.<n>.<host>.tmp<pid>` of atomic writes that never finished
/// (`crate::io::write_atomic`): this machine's whose process is no longer
/// running or that are older than an hour (its pid taken by another
/// process since); another machine's (a cache on a shared file system)
/// only when older than a day, since its process cannot be looked up from
/// here. No write takes that long, and a shard writing into a shared
/// cache while this build runs keeps its files. The names of older
/// versions (no host) go when their process is gone or they are older
/// than `since` (the start of the current build, which holds the folder's
/// lock). Returns how many were removed.
pub fn remove_stale_tmp(dir: &Path, since: std::time::SystemTime) -> usize {
    let me = std::process::id();
    let now = std::time::SystemTime::now();
    let hour_ago = now - std::time::Duration::from_secs(3_600);
    let day_ago = now - std::time::Duration::from_secs(86_400);
    let mut n = 0;
    for e in walkdir::WalkDir::new(dir).into_iter().flatten() {
        if !e.file_type().is_file() {
            continue;
        }
        let name = e.file_name().to_string_lossy();
        let Some((host, pid)) = tmp_host_pid(&name) else {
            continue;
        };
        let older = |t: std::time::SystemTime| {
            e.metadata()
                .ok()
                .and_then(|m| m.modified().ok())
                .is_some_and(|m| m < t)
        };
        let gone = pid != me && !pid_alive(pid);
        let stale = match host {
            None => gone || older(since),
            Some(h) if h == crate::io::host_tag() => gone || older(hour_ago),
            Some(_) => older(day_ago),
        };
        if stale && std::fs::remove_file(e.path()).is_ok() {
            n += 1;
        }
    }
    n
}

/// Claims `dir` as a stage cache of its own (a recipe's `corpus.cache`
/// outside the output folder): a new or empty folder (then marked with
/// [`CACHE_MARKER`]) or one that holds the marker. Any other non-empty
/// folder is refused, so that `build-corpus gc` never deletes a user's
/// files. Several builds may claim one cache at once (the marker is
/// written atomically, with the same bytes).
pub fn claim_cache(dir: &Path) -> Result<()> {
    let marker = dir.join(CACHE_MARKER);
    if marker.is_file() {
        return Ok(());
    }
    let empty = match std::fs::read_dir(dir) {
        Ok(mut rd) => rd.all(|e| {
            // Another build claiming it at the same moment.
            e.is_ok_and(|e| {
                let n = e.file_name().to_string_lossy().into_owned();
                n.starts_with(&format!(".{CACHE_MARKER}.")) || n == CACHE_MARKER
            })
        }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
            true
        }
        Err(e) => return Err(Error::io(dir, e)),
    };
    if !empty {
        return Err(Error::output(
            dir.display().to_string(),
            format!(
                "this folder is not empty and is not a facecorpus cache (it has no {CACHE_MARKER} \
                 marker), so the build will not write into it: set corpus.cache (or --cache) to a \
                 new or empty folder"
            ),
        ));
    }
    crate::io::write_atomic(&marker, CACHE_MARKER_TEXT.as_bytes())
}

/// Makes the output folder `dir` ready for `command` (`build`, `train`):
/// claims it ([`claim`]) and the stage cache `cache` when that lies
/// elsewhere ([`claim_cache`]), takes the output's lock ([`Lock`]), undoes a
/// publish that a dead process left unfinished (`publish::recover`) and
/// removes the temporary files of unfinished cache writes
/// ([`remove_stale_tmp`]). Returns the lock (hold it until the command
/// ends) and notes for the user.
pub fn hold(dir: &Path, cache: &Path, command: &str) -> Result<(Lock, Vec<String>)> {
    claim(dir, "corpus.output")?;
    if !cache.starts_with(dir) {
        claim_cache(cache)?;
    }
    let since = std::time::SystemTime::now();
    let lock = Lock::acquire(dir, command)?;
    let mut notes: Vec<String> = lock.note.iter().cloned().collect();
    if super::publish::recover(dir)? {
        notes.push(format!(
            "an earlier build was interrupted while publishing into {}; its previous corpus was put back",
            dir.display()
        ));
    }
    let n = remove_stale_tmp(cache, since);
    if n > 0 {
        notes.push(format!(
            "removed {n} temporary file(s) that unfinished writes left in {}",
            cache.display()
        ));
    }
    Ok((lock, notes))
}

/// The host tag (`None` in the names written before it was added) and
/// pid of a temporary file name `.<name>.<n>.<host>.tmp<pid>`.
fn tmp_host_pid(name: &str) -> Option<(Option<&str>, u32)> {
    let rest = name.strip_prefix('.')?;
    let (before, pid) = rest.rsplit_once(".tmp")?;
    if pid.is_empty() || !pid.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let pid = pid.parse().ok()?;
    // The tag follows the write counter (digits); without both, the name
    // is one of the older forms `.<name>.tmp<pid>` or `.<name>.<n>.tmp<pid>`.
    let host = before.rsplit_once('.').and_then(|(prefix, h)| {
        let counter = prefix.rsplit_once('.').map_or(prefix, |(_, n)| n);
        let tagged = !h.is_empty()
            && !h.bytes().all(|b| b.is_ascii_digit())
            && !counter.is_empty()
            && counter.bytes().all(|b| b.is_ascii_digit());
        tagged.then_some(h)
    });
    Some((host, pid))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_are_utc_calendar_dates() {
        let t = |s: u64| utc(std::time::UNIX_EPOCH + std::time::Duration::from_secs(s));
        assert_eq!(t(0), "1970-01-01 00:00:00 UTC");
        assert_eq!(t(951_782_400), "2000-02-29 00:00:00 UTC");
        assert_eq!(t(1_797_498_245), "2026-12-17 09:04:05 UTC");
    }

    #[test]
    fn temporary_names_carry_their_pid() {
        assert_eq!(tmp_host_pid(".abc.bin.tmp123"), Some((None, 123)));
        assert_eq!(tmp_host_pid(".abc.bin.7.tmp123"), Some((None, 123)));
        assert_eq!(
            tmp_host_pid(".abc.bin.7.node-3.tmp123"),
            Some((Some("node-3"), 123))
        );
        assert_eq!(tmp_host_pid(".abc.bin.tmp"), None);
        assert_eq!(tmp_host_pid("abc.bin.tmp12"), None);
        assert_eq!(tmp_host_pid(".abc.tmp12x"), None);
        // The names write_atomic gives carry this machine's tag.
        let ours = format!(".a.bin.0.{}.tmp9", crate::io::host_tag());
        assert_eq!(tmp_host_pid(&ours), Some((Some(crate::io::host_tag()), 9)));
    }
}
