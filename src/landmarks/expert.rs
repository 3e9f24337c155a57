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
use crate::limits;
use crate::mesh::Mesh;
use serde::{Deserialize, Serialize};

/// How the nose tip is found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum NoseTipRule {
    /// The vertices closest to the camera (largest y), averaged and snapped
    /// (thesis 3.2.3, rule 1). Needs a frontal face.
    #[default]
    Closest,
    /// The HKS rule at the end of thesis 3.2.3, independent of the pose.
    /// Needs heat-kernel signatures.
    RotationInvariant,
}

/// How the nasion is found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum NasionRule {
    /// The deepest point of the midline profile between the nose tip and
    /// the glabella (see the module documentation).
    #[default]
    Profile,
    /// The smallest first-step HKS above the nose tip (thesis 3.2.3,
    /// rule 2). Needs heat-kernel signatures.
    Hks,
}

/// How the geometric mouth rule (no colour) finds the slit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SlitRule {
    /// Tracks the horizontal valley from its deepest midline point to both
    /// ends (see the module documentation).
    #[default]
    Track,
    /// The widest edge-connected component of low shape index spanning the
    /// midline.
    Component,
}

/// Which rule found the mouth corners.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MouthRule {
    /// Lip colour (thesis eq. 3.1).
    Colour,
    /// The mouth slit as a valley of the shape index (no usable colour).
    Geometric,
}

