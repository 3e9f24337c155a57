//! A procedural, parametric face in the canonical frame.
//!
//! The face is a surface over two *canonical coordinates* `(s, t)`:
//!
//! - `s` is the azimuth around the vertical axis, in radians, from
//!   `-S_MAX` to `+S_MAX` (110°); `s = 0` looks straight at the viewer
//!   (+y) and positive `s` turns toward +x, which in the canonical frame
//!   (`x = y × z`, see [`crate::frame`]) is the **subject's right**;
//! - `t` runs from 0 (the lower edge of the neck) to 1 (the top edge of the
//!   forehead).
//!
//! Every anatomical feature is laid out at fixed `(s, t)`, the same for all
//! identities, so [`position`]`(identity, s, t)` is always the same
//! anatomical point: varying the identity moves and reshapes the features in
//! 3D but never slides them over the parametrisation. That is what makes the
//! dense ground truth of [`crate::synth`] possible.
//!
//! # Construction
//!
//! 1. *Height.* The linear height `v = V_TOP · t` is mapped to the height `z`
//!    by a profile that slows down across a band around the jaw line (lower
//!    at the chin, rising toward the jaw angles): there the surface turns
//!    from the chin under the jaw to the throat, so it moves a lot in radius
//!    and little in height. Below the band `z = v`; above it `z = v - 12.8`,
//!    so the forehead top edge is at `z = 220` mm on the mean face.
//! 2. *Radius.* Around the vertical axis through the origin the surface is
//!    a radial field: a neck (an off-centre circle, 115 mm wide) blends
//!    across the jaw band into the head, an ellipse per height whose
//!    half-width and frontal half-depth follow smooth height profiles
//!    (about 145 mm wide at the temples), plus a forward bulge of the
//!    dental arch around the mouth.
//! 3. *Features* add radial relief, each a compactly supported smooth bump
//!    (mostly `(1 - ρ²)³`) in the local layout coordinates
//!    `u = ARC_MM · s` (mm of arc) and `z`: brow ridge, nasion dip, eye
//!    sockets (concave) holding the convex globe under the lids and, inside
//!    the almond-shaped palpebral fissure, the exposed eyeball (a groove
//!    along the lid margin, a deliberate crease, and the cornea's bulge);
//!    cheek bones; the nose (a rounded dorsum ridge following a projection
//!    profile, the tip lobule, alae, alar-facial grooves, two nostril pits
//!    at its base, a subnasal dip); the lips (upper and lower vermilion,
//!    whose mid-lines bend down to the mouth corners, a crease along the
//!    mouth line, pits at the corners); the labiomental fold and the chin.
//! 4. *Identity.* An [`Identity`] scales the feature amplitudes (nose
//!    projection, width and length, lips, brow, chin, cheeks, eye depth),
//!    remaps heights by a smooth monotone sine series, scales width, depth
//!    and height anisotropically (±8 %) about the face centre and adds a
//!    low-order polynomial warp. All of these are smooth maps of the whole
//!    surface, applied after the features, so features stay attached to
//!    their `(s, t)`.
//!
//! The surface is C1 everywhere except at the lid margins (a deliberate
//! crease). Colours ([`color`]) are skin-coloured, with red lips (hue
//! below 0.03 or above 0.9 in HSV, while skin hue stays between 0.03 and
//! 0.12, the thesis's lip rule), brows, eyes (sclera, iris, pupil) and
//! darker nostrils.
//!
//! The landmark layout ([`landmark_st`]):
//!
//! | landmark | u (mm) | z (mm) | s (rad) | t |
//! |---|---|---|---|---|
//! | forehead_top | 0 | 218 | 0 | 0.9914 |
//! | nasion | 0 | 154 | 0 | 0.7165 |
//! | pronasal | 0 | 118.5 | 0 | 0.5640 |
//! | subnasal | 0 | 97.5 | 0 | 0.4738 |
//! | cheilion_right / left | ±25 | 80 | ±0.2778 | 0.3986 |
//! | pogonion | 0 | 47 | 0 | 0.2569 |
//! | cervical_right / left | ±81 | 10 | ±0.9 | 0.0430 |
//! | cervical_center | 0 | 6 | 0 | 0.0258 |
//! | exocanthion_right / left | ±44.96 | 153.51 | ±0.4996 | 0.7144 |
//! | endocanthion_right / left | ±16.04 | 151.49 | ±0.1782 | 0.7057 |
//! | alare_right / left | ±19 | 102.5 | ±0.2111 | 0.4953 |
//!
//! (`z` here is the height on the mean face before the identity's warps.)

use crate::anatomy::{LandmarkName, Landmarks};
use crate::mesh::{self, Mesh};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{FRAC_PI_2, PI};

/// Half-range of the azimuth `s`, in radians (110°).
pub const S_MAX: f64 = 110.0 * PI / 180.0;
/// Millimetres of facial arc per radian of `s`: features are laid out in
/// `u = ARC_MM · s`.
pub const ARC_MM: f64 = 90.0;

/// Linear height at `t = 1`, before the slow-down across the jaw band.
const V_TOP: f64 = 232.8;
/// Centre of the jaw band (in `v`) at the front and its rise toward the sides.
const JAW_FRONT: f64 = 31.0;
const JAW_RISE: f64 = 52.0;
/// Half-width of the jaw band (in `v`) and how much it slows the height.
const JAW_HALF: f64 = 15.0;
const JAW_SLOW: f64 = 0.8;
/// The height lost across the whole band: `JAW_SLOW · JAW_HALF · ∫(1-u²)²`.
const JAW_DROP: f64 = JAW_SLOW * JAW_HALF * 16.0 / 15.0;
/// Height (mm) of the forehead top edge (`t = 1`) on the mean face.
pub const Z_TOP: f64 = V_TOP - JAW_DROP;
/// Centre height of the identity's scale and warp.
const Z_CENTRE: f64 = 110.0;
/// Length unit of the identity's polynomial warp.
const WARP_LEN: f64 = 100.0;

