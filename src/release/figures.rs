//! The release figures, drawn by the tool itself into RGB buffers and
//! written as PNG (deterministic bytes, fixed sizes):
//!
//! | file | size | what |
//! |---|---|---|
//! | `figures/average_face.png` | [`AVERAGE_FACE`] | the average face, shaded, front and side |
//! | `figures/regions.png` | [`REGIONS`] | the face regions the scorer reports per region, as colour on the average face (when the corpus has them) |
//! | `figures/distance_map.png` | [`DISTANCE_MAP`] | per-vertex mean final distance to the scan, as colour on the average face, with a colour bar in mm |
//! | `figures/landmark_error.png` | [`LANDMARK_ERROR`] | box plots of the landmark transfer error per landmark |
//! | `figures/icp_distance.png` | [`ICP_DISTANCE`] | distance to the scan per registration step (thesis figure 5.4) |
//! | `figures/icp_truth_error.png` | [`ICP_TRUTH`] | correspondence error against dense truth per step (only with truth) |
//! | `figures/timings.png` | [`TIMINGS`] | wall time per face by stage, and per stage over faces (thesis figure 5.5) |
//! | `figures/model_modes.png`, `figures/model_quality.png` | [`super::model_figures`] | the shape model's first components as faces, and its quality curves (when the corpus has a model) |
//!
//! Faces are drawn with an orthographic z-buffered rasteriser
//! ([`super::canvas::Raster`]) at twice the size and averaged down, lit by
//! one light from the upper left of the viewer (Lambert) plus ambient light.

use super::canvas::{self, Canvas, FontSize, HAlign, Rgb, VAlign, BLACK, DIM, WHITE};
use super::plot::{self, Orient, Rect, Scale};
use super::read::Corpus;
use super::render::{layout, render, FigureSpec, Panels, View, SKIN};
use crate::anatomy::LandmarkName;
use crate::error::Result;
use crate::mesh::Mesh;
use crate::stats::{quantile_sorted, sorted, BoxStats};
use std::collections::BTreeMap;
use std::path::Path;

/// The average face, front and side.
pub const AVERAGE_FACE: FigureSpec = FigureSpec {
    file: "figures/average_face.png",
    width: 1200,
    height: 680,
};
/// The face regions on the average face.
pub const REGIONS: FigureSpec = FigureSpec {
    file: "figures/regions.png",
    width: 1200,
    height: 680,
};
/// Mean final distance per vertex on the average face.
pub const DISTANCE_MAP: FigureSpec = FigureSpec {
    file: "figures/distance_map.png",
    width: 1320,
    height: 680,
};
/// Landmark transfer error box plots.
pub const LANDMARK_ERROR: FigureSpec = FigureSpec {
    file: "figures/landmark_error.png",
    width: 1000,
    height: 720,
};
/// Distance per registration step (thesis figure 5.4).
pub const ICP_DISTANCE: FigureSpec = FigureSpec {
    file: "figures/icp_distance.png",
    width: 1000,
    height: 620,
};
/// Correspondence error against truth per step.
pub const ICP_TRUTH: FigureSpec = FigureSpec {
    file: "figures/icp_truth_error.png",
    width: 1000,
    height: 620,
};
/// Wall time per face and per stage (thesis figure 5.5).
pub const TIMINGS: FigureSpec = FigureSpec {
    file: "figures/timings.png",
    width: 1400,
    height: 640,
};

/// A figure that was written, with the caption the data card gives it.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Its file and size.
    pub spec: FigureSpec,
    /// A short title (the image's alternative text).
    pub title: String,
    /// One-sentence caption.
    pub caption: String,
}

/// The stages of `timings.parquet`, in pipeline order.
pub fn stage_names() -> Vec<&'static str> {
    crate::corpus::record::STAGES.to_vec()
}