/// Thresholds of the expert rules (`[landmarks.expert]` in the recipe).
/// Distances are in the unit-height frame (fractions of the face height)
/// unless stated otherwise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExpertParams {
    /// Nose tip rule (default `closest`).
    pub nose_tip: NoseTipRule,
    /// Vertices closest to the camera averaged for the nose tip (thesis 20).
    pub tip_vertices: usize,
    /// HKS step (1-based, of 100) whose coolest vertices are the
    /// rotation-invariant nose tip's candidates (thesis 50).
    pub rotation_step: usize,
    /// Fraction of vertices, the coolest at `rotation_step`, that are
    /// candidates for the rotation-invariant nose tip (thesis 0.08).
    pub rotation_coolest: f64,
    /// Distance along edges from the boundary within which the HKS rules
    /// ignore vertices.
    pub hks_boundary_margin: f64,
    /// Nasion rule (default `profile`).
    pub nasion: NasionRule,
    /// Half-width in x of the nasion's search strip (thesis 0.05; the HKS
    /// rule and the neck test).
    pub nasion_half_width: f64,
    /// Half-width in x of the midline strip of the nasion's profile rule.
    pub profile_half_width: f64,
    /// How far above the nose tip the profile rule searches the nasion.
    pub profile_above: f64,
    /// How far above the nose tip the nasion is searched.
    pub nasion_above: f64,
    /// Smallest first-step HKS values averaged for the nasion (thesis 1).
    pub nasion_vertices: usize,
    /// Half-width in x of the forehead top's strip (thesis 0.05).
    pub forehead_half_width: f64,
    /// Highest vertices averaged for the forehead top (thesis 20).
    pub forehead_vertices: usize,
    /// Half-width in x of the subnasal strip (thesis 0.01).
    pub subnasal_half_width: f64,
    /// How far below the nose tip the subnasal is searched (thesis 0.1).
    pub subnasal_below: f64,
    /// Smallest Gaussian curvatures averaged for the subnasal (thesis 10;
    /// see the module documentation).
    pub subnasal_vertices: usize,
    /// How far behind the nose tip (in y) the mouth is searched (thesis:
    /// the front 20 % of the face's depth; see the module documentation).
    pub mouth_front: f64,
    /// The mouth's search band below the nose tip, `[from, to]`
    /// (thesis 0.03 to 0.2).
    pub mouth_below: [f64; 2],
    /// Width of the mouth's search band as a fraction of the face's width,
    /// centred at the nose tip (thesis 2/5).
    pub mouth_band: f64,
    /// Lip hues: below the first or above the second (thesis 0.03, 0.12).
    pub lip_hue: [f64; 2],
    /// Least saturation of a lip vertex (greys have hue 0).
    pub lip_min_saturation: f64,
    /// Fewest lip vertices for the colour rule; with fewer the geometric
    /// rule is used.
    pub lip_min_vertices: usize,
    /// Fraction of the lip box's width, at each end, searched for a corner.
    pub corner_fraction: f64,
    /// Slit rule of the geometric mouth rule (default `track`).
    pub slit: SlitRule,
    /// Largest shape index of a mouth-slit vertex (`component` slit rule).
    pub slit_shape_index: f64,
    /// Band below the subnasal, `[from, to]`, where the `track` slit rule
    /// seeks the slit's deepest midline point.
    pub slit_below: [f64; 2],
    /// Half-height of the window in which the `track` rule follows the slit
    /// from one column to the next.
    pub slit_window: f64,
    /// The slit ends where its valley is shallower than this fraction of
    /// the valley at its midline seed (`track` rule).
    pub slit_stop: f64,
    /// The longest stretch (in x) of shallower valley that the `track`
    /// rule bridges.
    pub slit_gap: f64,
    /// Height of the lower lip below the slit (geometric rule).
    pub lower_lip: f64,
    /// Depth of the chin's search band below the lip box (thesis 0.1).
    pub chin_below: f64,
    /// Half-width in x of the chin's search strip (thesis 0.01).
    pub chin_half_width: f64,
    /// Least forward rise of the midline profile below the mentolabial
    /// sulcus for the sulcus to bound the chin's search.
    pub chin_rise: f64,
    /// Weight α of the normal term of the chin score (thesis 0.4).
    pub chin_alpha: f64,
    /// Weight β of the depth term of the chin score (thesis 0.6).
    pub chin_beta: f64,
    /// Weight γ of a lowness term of the chin score, `(z_max - z)` rescaled
    /// to `[0, 1]` over the candidates (not in the thesis: 0).
    pub chin_gamma: f64,
    /// The chin's desired unit normal `v` (thesis `(0, 0, -1)`).
    pub chin_normal: [f64; 3],
    /// Best-scoring vertices averaged for the chin (thesis 2).
    pub chin_vertices: usize,
    /// Half-width in x of the neck centre's strip (thesis 0.01).
    pub neck_half_width: f64,
    /// Lowest vertices averaged for the neck centre (thesis 20).
    pub neck_vertices: usize,
    /// A neck exists when at least `neck_min_vertices` forward-facing
    /// vertices below the chin lie more than this behind it.
    pub neck_below_chin: f64,
    /// See `neck_below_chin`.
    pub neck_min_vertices: usize,
    /// Run the frame checks: unless the rules' landmarks already fit an
    /// average face closely, run them again on the face turned about the
    /// front axis and refuse the declared frame if a turned copy fits
    /// clearly better ([`super::frame_check`]); and refuse the declared
    /// frame when the pose search (`pose`) finds the face's up more than
    /// `pose_max_deg` from it (not in the thesis; default true).
    pub frame_check: bool,
    /// Estimate the face's pose before the rules ([`super::pose`]): with
    /// `frame_check`, a face whose up lies more than `pose_max_deg` from
    /// the declared up is refused; with `pose_correct`, a face tilted by
    /// more than `pose_min_deg` is turned upright for the rules and the
    /// detector (not in the thesis; default true).
    pub pose: bool,
    /// Turn a tilted face upright before the rules (default false: on the
    /// demo's synthetic faces it holds the rules' error at a 20-degree
    /// tilt to that of an upright face, but on held-out scans it broke
    /// one expression face of 20 and the real scan james's nasion;
    /// docs/pose.md).
    pub pose_correct: bool,
    /// Tilts (degrees) up to which the face is left as declared (default 5).
    pub pose_min_deg: f64,
    /// Largest tilt (degrees) corrected; a face turned further from the
    /// declared frame is refused (default 45).
    pub pose_max_deg: f64,
    /// A wrong frame is refused only when its fit beats every fit near the
    /// declared frame this many times (trimmed RMS; default 1.2).
    pub pose_margin: f64,
}