/// Half-width of the head (mm) against height.
const A_KNOTS: [(f64, f64); 9] = [
    (0.0, 55.0),
    (30.0, 56.0),
    (55.0, 59.0),
    (85.0, 63.0),
    (115.0, 69.0),
    (140.0, 72.0),
    (165.0, 72.0),
    (195.0, 70.0),
    (220.0, 67.0),
];
/// Frontal half-depth of the head (mm) against height.
const B_KNOTS: [(f64, f64); 10] = [
    (0.0, 84.0),
    (35.0, 87.0),
    (60.0, 89.0),
    (90.0, 91.0),
    (120.0, 92.0),
    (150.0, 93.0),
    (168.0, 94.0),
    (190.0, 91.0),
    (208.0, 87.0),
    (222.0, 81.0),
];
/// Projection (mm) of the nasal dorsum against height.
const NOSE_KNOTS: [(f64, f64); 11] = [
    (97.0, 0.0),
    (99.0, 1.5),
    (103.0, 5.0),
    (110.0, 11.5),
    (118.5, 15.0),
    (127.0, 11.5),
    (135.0, 7.5),
    (145.0, 4.0),
    (152.0, 1.5),
    (154.0, 0.8),
    (158.0, 0.0),
];
/// Half-width (mm) of the nasal dorsum against height.
const NOSE_WIDTH_KNOTS: [(f64, f64); 6] = [
    (100.0, 15.0),
    (108.0, 17.0),
    (118.5, 17.0),
    (130.0, 12.0),
    (145.0, 9.5),
    (156.0, 9.0),
];

/// The nostril centres, u and z.
const NOSTRIL_U: f64 = 6.0;
const NOSTRIL_Z: f64 = 100.5;
/// The alar-facial groove (alare landmark), u and z.
const ALARE_U: f64 = 19.0;
const ALARE_Z: f64 = 102.5;

/// Eye centre (u, z), half-length and half-height of the palpebral
/// fissure, and canthal tilt (the outer corner is higher).
const EYE_U: f64 = 30.5;
const EYE_Z: f64 = 152.5;
const EYE_HALF_LEN: f64 = 14.5;
const EYE_HALF_HEIGHT: f64 = 6.5;
const EYE_TILT: f64 = 4.0 * PI / 180.0;

/// Half-width of the mouth (the corners' |u|) and the mouth line's height.
const MOUTH_HALF: f64 = 25.0;
const MOUTH_Z: f64 = 80.0;

/// The parameters that make one synthetic person.
///
/// Multipliers are 1 and offsets 0 on [`Identity::mean`].
#[derive(Debug, Clone, PartialEq)]
pub struct Identity {
    /// Scale of width (x), depth (y) and height (z) about the face centre.
    pub scale: [f64; 3],
    /// Coefficients of the low-order warp, in units of 100 mm: x gains
    /// `w0·x·q + w1·x·q²`, y gains `w2·p² + w3·q² + w4·q` and z gains
    /// `w5·p² + w6·p`, where `p = x / 100`, `q = (z - 110) / 100`.
    pub warp: [f64; 7],
    /// Coefficients (mm) of the vertical remapping
    /// `z + Σ c_k sin(k π z / Z_TOP)`, k = 1, 2, 3 (monotone, as needed,
    /// while `Σ k |c_k| π / Z_TOP` plus the nose-length term stays below 1,
    /// as it does for every identity [`Identity::random`] draws).
    pub vertical: [f64; 3],
    /// Vertical shift (mm) of the nose tip region against nasion and mouth.
    pub nose_length: f64,
    /// Multiplier of the nose's projection (dorsum and tip).
    pub nose_projection: f64,
    /// Multiplier of the alae's bulk.
    pub nose_width: f64,
    /// Multiplier of the upper lip's thickness.
    pub lip_upper: f64,
    /// Multiplier of the lower lip's thickness.
    pub lip_lower: f64,
    /// Multiplier of the brow ridge.
    pub brow: f64,
    /// Multiplier of the chin's projection.
    pub chin: f64,
    /// Multiplier of the cheek bones.
    pub cheek: f64,
    /// Multiplier of the eye sockets' depth.
    pub eye_depth: f64,
    /// Skin colour (RGB in [0, 1]).
    pub skin: [f32; 3],
    /// Lip colour.
    pub lip_color: [f32; 3],
    /// Iris colour.
    pub iris: [f32; 3],
    /// Eyebrow colour.
    pub brow_color: [f32; 3],
}

impl Identity {
    /// The mean face: all multipliers 1, no warp, mid-range colours.
    pub fn mean() -> Self {
        Identity {
            scale: [1.0; 3],
            warp: [0.0; 7],
            vertical: [0.0; 3],
            nose_length: 0.0,
            nose_projection: 1.0,
            nose_width: 1.0,
            lip_upper: 1.0,
            lip_lower: 1.0,
            brow: 1.0,
            chin: 1.0,
            cheek: 1.0,
            eye_depth: 1.0,
            skin: [0.82, 0.64, 0.52],
            lip_color: [0.70, 0.32, 0.35],
            iris: [0.33, 0.22, 0.13],
            brow_color: [0.24, 0.17, 0.12],
        }
    }