/// Draws every figure of `corpus` into `release_dir`.
pub fn write_all(corpus: &Corpus, release_dir: &Path) -> Result<Vec<Figure>> {
    let mut out = Vec::new();
    let n_ok = corpus.ok_faces().count();
    let avg = corpus.mesh("average.off")?;

    let c = average_face(&avg, n_ok);
    c.save(&release_dir.join(AVERAGE_FACE.file))?;
    out.push(Figure {
        spec: AVERAGE_FACE,
        title: "Average face, front and side".into(),
        caption: format!(
            "The average of the {n_ok} registered faces (after similarity alignment to the reference), shaded, from the front and from the subject's right."
        ),
    });

    if let Some(labels) = super::read::regions(&corpus.dir, avg.n_vertices())? {
        let c = regions_figure(&avg, &labels);
        c.save(&release_dir.join(REGIONS.file))?;
        out.push(Figure {
            spec: REGIONS,
            title: "Face regions".into(),
            caption: "The face regions of the reference (regions.parquet, defined from the reference's landmarks), shown on the average face: `build-corpus score` reports its errors per region.".into(),
        });
    }

    let dist = corpus.vertex_mean_distance(avg.n_vertices())?;
    let c = distance_map(&avg, &dist, n_ok);
    c.save(&release_dir.join(DISTANCE_MAP.file))?;
    out.push(Figure {
        spec: DISTANCE_MAP,
        title: "Mean final distance per vertex on the average face".into(),
        caption: "Per-vertex mean final distance from the registered vertex to the scan surface (mm), over the faces where the vertex lies over the scan, shown on the average face; grey vertices never lie over a scan.".into(),
    });

    let c = landmark_error(corpus);
    c.save(&release_dir.join(LANDMARK_ERROR.file))?;
    out.push(Figure {
        spec: LANDMARK_ERROR,
        title: "Landmark transfer error per landmark".into(),
        caption: "Landmark transfer error of the registration: distance from where each reference landmark lands on the registered face to the scan's own landmark, per landmark over faces (mm).".into(),
    });

    let c = step_figure(corpus, false);
    c.save(&release_dir.join(ICP_DISTANCE.file))?;
    out.push(Figure {
        spec: ICP_DISTANCE,
        title: "Distance to the scan per registration step".into(),
        caption: "Mean distance from the registered vertices to the scan surface after each registration step, over faces (log scale; after the thesis's figure 5.4).".into(),
    });
    if corpus.steps.iter().any(|s| s.truth_mean.is_some()) {
        let c = step_figure(corpus, true);
        c.save(&release_dir.join(ICP_TRUTH.file))?;
        out.push(Figure {
            spec: ICP_TRUTH,
            title: "Correspondence error per registration step".into(),
            caption: "Mean correspondence error against dense ground truth after each registration step, over faces (mm).".into(),
        });
    }

    if let Some((info, rows)) = super::read::model(&corpus.dir)? {
        use super::model_figures::{self as mf, MODEL_MODES, MODEL_QUALITY};
        mf::modes(&corpus.dir, &info)?.save(&release_dir.join(MODEL_MODES.file))?;
        out.push(Figure {
            spec: MODEL_MODES,
            title: "Shape model: the first components".into(),
            caption: "The shape model's mean face and its first components, each at 3 standard deviations below and above the mean, from the front and the side, all at one scale (`corpus/model/`).".into(),
        });
        mf::quality(&info, &rows).save(&release_dir.join(MODEL_QUALITY.file))?;
        out.push(Figure {
            spec: MODEL_QUALITY,
            title: "Shape model quality".into(),
            caption: "Compactness (variance explained), generalisation (error of held-out faces projected on the model) and specificity (distance of random model faces to the nearest train face) against the number of components (`corpus/model/quality.parquet`).".into(),
        });
    }

    let c = timings(corpus);
    c.save(&release_dir.join(TIMINGS.file))?;
    out.push(Figure {
        spec: TIMINGS,
        title: "Wall time per face and per stage".into(),
        caption: "Wall time per face, stacked by stage, and the spread of each stage's time over faces (after the thesis's figure 5.5). Times are the build machine's and vary between runs.".into(),
    });
    Ok(out)
}

/// A scale bar of `mm` millimetres with its left end at `(x, y)`.
fn scale_bar(c: &mut Canvas, x: i32, y: i32, mm: f64, px_per_mm: f64) {
    let len = (mm * px_per_mm).round() as i32;
    c.line(x, y, x + len, y, 3, BLACK);
    c.line(x, y - 6, x, y + 6, 2, BLACK);
    c.line(x + len, y - 6, x + len, y + 6, 2, BLACK);
    c.text(
        x + len / 2,
        y - 8,
        &format!("{mm:.0} mm"),
        FontSize::Normal,
        (HAlign::Center, VAlign::Bottom),
        BLACK,
    );
}

const NO_DATA: [f64; 3] = [175.0, 175.0, 175.0];

