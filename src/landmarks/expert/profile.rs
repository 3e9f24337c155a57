//! The rules on the midline: the nose tip (z-max or the rotation-invariant
//! HKS rule), the nasion (profile valley or HKS), the subnasal, the
//! mentolabial sulcus and the chin.

use super::ctx::{rank_desc, Ctx, MouthBox};
use super::params::{ExpertParams, NoseTipRule};

/// Step `rotation_step` of 100, scaled to `steps` computed, 0-based.
pub(super) fn rotation_step_index(params: &ExpertParams, steps: usize) -> usize {
    ((params.rotation_step as f64 / 100.0 * steps as f64).round() as usize).clamp(1, steps) - 1
}

/// Thesis rule 2: the smallest first-step HKS above the tip.
pub(super) fn nasion_hks(c: &Ctx, t: [f64; 3]) -> std::result::Result<[f64; 3], String> {
    let p = c.p;
    if c.f.hks.is_none() {
        return Err(
            "no heat-kernel signatures were computed (features.hks.eigenpairs = 0)".to_string(),
        );
    }
    let cands = c.select(|i, q| {
        c.interior[i]
            && q[2] > t[2]
            && q[2] <= t[2] + p.nasion_above
            && (q[0] - t[0]).abs() <= p.nasion_half_width
    });
    let r = rank_desc(&cands, p.nasion_vertices, |i| {
        -c.hks0(i).unwrap_or(f64::NAN)
    });
    if r.is_empty() {
        Err(format!(
            "no interior vertex within {} in x of the nose tip and up to {} above it",
            p.nasion_half_width, p.nasion_above
        ))
    } else {
        Ok(c.snap_mean(&r[..r.len().min(p.nasion_vertices)]))
    }
}

/// Height bin of the midline profiles (unit-height frame).
const PROFILE_BIN: f64 = 0.005;

/// The midline profile of `strip`: per height bin of [`PROFILE_BIN`] from
/// `z0` (upward when `up`), the vertex with the largest y (the surface
/// seen from the front), `None` for an empty bin.
fn profile(c: &Ctx, strip: &[usize], z0: f64, up: bool, len: f64) -> Vec<Option<usize>> {
    let nb = (len / PROFILE_BIN).ceil() as usize;
    let mut prof: Vec<Option<usize>> = vec![None; nb];
    for &i in strip {
        let d = if up { c.q[i][2] - z0 } else { z0 - c.q[i][2] };
        if !(d >= 0.0) {
            continue;
        }
        let b = (d / PROFILE_BIN) as usize;
        if b >= nb {
            continue;
        }
        let better = match prof[b] {
            None => true,
            Some(j) => c.q[i][1] > c.q[j][1] || (c.q[i][1] == c.q[j][1] && i < j),
        };
        if better {
            prof[b] = Some(i);
        }
    }
    prof
}

/// The subnasal by the thesis's curvature rule: the smallest Gaussian
/// curvatures in a narrow strip below the tip, averaged and snapped.
pub(super) fn subnasal_curvature(c: &Ctx, t: [f64; 3]) -> std::result::Result<[f64; 3], String> {
    let p = c.p;
    let cands = c.select(|_, q| {
        q[2] < t[2]
            && q[2] >= t[2] - p.subnasal_below
            && (q[0] - t[0]).abs() <= p.subnasal_half_width
    });
    let r = rank_desc(&cands, p.subnasal_vertices, |i| -c.f.gaussian[i]);
    if r.is_empty() {
        Err(format!(
            "no vertex within {} in x of the nose tip and up to {} below it",
            p.subnasal_half_width, p.subnasal_below
        ))
    } else {
        Ok(c.snap_mean(&r[..r.len().min(p.subnasal_vertices)]))
    }
}

/// The nasion as the deepest point of the midline profile above the nose
/// tip: the bin whose valley, the smaller of the profile's rises above and
/// below it, is deepest.
pub(super) fn nasion_profile(c: &Ctx, t: [f64; 3]) -> std::result::Result<[f64; 3], String> {
    let p = c.p;
    let strip = c.select(|i, q| {
        !c.f.boundary[i] && q[2] > t[2] && (q[0] - t[0]).abs() <= p.profile_half_width
    });
    let prof = profile(c, &strip, t[2], true, p.profile_above);
    deepest_valley(c, &prof).ok_or_else(|| {
        format!(
            "the midline profile within {} in x of the nose tip and up to {} above it has no \
             valley",
            p.profile_half_width, p.profile_above
        )
    })
}

/// The deepest valley of a profile: the bin whose smaller rise (the
/// profile's highest y on either side of it) is largest, averaged with its
/// neighbour bins and snapped; `None` without a valley.
fn deepest_valley(c: &Ctx, prof: &[Option<usize>]) -> Option<[f64; 3]> {
    let ys: Vec<(usize, f64)> = prof
        .iter()
        .enumerate()
        .filter_map(|(k, v)| v.map(|i| (k, c.q[i][1])))
        .collect();
    let k = deepest_dip(&ys, |d| d > 0.0)?;
    let verts: Vec<usize> = ys[k - 1..=k + 1]
        .iter()
        .filter_map(|&(b, _)| prof[b])
        .collect();
    Some(c.snap_mean(&verts))
}

