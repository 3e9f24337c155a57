//! A score as JSON and as a Markdown report (fixed decimals, so the same
//! score gives the same bytes).

use super::{ErrorStats, Score, Task};
use serde::Serialize;

fn f(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "–".into()
    }
}

fn pct(x: f64) -> String {
    if x.is_finite() {
        format!("{:.1} %", 100.0 * x)
    } else {
        "–".into()
    }
}

impl Score {
    /// The score as pretty JSON (ends with a newline).
    pub fn json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).unwrap_or_default();
        s.push('\n');
        s
    }

    /// The score as a Markdown report: what was scored, then the tables.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        let t = &self.target;
        s.push_str(&format!(
            "# Score: {} task on {} {} ({})\n\n",
            self.task.as_str(),
            t.name,
            t.version,
            t.kind
        ));
        if self.against == "truth" {
            s.push_str("- scored against the truth meshes given with --truth, not the corpus's registered faces\n");
        }
        s.push_str(&format!(
            "- target manifest blake3: `{}`\n- split: {}, {} faces scored\n- submission frame: {}\n",
            t.manifest_blake3,
            json_word(&self.split),
            self.faces.len(),
            json_word(&self.frame)
        ));
        if let Some(a) = self.alignment {
            s.push_str(&format!(
                "- alignment on the landmarks: {}\n",
                json_word(&a)
            ));
        }
        s.push_str(&format!("- scored by facecorpus {}\n\n", self.tool_version));
        let head = "| | n | mean (mm) | median | p95 | max | within 1 mm | 2 mm | 5 mm |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|\n";
        let row = |name: &str, e: &ErrorStats| {
            format!(
                "| {name} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                e.n,
                f(e.mean_mm, 3),
                f(e.median_mm, 3),
                f(e.p95_mm, 3),
                f(e.max_mm, 3),
                pct(e.within_1mm),
                pct(e.within_2mm),
                pct(e.within_5mm)
            )
        };
        if self.task == Task::Landmarks {
            s.push_str("| landmark | n | missing | mean (mm) | std | max | within 10 mm | within 20 mm |\n|---|---:|---:|---:|---:|---:|---:|---:|\n");
            for l in &self.landmarks {
                s.push_str(&format!(
                    "| {} | {} | {} | {} | {} | {} | {} | {} |\n",
                    l.landmark,
                    l.n,
                    l.missing,
                    f(l.mean_mm, 2),
                    f(l.std_mm, 2),
                    f(l.max_mm, 2),
                    pct(l.within_10mm),
                    pct(l.within_20mm)
                ));
            }
            s.push_str(&format!("\nAll landmarks pooled:\n\n{head}"));
            s.push_str(&row("all", &self.overall));
        } else {
            s.push_str(head);
            s.push_str(&row("**all**", &self.overall));
            for r in &self.regions {
                s.push_str(&row(&r.region, &r.errors));
            }
        }
        s.push_str(&format!(
            "\n## Per face\n\n{}",
            head.replacen("| |", "| face |", 1)
        ));
        for fs in &self.faces {
            s.push_str(&row(&fs.face, &fs.errors));
        }
        s
    }
}

fn json_word<T: Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(String::from))
        .unwrap_or_default()
}