    /// A random identity, a deterministic function of `seed` (ChaCha8).
    ///
    /// Ranges: scales 0.92 to 1.08; warp coefficients up to ±0.03 (tilt
    /// ±0.02, roll ±0.01); vertical coefficients up to ±4, ±3, ±2 mm;
    /// nose length ±5 mm; nose projection 0.85 to 1.2; other multipliers
    /// 0.7 to 1.3 (lips 0.75 to 1.25, brow 0.5 to 1.5, eye depth 0.8 to 1.2);
    /// skin from light to darker tones with a little per-channel jitter.
    pub fn random(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut u = |lo: f64, hi: f64| -> f64 { rng.random_range(lo..hi) };
        let scale = [u(0.92, 1.08), u(0.92, 1.08), u(0.92, 1.08)];
        let warp = [
            u(-0.03, 0.03),
            u(-0.03, 0.03),
            u(-0.03, 0.03),
            u(-0.03, 0.03),
            u(-0.02, 0.02),
            u(-0.03, 0.03),
            u(-0.01, 0.01),
        ];
        let vertical = [u(-4.0, 4.0), u(-3.0, 3.0), u(-2.0, 2.0)];
        let nose_length = u(-5.0, 5.0);
        let nose_projection = u(0.85, 1.2);
        let nose_width = u(0.7, 1.3);
        let lip_upper = u(0.75, 1.25);
        let lip_lower = u(0.75, 1.25);
        let brow = u(0.5, 1.5);
        let chin = u(0.7, 1.3);
        let cheek = u(0.7, 1.3);
        let eye_depth = u(0.8, 1.2);
        let tone = u(0.0, 1.0);
        let light = [0.93, 0.76, 0.64];
        let dark = [0.62, 0.43, 0.32];
        let mut skin = [0.0f32; 3];
        for k in 0..3 {
            skin[k] = (light[k] + (dark[k] - light[k]) * tone + u(-0.02, 0.02)) as f32;
        }
        let lip_color = [
            (0.72 + u(-0.05, 0.05)) as f32,
            (0.33 + u(-0.04, 0.04)) as f32,
            (0.36 + u(-0.04, 0.04)) as f32,
        ];
        let iris_shade = u(0.0, 1.0);
        let iris = [
            (0.20 + 0.20 * iris_shade) as f32,
            (0.13 + 0.15 * iris_shade) as f32,
            (0.08 + 0.10 * iris_shade) as f32,
        ];
        let hair = u(0.6, 1.4);
        let brow_color = [
            (0.24 * hair) as f32,
            (0.17 * hair) as f32,
            (0.12 * hair) as f32,
        ];
        Identity {
            scale,
            warp,
            vertical,
            nose_length,
            nose_projection,
            nose_width,
            lip_upper,
            lip_lower,
            brow,
            chin,
            cheek,
            eye_depth,
            skin,
            lip_color,
            iris,
            brow_color,
        }
    }
}

/// The compact smooth kernel `(1 - q)³` of a squared normalised radius `q`
/// (C2 at `q = 1`, zero beyond).
#[inline]
fn kernel(q: f64) -> f64 {
    if q >= 1.0 {
        0.0
    } else {
        let a = 1.0 - q;
        a * a * a
    }
}

/// The softer compact kernel `(1 - q)²` (C1 at `q = 1`), for the nose,
/// whose ridge it rounds more widely for the same support.
#[inline]
fn kernel2(q: f64) -> f64 {
    if q >= 1.0 {
        0.0
    } else {
        (1.0 - q) * (1.0 - q)
    }
}

/// [`kernel`] of an axis-aligned ellipse with semi-axes `au`, `az`.
#[inline]
fn bump(du: f64, dz: f64, au: f64, az: f64) -> f64 {
    let a = du / au;
    let b = dz / az;
    kernel(a * a + b * b)
}

/// Cubic smoothstep from 0 at `e0` to 1 at `e1` (C1).
#[inline]
fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Quintic smootherstep from 0 at `e0` to 1 at `e1` (C2), for blends
/// that span the whole face, where a curvature jump would show.
#[inline]
fn smootherstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * t * (t * (6.0 * t - 15.0) + 10.0)
}

/// A C1 cubic Hermite interpolant through `knots` (ascending x), with
/// Catmull-Rom tangents inside, zero tangents at the ends and constant
/// values beyond them.
fn spline(knots: &[(f64, f64)], x: f64) -> f64 {
    let n = knots.len();
    if x <= knots[0].0 {
        return knots[0].1;
    }
    if x >= knots[n - 1].0 {
        return knots[n - 1].1;
    }
    let i = knots
        .partition_point(|k| k.0 <= x)
        .saturating_sub(1)
        .min(n - 2);
    let tangent = |j: usize| -> f64 {
        if j == 0 || j == n - 1 {
            0.0
        } else {
            (knots[j + 1].1 - knots[j - 1].1) / (knots[j + 1].0 - knots[j - 1].0)
        }
    };
    let (x0, y0) = knots[i];
    let (x1, y1) = knots[i + 1];
    let h = x1 - x0;
    let u = (x - x0) / h;
    let u2 = u * u;
    let u3 = u2 * u;
    let h00 = 2.0 * u3 - 3.0 * u2 + 1.0;
    let h10 = u3 - 2.0 * u2 + u;
    let h01 = -2.0 * u3 + 3.0 * u2;
    let h11 = u3 - u2;
    h00 * y0 + h10 * h * tangent(i) + h01 * y1 + h11 * h * tangent(i + 1)
}

/// Centre (in `v`) of the jaw band at azimuth `s`: low at the chin, rising
/// toward the jaw angles, constant behind them (C1 because `sin²` is flat
/// at 90°).
fn jaw_centre(s: f64) -> f64 {
    let a = s.abs().min(FRAC_PI_2).sin();
    JAW_FRONT + JAW_RISE * a * a
}

/// `∫_{-1}^{u} (1 - x²)² dx`, clamped to [0, 16/15].
fn bump_integral(u: f64) -> f64 {
    if u <= -1.0 {
        0.0
    } else if u >= 1.0 {
        16.0 / 15.0
    } else {
        let u3 = u * u * u;
        u - 2.0 * u3 / 3.0 + u3 * u * u / 5.0 + 8.0 / 15.0
    }
}