/// The front and side views of `mesh` side by side, labelled, each with a
/// 50 mm scale bar.
fn face_panels(c: &mut Canvas, mesh: &Mesh, colors: &[[f64; 3]], p: Panels) {
    let (x0, y0, pw, ph, gap) = (p.x0, p.y0, p.w, p.h, p.gap);
    let views = [View::Front, View::Side];
    let lay = layout(mesh, &views, pw as f64, ph as f64);
    for (k, v) in views.iter().enumerate() {
        let img = render(mesh, colors, *v, &p, lay.px_per_mm, lay.centres[k]);
        let x = x0 + k as i32 * (pw as i32 + gap);
        c.blit(&img, x, y0);
        let label = match v {
            View::Front => "front",
            View::Side => "side (from the subject's right)",
        };
        c.text(
            x + pw as i32 / 2,
            y0 + ph as i32 + 6,
            label,
            FontSize::Normal,
            (HAlign::Center, VAlign::Top),
            BLACK,
        );
        scale_bar(c, x + 20, y0 + ph as i32 - 14, 50.0, lay.px_per_mm);
    }
}

fn average_face(avg: &Mesh, n_ok: usize) -> Canvas {
    let s = AVERAGE_FACE;
    let mut c = Canvas::new(s.width, s.height, WHITE);
    plot::title(
        &mut c,
        s.width as i32 / 2,
        14,
        &format!("Average face of {n_ok} registered faces"),
    );
    let colors = vec![SKIN; avg.n_vertices()];
    let p = Panels {
        x0: 20,
        y0: 50,
        w: 570,
        h: 580,
        gap: 20,
        ambient: 0.22,
    };
    face_panels(&mut c, avg, &colors, p);
    plot::note(
        &mut c,
        20,
        s.height as i32 - 20,
        &format!(
            "{} vertices, {} triangles (the reference topology); orthographic views",
            avg.n_vertices(),
            avg.n_triangles()
        ),
    );
    c
}

/// The colour of each region of [`crate::corpus::regions::REGIONS`].
const REGION_COLOURS: [Rgb; 7] = [
    [70, 120, 200],
    [230, 140, 40],
    [200, 50, 60],
    [140, 90, 170],
    [90, 170, 90],
    [225, 200, 80],
    [175, 175, 175],
];

fn regions_figure(avg: &Mesh, labels: &[u8]) -> Canvas {
    use crate::corpus::regions::REGIONS as NAMES;
    let s = REGIONS;
    let mut c = Canvas::new(s.width, s.height, WHITE);
    plot::title(
        &mut c,
        s.width as i32 / 2,
        14,
        "Face regions of the reference",
    );
    let colors: Vec<[f64; 3]> = labels
        .iter()
        .map(|&l| REGION_COLOURS[(l as usize).min(6)].map(f64::from))
        .collect();
    let p = Panels {
        x0: 20,
        y0: 50,
        w: 500,
        h: 580,
        gap: 20,
        ambient: 0.35,
    };
    face_panels(&mut c, avg, &colors, p);
    let counts = crate::corpus::regions::counts(labels);
    let items: Vec<(String, Rgb)> = NAMES
        .iter()
        .zip(REGION_COLOURS)
        .zip(counts)
        .map(|((n, col), k)| (format!("{n} ({k})"), col))
        .collect();
    plot::legend(&mut c, s.width as i32 - 20, 60, &items);
    plot::note(
        &mut c,
        20,
        s.height as i32 - 20,
        "vertices per region in brackets; rules from the reference's landmarks (src/corpus/regions.rs)",
    );
    c
}

fn distance_map(avg: &Mesh, dist: &[Option<f64>], n_ok: usize) -> Canvas {
    let s = DISTANCE_MAP;
    let mut c = Canvas::new(s.width, s.height, WHITE);
    plot::title(
        &mut c,
        s.width as i32 / 2 - 60,
        14,
        &format!("Mean final distance to the scan surface per vertex ({n_ok} faces)"),
    );
    let vals = sorted(dist.iter().flatten().copied());
    let top = if vals.is_empty() {
        1.0
    } else {
        quantile_sorted(&vals, 0.99)
    };
    let scale = Scale::from_zero(top);
    let over = vals.last().is_some_and(|m| *m > scale.hi);
    let colors: Vec<[f64; 3]> = dist
        .iter()
        .map(|d| match d {
            Some(d) => canvas::ramp(scale.frac(*d)).map(f64::from),
            None => NO_DATA,
        })
        .collect();
    let p = Panels {
        x0: 20,
        y0: 50,
        w: 520,
        h: 580,
        gap: 20,
        ambient: 0.55,
    };
    face_panels(&mut c, avg, &colors, p);
    let bar = Rect {
        x0: 1120,
        y0: 90,
        x1: 1150,
        y1: 590,
    };
    plot::colour_bar(
        &mut c,
        &bar,
        &scale,
        canvas::ramp,
        "mean distance to the scan surface (mm)",
        over,
    );
    c.fill_rect(1120, 612, 1150, 626, NO_DATA.map(|v| v as u8));
    c.stroke_rect(1120, 612, 1150, 626, BLACK);
    c.text(
        1158,
        619,
        "not over a scan",
        FontSize::Small,
        (HAlign::Left, VAlign::Middle),
        BLACK,
    );
    if let Some(m) = vals.last() {
        plot::note(
            &mut c,
            20,
            s.height as i32 - 20,
            &format!(
                "colour scale 0 to {} mm (99th percentile of vertices {}); largest vertex mean {} mm",
                plot::fmt_sig(scale.hi),
                plot::fmt_sig(top),
                plot::fmt_sig(*m)
            ),
        );
    }
    c
}

