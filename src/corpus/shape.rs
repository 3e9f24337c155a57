//! Writing the corpus's shape model ([`crate::shape_model`]) into
//! `model/` (schemas/tables.md, "The shape model"):
//!
//! ```text
//! model/shape-model.npz   mean, components, variances, vertices, triangles (numpy.load)
//! model/quality.parquet   compactness, generalisation and specificity per component count
//! model/model.json        what it was built from and how, and a summary
//! ```
//!
//! The model is built from the train split's registered faces, as they
//! are written to `shapes.parquet` (float32), over the face regions'
//! vertices by default; the test split's faces measure its
//! generalisation (without a test split: 5-fold cross-validation over
//! the train faces). Fewer than [`MIN_FACES`] train faces give no model,
//! and the reason is reported instead.

use crate::error::{Error, Result};
use crate::io::npz::{self, Array, Values};
use crate::mesh::Mesh;
use crate::shape_model::quality::{self, GeneralisationMethod, Row};
use crate::shape_model::{fit, ModelParams, VertexSet, MIN_FACES};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

use crate::io::parquet::{self, Column, Table};

/// The model's files, relative to the corpus folder.
pub const FILES: [&str; 3] = [
    "model/shape-model.npz",
    "model/quality.parquet",
    "model/model.json",
];

/// The variance shares whose component counts `model.json` reports.
pub const SHARES: [f64; 3] = [0.90, 0.95, 0.99];

/// One registered face as the model sees it: the modelled vertices only.
pub struct ModelFace {
    /// Face id.
    pub id: String,
    /// `train` or `test`.
    pub split: &'static str,
    /// Its positions at the modelled vertices (float32 values, as written).
    pub positions: Vec<[f64; 3]>,
}

/// The reference vertices a model of `params` describes: the face
/// regions' (every region but `other`) when there are regions, else all.
pub fn model_vertices(params: &ModelParams, labels: Option<&[u8]>, n: usize) -> Vec<u32> {
    let other = crate::corpus::regions::index("other").map(|i| i as u8);
    match (params.vertices, labels, other) {
        (VertexSet::Face, Some(l), Some(o)) => {
            (0..n as u32).filter(|&v| l[v as usize] != o).collect()
        }
        _ => (0..n as u32).collect(),
    }
}

/// The model's mesh: the triangles of `reference` with every corner among
/// `vertices` (increasing reference indices), renumbered over them.
pub fn model_triangles(reference: &Mesh, vertices: &[u32]) -> Vec<[u32; 3]> {
    let mut new_index = vec![u32::MAX; reference.n_vertices()];
    for (i, &v) in vertices.iter().enumerate() {
        new_index[v as usize] = i as u32;
    }
    reference
        .triangles
        .iter()
        .map(|t| t.map(|v| new_index[v as usize]))
        .filter(|t| t.iter().all(|&v| v != u32::MAX))
        .collect()
}

/// `model.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModelInfo {
    /// Always "facecorpus shape model".
    pub format: String,
    /// Layout version of the files.
    pub format_version: u32,
    /// The tool version that wrote it.
    pub tool_version: String,
    /// The settings it was built with (`[model]`).
    pub params: ModelParams,
    /// Which vertices: `face` (the face regions) or `all`, as applied
    /// (`all` when the reference has no regions).
    pub vertex_set: String,
    /// Vertices `V` of the model.
    pub vertices: usize,
    /// Triangles of the model's mesh (reference triangles with all three
    /// corners modelled).
    pub triangles: usize,
    /// Components `K` kept.
    pub components: usize,
    /// The train faces it was built from, in id order.
    pub train_faces: Vec<String>,
    /// The faces' total variance (mm²).
    pub total_variance_mm2: f64,
    /// Components needed for 90, 95 and 99 % of the variance (null: more
    /// than were kept).
    pub components_for: BTreeMap<String, Option<usize>>,
    /// How the generalisation was measured, and on which faces.
    pub generalisation: GeneralisationMethod,
    /// Random instances of the specificity.
    pub specificity_samples: usize,
    /// The quality rows at the component counts of `components_for` and
    /// at `K` (every row is in `quality.parquet`).
    pub summary: Vec<Row>,
}

