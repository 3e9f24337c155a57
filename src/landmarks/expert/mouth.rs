//! The mouth: the lip box from colour, or the slit tracked as a horizontal
//! valley (or its component), its openings, and the mouth corners.

use super::ctx::{rank_desc, Ctx, MouthBox};
use super::params::{MouthRule, SlitRule};

/// The mouth: the rule used, the lip (or slit) box and the corners
/// (right, left) in mm.
#[allow(clippy::type_complexity)]
pub(super) fn mouth(
    c: &Ctx,
    t: [f64; 3],
    sz: f64,
) -> (
    MouthRule,
    Option<MouthBox>,
    std::result::Result<([f64; 3], [f64; 3]), String>,
) {
    let p = c.p;
    let width = c.hi[0] - c.lo[0];
    let half = 0.5 * p.mouth_band * width;
    let region = c.select(|_, q| {
        q[1] >= t[1] - p.mouth_front
            && q[2] <= t[2] - p.mouth_below[0]
            && q[2] >= t[2] - p.mouth_below[1]
            && (q[0] - t[0]).abs() <= half
    });
    if region.is_empty() {
        return (
            MouthRule::Geometric,
            None,
            Err(
                "the mouth's search region (front of the face, below the nose tip) is empty".into(),
            ),
        );
    }
    // Colour rule.
    let mut why_not_colour = "the mesh has no colours".to_string();
    if let Some(hsv) = &c.f.hsv {
        let lips: Vec<usize> = region
            .iter()
            .copied()
            .filter(|&i| {
                let [hh, s, _] = hsv[i];
                s >= p.lip_min_saturation && (hh < p.lip_hue[0] || hh > p.lip_hue[1])
            })
            .collect();
        let comp = c
            .components(&lips)
            .into_iter()
            .max_by(|a, b| a.len().cmp(&b.len()).then(b[0].cmp(&a[0])));
        match comp {
            Some(comp) if comp.len() >= p.lip_min_vertices => {
                let b = bbox(c, &comp);
                return (MouthRule::Colour, Some(b), corners(c, &region, &b));
            }
            other => {
                why_not_colour = format!(
                    "only {} connected lip-coloured vertices",
                    other.map_or(0, |v| v.len())
                );
            }
        }
    }
    if p.slit == SlitRule::Track {
        return match slit_track(c, &region, t, sz) {
            Ok((b, r, l)) => {
                let lipbox = MouthBox {
                    x: b.x,
                    z: [b.z[0] - p.lower_lip, b.z[1]],
                };
                (
                    MouthRule::Geometric,
                    Some(lipbox),
                    Ok((c.mesh.positions[r], c.mesh.positions[l])),
                )
            }
            Err(m) => (
                MouthRule::Geometric,
                None,
                Err(format!("no mouth found: {why_not_colour}, and {m}")),
            ),
        };
    }
    // Geometric rule: the widest valley component that spans the tip's x.
    let valley: Vec<usize> = region
        .iter()
        .copied()
        .filter(|&i| !c.f.boundary[i] && c.f.shape_index[i] <= p.slit_shape_index)
        .collect();
    let best = c
        .components(&valley)
        .into_iter()
        .filter(|comp| comp.len() >= 3)
        .map(|comp| (bbox(c, &comp), comp))
        .filter(|(b, _)| b.x[0] < t[0] && b.x[1] > t[0])
        .max_by(|a, b| {
            (a.0.x[1] - a.0.x[0])
                .total_cmp(&(b.0.x[1] - b.0.x[0]))
                .then(b.1[0].cmp(&a.1[0]))
        });
    match best {
        None => (
            MouthRule::Geometric,
            None,
            Err(format!(
                "no mouth found: {why_not_colour}, and no valley (shape index <= {}) spans the \
                 midline below the nose",
                p.slit_shape_index
            )),
        ),
        Some((b, _)) => {
            let res = corners(c, &region, &b);
            let lipbox = MouthBox {
                x: b.x,
                z: [b.z[0] - p.lower_lip, b.z[1]],
            };
            (MouthRule::Geometric, Some(lipbox), res)
        }
    }
}

