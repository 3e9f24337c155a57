//! The data-driven detector of the eye corners and nostrils (thesis 4.2).
//!
//! Offline ([`train`]): every training face is warped onto the reference by
//! a thin-plate spline through its control landmarks; the warped
//! ground-truth positions of each of the 6 [`TRAINED`] landmarks, averaged,
//! are the cluster seeds. Per landmark, the ground-truth vertex and its 4
//! nearest vertices are positives, the vertices between `beta` and `alpha`
//! times the face's diameter from the landmark are negatives; positives are
//! repeated to balance the classes, descriptors (hue, saturation, k1, k2,
//! Gaussian curvature, shape index, optionally heat-kernel steps) are
//! standardised with the training statistics, and an MLP and an AdaBoost
//! classifier are trained and cross-validated (grouped by face, table 4.1).
//!
//! Online ([`detect`]): the scan is warped onto the reference through its
//! control landmarks, the `cluster_size` scan vertices whose warped
//! positions lie nearest each seed form that landmark's cluster, the
//! classifier scores them and one point per cluster is picked
//! ([`Pick`]), reported in scan coordinates.
//!
//! Beyond the thesis (all off by default, each measured in
//! `recipes/sfm.toml`): relief rings in the descriptor
//! ([`Feature::Relief`], read from a [`DepthMap`](crate::geometry::depthmap::DepthMap)), per-landmark negative
//! bands ([`TrainParams::bands`]), more passes re-centred on the last pick
//! ([`TrainParams::recentre`]), learnt offsets of the expert landmarks and
//! classifiers that refine chosen expert landmarks around the rules' points
//! ([`TrainParams::refine`], [`refine`]), seeds from the refined landmarks
//! ([`TrainParams::refined_seeds`]), MLP ensembles (`mlp.ensemble`),
//! mirrored training samples ([`TrainParams::mirror`]), a shape model
//! of the landmarks ([`TrainParams::shape`], [`super::shape`]) and the
//! distance to the nearest hole in the descriptor
//! ([`TrainParams::hole_distance`]).
//!
//! Nearest-vertex queries are brute force over the vertex array (one pass
//! per landmark and face, partial selection with `select_nth_unstable`):
//! 6 passes over 65,000 vertices cost about a millisecond, so no k-d tree.

mod descriptor;
mod detect;
mod model;
mod params;
mod train;

pub(crate) use descriptor::Source;
pub use descriptor::{HOLE_MAX_MM, RELIEF_DIRECTIONS};
pub use detect::{detect, detect_with, refine, DetectOptions, DetectedLandmark, Detection};
pub(crate) use detect::{detect_in, offsets_and_refine, redetect_in};
pub use model::{ExpertOffset, LandmarkModel, TrainedModel, FORMAT_VERSION};
pub use params::{
    Band, ClassifierChoice, ControlSource, Feature, Mirror, Pick, TrainParams, EXPERT, MIN_CONTROL,
    TRAINED,
};
pub use train::{train, LandmarkReport, TrainReport, TrainingFace};

#[cfg(test)]
mod tests {
    use super::descriptor::{layout, mirror_permutation};
    use super::*;
    use crate::geometry::features::local_features;
    use crate::geometry::primitives;
    use crate::landmarks::LandmarkName;
    use crate::mesh::Mesh;

    /// The mirrored descriptor of the plane y = 0.3 x - 0.2 z is the
    /// descriptor of its mirror image y = -0.3 x - 0.2 z, entry by entry.
    #[test]
    fn a_mirrored_descriptor_is_the_descriptor_of_the_mirror_image() {
        let params = TrainParams {
            relief: vec![2.0, 5.0],
            hks_steps: Vec::new(),
            ..TrainParams::default()
        };
        let layout = layout(&params, false);
        let centre_of = |m: &Mesh| {
            m.positions
                .iter()
                .position(|p| p[0].abs() < 1e-9 && p[2].abs() < 1e-9)
                .unwrap()
        };
        let read = |slope: f64| {
            let plane = primitives::height_field(41, 41, 20.0, |x, z| slope * x - 0.2 * z);
            let features = local_features(&plane, &Default::default()).unwrap();
            let source = Source::new(&params.relief, &plane, &features);
            let mut out = Vec::new();
            source.descriptor(&layout, centre_of(&plane), &mut out);
            out
        };
        let original = read(0.3);
        let mirrored: Vec<f64> = mirror_permutation(&layout)
            .iter()
            .map(|&j| original[j])
            .collect();
        let image = read(-0.3);
        assert_eq!(mirrored.len(), image.len());
        for (i, (a, b)) in mirrored.iter().zip(&image).enumerate() {
            assert!(
                (a - b).abs() < 1e-9,
                "entry {i} ({:?}): {a} vs {b}",
                layout[i]
            );
        }
        // And the relief did change: the plane is not its own mirror image.
        assert!(read(0.3)
            .iter()
            .zip(&image)
            .any(|(a, b)| (a - b).abs() > 0.1));
    }

