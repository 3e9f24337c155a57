//! Conversion from an input's axes and units to the canonical frame.
//!
//! Canonical frame: +z up, +y toward the viewer (the face looks along +y),
//! millimetres. The third axis is x = y × z, so the frame is right-handed
//! and conversion is a rotation (triangle winding and outward normals are
//! kept). In this frame +x points to the viewer's *left*, i.e. the
//! subject's right. `DESIGN.md` asked for +x to the viewer's right together
//! with +y front and +z up; those three cannot form a right-handed frame, and
//! a left-handed one would mirror every face when loaded into ordinary tools,
//! so we keep right-handedness and document the x direction instead.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// A signed coordinate axis of the input, such as `+y` or `-z`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct SignedAxis {
    /// 0 = x, 1 = y, 2 = z.
    pub axis: usize,
    /// +1 or -1.
    pub sign: f64,
}

impl SignedAxis {
    /// The unit vector of this axis in input coordinates.
    pub fn vector(self) -> [f64; 3] {
        let mut v = [0.0; 3];
        v[self.axis] = self.sign;
        v
    }
}

impl FromStr for SignedAxis {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let t = s.trim();
        let (sign, rest) = match t.as_bytes().first() {
            Some(b'+') => (1.0, &t[1..]),
            Some(b'-') => (-1.0, &t[1..]),
            _ => (1.0, t),
        };
        let axis = match rest {
            "x" | "X" => 0,
            "y" | "Y" => 1,
            "z" | "Z" => 2,
            _ => {
                return Err(format!(
                    "`{s}` is not an axis; expected one of +x, -x, +y, -y, +z, -z"
                ))
            }
        };
        Ok(SignedAxis { axis, sign })
    }
}

impl TryFrom<String> for SignedAxis {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl From<SignedAxis> for String {
    fn from(a: SignedAxis) -> String {
        a.to_string()
    }
}

impl fmt::Display for SignedAxis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = if self.sign > 0.0 { '+' } else { '-' };
        write!(f, "{s}{}", ["x", "y", "z"][self.axis])
    }
}

/// An input axis as a recipe or `--up`/`--front` gives it: a signed axis,
/// or `auto`, the frame found per scan by fitting an average face
/// (`landmarks::pose::estimate_frame`, docs/pose.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum AxisChoice {
    /// This axis.
    Given(SignedAxis),
    /// Found per scan.
    Auto,
}

impl FromStr for AxisChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s.trim().eq_ignore_ascii_case("auto") {
            return Ok(AxisChoice::Auto);
        }
        s.parse().map(AxisChoice::Given).map_err(|_| {
            format!("`{s}` is not an axis; expected one of +x, -x, +y, -y, +z, -z or auto")
        })
    }
}

impl TryFrom<String> for AxisChoice {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl From<AxisChoice> for String {
    fn from(a: AxisChoice) -> String {
        match a {
            AxisChoice::Given(x) => x.to_string(),
            AxisChoice::Auto => "auto".into(),
        }
    }
}

/// The frame an input declares: its up and front axes, or found per scan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Orientation {
    /// These axes.
    Declared(SignedAxis, SignedAxis),
    /// Found per scan (`up = "auto"`).
    Auto,
}

impl Orientation {
    /// The canonical frame's axes: +z up, +y front (the command line's
    /// and the recipe's default).
    pub fn canonical() -> Orientation {
        Orientation::Declared(
            SignedAxis { axis: 2, sign: 1.0 },
            SignedAxis { axis: 1, sign: 1.0 },
        )
    }

    /// The orientation the strings `up` and `front` give, as `--up` and
    /// `--front` take them (`front` None: not given); errors name them.
    pub fn parse(up: &str, front: Option<&str>) -> crate::Result<Self> {
        let up: AxisChoice = up
            .parse()
            .map_err(|e: String| crate::Error::setting("--up", e))?;
        let front: Option<AxisChoice> = front
            .map(|f| {
                f.parse()
                    .map_err(|e: String| crate::Error::setting("--front", e))
            })
            .transpose()?;
        Orientation::new(up, front)
            .map_err(|e| crate::Error::setting("--up/--front", e.into_message()))
    }

