//! The thesis's expert rules for the first 10 landmarks (thesis 3.2.3).
//!
//! [`expert_landmarks`] finds, on a frontal face in the canonical frame (mm,
//! +z up, +y toward the viewer, +x the subject's right), spike-removed and
//! Taubin-smoothed, with its per-vertex features: the nose tip, nasion, top
//! of the forehead, subnasal, both mouth corners, both neck sides, chin and
//! neck centre, in the thesis's order, each rule using the landmarks found
//! before it. [`sanity`] checks a landmark set for gross errors.
//!
//! Thresholds are the thesis's, in the unit-height frame (coordinates
//! divided by the face's height `mm_per_unit`, thesis 3.2.2); the rules
//! compare `p / mm_per_unit` with them and return points in mm. Every
//! "averaged, snapped" rule averages the selected vertices in mm and takes
//! the closest point of the surface ([`SurfaceScan::closest`]). Ties in a
//! ranking are broken by vertex index, so the result is deterministic.
//!
//! Choices where the thesis is vague or where we depart from it:
//!
//! - *HKS rules and the boundary.* The heat-kernel signature is largest on
//!   and near the mesh boundary. The rules that rank HKS (nasion, neck
//!   sides, rotation-invariant nose tip) ignore the vertices within
//!   [`ExpertParams::hks_boundary_margin`] of the boundary (shortest paths
//!   along edges), a distance rather than a number of edge rings so that it
//!   does not depend on the mesh resolution.
//! - *Nasion* ([`NasionRule`]). The default departs from the thesis: the
//!   nasion is the deepest point of the nose bridge on the midline
//!   profile. The profile is, per 0.005 of height from the nose tip up to
//!   [`ExpertParams::profile_above`], the frontmost (largest y) vertex
//!   within [`ExpertParams::profile_half_width`] of the tip's x; the
//!   nasion is the bin whose valley (the smaller of the profile's rises
//!   above and below it: up to the glabella, down to the tip) is deepest,
//!   averaged with its neighbour bins and snapped. It needs no HKS and no
//!   eyes. The thesis's rule (`nasion = "hks"`) bounds the search above by
//!   "the middle of the eyes", which is not known yet; it searches up to
//!   [`ExpertParams::nasion_above`] above the nose tip and averages the
//!   [`ExpertParams::nasion_vertices`] smallest first-step HKS values.
//!   Measured (10 faces each, `cargo bench --bench landmarks -- --faces
//!   10`): synthetic 7.21 mm (HKS) to 1.49 mm (profile), Surrey re-scans
//!   7.76 mm with outliers to 31.6 mm to 2.00 mm (max 3.98), menpo3d james
//!   3.2 mm (its ground truth, ibug 28, lies slightly below the nasion).
//! - *Forehead x.* The thesis averages the x of the nose tip and of "the
//!   middle of the eyes"; before the eyes are found we use the nasion, which
//!   lies between the eyes (the nose tip when the nasion is missing).
//! - *Mouth search depth.* The thesis searches the front 20 % of the
//!   face's depth, which depends on how far the scan wraps around the head:
//!   on a Surrey model face (a mask) the mouth corners lie 0.18 of the
//!   height behind the nose tip, outside that slab. We search up to
//!   [`ExpertParams::mouth_front`] behind the nose tip instead.
//! - *Subnasal.* The thesis averages the 10 smallest Gaussian curvatures
//!   in its strip; on the synthetic faces that average lies on the
//!   columella, 8 mm from the subnasal; the 3 smallest cut the error to
//!   2.0 mm there and change it little on the Surrey faces (2.9 to
//!   3.3 mm), so we average 3.
//! - *Lip colour.* A vertex is a lip vertex when its hue is below
//!   `lip_hue[0]` or above `lip_hue[1]` (thesis eq. 3.1: 0.03, 0.12) *and*
//!   its saturation is at least [`ExpertParams::lip_min_saturation`]: a grey
//!   has hue 0 and would otherwise count as lip. The synthetic faces' lips
//!   (red, hue ≈ 0.98) and skin (hue 0.03 to 0.12) follow the thesis rule.
//!   Of the lip vertices in the search region, the largest edge-connected
//!   component is the mouth, so stray reddish skin does not widen the box.
//! - *Mouth corners.* The "right and left ends of the lip box" are the
//!   slabs [`ExpertParams::corner_fraction`] of the box's width at each
//!   end; the corner is the vertex of the search region inside that slab
//!   and the box's height with the highest Gaussian curvature (the corner's
//!   pit is concave both ways).
//! - *Geometric mouth rule* (no colour, or too few lip vertices;
//!   [`SlitRule`]). Not in the thesis. The default `track` rule finds the
//!   mouth slit as a horizontal valley: a vertex's valley depth is minus
//!   its normal curvature in the vertical tangent direction (Euler's
//!   formula from `k1`, `k2` and their directions; 0 where convex), so
//!   ruts across the slit and the cups at its ends both count. The seed is
//!   the deepest valley vertex within two columns of the tip's x, between
//!   `slit_below[0]` and `slit_below[1]` below the subnasal (below the
//!   subnasal's own crease, above the mentolabial sulcus). From it the
//!   slit is tracked outward in columns of the mesh's mean edge length
//!   (at least 0.005): in each column, the deepest valley vertex within
//!   [`ExpertParams::slit_window`] in z of the previous one continues the
//!   slit when its depth is at least [`ExpertParams::slit_stop`] of the
//!   deepest crease met so far on that side (the seed's at first); up to
//!   [`ExpertParams::slit_gap`] of shallower or empty columns are bridged.
//!   *Mouth openings:* an open mouth, or a lip gap the scanner saw through,
//!   is a hole in the scan (a boundary loop other than the outer one)
//!   whose rim has no curvature estimate; rim vertices in the search
//!   region count as slit, deeper than any crease, on a rim the track
//!   follows the edge nearest in height, and the first reference depth is
//!   the deepest non-rim seed's. The mouth corners are the last vertices
//!   accepted on each side, and the slit's box (extended down by
//!   [`ExpertParams::lower_lip`] for the lower lip) bounds the chin's
//!   search. Measured: Surrey re-scans 30.7/30.4 mm (right/left) with the
//!   older `component` rule to 2.46/1.84 mm, synthetic faces without colour
//!   0.79/0.68 to 1.45/1.51 mm, james 1.9/1.9 mm, DemoFace 1.7/1.9 mm;
//!   `slit_stop` 0.25 and `slit_gap` 0.025 were chosen among 0.08 to 0.3
//!   and 0.015 to 0.03 on the Surrey faces (a lower stop or a longer gap
//!   overshoots on the real scans, a shorter gap stops inside the slit).
//!   The openings and the growing reference depth then took the synthetic
//!   faces without colour to 1.20/1.34 mm, left the 10 neutral Surrey
//!   faces (2.45/1.84) and the real scans as they were (`cargo bench
//!   --bench landmarks -- --faces 10`), and took the Surrey corpus of
//!   `recipes/sfm.toml` (30 % of its faces with an expression, often an
//!   open mouth) from 8.25/7.99 to 2.21/2.75 mm on its test faces and from
//!   29 faces failing the sanity check to none. Counting every hole as an
//!   opening, not only those reaching the midline, moved the corners of
//!   neutral Surrey faces toward small holes beyond them (2.45/1.84 to
//!   3.32/3.49 mm).
//!   The `component` rule (kept selectable): the vertices of the search
//!   region whose shape index is at most [`ExpertParams::slit_shape_index`]
//!   (ruts and cups); the slit is their edge-connected component that spans
//!   the midline and is widest in x; its box takes the place of the lip
//!   box, extended down by `lower_lip`, and the corners follow the colour
//!   rule's end-slab rule. On the Surrey faces its components break up near
//!   the midline, where the lips' shape index is higher.
//! - *Chin.* The thesis's candidates lie "below the lower side of the lip
//!   box by 0.1": we read it as the band from the box's lower side down to
//!   [`ExpertParams::chin_below`] below it, within `chin_half_width` of the
//!   estimated x and in the front half of the depth. Right below the lips
//!   that band holds the lower lip's underside, which protrudes and faces
//!   down and so outscores the chin; the candidates therefore start below
//!   the mentolabial sulcus, found on the band's midline profile (the
//!   largest y per 0.01 of height, top down) as its deepest valley: the
//!   bin whose smaller rise, up to the lower lip above and to the chin
//!   below, is largest and at least [`ExpertParams::chin_rise`]; without
//!   such a valley the whole band is used, as in the thesis. (An earlier
//!   rule took the first local minimum followed by a rise; when the lip
//!   box held only the upper vermilion, the band's top bin was that
//!   minimum and the chin landed on the lower lip: colour rule 8.37 mm,
//!   3 of 10 synthetic faces ~25 mm off.) The score is
//!   `s = α p + β y` with `p = n · v` and `y` the depth rescaled to `[0, 1]`
//!   over the candidates, so that α and β weigh comparable terms (in raw
//!   unit-height coordinates the depth spans a few hundredths and `p`
//!   would decide alone). See [`ExpertParams::chin_normal`] for `v`.
//! - *Chin on Surrey faces.* The Surrey model's (and menpo3d james's)
//!   "pogonion" is ibug point 9, the lowest point of the chin (menton /
//!   gnathion): on the re-scans it lies on the chin's underside, 43 mm
//!   below the mouth corners, 46 mm behind the nose tip and about 5 mm
//!   above the mask's lower edge, below the chin band. The defaults target
//!   the anatomical pogonion (the most anterior chin point; 33.3 mm from
//!   ibug 9 on average). A downward normal alone targets ibug 9:
//!   `chin_alpha = 1, chin_beta = 0, chin_below = 0.3` gives 6.25 mm on
//!   the Surrey re-scans (9 of 10 within 10 mm) but 39.6 mm on the
//!   synthetic faces, whose pogonion is the anterior one. On Surrey faces
//!   whose mentolabial sulcus is not found, the lower lip's underside
//!   (also facing down) wins, about 30 mm above ibug 9;
//!   [`ExpertParams::chin_gamma`] adds a lowness term that favours the
//!   chin's underside: with `chin_gamma = 0.5` the Surrey test faces went
//!   from 4.66 mm (88.7 % within 10 mm) to 2.84 mm (100 %), with the
//!   refining classifier of `[train] refine` after it.
//! - *Neck.* The thesis's faces have necks; ours may not (Surrey model faces
//!   stop at the chin). The neck landmarks are searched only when at least
//!   [`ExpertParams::neck_min_vertices`] vertices below the chin, within
//!   `nasion_half_width` of its x, lie more than
//!   [`ExpertParams::neck_below_chin`] behind it with a forward-facing
//!   normal (`n_y` >= 0.7): the front of a throat. Under a mask's chin the
//!   surface that far back faces down, and the jaw line beside it is
//!   outside the strip. Otherwise they are
//!   reported missing. The neck sides are split at the nose tip's x (the
//!   thesis splits at x = 0, which assumes a centred face).
//! - *Rotation-invariant nose tip.* HKS at step
//!   [`ExpertParams::rotation_step`] (1-based, thesis 50 of 100; scaled to
//!   the computed number of steps), the coolest
//!   [`ExpertParams::rotation_coolest`] of the vertices as candidates, the
//!   largest first-step HKS among them.
//! - *HKS steps.* The rules read only the steps [`hks_steps_used`] returns
//!   (the first; with the rotation-invariant nose tip also its step), so a
//!   pipeline may keep only those; the others may be NaN.
//!
//! A rule that cannot apply (no HKS, no neck, an empty search region)
//! leaves its landmark out and says why in [`ExpertResult::missing`];
//! later rules that need it use a documented substitute or are left out
//! too.

