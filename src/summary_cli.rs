//! What `build-corpus RECIPE` prints when the build returns: the summary
//! of [`BuildSummary`], the frames found, the scans read with warnings.

use facecorpus::pipeline::BuildSummary;

pub(crate) fn print_summary(s: &BuildSummary, quiet: bool) {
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
            eprintln!("  rejected {id}: [{}] {why}", why.code.as_str());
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
            eprintln!("rejected {id}: [{}] {why}", why.code.as_str());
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
