//! `faces.parquet`: one row per scan of the build, registered or rejected
//! (schemas/tables.md lists every column). The columns come in four
//! groups, each made by one function here, in the table's order: the
//! scan and its outcome, its preparation, its landmarks and registration,
//! and the quality gates.

use super::opt;
use super::record::{FaceRecord, FaceSummary, StepStats};
use crate::error::Result;
use crate::io::parquet::{Column, Table};
use crate::landmarks::detect::{FaceLandmarks, PoseReport};
use crate::register::gates::{GateMetrics, ShapeGates};
use crate::stats::Stats;
use std::path::Path;

/// Writes `faces.parquet` of `records` (with their registered summaries
/// `sums`, `None` for a rejected face) into `out`.
pub(super) fn write(
    out: &Path,
    records: &[FaceRecord],
    sums: &[Option<FaceSummary>],
) -> Result<()> {
    let t = Table::new();
    let t = source_columns(t, records);
    let t = preparation_columns(t, sums);
    let t = registration_columns(t, records, sums);
    let t = gate_columns(t, records);
    crate::io::parquet::write_parquet(&out.join("faces.parquet"), [t.batch()])
}

/// The last registration step of a registered face.
pub(super) fn last_step(s: &Option<FaceSummary>) -> Option<StepStats> {
    s.as_ref().and_then(|s| s.steps.last().cloned())
}

/// A count of every registered face (null for a rejected one).
fn u32_col(sums: &[Option<FaceSummary>], f: &dyn Fn(&FaceSummary) -> u32) -> Column {
    Column::OptU32(sums.iter().map(|s| s.as_ref().map(f)).collect())
}

/// A statistic of the final distance to the scan: null when nothing was
/// measured (no vertex over the scan), never 0.
fn surface_col(sums: &[Option<FaceSummary>], f: &dyn Fn(&Stats) -> f64) -> Column {
    Column::OptF64(
        sums.iter()
            .map(|s| last_step(s).and_then(|st| st.surface.get(f)))
            .collect(),
    )
}

/// A statistic of the final correspondence error against dense truth.
fn truth_col(sums: &[Option<FaceSummary>], f: &dyn Fn(&Stats) -> f64) -> Column {
    Column::OptF64(
        sums.iter()
            .map(|s| last_step(s).and_then(|st| opt(st.truth, f)))
            .collect(),
    )
}

/// A quality gate's metric, also of the faces the gates rejected.
fn gate_col(records: &[FaceRecord], f: &dyn Fn(&GateMetrics) -> Option<f64>) -> Column {
    Column::OptF64(
        records
            .iter()
            .map(|r| r.gates.as_ref().and_then(|(m, _)| f(m)))
            .collect(),
    )
}

/// A shape gate's metric (null where the shape gates did not run).
fn shape_col(records: &[FaceRecord], f: &dyn Fn(&ShapeGates) -> Option<f64>) -> Column {
    gate_col(records, &|m| m.shape.as_ref().and_then(f))
}

/// A figure of the pose search, null where it did not run.
fn pose_col(records: &[FaceRecord], f: &dyn Fn(&PoseReport) -> f64) -> Column {
    Column::OptF64(
        records
            .iter()
            .map(|r| r.detected.as_ref().and_then(|d| d.pose.as_ref()).map(f))
            .collect(),
    )
}

/// A per-face list of the detection's, joined by "; " (null: no
/// detection, or an empty list).
fn listed_col(records: &[FaceRecord], f: &dyn Fn(&FaceLandmarks) -> Vec<String>) -> Column {
    Column::OptStr(
        records
            .iter()
            .map(|r| {
                r.detected
                    .as_ref()
                    .map(f)
                    .filter(|l| !l.is_empty())
                    .map(|l| l.join("; "))
            })
            .collect(),
    )
}