fn empty_message(c: &mut Canvas, r: &Rect, msg: &str) {
    plot::frame(c, r);
    c.text(
        (r.x0 + r.x1) / 2,
        (r.y0 + r.y1) / 2,
        msg,
        FontSize::Normal,
        (HAlign::Center, VAlign::Middle),
        DIM,
    );
}

fn landmark_error(corpus: &Corpus) -> Canvas {
    let s = LANDMARK_ERROR;
    let mut c = Canvas::new(s.width, s.height, WHITE);
    let faces: std::collections::BTreeSet<&str> = corpus
        .landmark_errors
        .iter()
        .map(|e| e.face.as_str())
        .collect();
    plot::title(
        &mut c,
        s.width as i32 / 2,
        14,
        &format!(
            "Landmark transfer error of the registration ({} faces)",
            faces.len()
        ),
    );
    let r = Rect {
        x0: 200,
        y0: 60,
        x1: 960,
        y1: 640,
    };
    let mut by: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    for e in &corpus.landmark_errors {
        by.entry(e.landmark.as_str()).or_default().push(e.error_mm);
    }
    // Pipeline order first, then any other names.
    let mut names: Vec<String> = LandmarkName::ALL
        .iter()
        .map(|n| n.as_str().to_string())
        .filter(|n| by.contains_key(n.as_str()))
        .collect();
    for k in by.keys() {
        if !names.iter().any(|n| n == k) {
            names.push(k.to_string());
        }
    }
    if names.is_empty() {
        empty_message(&mut c, &r, "no registered landmarks in this corpus");
        return c;
    }
    let max = by.values().flatten().copied().fold(0.0f64, f64::max);
    let scale = Scale::from_zero(max);
    plot::x_axis(
        &mut c,
        &r,
        &scale,
        "distance from the registered to the scan's landmark (mm)",
    );
    plot::y_categories(&mut c, &r, &names);
    let half = ((r.height() / names.len() as i32) / 3).clamp(3, 14);
    for (i, n) in names.iter().enumerate() {
        if let Some(b) = by
            .get(n.as_str())
            .and_then(|v| BoxStats::of(v.iter().copied()))
        {
            plot::box_plot(
                &mut c,
                &r,
                &scale,
                Orient::Horizontal,
                i,
                names.len(),
                half,
                &b,
                [158, 202, 225],
            );
        }
    }
    plot::frame(&mut c, &r);
    plot::note(
        &mut c,
        20,
        s.height as i32 - 20,
        "boxes: quartiles; thick line: median; whiskers: 1.5 interquartile ranges; dots: beyond",
    );
    c
}

/// The label of each step number: `TPS`, `refit`, then ICP iteration numbers.
fn step_labels(corpus: &Corpus) -> BTreeMap<u32, String> {
    let mut m = BTreeMap::new();
    for s in &corpus.steps {
        m.entry(s.step).or_insert_with(|| match s.phase.as_str() {
            "tps" => "TPS".to_string(),
            "refit" => "refit".to_string(),
            "icp" => s.icp_iteration.to_string(),
            other => other.to_string(),
        });
    }
    m
}