impl ExpertParams {
    /// The bounds of `[landmarks.expert]`'s counts (`rotation_step` is a
    /// percentage of the heat-kernel steps; [`crate::limits`]).
    pub fn check_bounds(&self) -> Result<(), String> {
        for (k, v) in [
            ("tip_vertices", self.tip_vertices),
            ("nasion_vertices", self.nasion_vertices),
            ("forehead_vertices", self.forehead_vertices),
            ("subnasal_vertices", self.subnasal_vertices),
            ("lip_min_vertices", self.lip_min_vertices),
            ("chin_vertices", self.chin_vertices),
            ("neck_vertices", self.neck_vertices),
            ("neck_min_vertices", self.neck_min_vertices),
        ] {
            limits::count(
                &format!("landmarks.expert.{k}"),
                v as u64,
                1,
                limits::EXPERT_VERTICES,
            )?;
        }
        limits::count(
            "landmarks.expert.rotation_step",
            self.rotation_step as u64,
            1,
            100,
        )
    }

    /// The keys that only detection reads (the frame checks and the pose
    /// search): a model trained with other values still applies. Keep in
    /// step with [`crate::single::model_expert`], which takes these from
    /// the request and the rest from the model.
    pub const DETECTION_ONLY: [&'static str; 6] = [
        "frame_check",
        "pose",
        "pose_correct",
        "pose_min_deg",
        "pose_max_deg",
        "pose_margin",
    ];

    /// The keys (other than [`Self::DETECTION_ONLY`]) whose values differ
    /// between `self` and `other`, each as `(key, ours, theirs)` (values as
    /// JSON), sorted by key.
    pub fn differences(&self, other: &ExpertParams) -> Vec<(String, String, String)> {
        let (Ok(serde_json::Value::Object(a)), Ok(serde_json::Value::Object(b))) =
            (serde_json::to_value(self), serde_json::to_value(other))
        else {
            return Vec::new();
        };
        a.iter()
            .filter(|(k, _)| !Self::DETECTION_ONLY.contains(&k.as_str()))
            .filter_map(|(k, va)| {
                let vb = b.get(k)?;
                (va != vb).then(|| (k.clone(), va.to_string(), vb.to_string()))
            })
            .collect()
    }

    /// The pose search's settings.
    pub fn pose_params(&self) -> super::pose::PoseParams {
        super::pose::PoseParams {
            min_deg: self.pose_min_deg,
            max_deg: self.pose_max_deg,
            margin: self.pose_margin,
        }
    }
}

impl Default for ExpertParams {
    fn default() -> Self {
        ExpertParams {
            nose_tip: NoseTipRule::Closest,
            tip_vertices: 20,
            rotation_step: 50,
            rotation_coolest: 0.08,
            hks_boundary_margin: 0.06,
            nasion: NasionRule::Profile,
            nasion_half_width: 0.05,
            profile_half_width: 0.012,
            profile_above: 0.35,
            nasion_above: 0.25,
            nasion_vertices: 1,
            forehead_half_width: 0.05,
            forehead_vertices: 20,
            subnasal_half_width: 0.01,
            subnasal_below: 0.1,
            subnasal_vertices: 3,
            mouth_front: 0.25,
            mouth_below: [0.03, 0.2],
            mouth_band: 0.4,
            lip_hue: [0.03, 0.12],
            lip_min_saturation: 0.15,
            lip_min_vertices: 20,
            corner_fraction: 0.15,
            slit: SlitRule::Track,
            slit_shape_index: 0.35,
            slit_below: [0.04, 0.16],
            slit_window: 0.015,
            slit_stop: 0.25,
            slit_gap: 0.025,
            lower_lip: 0.045,
            chin_below: 0.15,
            chin_half_width: 0.01,
            chin_rise: 0.005,
            chin_alpha: 0.4,
            chin_beta: 0.6,
            chin_gamma: 0.0,
            chin_normal: [0.0, 0.0, -1.0],
            chin_vertices: 2,
            neck_half_width: 0.01,
            neck_vertices: 20,
            neck_below_chin: 0.1,
            neck_min_vertices: 20,
            frame_check: true,
            pose: true,
            pose_correct: false,
            pose_min_deg: 5.0,
            pose_max_deg: 45.0,
            pose_margin: 1.2,
        }
    }
}