/// What became of the shape model in a build.
#[derive(Debug, Clone)]
pub enum Outcome {
    /// Built; the files were written.
    Built(Box<ModelInfo>),
    /// Not built, and why (too few train faces).
    Skipped(String),
    /// `[model] enabled = false`.
    Off,
}

impl Outcome {
    /// One line for the build summary, or none.
    pub fn line(&self) -> Option<String> {
        match self {
            Outcome::Off => None,
            Outcome::Skipped(why) => Some(format!("shape model: not built: {why}")),
            Outcome::Built(m) => Some(m.line()),
        }
    }
}

impl ModelInfo {
    /// One line: components, the counts for the shares, and the
    /// generalisation and specificity at 95 % (or at `K`).
    pub fn line(&self) -> String {
        let k = |s: &str| {
            self.components_for
                .get(s)
                .copied()
                .flatten()
                .map_or("-".to_string(), |k| k.to_string())
        };
        let at = self
            .components_for
            .get("0.95")
            .copied()
            .flatten()
            .unwrap_or(self.components);
        let row = self.summary.iter().find(|r| r.components == at);
        let mm = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.2} mm"));
        format!(
            "shape model: {} component{} from {} train faces over {} vertices; 90/95/99 % of the variance in {}/{}/{}; with {at}: generalisation {} ({}), specificity {}",
            self.components,
            if self.components == 1 { "" } else { "s" },
            self.train_faces.len(),
            self.vertices,
            k("0.90"),
            k("0.95"),
            k("0.99"),
            mm(row.and_then(|r| r.generalisation_mean_mm)),
            self.generalisation.method,
            mm(row.and_then(|r| r.specificity_mean_mm)),
        )
    }
}

fn quality_table(rows: &[Row]) -> Table {
    Table::new()
        .col(
            "components",
            Column::U32(rows.iter().map(|r| r.components as u32).collect()),
        )
        .col(
            "variance_mm2",
            Column::OptF64(rows.iter().map(|r| r.variance_mm2).collect()),
        )
        .col(
            "explained",
            Column::F64(rows.iter().map(|r| r.explained).collect()),
        )
        .col(
            "generalisation_mean_mm",
            Column::OptF64(rows.iter().map(|r| r.generalisation_mean_mm).collect()),
        )
        .col(
            "generalisation_std_mm",
            Column::OptF64(rows.iter().map(|r| r.generalisation_std_mm).collect()),
        )
        .col(
            "specificity_mean_mm",
            Column::OptF64(rows.iter().map(|r| r.specificity_mean_mm).collect()),
        )
        .col(
            "specificity_std_mm",
            Column::OptF64(rows.iter().map(|r| r.specificity_std_mm).collect()),
        )
}