fn step_figure(corpus: &Corpus, truth: bool) -> Canvas {
    let s = if truth { ICP_TRUTH } else { ICP_DISTANCE };
    let mut c = Canvas::new(s.width, s.height, WHITE);
    let faces: std::collections::BTreeSet<&str> =
        corpus.steps.iter().map(|e| e.face.as_str()).collect();
    let t = if truth {
        format!(
            "Correspondence error per registration step ({} faces)",
            faces.len()
        )
    } else {
        format!(
            "Distance to the scan per registration step ({} faces)",
            faces.len()
        )
    };
    plot::title(&mut c, s.width as i32 / 2, 14, &t);
    let r = Rect {
        x0: 110,
        y0: 60,
        x1: 960,
        y1: 530,
    };
    let labels = step_labels(corpus);
    let mut by: BTreeMap<u32, Vec<f64>> = BTreeMap::new();
    for st in &corpus.steps {
        let v = if truth {
            st.truth_mean
        } else {
            Some(st.distance_mean)
        };
        if let Some(v) = v.filter(|v| v.is_finite()) {
            by.entry(st.step).or_default().push(v);
        }
    }
    if by.is_empty() {
        empty_message(&mut c, &r, "no registration steps recorded");
        return c;
    }
    let all = sorted(by.values().flatten().copied());
    let scale = if truth {
        Scale::from_zero(all.last().copied().unwrap_or(1.0))
    } else {
        Scale::log(
            all.iter().copied().find(|v| *v > 0.0).unwrap_or(1e-3),
            all.last().copied().unwrap_or(1.0),
        )
    };
    let ylabel = if truth {
        "mean correspondence error per face (mm)"
    } else {
        "mean distance per face (mm, log scale)"
    };
    plot::y_axis(&mut c, &r, &scale, ylabel);
    let steps: Vec<u32> = labels.keys().copied().collect();
    let names: Vec<String> = steps.iter().map(|k| labels[k].clone()).collect();
    plot::x_categories(
        &mut c,
        &r,
        &names,
        "step: landmark TPS, refit, then ICP iteration",
    );
    let n = steps.len();
    let half = ((r.width() / n as i32) / 4).clamp(3, 22);
    let mut medians = Vec::new();
    for (i, k) in steps.iter().enumerate() {
        if let Some(b) = by.get(k).and_then(|v| BoxStats::of(v.iter().copied())) {
            let fill = match labels[k].as_str() {
                "TPS" => [253, 208, 162],
                "refit" => [199, 233, 192],
                _ => [158, 202, 225],
            };
            plot::box_plot(&mut c, &r, &scale, Orient::Vertical, i, n, half, &b, fill);
            medians.push((
                plot::slot(r.x0, r.x1, i, n),
                plot::y_of(&r, &scale, b.median),
            ));
        }
    }
    for w in medians.windows(2) {
        c.line(w[0].0, w[0].1, w[1].0, w[1].1, 1, canvas::PALETTE[3]);
    }
    plot::frame(&mut c, &r);
    plot::note(
        &mut c,
        20,
        s.height as i32 - 22,
        "boxes: quartiles over faces; thick line and red trace: median; whiskers: 1.5 interquartile ranges; dots: beyond",
    );
    c
}

fn timings(corpus: &Corpus) -> Canvas {
    let s = TIMINGS;
    let mut c = Canvas::new(s.width, s.height, WHITE);
    let stages = stage_names();
    let mut per_face: BTreeMap<&str, BTreeMap<&str, f64>> = BTreeMap::new();
    for t in &corpus.timings {
        if t.ms.is_finite() {
            *per_face
                .entry(t.face.as_str())
                .or_default()
                .entry(t.stage.as_str())
                .or_default() += t.ms;
        }
    }
    plot::title(
        &mut c,
        s.width as i32 / 2,
        14,
        &format!(
            "Wall time per face and per stage ({} faces)",
            per_face.len()
        ),
    );
    let left = Rect {
        x0: 100,
        y0: 60,
        x1: 820,
        y1: 540,
    };
    let right = Rect {
        x0: 1010,
        y0: 60,
        x1: 1370,
        y1: 540,
    };
    if per_face.is_empty() {
        empty_message(&mut c, &left, "no timings recorded");
        return c;
    }
    for (r, t) in [
        (&left, "per face, stacked by stage"),
        (&right, "per stage, over faces"),
    ] {
        c.text(
            (r.x0 + r.x1) / 2,
            r.y0 - 6,
            t,
            FontSize::Normal,
            (HAlign::Center, VAlign::Bottom),
            DIM,
        );
    }
    let mut all_stages: Vec<&str> = stages.clone();
    for f in per_face.values() {
        for k in f.keys() {
            if !all_stages.contains(k) {
                all_stages.push(k);
            }
        }
    }
    stacked_bars(&mut c, &left, &per_face, &all_stages);
    stage_boxes(&mut c, &right, &per_face, &all_stages);
    plot::frame(&mut c, &right);
    plot::note(
        &mut c,
        20,
        s.height as i32 - 22,
        "wall times of the build machine when each stage was computed (reused stages keep their first time); they vary between runs",
    );
    c
}