impl ExpertParams {
    /// Checks the parameters; the message names the recipe key and the
    /// range expected.
    pub fn validate(&self) -> std::result::Result<(), String> {
        let key = |k: &str| format!("landmarks.expert.{k}");
        let counts = [
            ("tip_vertices", self.tip_vertices),
            ("rotation_step", self.rotation_step),
            ("nasion_vertices", self.nasion_vertices),
            ("forehead_vertices", self.forehead_vertices),
            ("subnasal_vertices", self.subnasal_vertices),
            ("lip_min_vertices", self.lip_min_vertices),
            ("chin_vertices", self.chin_vertices),
            ("neck_vertices", self.neck_vertices),
            ("neck_min_vertices", self.neck_min_vertices),
        ];
        for (k, v) in counts {
            if v == 0 {
                return Err(format!("{} must be at least 1, not 0", key(k)));
            }
        }
        let positive = [
            ("nasion_half_width", self.nasion_half_width),
            ("nasion_above", self.nasion_above),
            ("profile_half_width", self.profile_half_width),
            ("profile_above", self.profile_above),
            ("slit_window", self.slit_window),
            ("forehead_half_width", self.forehead_half_width),
            ("subnasal_half_width", self.subnasal_half_width),
            ("subnasal_below", self.subnasal_below),
            ("chin_below", self.chin_below),
            ("mouth_front", self.mouth_front),
            ("chin_half_width", self.chin_half_width),
            ("neck_half_width", self.neck_half_width),
        ];
        for (k, v) in positive {
            if !(v.is_finite() && v > 0.0 && v <= 1.0) {
                return Err(format!(
                    "{} must be in (0, 1] (a fraction of the face height), not {v}",
                    key(k)
                ));
            }
        }
        let fractions = [
            ("rotation_coolest", self.rotation_coolest),
            ("mouth_band", self.mouth_band),
            ("corner_fraction", self.corner_fraction),
        ];
        for (k, v) in fractions {
            if !(v.is_finite() && v > 0.0 && v <= 1.0) {
                return Err(format!("{} must be in (0, 1], not {v}", key(k)));
            }
        }
        let unit = [
            ("lip_min_saturation", self.lip_min_saturation),
            ("slit_shape_index", self.slit_shape_index),
            ("slit_stop", self.slit_stop),
            ("slit_gap", self.slit_gap),
            ("lower_lip", self.lower_lip),
            ("neck_below_chin", self.neck_below_chin),
            ("hks_boundary_margin", self.hks_boundary_margin),
            ("chin_alpha", self.chin_alpha),
            ("chin_rise", self.chin_rise),
            ("chin_beta", self.chin_beta),
            ("chin_gamma", self.chin_gamma),
        ];
        for (k, v) in unit {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return Err(format!("{} must be in [0, 1], not {v}", key(k)));
            }
        }
        let (lo, hi) = (self.pose_min_deg, self.pose_max_deg);
        if !(lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo < hi && hi <= 90.0) {
            return Err(format!(
                "{} and {} must be degrees with 0 <= min < max <= 90, not {lo} and {hi}",
                key("pose_min_deg"),
                key("pose_max_deg")
            ));
        }
        if !(self.pose_margin.is_finite() && (1.0..=10.0).contains(&self.pose_margin)) {
            return Err(format!(
                "{} must be in [1, 10], not {}",
                key("pose_margin"),
                self.pose_margin
            ));
        }
        let [a, b] = self.mouth_below;
        if !(a.is_finite() && b.is_finite() && 0.0 <= a && a < b && b <= 1.0) {
            return Err(format!(
                "{} must be [from, to] with 0 <= from < to <= 1, not [{a}, {b}]",
                key("mouth_below")
            ));
        }
        let [a, b] = self.slit_below;
        if !(a.is_finite() && b.is_finite() && 0.0 <= a && a < b && b <= 1.0) {
            return Err(format!(
                "{} must be [from, to] with 0 <= from < to <= 1, not [{a}, {b}]",
                key("slit_below")
            ));
        }
        let [a, b] = self.lip_hue;
        if !(a.is_finite() && b.is_finite() && 0.0 <= a && a <= b && b <= 1.0) {
            return Err(format!(
                "{} must be [low, high] with 0 <= low <= high <= 1, not [{a}, {b}]",
                key("lip_hue")
            ));
        }
        let n = crate::mesh::norm(self.chin_normal);
        if !(n.is_finite() && (n - 1.0).abs() < 1e-6) {
            return Err(format!(
                "{} must be a unit vector, not {:?} (length {n})",
                key("chin_normal"),
                self.chin_normal
            ));
        }
        Ok(())
    }
}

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