/// The scan, its files, split and outcome, what the reader dropped and the
/// frame found.
fn source_columns(t: Table, records: &[FaceRecord]) -> Table {
    t.col(
        "face",
        Column::Str(records.iter().map(|r| r.input.id.clone()).collect()),
    )
    .col(
        "source",
        Column::Str(records.iter().map(|r| r.input.rel.clone()).collect()),
    )
    .col(
        "source_blake3",
        Column::Str(records.iter().map(|r| r.source_blake3.clone()).collect()),
    )
    .col(
        "landmarks_blake3",
        Column::Str(records.iter().map(|r| r.landmarks_blake3.clone()).collect()),
    )
    .col(
        "split",
        Column::Str(records.iter().map(|r| r.split.to_string()).collect()),
    )
    .col(
        "status",
        Column::Str(
            records
                .iter()
                .map(|r| if r.outcome.is_ok() { "ok" } else { "rejected" }.into())
                .collect(),
        ),
    )
    .col(
        "reason",
        Column::OptStr(
            records
                .iter()
                .map(|r| r.outcome.as_ref().err().map(|e| e.message.clone()))
                .collect(),
        ),
    )
    .col(
        "reason_code",
        Column::OptStr(
            records
                .iter()
                .map(|r| r.outcome.as_ref().err().map(|e| e.code.as_str().into()))
                .collect(),
        ),
    )
    .col(
        "read_warnings",
        Column::OptStr(
            records
                .iter()
                .map(|r| (!r.read_warnings.is_empty()).then(|| r.read_warnings.join("; ")))
                .collect(),
        ),
    )
    .col(
        "frame",
        Column::OptStr(records.iter().map(|r| r.frame.map(|f| f.axes())).collect()),
    )
    .col(
        "frame_tilt_deg",
        Column::OptF64(
            records
                .iter()
                .map(|r| r.frame.map(|f| f.up_off_deg))
                .collect(),
        ),
    )
}

/// Counts before and after cleaning, the scale, and what spike removal did.
fn preparation_columns(t: Table, sums: &[Option<FaceSummary>]) -> Table {
    t.col("input_vertices", u32_col(sums, &|s| s.input_vertices))
        .col("input_triangles", u32_col(sums, &|s| s.input_triangles))
        .col("clean_vertices", u32_col(sums, &|s| s.clean_vertices))
        .col("clean_triangles", u32_col(sums, &|s| s.clean_triangles))
        .col(
            "removed_duplicate_vertices",
            u32_col(sums, &|s| s.clean.duplicate_vertices),
        )
        .col(
            "removed_unreferenced_vertices",
            u32_col(sums, &|s| s.clean.unreferenced_vertices),
        )
        .col(
            "removed_degenerate_triangles",
            u32_col(sums, &|s| s.clean.degenerate_triangles),
        )
        .col(
            "removed_duplicate_triangles",
            u32_col(sums, &|s| s.clean.duplicate_triangles),
        )
        .col(
            "removed_component_triangles",
            u32_col(sums, &|s| s.clean.component_triangles),
        )
        .col(
            "removed_component_vertices",
            u32_col(sums, &|s| s.clean.component_vertices),
        )
        .col(
            "scale_mm_per_unit",
            Column::OptF64(
                sums.iter()
                    .map(|s| s.as_ref().map(|s| s.mm_per_unit))
                    .collect(),
            ),
        )
        .col(
            "despike_moved_vertices",
            u32_col(sums, &|s| {
                s.despike.as_ref().map_or(0, |d| d.moved_vertices as u32)
            }),
        )
        .col(
            "despike_rounds",
            u32_col(sums, &|s| {
                s.despike.as_ref().map_or(0, |d| d.rounds.len() as u32)
            }),
        )
        .col(
            "despike_max_mm",
            Column::OptF64(
                sums.iter()
                    .map(|s| {
                        s.as_ref()
                            .map(|s| s.despike.as_ref().map_or(0.0, |d| d.max_displacement))
                    })
                    .collect(),
            ),
        )
        .col(
            "despike_mean_mm",
            Column::OptF64(
                sums.iter()
                    .map(|s| {
                        s.as_ref()
                            .map(|s| s.despike.as_ref().map_or(0.0, |d| d.mean_displacement))
                    })
                    .collect(),
            ),
        )
}