    /// The orientation `up` and `front` give (`front` None: not given,
    /// +y unless `up` is `auto`). `auto` goes with `auto` or no front: the
    /// search finds both axes, so a given front with `up = "auto"` (or a
    /// front `auto` with a given up) is refused with what to write.
    pub fn new(up: AxisChoice, front: Option<AxisChoice>) -> crate::Result<Self> {
        let y = SignedAxis { axis: 1, sign: 1.0 };
        match (up, front) {
            (AxisChoice::Auto, None | Some(AxisChoice::Auto)) => Ok(Orientation::Auto),
            (AxisChoice::Auto, Some(AxisChoice::Given(f))) => Err(crate::Error::setting("frame", format!(
                "up = auto finds the front too, so front = {f} cannot be given with it; leave the front out (or give both axes)"
            ))),
            (AxisChoice::Given(u), Some(AxisChoice::Auto)) => Err(crate::Error::setting("frame", format!(
                "front = auto needs up = auto (the search finds both), not up = {u}"
            ))),
            (AxisChoice::Given(u), f) => {
                let f = match f {
                    Some(AxisChoice::Given(f)) => f,
                    _ => y,
                };
                if u.axis == f.axis {
                    return Err(crate::Error::setting("frame", format!("up ({u}) and front ({f}) must be different axes")));
                }
                Ok(Orientation::Declared(u, f))
            }
        }
    }

    /// The transform from the input to the canonical frame, in mm: the
    /// declared axes', or for `Auto` the input's axes as they are (the
    /// frame search turns each scan afterwards).
    pub fn transform(self, mm_per_unit: f64) -> crate::Result<FrameTransform> {
        match self {
            Orientation::Declared(u, f) => FrameTransform::new(u, f, mm_per_unit),
            Orientation::Auto => FrameTransform::new(
                SignedAxis { axis: 2, sign: 1.0 },
                SignedAxis { axis: 1, sign: 1.0 },
                mm_per_unit,
            ),
        }
    }

    /// Whether the frame is found per scan.
    pub fn is_auto(self) -> bool {
        self == Orientation::Auto
    }
}

/// A rigid rotation plus uniform scale from input coordinates to the
/// canonical frame in millimetres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameTransform {
    /// Rows are the canonical x, y, z axes expressed in input coordinates.
    pub rows: [[f64; 3]; 3],
    /// Millimetres per input unit.
    pub mm_per_unit: f64,
}

impl FrameTransform {
    /// The same axes, for coordinates in `units` (a landmark file's own
    /// units, beside a mesh in others).
    pub fn in_units(&self, units: Units) -> FrameTransform {
        FrameTransform {
            rows: self.rows,
            mm_per_unit: units.mm(),
        }
    }

    /// The transform for an input whose `up` and `front` axes are given,
    /// in units of `mm_per_unit` millimetres. Fails when up and front are
    /// the same axis.
    pub fn new(up: SignedAxis, front: SignedAxis, mm_per_unit: f64) -> crate::Result<Self> {
        if up.axis == front.axis {
            return Err(crate::Error::setting(
                "frame",
                format!("up ({up}) and front ({front}) must be different axes"),
            ));
        }
        if !(mm_per_unit.is_finite() && mm_per_unit > 0.0) {
            return Err(crate::Error::setting(
                "frame",
                format!("the unit scale must be positive, not {mm_per_unit}"),
            ));
        }
        let z = up.vector();
        let y = front.vector();
        let x = crate::mesh::cross(y, z);
        Ok(FrameTransform {
            rows: [x, y, z],
            mm_per_unit,
        })
    }

    /// The identity (input already canonical, in mm).
    pub fn identity() -> Self {
        FrameTransform {
            rows: [[1., 0., 0.], [0., 1., 0.], [0., 0., 1.]],
            mm_per_unit: 1.0,
        }
    }

    /// Maps an input point to the canonical frame in mm.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.rows;
        let s = self.mm_per_unit;
        [
            s * crate::mesh::dot(r[0], p),
            s * crate::mesh::dot(r[1], p),
            s * crate::mesh::dot(r[2], p),
        ]
    }

    /// Maps a canonical point in mm back to input coordinates.
    pub fn invert(&self, q: [f64; 3]) -> [f64; 3] {
        let r = &self.rows;
        let s = 1.0 / self.mm_per_unit;
        let mut p = [0.0; 3];
        for k in 0..3 {
            p[k] = s * (r[0][k] * q[0] + r[1][k] * q[1] + r[2][k] * q[2]);
        }
        p
    }
}