/// Least column width of the slit tracking (unit-height frame).
const SLIT_COLUMN: f64 = 0.005;

/// The valley depth given to the rim of a mouth opening: deeper than any
/// crease (curvatures are in 1/unit height, a few hundred at most).
const OPENING: f64 = 1.0e6;

/// Per vertex: in `region` and on the rim of a hole in the mesh (a
/// boundary loop other than the outer one) that reaches into `region`
/// within `half_width` of `x` (the midline). An open mouth, or a lip gap
/// that the scanner saw through, is such a hole; small holes off the
/// midline (near the corners, on the cheeks) are not the mouth. The outer
/// boundary is the boundary component with the most vertices.
fn mouth_opening(c: &Ctx, region: &[usize], x: f64, half_width: f64) -> Vec<bool> {
    let n = c.q.len();
    let rim: Vec<usize> = (0..n).filter(|&i| c.f.boundary[i]).collect();
    let comps = c.components(&rim);
    let outer = comps
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.len().cmp(&b.1.len()).then(b.1[0].cmp(&a.1[0])))
        .map(|(k, _)| k);
    let mut in_region = vec![false; n];
    for &i in region {
        in_region[i] = true;
    }
    let mut out = vec![false; n];
    for (k, comp) in comps.iter().enumerate() {
        if Some(k) != outer
            && comp
                .iter()
                .any(|&i| in_region[i] && (c.q[i][0] - x).abs() <= half_width)
        {
            for &i in comp {
                out[i] = in_region[i];
            }
        }
    }
    out
}

/// The `track` slit rule: the mouth slit's box and its right and left ends
/// (vertex indices). See the module documentation.
fn slit_track(
    c: &Ctx,
    region: &[usize],
    t: [f64; 3],
    sz: f64,
) -> std::result::Result<(MouthBox, usize, usize), String> {
    let p = c.p;
    let depth = |i: usize| valley_depth(c, i);
    let col_w = column_width(c, region);
    let gap = (p.slit_gap / col_w).round() as usize;
    let opening = mouth_opening(c, region, t[0], 2.0 * col_w);
    let valley = |i: usize| if opening[i] { OPENING } else { depth(i) };
    let seeds: Vec<usize> = region
        .iter()
        .copied()
        .filter(|&i| {
            let q = c.q[i];
            (q[0] - t[0]).abs() <= 2.0 * col_w
                && q[2] <= sz - p.slit_below[0]
                && q[2] >= sz - p.slit_below[1]
        })
        .collect();
    let seed = *rank_desc(&seeds, 1, valley)
        .first()
        .filter(|&&i| valley(i) > 0.0)
        .ok_or_else(|| {
            format!(
                "no horizontal valley on the midline {} to {} below the subnasal",
                p.slit_below[0], p.slit_below[1]
            )
        })?;
    // The stop threshold refers to the deepest crease among the seeds, not
    // to an opening's rim.
    let v0 = match rank_desc(&seeds, 1, depth).first() {
        Some(&i) if depth(i) > 0.0 => depth(i),
        _ => valley(seed),
    };
    let mut zs = [c.q[seed][2]; 2];
    let mut ends = [seed; 2];
    for (e, side) in [(0usize, 1.0f64), (1, -1.0)] {
        let mut z = c.q[seed][2];
        let mut misses = 0;
        let mut v_ref = v0;
        for k in 1.. {
            let xc = c.q[seed][0] + side * k as f64 * col_w;
            let col: Vec<usize> = region
                .iter()
                .copied()
                .filter(|&i| {
                    let q = c.q[i];
                    (q[0] - xc).abs() <= 0.5 * col_w && (q[2] - z).abs() <= p.slit_window
                })
                .collect();
            if col.is_empty() && side * (xc - t[0]) > 0.5 * p.mouth_band * (c.hi[0] - c.lo[0]) {
                break;
            }
            // On an opening's rim, follow the edge nearest in height.
            match rank_desc(&col, 1, |i| {
                if opening[i] {
                    OPENING - (c.q[i][2] - z).abs()
                } else {
                    depth(i)
                }
            })
            .first()
            {
                Some(&b) if valley(b) >= p.slit_stop * v_ref => {
                    // The reference grows to the deepest crease met on
                    // this side, so that a shallow seed band (beside an
                    // opening) does not let the track run past the corner.
                    if !opening[b] {
                        v_ref = v_ref.max(depth(b));
                    }
                    ends[e] = b;
                    z = c.q[b][2];
                    zs = [zs[0].min(z), zs[1].max(z)];
                    misses = 0;
                }
                _ => {
                    misses += 1;
                    if misses > gap {
                        break;
                    }
                }
            }
        }
    }
    let [r, l] = ends;
    if r == seed || l == seed {
        return Err("the slit's valley does not extend from its midline seed".into());
    }
    let b = MouthBox {
        x: [c.q[l][0], c.q[r][0]],
        z: zs,
    };
    Ok((b, r, l))
}