/// Builds the model of `faces` (train and test, in id order) and writes
/// its files under `out` (the staging folder); `vertices` are the
/// modelled reference vertices, `reference` the reference (canonical
/// frame, mm) whose positions anchor the model's frame.
pub fn write(
    out: &Path,
    params: &ModelParams,
    reference: &Mesh,
    vertices: &[u32],
    labelled: bool,
    faces: &[ModelFace],
) -> Result<Outcome> {
    if !params.enabled {
        return Ok(Outcome::Off);
    }
    let train: Vec<&ModelFace> = faces.iter().filter(|f| f.split == "train").collect();
    let test: Vec<&ModelFace> = faces.iter().filter(|f| f.split != "train").collect();
    if train.len() < MIN_FACES {
        return Ok(Outcome::Skipped(format!(
            "{} registered train face(s); a model needs at least {MIN_FACES}",
            train.len()
        )));
    }
    let anchor: Vec<[f64; 3]> = vertices
        .iter()
        .map(|&v| reference.positions[v as usize])
        .collect();
    let shapes: Vec<Vec<[f64; 3]>> = train.iter().map(|f| f.positions.clone()).collect();
    // A model that cannot be fitted (faces the gates let through with a
    // degenerate vertex set) leaves the corpus without one, not unbuilt.
    let f = match fit(&shapes, &anchor, params.alignment, params.max_components) {
        Ok(f) => f,
        Err(e) => return Ok(Outcome::Skipped(e.to_string())),
    };
    let model = &f.model;
    let train_ids: Vec<String> = train.iter().map(|f| f.id.clone()).collect();
    let (errors, method, spec, components_for) =
        match measure(params, &f, &shapes, &anchor, &test, &train_ids) {
            Ok(m) => m,
            Err(e) => {
                return Ok(Outcome::Skipped(format!(
                    "its quality could not be measured: {e}"
                )))
            }
        };
    let rows = quality::rows(model, &errors, &spec);

    let triangles: Vec<u32> = model_triangles(reference, vertices)
        .into_iter()
        .flatten()
        .collect();
    let (nv, k) = (model.n_vertices(), model.n_components());
    let f32s = |p: &[[f64; 3]]| p.iter().flatten().map(|&c| c as f32).collect::<Vec<_>>();
    std::fs::create_dir_all(out.join("model")).map_err(|e| Error::io(out, e))?;
    npz::write(
        &out.join(FILES[0]),
        &[
            Array {
                name: "mean".into(),
                shape: vec![nv, 3],
                values: Values::F32(f32s(&model.mean)),
            },
            Array {
                name: "components".into(),
                shape: vec![k, nv, 3],
                values: Values::F32(model.components.iter().flat_map(|u| f32s(u)).collect()),
            },
            Array {
                name: "variances".into(),
                shape: vec![k],
                values: Values::F64(model.variances.clone()),
            },
            Array {
                name: "vertices".into(),
                shape: vec![nv],
                values: Values::U32(vertices.to_vec()),
            },
            Array {
                name: "triangles".into(),
                shape: vec![triangles.len() / 3, 3],
                values: Values::U32(triangles.clone()),
            },
        ],
    )?;
    parquet::write_parquet(&out.join(FILES[1]), [quality_table(&rows).batch()])?;
    let mut at: Vec<usize> = components_for.values().flatten().copied().collect();
    at.push(k);
    at.sort_unstable();
    at.dedup();
    let info = ModelInfo {
        format: "facecorpus shape model".into(),
        format_version: 1,
        tool_version: env!("CARGO_PKG_VERSION").into(),
        params: *params,
        vertex_set: if labelled && params.vertices == VertexSet::Face {
            "face"
        } else {
            "all"
        }
        .into(),
        vertices: nv,
        triangles: triangles.len() / 3,
        components: k,
        train_faces: train.iter().map(|f| f.id.clone()).collect(),
        total_variance_mm2: model.total_variance,
        components_for,
        generalisation: method,
        specificity_samples: params.specificity_samples,
        summary: rows
            .iter()
            .filter(|r| at.contains(&r.components))
            .cloned()
            .collect(),
    };
    let text = serde_json::to_string_pretty(&info)
        .map_err(|e| Error::output("model.json", e.to_string()))?;
    crate::io::write_atomic(&out.join(FILES[2]), format!("{text}\n").as_bytes())?;
    Ok(Outcome::Built(Box::new(info)))
}

/// The component counts a short table shows: 0, 1, 2, 5, 10, 20, 50, 100,
/// 200, those of the shares, and `K`.
pub fn table_counts(info: &ModelInfo) -> Vec<usize> {
    let mut at: Vec<usize> = [0, 1, 2, 5, 10, 20, 50, 100, 200]
        .into_iter()
        .filter(|&k| k <= info.components)
        .collect();
    at.extend(info.components_for.values().flatten());
    at.push(info.components);
    at.sort_unstable();
    at.dedup();
    at
}

/// A Markdown table of `rows` at `at` components: explained variance,
/// generalisation and specificity (mean ± sd, mm).
pub fn markdown(rows: &[Row], at: &[usize]) -> String {
    let pm = |m: Option<f64>, s: Option<f64>| match (m, s) {
        (Some(m), Some(s)) => format!("{m:.2} ± {s:.2}"),
        (Some(m), None) => format!("{m:.2}"),
        _ => "-".into(),
    };
    let mut t = String::from(
        "| components | variance explained | generalisation (mm) | specificity (mm) |\n|---:|---:|---:|---:|\n",
    );
    for r in rows.iter().filter(|r| at.contains(&r.components)) {
        t.push_str(&format!(
            "| {} | {:.1} % | {} | {} |\n",
            r.components,
            100.0 * r.explained,
            pm(r.generalisation_mean_mm, r.generalisation_std_mm),
            pm(r.specificity_mean_mm, r.specificity_std_mm),
        ));
    }
    t
}