use crate::error::{Error, Result};
use crate::geometry::features::VertexFeatures;
use crate::geometry::spatial::SurfaceScan;
use crate::landmarks::{LandmarkName, Landmarks};
use crate::mesh::Mesh;

mod ctx;
mod mouth;
mod params;
mod profile;

use ctx::{rank_desc, Ctx, MouthBox};
use mouth::mouth;
pub use params::{ExpertParams, MouthRule, NasionRule, NoseTipRule, SlitRule};
use profile::{
    nasion_hks, nasion_profile, nose_tip, pogonion, rotation_step_index, subnasal_curvature,
};

/// What [`expert_landmarks`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct ExpertResult {
    /// The landmarks found, in mm.
    pub landmarks: Landmarks,
    /// The rule that found (or tried to find) the mouth corners.
    pub mouth: MouthRule,
    /// Landmarks left out, each with the reason.
    pub missing: Vec<(LandmarkName, String)>,
}

/// Least y component of a throat vertex's normal (the neck test).
const THROAT_NORMAL_Y: f64 = 0.7;

/// `false` for the vertices within `margin` (mm, shortest paths along
/// edges) of a boundary vertex (multi-source Dijkstra, cut at `margin`).
fn interior_mask(
    mesh: &Mesh,
    boundary: &[bool],
    adj: &crate::mesh::Adjacency,
    margin: f64,
) -> Vec<bool> {
    use std::collections::BinaryHeap;
    #[derive(PartialEq)]
    struct Item(f64, usize);
    impl Eq for Item {}
    impl PartialOrd for Item {
        fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
            Some(self.cmp(o))
        }
    }
    impl Ord for Item {
        fn cmp(&self, o: &Self) -> std::cmp::Ordering {
            o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
        }
    }
    let n = boundary.len();
    let mut d = vec![f64::INFINITY; n];
    let mut heap = BinaryHeap::new();
    for v in (0..n).filter(|&v| boundary[v]) {
        d[v] = 0.0;
        heap.push(Item(0.0, v));
    }
    while let Some(Item(dv, v)) = heap.pop() {
        if dv > d[v] {
            continue;
        }
        for &w in adj.neighbours(v) {
            let w = w as usize;
            let nd = dv + crate::mesh::dist(mesh.positions[v], mesh.positions[w]);
            if nd < d[w] && nd <= margin {
                d[w] = nd;
                heap.push(Item(nd, w));
            }
        }
    }
    d.into_iter().map(|x| x > margin).collect()
}