/// Valley depth across a horizontal crease at vertex `i`: minus the normal
/// curvature in the vertical tangent direction (Euler: k1 cos² + k2 sin²),
/// so that a cup (the corner's pit) counts as well as a rut. The rim of a
/// mouth opening has no curvature estimate (0); it is part of the slit.
fn valley_depth(c: &Ctx, i: usize) -> f64 {
    let n = c.f.normals[i];
    let u = [-n[2] * n[0], -n[2] * n[1], 1.0 - n[2] * n[2]];
    let len = crate::mesh::norm(u);
    if c.f.boundary[i] || !(len > 0.3) {
        return 0.0;
    }
    let c1 = crate::mesh::dot(u, c.f.dir1[i]) / len;
    let c2 = crate::mesh::dot(u, c.f.dir2[i]) / len;
    let k = c.f.k1[i] * c1 * c1 + c.f.k2[i] * c2 * c2;
    if k < 0.0 {
        -k
    } else {
        0.0
    }
}

/// The slit track's column width: the mean edge around `region`, at
/// least [`SLIT_COLUMN`].
fn column_width(c: &Ctx, region: &[usize]) -> f64 {
    let (mut sum, mut cnt) = (0.0, 0usize);
    for &i in region {
        for &w in c.adj.neighbours(i) {
            sum += crate::mesh::dist(c.q[i], c.q[w as usize]);
            cnt += 1;
        }
    }
    if cnt > 0 {
        (sum / cnt as f64).max(SLIT_COLUMN)
    } else {
        SLIT_COLUMN
    }
}

fn bbox(c: &Ctx, verts: &[usize]) -> MouthBox {
    let mut b = MouthBox {
        x: [f64::INFINITY, f64::NEG_INFINITY],
        z: [f64::INFINITY, f64::NEG_INFINITY],
    };
    for &v in verts {
        let q = c.q[v];
        b.x = [b.x[0].min(q[0]), b.x[1].max(q[0])];
        b.z = [b.z[0].min(q[2]), b.z[1].max(q[2])];
    }
    b
}

/// The highest Gaussian curvature in each end slab of `b` (right: +x).
fn corners(
    c: &Ctx,
    region: &[usize],
    b: &MouthBox,
) -> std::result::Result<([f64; 3], [f64; 3]), String> {
    let w = (b.x[1] - b.x[0]) * c.p.corner_fraction;
    let pick = |right: bool| {
        let slab: Vec<usize> = region
            .iter()
            .copied()
            .filter(|&i| {
                let q = c.q[i];
                let inx = if right {
                    q[0] >= b.x[1] - w && q[0] <= b.x[1]
                } else {
                    q[0] <= b.x[0] + w && q[0] >= b.x[0]
                };
                inx && q[2] >= b.z[0] && q[2] <= b.z[1] && !c.f.boundary[i]
            })
            .collect();
        rank_desc(&slab, 1, |i| c.f.gaussian[i])
            .first()
            .map(|&v| c.mesh.positions[v])
    };
    match (pick(true), pick(false)) {
        (Some(r), Some(l)) => Ok((r, l)),
        _ => Err("an end of the mouth box holds no vertex".into()),
    }
}
