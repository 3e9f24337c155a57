//! The shape model's release figures (when the corpus has a model,
//! `model/`):
//!
//! | file | size | what |
//! |---|---|---|
//! | `figures/model_modes.png` | [`MODEL_MODES`] | the first three components as faces: the mean and the mean ± 3 standard deviations, front and side |
//! | `figures/model_quality.png` | [`MODEL_QUALITY`] | compactness, generalisation and specificity against the number of components |

use super::canvas::{Canvas, FontSize, HAlign, VAlign, BLACK, PALETTE, WHITE};
use super::plot::{self, Rect, Scale};
use super::render::{layout, render, FigureSpec, Panels, View, SKIN};
use crate::corpus::shape::ModelInfo;
use crate::error::Result;
use crate::mesh::Mesh;
use crate::shape_model::quality::Row;
use std::path::Path;

/// The first modes as faces.
pub const MODEL_MODES: FigureSpec = FigureSpec {
    file: "figures/model_modes.png",
    width: 1320,
    height: 900,
};

/// The quality curves.
pub const MODEL_QUALITY: FigureSpec = FigureSpec {
    file: "figures/model_quality.png",
    width: 1320,
    height: 470,
};

/// Standard deviations each side of the mean in [`MODEL_MODES`].
const SD: f64 = 3.0;

/// The model's mean and first `n` components as meshes, read from the
/// corpus folder's `model/shape-model.npz`: (mean, [(sd, component)]).
type Modes = (Mesh, Vec<(f64, Vec<[f64; 3]>)>);

fn read_modes(corpus_dir: &Path, n: usize) -> Result<Modes> {
    let f = crate::shape_model::file::read(&corpus_dir.join("model"))?;
    let m = f.model;
    let modes = m
        .variances
        .iter()
        .zip(m.components)
        .take(n)
        .map(|(v, u)| (v.sqrt(), u))
        .collect();
    Ok((Mesh::new(m.mean, f.triangles), modes))
}

fn offset(mean: &Mesh, u: &[[f64; 3]], c: f64) -> Mesh {
    Mesh::new(
        mean.positions
            .iter()
            .zip(u)
            .map(|(p, q)| crate::mesh::add(*p, crate::mesh::scale(*q, c)))
            .collect(),
        mean.triangles.clone(),
    )
}

/// Draws [`MODEL_MODES`]: a row per component (at most three), columns
/// front −3 sd, mean, +3 sd, then side −3 sd and +3 sd, all at one scale.
pub fn modes(corpus_dir: &Path, info: &ModelInfo) -> Result<Canvas> {
    let s = MODEL_MODES;
    let mut c = Canvas::new(s.width, s.height, WHITE);
    let (mean, modes) = read_modes(corpus_dir, 3)?;
    plot::title(
        &mut c,
        s.width as i32 / 2,
        14,
        &format!(
            "Shape model: the first {} components, mean ± {SD} standard deviations ({} train faces)",
            modes.len(),
            info.train_faces.len()
        ),
    );
    let (pw, ph, gap, x0, y0) = (236u32, 250u32, 16i32, 120i32, 74i32);
    let p = Panels {
        x0,
        y0,
        w: pw,
        h: ph,
        gap,
        ambient: 0.22,
    };
    // One scale for every panel, with room for the modes' reach.
    let lay = layout(
        &mean,
        &[View::Front, View::Side],
        pw as f64 * 0.8,
        ph as f64 * 0.8,
    );
    let colours = vec![SKIN; mean.n_vertices()];
    let columns = [
        (View::Front, -SD, "front, -3 sd"),
        (View::Front, 0.0, "front, mean"),
        (View::Front, SD, "front, +3 sd"),
        (View::Side, -SD, "side, -3 sd"),
        (View::Side, SD, "side, +3 sd"),
    ];
    for (j, (_, _, label)) in columns.iter().enumerate() {
        c.text(
            x0 + j as i32 * (pw as i32 + gap) + pw as i32 / 2,
            y0 - 8,
            label,
            FontSize::Normal,
            (HAlign::Center, VAlign::Bottom),
            BLACK,
        );
    }
    for (i, (sd, u)) in modes.iter().enumerate() {
        let y = y0 + i as i32 * (ph as i32 + 12);
        c.text(
            x0 - 12,
            y + ph as i32 / 2,
            &format!("component {}", i + 1),
            FontSize::Normal,
            (HAlign::Right, VAlign::Middle),
            BLACK,
        );
        c.text(
            x0 - 12,
            y + ph as i32 / 2 + 18,
            &format!("sd {:.1} mm", sd / (mean.n_vertices() as f64).sqrt()),
            FontSize::Small,
            (HAlign::Right, VAlign::Middle),
            BLACK,
        );
        for (j, (view, k, _)) in columns.iter().enumerate() {
            let m = offset(&mean, u, k * sd);
            let centre = lay.centres[usize::from(*view == View::Side)];
            let img = render(&m, &colours, *view, &p, lay.px_per_mm, centre);
            c.blit(&img, x0 + j as i32 * (pw as i32 + gap), y);
        }
    }
    plot::note(
        &mut c,
        20,
        s.height as i32 - 20,
        &format!(
            "{} vertices of the face regions; sd: each component's standard deviation per vertex (its coefficient's, over the square root of the vertex count)",
            mean.n_vertices()
        ),
    );
    Ok(c)
}