/// The first `k` vertex indices by `key` descending, ties by index; NaN
/// and infinite keys are left out ([`super::first_k`]: linear time for a
/// few of many; the result is the first `k` of the full sort).
fn rank_desc(cands: &[usize], k: usize, key: impl Fn(usize) -> f64) -> Vec<usize> {
    let v: Vec<(f64, usize)> = cands
        .iter()
        .map(|&i| (key(i), i))
        .filter(|(k, _)| k.is_finite())
        .collect();
    super::first_k(v, k, |a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)))
        .into_iter()
        .map(|(_, i)| i)
        .collect()
}

/// The state shared by the rules of one face.
struct Ctx<'a> {
    mesh: &'a Mesh,
    f: &'a VertexFeatures,
    h: f64,
    p: &'a ExpertParams,
    /// Positions in the unit-height frame.
    q: Vec<[f64; 3]>,
    /// Far enough from the boundary for the HKS rules.
    interior: Vec<bool>,
    adj: crate::mesh::Adjacency,
    index: SurfaceScan<'a>,
    lo: [f64; 3],
    hi: [f64; 3],
}

impl Ctx<'_> {
    /// Vertices satisfying `pred` (on unit-height positions).
    fn select(&self, pred: impl Fn(usize, [f64; 3]) -> bool) -> Vec<usize> {
        (0..self.q.len()).filter(|&i| pred(i, self.q[i])).collect()
    }

    /// The mean of `verts` (mm) snapped to the surface.
    fn snap_mean(&self, verts: &[usize]) -> [f64; 3] {
        let mut m = [0.0; 3];
        for &v in verts {
            m = crate::mesh::add(m, self.mesh.positions[v]);
        }
        let m = crate::mesh::scale(m, 1.0 / verts.len() as f64);
        self.index.snap(m)
    }

    /// First-step HKS, when computed.
    fn hks0(&self, v: usize) -> Option<f64> {
        self.f.hks.as_ref().map(|h| h.value(v, 0))
    }

    /// Unit-height version of a mm point.
    fn unit(&self, p: [f64; 3]) -> [f64; 3] {
        crate::mesh::scale(p, 1.0 / self.h)
    }

    /// Edge-connected components of the vertex set `verts`.
    fn components(&self, verts: &[usize]) -> Vec<Vec<usize>> {
        let n = self.q.len();
        let mut inset = vec![false; n];
        for &v in verts {
            inset[v] = true;
        }
        let mut seen = vec![false; n];
        let mut out = Vec::new();
        for &s in verts {
            if seen[s] {
                continue;
            }
            seen[s] = true;
            let mut comp = vec![s];
            let mut k = 0;
            while k < comp.len() {
                let v = comp[k];
                k += 1;
                for &w in self.adj.neighbours(v) {
                    let w = w as usize;
                    if inset[w] && !seen[w] {
                        seen[w] = true;
                        comp.push(w);
                    }
                }
            }
            comp.sort_unstable();
            out.push(comp);
        }
        out
    }
}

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