/// The height of canonical point `(s, v)` on the mean face (before the
/// identity's warps).
fn height(s: f64, v: f64) -> f64 {
    v - JAW_SLOW * JAW_HALF * bump_integral((v - jaw_centre(s)) / JAW_HALF)
}

/// The `t` at which the surface at azimuth `s` reaches mean-face height `z`
/// (the inverse of the height profile; bisection, exact to rounding).
fn t_at(s: f64, z: f64) -> f64 {
    let (mut lo, mut hi) = (-0.5 * V_TOP, 1.5 * V_TOP);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if height(s, mid) < z {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi) / V_TOP
}

/// The neck's radius: a circle of radius 58 mm centred 8 mm behind the axis.
fn neck_radius(s: f64) -> f64 {
    let (sn, cs) = s.sin_cos();
    let (cy, r) = (-8.0, 58.0);
    cy * cs + (r * r - cy * cy * sn * sn).sqrt()
}

/// Relief of one eye at mirrored local offsets `du` (positive toward the
/// outer corner) and `dz` from the eye centre: a concave socket holding
/// the convex globe under the lids, and inside the palpebral fissure the
/// exposed eyeball, a shallow groove along the lid margins (a deliberate
/// crease) and the cornea's bulge in the middle.
fn eye_relief(id: &Identity, du: f64, dz: f64) -> f64 {
    let socket = -7.5 * id.eye_depth * bump(du + 2.0, dz - 1.0, 25.0, 18.0);
    let globe = 4.0 * kernel2((du / 20.0).powi(2) + (dz / 14.0).powi(2));
    let (eu, ev) = eye_local(du, dz);
    let q = (eu / EYE_HALF_LEN).powi(2) + (ev / EYE_HALF_HEIGHT).powi(2);
    let fissure = if q < 1.0 {
        (1.0 - q) * (0.8 - 3.0 * q)
    } else {
        0.0
    };
    socket + globe + fissure
}

/// Eye-aligned coordinates (along the fissure, across it) of mirrored
/// offsets from the eye centre.
fn eye_local(du: f64, dz: f64) -> (f64, f64) {
    let (sa, ca) = EYE_TILT.sin_cos();
    (du * ca + dz * sa, -du * sa + dz * ca)
}

/// One lip's relief: a bump whose mid-line bends from `MOUTH_Z +
/// offset` in the middle to the mouth corner, and whose height shrinks
/// toward the corners, so that both lips converge on the cheilia.
fn lip(u: f64, z: f64, amplitude: f64, half_width: f64, offset: f64, half_height: f64) -> f64 {
    let m = u / half_width;
    let m2 = m * m;
    if m2 >= 1.0 {
        return 0.0;
    }
    let w = 1.0 - m2;
    let zc = MOUTH_Z + offset * w;
    let hz = half_height * (0.3 + 0.7 * w);
    amplitude * kernel(m2 * m2 + ((z - zc) / hz).powi(2))
}

/// The radial relief of all facial features at layout point `(u, z)`.
fn features(id: &Identity, u: f64, z: f64) -> f64 {
    let au = u.abs();
    let mut r = 0.0;
    // Brow ridge and the dip at the nasion.
    r += 5.0 * id.brow * kernel(((z - 168.0) / 12.0).powi(2)) * kernel((u / 60.0).powi(2));
    r -= 1.5 * bump(u, z - 154.0, 10.0, 6.0);
    // Eyes, mirrored so that positive du points to the outer corner.
    r += eye_relief(id, au - EYE_U, z - EYE_Z);
    // Cheek bones.
    r += 4.0 * id.cheek * bump(au - 52.0, z - 124.0, 30.0, 26.0);
    // Nose: dorsum (a rounded ridge), tip lobule, alae, alar-facial
    // grooves, nostrils, subnasal dip.
    let w = spline(&NOSE_WIDTH_KNOTS, z);
    r += id.nose_projection * spline(&NOSE_KNOTS, z) * kernel2((u / w).powi(2));
    r += 6.0 * id.nose_projection * kernel2((u / 14.0).powi(2) + ((z - 118.5) / 11.0).powi(2));
    r += 5.0 * id.nose_width * bump(au - 11.5, z - 104.5, 8.0, 7.0);
    r -= 1.5 * bump(au - ALARE_U, z - ALARE_Z, 3.5, 5.0);
    r -= 3.0 * bump(au - NOSTRIL_U, z - NOSTRIL_Z, 4.2, 3.4);
    r -= 0.8 * bump(u, z - 97.5, 6.0, 2.5);
    // Lips: upper and lower vermilion, the mouth-line crease, corner pits.
    r += lip(u, z, 5.0 * id.lip_upper, MOUTH_HALF + 1.0, 6.5, 6.5);
    r += lip(u, z, 5.0 * id.lip_lower, MOUTH_HALF, -6.5, 7.0);
    let crease_window = 1.0 - smoothstep(MOUTH_HALF - 2.0, MOUTH_HALF + 2.0, au);
    r -= 1.5 * (-((z - MOUTH_Z) / 1.6).powi(2)).exp() * crease_window;
    r -= 1.2 * bump(au - MOUTH_HALF, z - MOUTH_Z, 4.0, 3.0);
    // Labiomental fold and chin.
    r -= 2.5 * bump(u, z - 61.0, 18.0, 4.5);
    r += 6.0 * id.chin * bump(u, z - 47.0, 24.0, 13.0);
    r
}