/// The 10 expert landmarks of `mesh` (see the module documentation).
///
/// `features` must be [`crate::geometry::features::compute_features`] of
/// `mesh` (HKS may be absent: the HKS rules then report their landmarks
/// missing); `mm_per_unit` is the face's height in mm
/// ([`crate::geometry::normalise::unit_height_scale`]). Fails on an invalid
/// mesh, features of another mesh, a non-positive scale, invalid
/// parameters, or the rotation-invariant nose tip without HKS.
pub fn expert_landmarks(
    mesh: &Mesh,
    features: &VertexFeatures,
    mm_per_unit: f64,
    params: &ExpertParams,
) -> Result<ExpertResult> {
    const CTX: &str = "expert landmarks";
    params
        .validate()
        .map_err(|e| Error::setting(CTX, e.into_message()))?;
    mesh.validate(CTX)?;
    if !(mm_per_unit.is_finite() && mm_per_unit > 0.0) {
        return Err(Error::input(
            CTX,
            format!(
                "mm_per_unit must be the face's positive height in mm, not {mm_per_unit}; \
                 compute it with geometry::normalise::unit_height_scale"
            ),
        ));
    }
    let n = mesh.n_vertices();
    let f = features;
    let lens = [
        f.normals.len(),
        f.gaussian.len(),
        f.shape_index.len(),
        f.boundary.len(),
    ];
    let hks_ok = f
        .hks
        .as_ref()
        .is_none_or(|h| !h.times.is_empty() && h.values.len() == n * h.steps.len());
    let hsv_ok = f.hsv.as_ref().is_none_or(|c| c.len() == n);
    if lens.iter().any(|&l| l != n) || !hks_ok || !hsv_ok {
        return Err(Error::input(
            CTX,
            format!(
                "the features do not belong to this mesh of {n} vertices (normals {}, \
                 curvatures {}, boundary {}); compute them with compute_features on the same mesh",
                lens[0], lens[1], lens[3]
            ),
        ));
    }
    if params.nose_tip == NoseTipRule::RotationInvariant && f.hks.is_none() {
        return Err(Error::setting(
            CTX,
            "the rotation-invariant nose tip needs heat-kernel signatures, but the features \
             have none; set features.hks.eigenpairs above 1 or landmarks.expert.nose_tip = \"closest\"",
        ));
    }
    let (lo, hi) = mesh
        .bounds()
        .ok_or_else(|| Error::input(CTX, "the mesh has no vertices"))?;
    let adj = mesh.adjacency();
    let interior = interior_mask(
        mesh,
        &f.boundary,
        &adj,
        params.hks_boundary_margin * mm_per_unit,
    );
    let ctx = Ctx {
        mesh,
        f,
        h: mm_per_unit,
        p: params,
        q: mesh
            .positions
            .iter()
            .map(|p| p.map(|c| c / mm_per_unit))
            .collect(),
        interior,
        adj,
        index: SurfaceScan::new(mesh),
        lo: lo.map(|c| c / mm_per_unit),
        hi: hi.map(|c| c / mm_per_unit),
    };
    Ok(run(&ctx))
}