/// Length units an input may be in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Units {
    /// Millimetres.
    Mm,
    /// Centimetres.
    Cm,
    /// Metres.
    M,
}

impl FromStr for Units {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "mm" => Ok(Units::Mm),
            "cm" => Ok(Units::Cm),
            "m" => Ok(Units::M),
            _ => Err(format!("units must be mm, cm or m, not {s}")),
        }
    }
}

impl Units {
    /// Millimetres per unit.
    pub fn mm(self) -> f64 {
        match self {
            Units::Mm => 1.0,
            Units::Cm => 10.0,
            Units::M => 1000.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_and_orientations_parse_from_the_command_line_s_words() {
        assert_eq!("cm".parse::<Units>().unwrap().mm(), 10.0);
        assert_eq!(
            "inch".parse::<Units>().unwrap_err(),
            "units must be mm, cm or m, not inch"
        );
        assert_eq!(Orientation::parse("auto", None).unwrap(), Orientation::Auto);
        let e = Orientation::parse("+y", Some("+y"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("--up/--front: "), "{e}");
        let e = Orientation::parse("up", None).unwrap_err().to_string();
        assert!(e.starts_with("--up: `up` is not an axis"), "{e}");
    }

    #[test]
    fn sfm_frame_maps_to_canonical_by_a_rotation() {
        // SFM: +y up, +z toward the viewer.
        let t = FrameTransform::new("+y".parse().unwrap(), "+z".parse().unwrap(), 1.0).unwrap();
        assert_eq!(t.apply([0., 1., 0.]), [0., 0., 1.]);
        assert_eq!(t.apply([0., 0., 1.]), [0., 1., 0.]);
        // x = y × z in canonical terms: input x maps to canonical -x.
        assert_eq!(t.apply([1., 0., 0.]), [-1., 0., 0.]);
        let r = t.rows;
        let det = crate::mesh::dot(r[0], crate::mesh::cross(r[1], r[2]));
        assert!((det - 1.0).abs() < 1e-15);
        let p = [0.3, -2.0, 5.5];
        let q = t.invert(t.apply(p));
        assert!(crate::mesh::dist(p, q) < 1e-12);
    }

    #[test]
    fn auto_goes_with_auto_or_no_front() {
        let a = |s: &str| s.parse::<AxisChoice>().unwrap();
        assert_eq!(
            Orientation::new(a("auto"), None).unwrap(),
            Orientation::Auto
        );
        assert_eq!(
            Orientation::new(a("AUTO"), Some(a("auto"))).unwrap(),
            Orientation::Auto
        );
        let e = Orientation::new(a("auto"), Some(a("+z")))
            .unwrap_err()
            .to_string();
        assert!(e.contains("leave the front out"), "{e}");
        let e = Orientation::new(a("+y"), Some(a("auto")))
            .unwrap_err()
            .to_string();
        assert!(e.contains("needs up = auto"), "{e}");
        let axis = |s: &str| s.parse::<SignedAxis>().unwrap();
        // No front: +y, as before `auto` existed.
        assert_eq!(
            Orientation::new(a("+z"), None).unwrap(),
            Orientation::Declared(axis("+z"), axis("+y"))
        );
        assert!(Orientation::new(a("+y"), None).is_err());
        assert_eq!(
            Orientation::Auto.transform(10.0).unwrap(),
            FrameTransform {
                rows: FrameTransform::identity().rows,
                mm_per_unit: 10.0
            }
        );
        let e = "+w".parse::<AxisChoice>().unwrap_err();
        assert!(e.contains("or auto"), "{e}");
        assert_eq!(String::from(a("auto")), "auto");
        assert_eq!(String::from(a("-x")), "-x");
    }

    #[test]
    fn same_up_and_front_is_refused() {
        assert!(FrameTransform::new("+y".parse().unwrap(), "-y".parse().unwrap(), 1.0).is_err());
        assert!("+w".parse::<SignedAxis>().is_err());
    }
}