/// Generalisation errors, their method, the specificity points and the
/// component counts of [`SHARES`] for the model `f` of `shapes`.
type Measured = (
    Vec<Vec<f64>>,
    GeneralisationMethod,
    Vec<(usize, f64, f64)>,
    BTreeMap<String, Option<usize>>,
);

fn measure(
    params: &ModelParams,
    f: &crate::shape_model::Fit,
    shapes: &[Vec<[f64; 3]>],
    anchor: &[[f64; 3]],
    test: &[&ModelFace],
    train_ids: &[String],
) -> Result<Measured> {
    let model = &f.model;
    let (errors, method) = if !test.is_empty() {
        let held: Vec<Vec<[f64; 3]>> = test.iter().map(|f| f.positions.clone()).collect();
        (
            quality::generalisation(model, &held)?,
            GeneralisationMethod {
                method: "test split".into(),
                faces: test.iter().map(|f| f.id.clone()).collect(),
            },
        )
    } else {
        match quality::cross_validated(
            shapes,
            anchor,
            params.alignment,
            params.max_components,
            quality::FOLDS,
        )? {
            Some(e) => (
                e,
                GeneralisationMethod {
                    method: format!(
                        "{}-fold cross-validation over the train split",
                        quality::FOLDS
                    ),
                    faces: train_ids.to_vec(),
                },
            ),
            None => (
                Vec::new(),
                GeneralisationMethod {
                    method: "none".into(),
                    faces: Vec::new(),
                },
            ),
        }
    };
    // Specificity at its usual counts and at those of the shares.
    let components_for: BTreeMap<String, Option<usize>> = SHARES
        .iter()
        .map(|&s| (format!("{s:.2}"), model.components_for(s)))
        .collect();
    let mut at: Vec<usize> = quality::SPECIFICITY_AT.to_vec();
    at.extend(components_for.values().flatten());
    let spec = quality::specificity(
        model,
        &f.aligned,
        params.specificity_samples,
        params.seed,
        &at,
    );
    Ok((errors, method, spec, components_for))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shape_model::testdata::symmetric_base;

    fn faces(n: usize, base: &[[f64; 3]]) -> Vec<ModelFace> {
        (0..n)
            .map(|i| ModelFace {
                id: format!("f{i}"),
                split: if i % 4 == 3 { "test" } else { "train" },
                positions: base
                    .iter()
                    .map(|p| [p[0], p[1], p[2] * (1.0 + 0.01 * i as f64)])
                    .collect(),
            })
            .collect()
    }

    #[test]
    fn a_model_is_written_with_enough_train_faces_and_skipped_with_the_reason_otherwise() {
        let base = symmetric_base(40);
        let mesh = Mesh::new(base.clone(), vec![[0, 1, 2], [3, 4, 5]]);
        let vertices: Vec<u32> = (0..base.len() as u32).collect();
        let dir = std::env::temp_dir().join(format!("fc-shape-{}", std::process::id()));
        let p = ModelParams::default();
        // 3 faces, one of them test: 2 train faces.
        match write(&dir, &p, &mesh, &vertices, false, &faces(4, &base)[1..]).unwrap() {
            Outcome::Skipped(why) => assert!(why.contains("2 registered train face(s)"), "{why}"),
            o => panic!("{o:?}"),
        }
        assert!(!dir.join(FILES[0]).exists());
        let off = ModelParams {
            enabled: false,
            ..p
        };
        assert!(matches!(
            write(&dir, &off, &mesh, &vertices, false, &faces(8, &base)).unwrap(),
            Outcome::Off
        ));
        let Outcome::Built(info) =
            write(&dir, &p, &mesh, &vertices, false, &faces(8, &base)).unwrap()
        else {
            panic!("not built")
        };
        assert_eq!(info.train_faces, ["f0", "f1", "f2", "f4", "f5", "f6"]);
        assert_eq!(info.generalisation.faces, ["f3", "f7"]);
        assert_eq!(
            (info.components, info.triangles, info.vertex_set.as_str()),
            (1, 2, "all")
        );
        for f in FILES {
            assert!(dir.join(f).is_file(), "{f}");
        }
        assert!(
            info.line()
                .starts_with("shape model: 1 component from 6 train faces over 40 vertices"),
            "{}",
            info.line()
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