fn run(c: &Ctx) -> ExpertResult {
    use LandmarkName::*;
    let p = c.p;
    let mut lm = Landmarks::new();
    let mut missing: Vec<(LandmarkName, String)> = Vec::new();

    // 1. Pronasal.
    let tip = match nose_tip(c) {
        Ok(t) => t,
        Err(m) => {
            // Without the nose tip no other rule has an anchor.
            let missing = LandmarkName::ALL[..10]
                .iter()
                .map(|&n| (n, format!("no nose tip: {m}")))
                .collect();
            return ExpertResult {
                landmarks: lm,
                mouth: MouthRule::Geometric,
                missing,
            };
        }
    };
    lm.insert(Pronasal, tip);
    let t = c.unit(tip);

    // 2. Nasion.
    let nasion = match p.nasion {
        NasionRule::Profile => nasion_profile(c, t),
        NasionRule::Hks => nasion_hks(c, t),
    };
    let nasion = keep(&mut lm, &mut missing, Nasion, nasion);

    // 3. Forehead top: the highest vertices near the estimated x.
    let forehead = forehead_top(c, t, nasion);
    let forehead = keep(&mut lm, &mut missing, ForeheadTop, forehead);

    // 4. Subnasal: the smallest Gaussian curvatures below the tip.
    let sub = subnasal_curvature(c, t);
    let sub = keep(&mut lm, &mut missing, Subnasal, sub);

    // 5. Cheilions.
    let sz = sub.map_or(t[2], |v| c.unit(v)[2]);
    let (mouth, mbox, corners) = mouth(c, t, sz);
    let (cr, cl) = match corners {
        Ok((r, l)) => (Ok(r), Ok(l)),
        Err(m) => (Err(m.clone()), Err(m)),
    };
    let cr = keep(&mut lm, &mut missing, CheilionRight, cr);
    let cl = keep(&mut lm, &mut missing, CheilionLeft, cl);

    // 7. Pogonion (before the neck sides: the neck test needs the chin).
    let mut xs = vec![t[0]];
    xs.extend(nasion.map(|v| c.unit(v)[0]));
    xs.extend(forehead.map(|v| c.unit(v)[0]));
    xs.extend(cr.map(|v| c.unit(v)[0]));
    xs.extend(cl.map(|v| c.unit(v)[0]));
    let cx = xs.iter().sum::<f64>() / xs.len() as f64;
    let chin = match &mbox {
        None => Err("no mouth box to search below (the mouth was not found)".to_string()),
        Some(b) => pogonion(c, b, cx),
    };
    let chin = keep(&mut lm, &mut missing, Pogonion, chin);

    // Neck test.
    let neck = neck_test(c, mbox.as_ref(), chin);

    // 6. Cervical right and left: the largest first-step HKS below the lips.
    for (name, side) in [(CervicalRight, 1.0), (CervicalLeft, -1.0)] {
        let r = match (&neck, c.f.hks.is_some()) {
            (Err(m), _) => Err(m.clone()),
            (_, false) => Err("no heat-kernel signatures were computed".into()),
            (Ok((b, _)), true) => {
                let cands =
                    c.select(|i, q| c.interior[i] && q[2] < b.z[0] && side * (q[0] - t[0]) > 0.0);
                let r = rank_desc(&cands, 1, |i| c.hks0(i).unwrap_or(f64::NAN));
                match r.first() {
                    Some(&v) => Ok(c.mesh.positions[v]),
                    None => Err("no interior vertex below the mouth on this side".into()),
                }
            }
        };
        keep(&mut lm, &mut missing, name, r);
    }

    // 8. Cervical centre: the lowest vertices below and behind the chin.
    let cc = cervical_centre(c, &neck, chin, &xs);
    keep(&mut lm, &mut missing, CervicalCenter, cc);
    missing.sort_by_key(|(n, _)| *n);
    ExpertResult {
        landmarks: lm,
        mouth,
        missing,
    }
}