    /// `mirror` reads as a bool or a list; a list mirrors only its sided,
    /// classified landmarks, and anything else is an error naming it.
    #[test]
    fn mirror_is_every_sided_landmark_or_a_list() {
        let read = |toml_text: &str| -> TrainParams { toml::from_str(toml_text).unwrap() };
        assert!(TrainParams::default().mirror.is_off());
        let every = read("mirror = true");
        assert!(every.mirror.covers(LandmarkName::CheilionLeft));
        assert!(!every.mirror.covers(LandmarkName::Nasion));
        let some = read("mirror = [\"alare_right\", \"alare_left\"]");
        assert_eq!(
            some.mirror,
            Mirror::Only(vec![LandmarkName::AlareRight, LandmarkName::AlareLeft])
        );
        some.validate().unwrap();
        assert!(some.mirror.covers(LandmarkName::AlareLeft));
        assert!(!some.mirror.covers(LandmarkName::EndocanthionLeft));
        for (list, named) in [
            ("[\"nasion\"]", "nasion, which has no other side"),
            (
                "[\"cheilion_right\"]",
                "cheilion_right, which has no classifier",
            ),
            (
                "[\"alare_left\", \"alare_left\"]",
                "alare_left, which is listed twice",
            ),
        ] {
            let e = read(&format!("mirror = {list}")).validate().unwrap_err();
            assert!(e.to_string().contains(named), "{e}");
        }
        // Off, the key is not written (model files stay as they were); an
        // empty list is off but round-trips as itself.
        let json = serde_json::to_string(&TrainParams::default()).unwrap();
        assert!(!json.contains("mirror"), "{json}");
        let empty = read("mirror = []");
        assert!(empty.mirror.is_off());
        let back: TrainParams =
            serde_json::from_str(&serde_json::to_string(&empty).unwrap()).unwrap();
        assert_eq!(back, empty);
    }

    /// On a flat 40 mm square with 1 mm spacing and the squares inside
    /// |x|, |z| < 3 mm cut out, the hole distance is the exact distance to
    /// the hole's square rim, capped at [`HOLE_MAX_MM`]; the outer border
    /// does not count, and without the hole every vertex reads the cap.
    #[test]
    fn hole_distance_is_the_distance_to_the_rim_of_the_hole_only() {
        let params = TrainParams {
            hole_distance: true,
            hks_steps: Vec::new(),
            ..TrainParams::default()
        };
        let layout = layout(&params, false);
        assert_eq!(layout.last(), Some(&Feature::HoleDistance));
        let plane = primitives::height_field(41, 41, 20.0, |_, _| 0.0);
        let inside = |t: &[u32; 3]| {
            t.iter().all(|&v| {
                let p = plane.positions[v as usize];
                p[0].abs() <= 3.0 + 1e-9 && p[2].abs() <= 3.0 + 1e-9
            })
        };
        let holed = Mesh::new(
            plane.positions.clone(),
            plane
                .triangles
                .iter()
                .filter(|t| !inside(t))
                .copied()
                .collect(),
        );
        let at = |m: &Mesh, x: f64, z: f64| {
            m.positions
                .iter()
                .position(|p| (p[0] - x).abs() < 1e-9 && (p[2] - z).abs() < 1e-9)
                .unwrap()
        };
        let read = |m: &Mesh, x: f64, z: f64| {
            let features = local_features(m, &Default::default()).unwrap();
            let source = Source::new(&params.relief, m, &features);
            let mut out = Vec::new();
            source.descriptor(&layout, at(m, x, z), &mut out);
            *out.last().unwrap()
        };
        for (x, z, want) in [
            (3.0, 0.0, 0.0),
            (-3.0, 2.0, 0.0),
            (8.0, 0.0, 5.0),
            (0.0, -12.0, 9.0),
            (6.0, 7.0, 5.0),
            (15.0, 15.0, HOLE_MAX_MM),
            (20.0, 0.0, HOLE_MAX_MM),
        ] {
            let got = read(&holed, x, z);
            assert!((got - want).abs() < 1e-9, "({x}, {z}): {got} vs {want}");
        }
        assert_eq!(read(&plane, 8.0, 0.0), HOLE_MAX_MM);
        assert_eq!(read(&plane, 20.0, 0.0), HOLE_MAX_MM);
    }

    /// On the plane y = 0.3 x - 0.2 z the relief at radius r in direction
    /// k is exactly 0.3 r cos(45 k) - 0.2 r sin(45 k); off the plane it
    /// reads as a drop of r.
    #[test]
    fn relief_of_a_tilted_plane_is_its_slope_times_the_offset() {
        let plane = primitives::height_field(41, 41, 20.0, |x, z| 0.3 * x - 0.2 * z);
        let features = local_features(&plane, &Default::default()).unwrap();
        let params = TrainParams {
            relief: vec![2.0, 5.0],
            ..TrainParams::default()
        };
        let layout = layout(&params, false);
        let source = Source::new(&params.relief, &plane, &features);
        let centre = plane
            .positions
            .iter()
            .position(|p| p[0].abs() < 1e-9 && p[2].abs() < 1e-9)
            .unwrap();
        let mut out = Vec::new();
        source.descriptor(&layout, centre, &mut out);
        let first = layout
            .iter()
            .position(|f| *f == Feature::Relief(0))
            .unwrap();
        assert_eq!(out.len() - first, 2 * RELIEF_DIRECTIONS);
        for (i, got) in out[first..].iter().enumerate() {
            let r = params.relief[i / RELIEF_DIRECTIONS];
            let a = std::f64::consts::TAU * (i % RELIEF_DIRECTIONS) as f64 / 8.0;
            let want = 0.3 * r * a.cos() - 0.2 * r * a.sin();
            assert!((got - want).abs() < 1e-9, "entry {i}: {got} vs {want}");
        }
        // A corner vertex: the offsets outside the plane read -r.
        let corner = plane
            .positions
            .iter()
            .position(|p| p[0] > 19.9 && p[2] > 19.9)
            .unwrap();
        out.clear();
        source.descriptor(&layout, corner, &mut out);
        // Direction 1 (45 degrees, toward +x and +z) leaves the plane.
        assert_eq!(out[first + 1], -2.0);
        assert_eq!(out[first + RELIEF_DIRECTIONS + 1], -5.0);
    }
}