/// The head's radius at azimuth `s` and mean-face height `z`, with features.
fn face_radius(id: &Identity, s: f64, z: f64) -> f64 {
    let a = spline(&A_KNOTS, z);
    let b = spline(&B_KNOTS, z);
    let (sn, cs) = s.sin_cos();
    let base = 1.0 / ((sn / a).powi(2) + (cs / b).powi(2)).sqrt();
    let arch = 8.0
        * (-(s / 0.5).powi(2)).exp()
        * smootherstep(30.0, 62.0, z)
        * (1.0 - smootherstep(88.0, 122.0, z));
    base + arch + features(id, ARC_MM * s, z)
}

/// The identity's vertical remapping, scale and warp of a mean-frame point.
fn warp(id: &Identity, p: [f64; 3]) -> [f64; 3] {
    let z0 = p[2];
    let mut z = z0;
    for (k, c) in id.vertical.iter().enumerate() {
        z += c * ((k + 1) as f64 * PI * z0 / Z_TOP).sin();
    }
    z += id.nose_length * kernel(((z0 - 125.0) / 35.0).powi(2));
    let x = p[0] * id.scale[0];
    let y = p[1] * id.scale[1];
    let z = Z_CENTRE + (z - Z_CENTRE) * id.scale[2];
    let px = x / WARP_LEN;
    let qz = (z - Z_CENTRE) / WARP_LEN;
    let w = &id.warp;
    [
        x + x * (w[0] * qz + w[1] * qz * qz),
        y + WARP_LEN * (w[2] * px * px + w[3] * qz * qz + w[4] * qz),
        z + WARP_LEN * (w[5] * px * px + w[6] * px),
    ]
}

/// The point of canonical coordinates `(s, t)` on `id`'s face, in the
/// canonical frame (mm, +z up, +y toward the viewer, +x the subject's
/// right).
pub fn position(id: &Identity, s: f64, t: f64) -> [f64; 3] {
    let v = V_TOP * t;
    let z = height(s, v);
    let rn = neck_radius(s);
    let rf = face_radius(id, s, z);
    let g = smootherstep(-1.0, 1.0, (v - jaw_centre(s)) / JAW_HALF);
    let r = rn + (rf - rn) * g;
    let (sn, cs) = s.sin_cos();
    warp(id, [r * sn, r * cs, z])
}

fn mix(a: [f32; 3], b: [f32; 3], w: f64) -> [f32; 3] {
    let w = w.clamp(0.0, 1.0) as f32;
    [
        a[0] + (b[0] - a[0]) * w,
        a[1] + (b[1] - a[1]) * w,
        a[2] + (b[2] - a[2]) * w,
    ]
}

/// The colour (RGB in [0, 1]) of canonical point `(s, t)` on `id`'s face.
pub fn color(id: &Identity, s: f64, t: f64) -> [f32; 3] {
    let z = height(s, V_TOP * t);
    let u = ARC_MM * s;
    let au = u.abs();
    let mut c = id.skin;
    // Eyebrows.
    let brow = bump(au - 31.0, z - 167.0, 19.0, 3.6);
    c = mix(c, id.brow_color, 3.0 * brow);
    // Lips: a lens of two half-ellipses meeting at the mouth corners.
    let dz = z - MOUTH_Z;
    let half_h = if dz >= 0.0 { 9.5 } else { 10.5 };
    let rho = ((u / (MOUTH_HALF + 0.5)).powi(2) + (dz / half_h).powi(2)).sqrt();
    c = mix(c, id.lip_color, 1.0 - smoothstep(0.88, 1.0, rho));
    // Nostrils: darker skin.
    let nostril = bump(au - NOSTRIL_U, z - NOSTRIL_Z, 4.2, 3.4);
    let dark = [c[0] * 0.45, c[1] * 0.45, c[2] * 0.45];
    c = mix(c, dark, 1.5 * nostril);
    // Eyes: sclera inside the fissure, then iris and pupil.
    let (du, dzz) = (au - EYE_U, z - EYE_Z);
    let (eu, ev) = eye_local(du, dzz);
    let q = ((eu / EYE_HALF_LEN).powi(2) + (ev / EYE_HALF_HEIGHT).powi(2)).sqrt();
    let inside = 1.0 - smoothstep(0.9, 1.0, q);
    if inside > 0.0 {
        let d = (du * du + dzz * dzz).sqrt();
        let mut eye = mix([0.90, 0.87, 0.83], id.iris, 1.0 - smoothstep(5.0, 5.6, d));
        eye = mix(eye, [0.04, 0.03, 0.03], 1.0 - smoothstep(1.8, 2.2, d));
        c = mix(c, eye, inside);
    }
    c
}

/// The canonical coordinates `(s, t)` of landmark `name` (the same for
/// every identity). Right is the subject's right, `s > 0`, which
/// [`position`] puts at `x > 0`.
pub fn landmark_st(name: LandmarkName) -> (f64, f64) {
    use LandmarkName::*;
    let (sa, ca) = EYE_TILT.sin_cos();
    let (eu, ez) = (EYE_HALF_LEN * ca, EYE_HALF_LEN * sa);
    let (u, z) = match name {
        ForeheadTop => (0.0, Z_TOP - 2.0),
        Nasion => (0.0, 154.0),
        Pronasal => (0.0, 118.5),
        Subnasal => (0.0, 97.5),
        CheilionRight => (MOUTH_HALF, MOUTH_Z),
        CheilionLeft => (-MOUTH_HALF, MOUTH_Z),
        Pogonion => (0.0, 47.0),
        CervicalRight => (0.9 * ARC_MM, 10.0),
        CervicalLeft => (-0.9 * ARC_MM, 10.0),
        CervicalCenter => (0.0, 6.0),
        ExocanthionRight => (EYE_U + eu, EYE_Z + ez),
        EndocanthionRight => (EYE_U - eu, EYE_Z - ez),
        EndocanthionLeft => (-(EYE_U - eu), EYE_Z - ez),
        ExocanthionLeft => (-(EYE_U + eu), EYE_Z + ez),
        AlareRight => (ALARE_U, ALARE_Z),
        AlareLeft => (-ALARE_U, ALARE_Z),
    };
    let s = u / ARC_MM;
    (s, t_at(s, z))
}