/// The top of the forehead: the highest vertices above the nasion near
/// the x between it and the nose tip `t` (unit-height frame).
fn forehead_top(c: &Ctx, t: [f64; 3], nasion: Option<[f64; 3]>) -> Result<[f64; 3], String> {
    let p = c.p;
    let fx = match nasion {
        Some(nz) => 0.5 * (t[0] + c.unit(nz)[0]),
        None => t[0],
    };
    let floor = nasion.map_or(t[2], |nz| c.unit(nz)[2]);
    let cands = c.select(|_, q| q[2] > floor && (q[0] - fx).abs() <= p.forehead_half_width);
    let r = rank_desc(&cands, p.forehead_vertices, |i| c.q[i][2]);
    if r.is_empty() {
        Err(format!(
            "no vertex above the nasion within {} in x of {fx:.3}",
            p.forehead_half_width
        ))
    } else {
        Ok(c.snap_mean(&r[..r.len().min(p.forehead_vertices)]))
    }
}

/// Whether the scan has a neck below the chin `chin` (enough
/// forward-facing vertices below and behind it near the midline): the
/// mouth's box and the chin's height, or why not.
fn neck_test(
    c: &Ctx,
    mbox: Option<&MouthBox>,
    chin: Option<[f64; 3]>,
) -> Result<(MouthBox, f64), String> {
    let p = c.p;
    match (mbox, chin) {
        (None, _) | (_, None) => Err("no chin or mouth box to search below".into()),
        (Some(b), Some(ch)) => {
            let cz = c.unit(ch)[2];
            let [chx, cy, _] = c.unit(ch);
            let below = c
                .select(|i, q| {
                    q[2] < cz
                        && q[1] < cy - p.neck_below_chin
                        && (q[0] - chx).abs() <= p.nasion_half_width
                        && c.f.normals[i][1] >= THROAT_NORMAL_Y
                })
                .len();
            if below < p.neck_min_vertices {
                Err(format!(
                    "no neck: {below} forward-facing vertices lie below the chin and more than {} \
                     behind it near the midline, fewer than {}",
                    p.neck_below_chin, p.neck_min_vertices
                ))
            } else {
                Ok((*b, cz))
            }
        }
    }
}