/// The landmarks used and detected, the pose search, the final distance
/// and correspondence error, and the ICP's rays.
fn registration_columns(t: Table, records: &[FaceRecord], sums: &[Option<FaceSummary>]) -> Table {
    t.col(
        "landmarks_used",
        u32_col(sums, &|s| s.landmarks_used.len() as u32),
    )
    .col(
        "landmarks_detected",
        Column::OptU32(
            records
                .iter()
                .map(|r| r.detected.as_ref().map(|d| d.landmarks.len() as u32))
                .collect(),
        ),
    )
    .col(
        "mouth_rule",
        Column::OptStr(
            records
                .iter()
                .map(|r| {
                    r.detected.as_ref().map(|d| {
                        match d.mouth {
                            crate::landmarks::expert::MouthRule::Colour => "colour",
                            crate::landmarks::expert::MouthRule::Geometric => "geometric",
                        }
                        .to_string()
                    })
                })
                .collect(),
        ),
    )
    .col("pose_up_deg", pose_col(records, &|p| p.up_deg))
    .col("pose_rms_mm", pose_col(records, &|p| p.rms_mm))
    .col(
        "landmarks_missing",
        listed_col(records, &|d| {
            d.missing
                .iter()
                .map(|(n, why)| format!("{}: {why}", n.as_str()))
                .collect()
        }),
    )
    .col(
        "landmarks_reshaped",
        listed_col(records, &|d| {
            d.reshaped
                .iter()
                .map(|f| format!("{} {:.1} mm", f.name.as_str(), f.residual_mm))
                .collect()
        }),
    )
    .col("distance_mean_mm", surface_col(sums, &|s| s.mean))
    .col("distance_median_mm", surface_col(sums, &|s| s.median))
    .col("distance_p95_mm", surface_col(sums, &|s| s.p95))
    .col("distance_max_mm", surface_col(sums, &|s| s.max))
    .col(
        "distance_vertices",
        Column::OptU32(
            sums.iter()
                .map(|s| last_step(s).map(|st| st.surface.n))
                .collect(),
        ),
    )
    .col("truth_error_mean_mm", truth_col(sums, &|s| s.mean))
    .col("truth_error_median_mm", truth_col(sums, &|s| s.median))
    .col("truth_error_p95_mm", truth_col(sums, &|s| s.p95))
    .col("truth_error_max_mm", truth_col(sums, &|s| s.max))
    .col(
        "truth_covered_vertices",
        Column::OptU32(
            sums.iter()
                .map(|s| last_step(s).and_then(|st| st.truth.map(|t| t.n)))
                .collect(),
        ),
    )
    .col("ray_hits", u32_col(sums, &|s| s.rays.ray_hits))
    .col("ray_misses", u32_col(sums, &|s| s.rays.misses))
    .col("ray_refused", u32_col(sums, &|s| s.rays.refused))
    .col("ray_nearest_fallbacks", u32_col(sums, &|s| s.rays.nearest))
    .col("ray_stayed", u32_col(sums, &|s| s.rays.stayed))
}

/// The quality gates' metrics, and the gates each face failed.
fn gate_columns(t: Table, records: &[FaceRecord]) -> Table {
    t.col(
        "gate_landmark_scale",
        gate_col(records, &|m| Some(m.landmarks.scale)),
    )
    .col(
        "gate_landmark_flatness",
        gate_col(records, &|m| m.landmarks.flatness),
    )
    .col(
        "gate_landmark_handedness",
        gate_col(records, &|m| m.landmarks.handedness),
    )
    .col(
        "gate_landmark_off_scan_mm",
        gate_col(records, &|m| Some(m.landmarks.off_scan_mm)),
    )
    .col(
        "gate_nonfinite_vertices",
        Column::OptU32(
            records
                .iter()
                .map(|r| {
                    r.gates
                        .as_ref()
                        .and_then(|(m, _)| m.shape.map(|s| s.nonfinite_vertices))
                })
                .collect(),
        ),
    )
    .col("gate_coverage", shape_col(records, &|s| Some(s.coverage)))
    .col(
        "gate_ray_hit_share",
        shape_col(records, &|s| s.ray_hit_share),
    )
    .col("gate_scale", shape_col(records, &|s| Some(s.scale)))
    .col(
        "gate_area_ratio",
        shape_col(records, &|s| Some(s.area_ratio)),
    )
    .col(
        "gate_flipped_share",
        shape_col(records, &|s| Some(s.flipped_share)),
    )
    .col("gate_handedness", shape_col(records, &|s| s.handedness))
    .col(
        "gate_distance_mean_mm",
        shape_col(records, &|s| {
            Some(s.distance_mean_mm).filter(|d| !d.is_nan())
        }),
    )
    .col(
        "gates_failed",
        Column::OptStr(
            records
                .iter()
                .map(|r| {
                    r.gates
                        .as_ref()
                        .filter(|(_, f)| !f.is_empty())
                        .map(|(_, f)| crate::register::gates::failed_names(f))
                })
                .collect(),
        ),
    )
}