/// The lip (or slit) box in the unit-height frame: x and z ranges.
#[derive(Debug, Clone, Copy)]
struct MouthBox {
    x: [f64; 2],
    z: [f64; 2],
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
    params.validate().map_err(|m| Error::invalid(CTX, m))?;
    mesh.validate(CTX)?;
    if !(mm_per_unit.is_finite() && mm_per_unit > 0.0) {
        return Err(Error::invalid(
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
        return Err(Error::invalid(
            CTX,
            format!(
                "the features do not belong to this mesh of {n} vertices (normals {}, \
                 curvatures {}, boundary {}); compute them with compute_features on the same mesh",
                lens[0], lens[1], lens[3]
            ),
        ));
    }
    if params.nose_tip == NoseTipRule::RotationInvariant && f.hks.is_none() {
        return Err(Error::invalid(
            CTX,
            "the rotation-invariant nose tip needs heat-kernel signatures, but the features \
             have none; set features.hks.eigenpairs above 1 or landmarks.expert.nose_tip = \"closest\"",
        ));
    }
    let (lo, hi) = mesh
        .bounds()
        .ok_or_else(|| Error::invalid(CTX, "the mesh has no vertices"))?;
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
    let fx = match nasion {
        Some(nz) => 0.5 * (t[0] + c.unit(nz)[0]),
        None => t[0],
    };
    let floor = nasion.map_or(t[2], |nz| c.unit(nz)[2]);
    let cands = c.select(|_, q| q[2] > floor && (q[0] - fx).abs() <= p.forehead_half_width);
    let r = rank_desc(&cands, p.forehead_vertices, |i| c.q[i][2]);
    let forehead = if r.is_empty() {
        Err(format!(
            "no vertex above the nasion within {} in x of {fx:.3}",
            p.forehead_half_width
        ))
    } else {
        Ok(c.snap_mean(&r[..r.len().min(p.forehead_vertices)]))
    };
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
    let neck: std::result::Result<(MouthBox, f64), String> = match (&mbox, chin) {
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
    };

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
    let cc = match (&neck, chin) {
        (Ok(_), Some(ch)) => {
            let chq = c.unit(ch);
            let mut xs = xs.clone();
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
    };
    keep(&mut lm, &mut missing, CervicalCenter, cc);
    missing.sort_by_key(|(n, _)| *n);
    ExpertResult {
        landmarks: lm,
        mouth,
        missing,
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

/// Step `rotation_step` of 100, scaled to `steps` computed, 0-based.
fn rotation_step_index(params: &ExpertParams, steps: usize) -> usize {
    ((params.rotation_step as f64 / 100.0 * steps as f64).round() as usize).clamp(1, steps) - 1
}

/// Thesis rule 2: the smallest first-step HKS above the tip.
fn nasion_hks(c: &Ctx, t: [f64; 3]) -> std::result::Result<[f64; 3], String> {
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
fn subnasal_curvature(c: &Ctx, t: [f64; 3]) -> std::result::Result<[f64; 3], String> {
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
fn nasion_profile(c: &Ctx, t: [f64; 3]) -> std::result::Result<[f64; 3], String> {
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

fn nose_tip(c: &Ctx) -> std::result::Result<[f64; 3], String> {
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

/// The mouth: the rule used, the lip (or slit) box and the corners
/// (right, left) in mm.
#[allow(clippy::type_complexity)]
fn mouth(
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
    // Valley depth across a horizontal crease: minus the normal curvature
    // in the vertical tangent direction (Euler: k1 cos² + k2 sin²), so that
    // a cup (the corner's pit) counts as well as a rut. The rim of a mouth
    // opening has no curvature estimate; it is part of the slit.
    let depth = |i: usize| {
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
    };
    // Columns at least as wide as the mean edge around the region.
    let (mut sum, mut cnt) = (0.0, 0usize);
    for &i in region {
        for &w in c.adj.neighbours(i) {
            sum += crate::mesh::dist(c.q[i], c.q[w as usize]);
            cnt += 1;
        }
    }
    let col_w = if cnt > 0 {
        (sum / cnt as f64).max(SLIT_COLUMN)
    } else {
        SLIT_COLUMN
    };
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

fn pogonion(c: &Ctx, b: &MouthBox, cx: f64) -> std::result::Result<[f64; 3], String> {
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