/// The cervical centre: the lowest vertices below and behind the chin,
/// near the mean x of the midline landmarks found (`xs`) and the chin's.
fn cervical_centre(
    c: &Ctx,
    neck: &Result<(MouthBox, f64), String>,
    chin: Option<[f64; 3]>,
    xs: &[f64],
) -> Result<[f64; 3], String> {
    let p = c.p;
    match (neck, chin) {
        (Ok(_), Some(ch)) => {
            let chq = c.unit(ch);
            let mut xs = xs.to_vec();
            xs.push(chq[0]);
            let nx = xs.iter().sum::<f64>() / xs.len() as f64;
            let cands = c.select(|_, q| {
                q[2] < chq[2] && q[1] < chq[1] && (q[0] - nx).abs() <= p.neck_half_width
            });
            let r = rank_desc(&cands, p.neck_vertices, |i| -c.q[i][2]);
            if r.is_empty() {
                Err(format!(
                    "no vertex below and behind the chin within {} in x of {nx:.3}",
                    p.neck_half_width
                ))
            } else {
                Ok(c.snap_mean(&r[..r.len().min(p.neck_vertices)]))
            }
        }
        (Err(m), _) => Err(m.clone()),
        (_, None) => Err("no chin".into()),
    }
}

/// Stores a found landmark or records why it is missing.
fn keep(
    lm: &mut Landmarks,
    missing: &mut Vec<(LandmarkName, String)>,
    name: LandmarkName,
    r: std::result::Result<[f64; 3], String>,
) -> Option<[f64; 3]> {
    match r {
        Ok(p) if p.iter().all(|c| c.is_finite()) => {
            lm.insert(name, p);
            Some(p)
        }
        Ok(_) => {
            missing.push((name, "the rule gave a non-finite point".into()));
            None
        }
        Err(m) => {
            missing.push((name, m));
            None
        }
    }
}