/// The canonical coordinates of the right and left eye centres (the apex
/// of each eyeball), where a scanner's eye spikes cluster.
pub fn eye_centres_st() -> [(f64, f64); 2] {
    let s = EYE_U / ARC_MM;
    [(s, t_at(s, EYE_Z)), (-s, t_at(-s, EYE_Z))]
}

/// All 16 landmarks of `id`, at their true positions on the surface.
pub fn landmarks(id: &Identity) -> Landmarks {
    let mut lm = Landmarks::new();
    for name in LandmarkName::ALL {
        let (s, t) = landmark_st(name);
        lm.insert(name, position(id, s, t));
    }
    lm
}

/// Rows (along `t`) and columns (along `s`) of a grid of about `n`
/// vertices whose cells are about square on the mean face.
fn grid_shape(n: usize) -> (usize, usize) {
    // Arc width about 2·S_MAX·80 mm against the linear height V_TOP.
    let aspect = 2.0 * S_MAX * 80.0 / V_TOP;
    let rows = ((n as f64 / aspect).sqrt().round() as usize).max(2);
    let cols = ((n as f64 / rows as f64).round() as usize).max(2);
    (rows, cols)
}

/// The canonical coordinates of the vertices of the grid [`sample_grid`]
/// uses for `n_target_vertices`, row-major (rows along `t` from the neck
/// up, columns along `s` from the subject's left to right), with the
/// grid's rows and columns.
pub fn grid_st(n_target_vertices: usize) -> (Vec<(f64, f64)>, usize, usize) {
    let (rows, cols) = grid_shape(n_target_vertices);
    let mut st = Vec::with_capacity(rows * cols);
    for i in 0..rows {
        let t = i as f64 / (rows - 1) as f64;
        for j in 0..cols {
            let s = -S_MAX + 2.0 * S_MAX * j as f64 / (cols - 1) as f64;
            st.push((s, t));
        }
    }
    (st, rows, cols)
}

/// Triangulates a row-major `rows × cols` grid of `positions` (rows
/// upward along `t`, columns along increasing `s`, i.e. toward +x at the
/// front): two triangles per cell, split along the shorter diagonal, each
/// counter-clockwise seen from outside (normals away from the axis).
fn grid_triangles(positions: &[[f64; 3]], rows: usize, cols: usize) -> Vec<[u32; 3]> {
    let mut tris = Vec::with_capacity(2 * (rows - 1) * (cols - 1));
    for i in 0..rows - 1 {
        for j in 0..cols - 1 {
            // Corners in outward counter-clockwise order: up, right, down.
            let a = (i * cols + j) as u32;
            let b = ((i + 1) * cols + j) as u32;
            let c = ((i + 1) * cols + j + 1) as u32;
            let d = (i * cols + j + 1) as u32;
            let ac = mesh::dist(positions[a as usize], positions[c as usize]);
            let bd = mesh::dist(positions[b as usize], positions[d as usize]);
            if ac <= bd {
                tris.push([a, b, c]);
                tris.push([a, c, d]);
            } else {
                tris.push([a, b, d]);
                tris.push([b, c, d]);
            }
        }
    }
    tris
}