/// Points of one curve: (components, value, standard deviation).
type Curve = Vec<(f64, f64, f64)>;

/// Draws [`MODEL_QUALITY`]: three panels against the number of components.
pub fn quality(info: &ModelInfo, rows: &[Row]) -> Canvas {
    let s = MODEL_QUALITY;
    let mut c = Canvas::new(s.width, s.height, WHITE);
    plot::title(
        &mut c,
        s.width as i32 / 2,
        14,
        &format!(
            "Shape model quality: {} components from {} train faces",
            info.components,
            info.train_faces.len()
        ),
    );
    let kmax = rows.last().map_or(1, |r| r.components).max(1) as f64;
    let xs = Scale::linear(0.0, kmax);
    let panels: [(&str, &str, Curve); 3] = [
        (
            "compactness",
            "variance explained (%)",
            rows.iter()
                .map(|r| (r.components as f64, 100.0 * r.explained, 0.0))
                .collect(),
        ),
        (
            "generalisation",
            "held-out faces: mean error (mm)",
            rows.iter()
                .filter_map(|r| {
                    r.generalisation_mean_mm.map(|m| {
                        (
                            r.components as f64,
                            m,
                            r.generalisation_std_mm.unwrap_or(0.0),
                        )
                    })
                })
                .collect(),
        ),
        (
            "specificity",
            "instances: mean distance (mm)",
            rows.iter()
                .filter_map(|r| {
                    r.specificity_mean_mm
                        .map(|m| (r.components as f64, m, r.specificity_std_mm.unwrap_or(0.0)))
                })
                .collect(),
        ),
    ];
    for (i, (name, ylabel, pts)) in panels.iter().enumerate() {
        let r = Rect {
            x0: 90 + i as i32 * 430,
            y0: 70,
            x1: 90 + i as i32 * 430 + 320,
            y1: 380,
        };
        c.text(
            (r.x0 + r.x1) / 2,
            r.y0 - 10,
            name,
            FontSize::Normal,
            (HAlign::Center, VAlign::Bottom),
            BLACK,
        );
        if pts.is_empty() {
            plot::frame(&mut c, &r);
            c.text(
                (r.x0 + r.x1) / 2,
                (r.y0 + r.y1) / 2,
                "not measured",
                FontSize::Normal,
                (HAlign::Center, VAlign::Middle),
                BLACK,
            );
            continue;
        }
        let hi = pts.iter().map(|p| p.1 + p.2).fold(0.0, f64::max);
        let ys = if i == 0 {
            Scale::linear(0.0, 100.0)
        } else {
            Scale::from_zero(hi.max(1e-3))
        };
        plot::y_axis(&mut c, &r, &ys, ylabel);
        plot::x_axis(&mut c, &r, &xs, "components");
        let colour = PALETTE[i % PALETTE.len()];
        let at = |p: &(f64, f64, f64)| (plot::x_of(&r, &xs, p.0), plot::y_of(&r, &ys, p.1));
        for w in pts.windows(2) {
            let (a, b) = (at(&w[0]), at(&w[1]));
            c.line(a.0, a.1, b.0, b.1, 2, colour);
        }
        for p in pts {
            let (x, y) = at(p);
            if p.2 > 0.0 {
                let (lo, hi) = (
                    plot::y_of(&r, &ys, (p.1 - p.2).max(0.0)),
                    plot::y_of(&r, &ys, p.1 + p.2),
                );
                c.line(x, lo, x, hi, 1, colour);
            }
            c.disc(x, y, 3, colour);
        }
        plot::frame(&mut c, &r);
    }
    plot::note(
        &mut c,
        20,
        s.height as i32 - 20,
        &format!(
            "generalisation: {} ({} faces); specificity: {} random instances, nearest train face; bars: one standard deviation",
            info.generalisation.method,
            info.generalisation.faces.len(),
            info.specificity_samples
        ),
    );
    c
}