/// The HKS step indices (0-based, of `steps` computed) that the rules
/// with `params` read: the first step (HKS nasion, neck sides) and, with
/// the rotation-invariant nose tip, step [`ExpertParams::rotation_step`]
/// scaled to `steps`. The rules read no other step, so the others may be
/// dropped (or NaN). Empty when `steps` is 0.
pub fn hks_steps_used(params: &ExpertParams, steps: usize) -> Vec<usize> {
    if steps == 0 {
        return Vec::new();
    }
    let mut v = vec![0];
    if params.nose_tip == NoseTipRule::RotationInvariant {
        let s = rotation_step_index(params, steps);
        if s != 0 {
            v.push(s);
        }
    }
    v
}

/// Gross errors in a landmark set (empty when none): right and left
/// swapped (the subject's right has the larger x), the midline order from
/// top to bottom (forehead top, nasion, nose tip, subnasal, chin in z), the
/// nose tip not between the eyes' and the mouth corners' sides in x, and
/// the mouth corners above the subnasal. Only the landmarks present are
/// checked.
pub fn sanity(l: &Landmarks) -> Vec<String> {
    use LandmarkName::*;
    let mut out = Vec::new();
    let pairs = [
        (CheilionRight, CheilionLeft),
        (CervicalRight, CervicalLeft),
        (ExocanthionRight, ExocanthionLeft),
        (EndocanthionRight, EndocanthionLeft),
        (ExocanthionRight, EndocanthionRight),
        (EndocanthionLeft, ExocanthionLeft),
        (AlareRight, AlareLeft),
    ];
    for (r, lf) in pairs {
        if let (Some(a), Some(b)) = (l.get(r), l.get(lf)) {
            if a[0] <= b[0] {
                out.push(format!(
                    "{r} (x {:.1}) is not right of {lf} (x {:.1}): the subject's right has the larger x; \
                     are right and left swapped or the frame mirrored?",
                    a[0], b[0]
                ));
            }
        }
    }
    let order = [
        ForeheadTop,
        Nasion,
        Pronasal,
        Subnasal,
        Pogonion,
        CervicalCenter,
    ];
    let present: Vec<(LandmarkName, [f64; 3])> = order
        .iter()
        .filter_map(|&n| l.get(n).map(|p| (n, p)))
        .collect();
    for w in present.windows(2) {
        let ((a, pa), (b, pb)) = (w[0], w[1]);
        if pa[2] <= pb[2] {
            out.push(format!(
                "{a} (z {:.1}) should be above {b} (z {:.1}); is the face upside down?",
                pa[2], pb[2]
            ));
        }
    }
    if let Some(tip) = l.get(Pronasal) {
        for (r, lf) in [
            (ExocanthionRight, ExocanthionLeft),
            (EndocanthionRight, EndocanthionLeft),
            (CheilionRight, CheilionLeft),
        ] {
            if let (Some(a), Some(b)) = (l.get(r), l.get(lf)) {
                if !(tip[0] < a[0] && tip[0] > b[0]) {
                    out.push(format!(
                        "the nose tip (x {:.1}) is not between {r} and {lf} (x {:.1} and {:.1})",
                        tip[0], a[0], b[0]
                    ));
                }
            }
        }
    }
    if let Some(s) = l.get(Subnasal) {
        for n in [CheilionRight, CheilionLeft] {
            if let Some(m) = l.get(n) {
                if m[2] >= s[2] {
                    out.push(format!(
                        "{n} (z {:.1}) should be below the subnasal (z {:.1})",
                        m[2], s[2]
                    ));
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn differences_name_the_changed_keys_but_not_the_detection_only_ones() {
        let a = ExpertParams::default();
        assert!(a.differences(&a).is_empty());
        let b = ExpertParams {
            tip_vertices: 15,
            mouth_below: [0.03, 0.25],
            frame_check: false,
            pose: false,
            pose_margin: 2.0,
            ..a
        };
        let d = a.differences(&b);
        let keys: Vec<&str> = d.iter().map(|x| x.0.as_str()).collect();
        assert_eq!(keys, vec!["mouth_below", "tip_vertices"], "{d:?}");
        assert_eq!(d[1], ("tip_vertices".into(), "20".into(), "15".into()));
    }
}