/// A triangulated `(s, t)` grid of `id`'s face with about
/// `n_target_vertices` vertices (at least 2 × 2), with colours and
/// outward-oriented triangles (normals toward the viewer on the front),
/// and each vertex's `(s, t)`.
pub fn sample_grid(id: &Identity, n_target_vertices: usize) -> (Mesh, Vec<(f64, f64)>) {
    let (st, rows, cols) = grid_st(n_target_vertices);
    let positions: Vec<[f64; 3]> = st.iter().map(|&(s, t)| position(id, s, t)).collect();
    let colors: Vec<[f32; 3]> = st.iter().map(|&(s, t)| color(id, s, t)).collect();
    let triangles = grid_triangles(&positions, rows, cols);
    let mesh = Mesh {
        positions,
        triangles,
        colors: Some(colors),
    };
    (mesh, st)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::spatial::SurfaceIndex;
    use crate::mesh::{dist, dot, sub};
    use LandmarkName::*;

    fn identities() -> Vec<Identity> {
        let mut v = vec![Identity::mean()];
        v.extend((0..8).map(|k| Identity::random(1000 + k)));
        v
    }

    fn hue(c: [f32; 3]) -> f64 {
        let (r, g, b) = (c[0] as f64, c[1] as f64, c[2] as f64);
        let max = r.max(g).max(b);
        let min = r.min(g).min(b);
        let d = max - min;
        let h = if d == 0.0 {
            0.0
        } else if max == r {
            ((g - b) / d) / 6.0
        } else if max == g {
            ((b - r) / d + 2.0) / 6.0
        } else {
            ((r - g) / d + 4.0) / 6.0
        };
        h.rem_euclid(1.0)
    }

    #[test]
    fn landmark_table_matches_the_layout() {
        // The (s, t) of every landmark maps back to its layout height on
        // the mean face, and the mirrored pairs mirror.
        let expect = [
            (ForeheadTop, 218.0),
            (Nasion, 154.0),
            (Pronasal, 118.5),
            (Subnasal, 97.5),
            (CheilionRight, 80.0),
            (Pogonion, 47.0),
            (CervicalCenter, 6.0),
            (CervicalRight, 10.0),
            (AlareRight, 102.5),
        ];
        for (name, z) in expect {
            let (s, t) = landmark_st(name);
            assert!((height(s, V_TOP * t) - z).abs() < 1e-9, "{name}");
            assert!((0.0..=1.0).contains(&t), "{name}: t = {t}");
            assert!(s.abs() < S_MAX);
        }
        for (r, l) in [
            (CheilionRight, CheilionLeft),
            (CervicalRight, CervicalLeft),
            (ExocanthionRight, ExocanthionLeft),
            (EndocanthionRight, EndocanthionLeft),
            (AlareRight, AlareLeft),
        ] {
            let (sr, tr) = landmark_st(r);
            let (sl, tl) = landmark_st(l);
            assert!(sr > 0.0 && (sr + sl).abs() < 1e-12 && (tr - tl).abs() < 1e-12);
        }
        assert!((Z_TOP - 220.0).abs() < 1e-9);
        // The table in the module documentation.
        let table = [
            (ForeheadTop, 0.0, 0.9914),
            (Nasion, 0.0, 0.7165),
            (Pronasal, 0.0, 0.5640),
            (Subnasal, 0.0, 0.4738),
            (CheilionRight, 0.2778, 0.3986),
            (CheilionLeft, -0.2778, 0.3986),
            (Pogonion, 0.0, 0.2569),
            (CervicalRight, 0.9, 0.0430),
            (CervicalLeft, -0.9, 0.0430),
            (CervicalCenter, 0.0, 0.0258),
            (ExocanthionRight, 0.4996, 0.7144),
            (EndocanthionRight, 0.1782, 0.7057),
            (EndocanthionLeft, -0.1782, 0.7057),
            (ExocanthionLeft, -0.4996, 0.7144),
            (AlareRight, 0.2111, 0.4953),
            (AlareLeft, -0.2111, 0.4953),
        ];
        assert_eq!(table.len(), LandmarkName::ALL.len());
        for (name, s, t) in table {
            let (ls, lt) = landmark_st(name);
            assert!(
                (ls - s).abs() < 6e-5 && (lt - t).abs() < 6e-5,
                "{name}: {ls} {lt}"
            );
        }
    }

    #[test]
    fn face_has_realistic_size() {
        for id in identities() {
            let (m, _) = sample_grid(&id, 20_000);
            let (lo, hi) = m.bounds().unwrap();
            let height = hi[2] - lo[2];
            let width = hi[0] - lo[0];
            assert!((195.0..=245.0).contains(&height), "height {height}");
            assert!((125.0..=170.0).contains(&width), "width {width}");
            let lm = landmarks(&id);
            let face_width = dist(
                lm.get(ExocanthionRight).unwrap(),
                lm.get(ExocanthionLeft).unwrap(),
            );
            assert!(
                (75.0..=105.0).contains(&face_width),
                "biocular {face_width}"
            );
        }
    }

    #[test]
    fn landmarks_lie_on_the_surface() {
        for id in identities() {
            let (m, _) = sample_grid(&id, 100_000);
            let index = SurfaceIndex::new(&m).unwrap();
            for (name, p) in &landmarks(&id).0 {
                let h = index.closest(*p);
                // The grid is about 0.9 mm; its chords stay within 0.15 mm.
                assert!(h.t < 0.15, "{name} is {} mm off the surface", h.t);
            }
        }
    }

    #[test]
    fn landmarks_are_in_anatomically_sane_places() {
        // Frame: x = y × z, so with +y toward the viewer and +z up, +x is
        // the subject's right (frame.rs); right landmarks have x > 0.
        for id in identities() {
            let lm = landmarks(&id);
            let g = |n| lm.get(n).unwrap();
            for (r, l) in [
                (CheilionRight, CheilionLeft),
                (CervicalRight, CervicalLeft),
                (ExocanthionRight, ExocanthionLeft),
                (EndocanthionRight, EndocanthionLeft),
                (AlareRight, AlareLeft),
            ] {
                assert!(g(r)[0] > 5.0 && g(l)[0] < -5.0, "{r} / {l}");
            }
            // Eye corners: endo between exo on each side and between the eyes.
            assert!(g(ExocanthionRight)[0] > g(EndocanthionRight)[0]);
            assert!(g(EndocanthionRight)[0] > g(EndocanthionLeft)[0]);
            assert!(g(EndocanthionLeft)[0] > g(ExocanthionLeft)[0]);
            // Vertical order along the midline.
            let zs = [
                g(ForeheadTop)[2],
                g(Nasion)[2],
                g(Pronasal)[2],
                g(Subnasal)[2],
                g(CheilionRight)[2],
                g(Pogonion)[2],
                g(CervicalCenter)[2],
            ];
            assert!(zs.windows(2).all(|w| w[0] > w[1]), "{zs:?}");
            assert!(g(AlareRight)[2] > g(Subnasal)[2] && g(AlareRight)[2] < g(Pronasal)[2]);
            // The neck is behind the chin.
            assert!(g(CervicalCenter)[1] < g(Pogonion)[1] - 20.0);
            // The nose tip is the most frontal point of the face.
            let (m, _) = sample_grid(&id, 40_000);
            let (imax, ymax) = m
                .positions
                .iter()
                .enumerate()
                .map(|(i, p)| (i, p[1]))
                .fold((0, f64::MIN), |a, b| if b.1 > a.1 { b } else { a });
            let tip = g(Pronasal);
            assert!(tip[1] > ymax - 0.5, "tip y {} vs max {}", tip[1], ymax);
            assert!(dist(m.positions[imax], tip) < 4.0);
            // Nasion is behind the nose tip and the brow.
            assert!(g(Nasion)[1] < tip[1] - 12.0);
        }
    }

    #[test]
    fn mesh_is_outward_oriented() {
        for id in identities().into_iter().take(3) {
            let (m, _) = sample_grid(&id, 20_000);
            let n = m.vertex_normals();
            let mut bad = 0;
            for (p, nv) in m.positions.iter().zip(&n) {
                if dot([p[0], p[1], 0.0], *nv) <= 0.0 {
                    bad += 1;
                }
            }
            // The underside of the jaw faces down, never inward.
            assert!(bad == 0, "{bad} vertices have inward normals");
            let lm = landmarks(&id);
            let tip = lm.get(Pronasal).unwrap();
            let i = m
                .positions
                .iter()
                .enumerate()
                .min_by(|a, b| dist(*a.1, tip).total_cmp(&dist(*b.1, tip)))
                .unwrap()
                .0;
            assert!(n[i][1] > 0.9, "nose tip normal {:?}", n[i]);
        }
    }

    /// The jump between the one-sided derivatives along s (`along_s`) or t
    /// at `(s, t)`: about `|p''| h` (tiny) where the surface is C1, the
    /// slope's jump at a crease.
    fn slope_jump(id: &Identity, s: f64, t: f64, along_s: bool) -> f64 {
        let h = 1e-6;
        let at = |d: f64| {
            if along_s {
                position(id, s + d, t)
            } else {
                position(id, s, t + d)
            }
        };
        let p0 = at(0.0);
        let right = crate::mesh::scale(sub(at(h), p0), 1.0 / h);
        let left = crate::mesh::scale(sub(p0, at(-h)), 1.0 / h);
        dist(right, left)
    }

    #[test]
    fn surface_is_c1_at_every_junction_and_creased_at_the_lids() {
        let id = Identity::random(7);
        // Places where pieces meet: the midline (|s| is used), the jaw
        // band's edges and its flat part behind 90°, every spline knot, the
        // smoothstep edges of the dental arch and of the mouth crease.
        let mut heights: Vec<f64> = A_KNOTS
            .iter()
            .chain(&B_KNOTS)
            .chain(&NOSE_KNOTS)
            .chain(&NOSE_WIDTH_KNOTS)
            .map(|k| k.0)
            .collect();
        heights.extend([30.0, 62.0, 88.0, 122.0, 80.0]);
        let azimuths = [
            0.0, 0.05, -0.12, 0.2, 0.2778, 0.5, 1.0, FRAC_PI_2, -FRAC_PI_2, 1.8,
        ];
        for &s in &azimuths {
            for &z in &heights {
                let t = t_at(s, z);
                assert!(slope_jump(&id, s, t, true) < 0.5, "s-kink at s {s}, z {z}");
                assert!(slope_jump(&id, s, t, false) < 2.0, "t-kink at s {s}, z {z}");
            }
            let c = jaw_centre(s);
            for v in [c - JAW_HALF, c, c + JAW_HALF] {
                let t = v / V_TOP;
                assert!(slope_jump(&id, s, t, true) < 0.5, "s-kink at jaw {s} {v}");
                assert!(slope_jump(&id, s, t, false) < 2.0, "t-kink at jaw {s} {v}");
            }
            for t in [0.1, 0.3, 0.5, 0.7, 0.9] {
                assert!(slope_jump(&id, s, t, true) < 0.5, "s-kink at {s} {t}");
                assert!(slope_jump(&id, s, t, false) < 2.0, "t-kink at {s} {t}");
            }
        }
        // The deliberate crease: the upper lid margin above the right eye.
        let (sa, ca) = EYE_TILT.sin_cos();
        let du = -EYE_HALF_HEIGHT * sa;
        let dz = EYE_HALF_HEIGHT * ca;
        let s = (EYE_U + du) / ARC_MM;
        let t = t_at(s, EYE_Z + dz);
        assert!(slope_jump(&id, s, t, false) > 50.0);
    }

    #[test]
    fn identities_differ_but_keep_correspondence() {
        let a = Identity::random(1);
        let b = Identity::random(2);
        assert_eq!(a, Identity::random(1));
        assert_ne!(a, b);
        let (sa, ta) = landmark_st(Pronasal);
        let pa = position(&a, sa, ta);
        let pb = position(&b, sa, ta);
        assert!(dist(pa, pb) > 0.5);
        // Landmarks differ in their relative layout too, not only by a shift.
        let la = landmarks(&a);
        let lb = landmarks(&b);
        let d = |l: &Landmarks, x, y| dist(l.get(x).unwrap(), l.get(y).unwrap());
        assert!((d(&la, Nasion, Pogonion) - d(&lb, Nasion, Pogonion)).abs() > 0.5);
        assert_eq!(la, landmarks(&a));
    }

    #[test]
    fn lips_are_red_and_skin_is_skin_coloured() {
        for id in identities() {
            // Centre of the lower lip and upper lip: lip hue (thesis rule:
            // hue < 0.03 or hue > 0.12; skin sits in between).
            for z in [74.0, 86.0] {
                let c = color(&id, 0.0, t_at(0.0, z));
                let h = hue(c);
                assert!(!(0.03..=0.12).contains(&h), "lip hue {h}");
            }
            for (s, z) in [(0.0, 190.0), (0.6, 120.0), (-0.5, 60.0), (0.0, 20.0)] {
                let c = color(&id, s, t_at(s, z));
                let h = hue(c);
                assert!((0.03..=0.12).contains(&h), "skin hue {h} at {s} {z}");
            }
        }
        assert_ne!(Identity::random(3).skin, Identity::random(4).skin);
    }

    #[test]
    fn grid_has_about_the_target_count_and_its_st() {
        for n in [500, 30_000, 65_000] {
            let (m, st) = sample_grid(&Identity::mean(), n);
            let k = m.n_vertices() as f64;
            assert!((k / n as f64 - 1.0).abs() < 0.02, "{k} for {n}");
            assert_eq!(st.len(), m.n_vertices());
            m.validate("grid").unwrap();
            for (p, &(s, t)) in m.positions.iter().zip(&st).step_by(97) {
                assert_eq!(*p, position(&Identity::mean(), s, t));
            }
        }
    }
}