/// The position in `ys` (profile bins and their y, in order) of the
/// deepest dip: the bin whose depth, the smaller of the profile's highest
/// y before it and after it minus its own, is largest among those `accept`
/// takes (the first of equally deep ones); never the first or last bin.
fn deepest_dip(ys: &[(usize, f64)], accept: impl Fn(f64) -> bool) -> Option<usize> {
    let highest = |s: &[(usize, f64)]| s.iter().map(|a| a.1).fold(f64::NEG_INFINITY, f64::max);
    let mut best: Option<(f64, usize)> = None;
    for k in 1..ys.len().saturating_sub(1) {
        let depth = (highest(&ys[..k]) - ys[k].1).min(highest(&ys[k + 1..]) - ys[k].1);
        if accept(depth) && best.is_none_or(|(d, _)| depth > d) {
            best = Some((depth, k));
        }
    }
    best.map(|(_, k)| k)
}

pub(super) fn nose_tip(c: &Ctx) -> std::result::Result<[f64; 3], String> {
    let p = c.p;
    let all: Vec<usize> = (0..c.q.len()).collect();
    match p.nose_tip {
        NoseTipRule::Closest => {
            let r = rank_desc(&all, p.tip_vertices, |i| c.q[i][1]);
            if r.is_empty() {
                return Err("no finite vertex".into());
            }
            Ok(c.snap_mean(&r[..r.len().min(p.tip_vertices)]))
        }
        NoseTipRule::RotationInvariant => {
            let h = c.f.hks.as_ref().ok_or("no heat-kernel signatures")?;
            let steps = h.times.len();
            // Step `rotation_step` of 100, scaled to the computed steps.
            let s = rotation_step_index(p, steps);
            let inner: Vec<usize> = all.iter().copied().filter(|&i| c.interior[i]).collect();
            let k = (p.rotation_coolest * c.q.len() as f64).ceil() as usize;
            let cool = rank_desc(&inner, k, |i| -h.value(i, s));
            let best = rank_desc(&cool, 1, |i| h.value(i, 0));
            best.first()
                .map(|&v| c.mesh.positions[v])
                .ok_or_else(|| "no interior vertex with a finite HKS".into())
        }
    }
}

pub(super) fn pogonion(c: &Ctx, b: &MouthBox, cx: f64) -> std::result::Result<[f64; 3], String> {
    let p = c.p;
    let mid_y = 0.5 * (c.lo[1] + c.hi[1]);
    let cands = c.select(|_, q| {
        q[2] < b.z[0]
            && q[2] >= b.z[0] - p.chin_below
            && (q[0] - cx).abs() <= p.chin_half_width
            && q[1] >= mid_y
    });
    if cands.is_empty() {
        return Err(format!(
            "no vertex in the front half within {} in x of {cx:.3} and {} below the mouth",
            p.chin_half_width, p.chin_below
        ));
    }
    let top = b.z[0];
    let cands = match sulcus(c, &cands, top) {
        Some(z) => cands.into_iter().filter(|&i| c.q[i][2] < z).collect(),
        None => cands,
    };
    // The candidates' range along an axis: (low, high, span > 0).
    let range = |ax: usize| {
        let (lo, hi) = cands
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |a, &i| {
                (a.0.min(c.q[i][ax]), a.1.max(c.q[i][ax]))
            });
        (lo, hi, (hi - lo).max(f64::MIN_POSITIVE))
    };
    let (ylo, _, span) = range(1);
    let (_, zhi, zspan) = range(2);
    let r = rank_desc(&cands, p.chin_vertices, |i| {
        let pn = crate::mesh::dot(c.f.normals[i], p.chin_normal);
        p.chin_alpha * pn
            + p.chin_beta * (c.q[i][1] - ylo) / span
            + p.chin_gamma * (zhi - c.q[i][2]) / zspan
    });
    Ok(c.snap_mean(&r[..r.len().min(p.chin_vertices)]))
}

/// The height of the mentolabial sulcus on the profile of `strip` below
/// `top` (see the module documentation), or `None`.
fn sulcus(c: &Ctx, strip: &[usize], top: f64) -> Option<f64> {
    const BIN: f64 = 0.01;
    let nb = (c.p.chin_below / BIN).ceil() as usize + 1;
    let mut prof = vec![f64::NEG_INFINITY; nb];
    for &i in strip {
        let b = (((top - c.q[i][2]) / BIN) as usize).min(nb - 1);
        prof[b] = prof[b].max(c.q[i][1]);
    }
    let bins: Vec<(usize, f64)> = prof
        .iter()
        .copied()
        .enumerate()
        .filter(|(_, y)| y.is_finite())
        .collect();
    // The deepest valley of the profile: the smaller of its rises above
    // (the lower lip) and below (the chin).
    let k = deepest_dip(&bins, |d| d >= c.p.chin_rise)?;
    Some(top - bins[k].0 as f64 * BIN)
}
