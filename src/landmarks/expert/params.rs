//! The expert rules' settings: `[landmarks.expert]` of a recipe
//! ([`ExpertParams`]) and the choice of rule for the nose tip, the nasion,
//! the mouth slit and the mouth corners, with their bounds and validation.

use crate::limits;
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
    /// clearly better ([`frame_check`](crate::landmarks::frame_check)); and refuse the declared
    /// frame when the pose search (`pose`) finds the face's up more than
    /// `pose_max_deg` from it (not in the thesis; default true).
    pub frame_check: bool,
    /// Estimate the face's pose before the rules ([`pose`](crate::landmarks::pose)): with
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
    pub fn check_bounds(&self) -> crate::Result<()> {
        for (k, v) in self.counts() {
            let hi = if k == "rotation_step" {
                100
            } else {
                limits::EXPERT_VERTICES
            };
            limits::count(&format!("landmarks.expert.{k}"), v as u64, 1, hi)?;
        }
        Ok(())
    }

    /// The counts of `[landmarks.expert]`, by key: the vertices each rule
    /// ranks, and `rotation_step` (a percentage of the heat-kernel steps).
    /// [`Self::check_bounds`] and [`Self::validate`] both check them.
    fn counts(&self) -> [(&'static str, usize); 9] {
        [
            ("tip_vertices", self.tip_vertices),
            ("rotation_step", self.rotation_step),
            ("nasion_vertices", self.nasion_vertices),
            ("forehead_vertices", self.forehead_vertices),
            ("subnasal_vertices", self.subnasal_vertices),
            ("lip_min_vertices", self.lip_min_vertices),
            ("chin_vertices", self.chin_vertices),
            ("neck_vertices", self.neck_vertices),
            ("neck_min_vertices", self.neck_min_vertices),
        ]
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
    pub fn pose_params(&self) -> crate::landmarks::pose::PoseParams {
        crate::landmarks::pose::PoseParams {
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
    pub fn validate(&self) -> crate::Result<()> {
        fn bad(m: impl Into<String>) -> crate::Error {
            crate::Error::setting("landmarks.expert", m)
        }
        let key = |k: &str| format!("landmarks.expert.{k}");
        for (k, v) in self.counts() {
            if v == 0 {
                return Err(bad(format!("{} must be at least 1, not 0", key(k))));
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
                return Err(bad(format!(
                    "{} must be in (0, 1] (a fraction of the face height), not {v}",
                    key(k)
                )));
            }
        }
        let fractions = [
            ("rotation_coolest", self.rotation_coolest),
            ("mouth_band", self.mouth_band),
            ("corner_fraction", self.corner_fraction),
        ];
        for (k, v) in fractions {
            if !(v.is_finite() && v > 0.0 && v <= 1.0) {
                return Err(bad(format!("{} must be in (0, 1], not {v}", key(k))));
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
                return Err(bad(format!("{} must be in [0, 1], not {v}", key(k))));
            }
        }
        let (lo, hi) = (self.pose_min_deg, self.pose_max_deg);
        if !(lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo < hi && hi <= 90.0) {
            return Err(bad(format!(
                "{} and {} must be degrees with 0 <= min < max <= 90, not {lo} and {hi}",
                key("pose_min_deg"),
                key("pose_max_deg")
            )));
        }
        if !(self.pose_margin.is_finite() && (1.0..=10.0).contains(&self.pose_margin)) {
            return Err(bad(format!(
                "{} must be in [1, 10], not {}",
                key("pose_margin"),
                self.pose_margin
            )));
        }
        let [a, b] = self.mouth_below;
        if !(a.is_finite() && b.is_finite() && 0.0 <= a && a < b && b <= 1.0) {
            return Err(bad(format!(
                "{} must be [from, to] with 0 <= from < to <= 1, not [{a}, {b}]",
                key("mouth_below")
            )));
        }
        let [a, b] = self.slit_below;
        if !(a.is_finite() && b.is_finite() && 0.0 <= a && a < b && b <= 1.0) {
            return Err(bad(format!(
                "{} must be [from, to] with 0 <= from < to <= 1, not [{a}, {b}]",
                key("slit_below")
            )));
        }
        let [a, b] = self.lip_hue;
        if !(a.is_finite() && b.is_finite() && 0.0 <= a && a <= b && b <= 1.0) {
            return Err(bad(format!(
                "{} must be [low, high] with 0 <= low <= high <= 1, not [{a}, {b}]",
                key("lip_hue")
            )));
        }
        let n = crate::mesh::norm(self.chin_normal);
        if !(n.is_finite() && (n - 1.0).abs() < 1e-6) {
            return Err(bad(format!(
                "{} must be a unit vector, not {:?} (length {n})",
                key("chin_normal"),
                self.chin_normal
            )));
        }
        Ok(())
    }
}