/// The colour of the `i`-th stage in the timing figure.
fn stage_colour(i: usize) -> Rgb {
    canvas::PALETTE[i % canvas::PALETTE.len()]
}

/// The timing figure's left panel: a bar per face, stacked by stage.
fn stacked_bars(
    c: &mut Canvas,
    left: &Rect,
    per_face: &BTreeMap<&str, BTreeMap<&str, f64>>,
    all_stages: &[&str],
) {
    let colour = stage_colour;
    let totals: Vec<f64> = per_face.values().map(|m| m.values().sum()).collect();
    let ymax = totals.iter().copied().fold(0.0, f64::max);
    let ys = Scale::from_zero(ymax * 1.25);
    plot::y_axis(c, left, &ys, "wall time per face (ms)");
    let ids: Vec<String> = per_face.keys().map(|k| k.to_string()).collect();
    let n = ids.len();
    let room = left.width() / n as i32;
    let fits = ids.iter().all(|l| FontSize::Small.width(l) + 6 <= room);
    let labels: Vec<String> = if fits {
        ids.clone()
    } else {
        (0..n).map(|i| i.to_string()).collect()
    };
    let xlabel = if fits {
        "face"
    } else {
        "face (position in id order, as in faces.parquet)"
    };
    plot::x_categories(c, left, &labels, xlabel);
    let half = ((room as f64 * 0.38).round() as i32).max(1);
    for (i, m) in per_face.values().enumerate() {
        let x = plot::slot(left.x0, left.x1, i, n);
        let mut acc = 0.0;
        for (k, st) in all_stages.iter().enumerate() {
            if let Some(ms) = m.get(st) {
                let y0 = plot::y_of(left, &ys, acc);
                acc += ms;
                let y1 = plot::y_of(left, &ys, acc);
                if y1 < y0 {
                    c.fill_rect(
                        x - half,
                        y1,
                        x + half - i32::from(half > 1),
                        y0 - 1,
                        colour(k),
                    );
                }
            }
        }
    }
    plot::frame(c, left);
    let items: Vec<(String, Rgb)> = all_stages
        .iter()
        .enumerate()
        .filter(|(_, st)| per_face.values().any(|m| m.contains_key(**st)))
        .map(|(k, st)| (st.to_string(), colour(k)))
        .collect();
    plot::legend(c, left.x1 - 6, left.y0 + 6, &items);
}

/// The timing figure's right panel: per stage, a box plot of its time
/// over faces (log scale).
fn stage_boxes(
    c: &mut Canvas,
    right: &Rect,
    per_face: &BTreeMap<&str, BTreeMap<&str, f64>>,
    all_stages: &[&str],
) {
    let colour = stage_colour;
    let mut by: Vec<(String, Vec<f64>)> = Vec::new();
    for st in all_stages {
        let v: Vec<f64> = per_face
            .values()
            .filter_map(|m| m.get(st).copied())
            .collect();
        if !v.is_empty() {
            by.push((st.to_string(), v));
        }
    }
    let pos = sorted(
        by.iter()
            .flat_map(|(_, v)| v.iter().copied())
            .filter(|v| *v > 0.0),
    );
    let xs = Scale::log(
        pos.first().copied().unwrap_or(0.1),
        pos.last().copied().unwrap_or(1.0),
    );
    plot::x_axis(c, right, &xs, "time per face (ms, log scale)");
    let names: Vec<String> = by.iter().map(|(n, _)| n.clone()).collect();
    plot::y_categories(c, right, &names);
    let bh = ((right.height() / names.len().max(1) as i32) / 3).clamp(3, 14);
    for (i, (name, v)) in by.iter().enumerate() {
        let k = all_stages.iter().position(|s| s == name).unwrap_or(i);
        // A zero time cannot sit on a log axis: clamp it to the axis.
        if let Some(b) = BoxStats::of(v.iter().map(|x| x.max(xs.lo))) {
            plot::box_plot(
                c,
                right,
                &xs,
                Orient::Horizontal,
                i,
                names.len(),
                bh,
                &b,
                canvas::mix(colour(k), WHITE, 0.45),
            );
        }
    }
}
