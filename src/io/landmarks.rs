//! JSON landmark files (`*.landmarks.json`, `schemas/landmarks.md`).
//!
//! A landmark file gives named 3D points on one scan:
//! `{"units": "mm", "landmarks": {"pronasal": [x, y, z], ...}}`. Names are
//! the 16 [`LandmarkName`]s; any subset is allowed (the registration stage
//! checks that enough are present). Other top-level fields (`source`,
//! `approximate`, `ljson_index`, ...) are accepted and ignored. Every error
//! names the file and either the JSON line (syntax) or the key
//! (`landmarks.pronasal`). [`to_json`] writes a canonical, deterministic
//! form that [`parse`] reads back exactly.

use crate::anatomy::{LandmarkName, Landmarks};
use crate::error::{Error, Location, Result};
use crate::frame::Units;
use serde::de::{Deserializer, MapAccess, Visitor};
use serde::Deserialize;
use std::fmt::{self, Write as _};
use std::path::Path;

/// The content of a landmark file.
#[derive(Debug, Clone, PartialEq)]
pub struct LandmarkFile {
    /// The unit of the coordinates.
    pub units: Units,
    /// The named points.
    pub landmarks: Landmarks,
}

/// Reads and checks a landmark file.
pub fn read(path: &Path) -> Result<LandmarkFile> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let text = std::str::from_utf8(&bytes).map_err(|e| {
        Error::format(
            path,
            Location::Byte(e.valid_up_to() as u64),
            "a JSON landmark file (UTF-8 text)",
            "bytes that are not valid UTF-8",
            "save the file as UTF-8",
        )
    })?;
    parse(text, path)
}

/// The raw document: `landmarks` keeps its entries in file order so that
/// duplicates can be reported; unknown fields are ignored.
#[derive(Deserialize)]
struct Raw {
    units: Option<serde_json::Value>,
    landmarks: Option<Entries>,
}

struct Entries(Vec<(String, serde_json::Value)>);

impl<'de> Deserialize<'de> for Entries {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Entries;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("an object mapping landmark names to [x, y, z]")
            }
            fn visit_map<A: MapAccess<'de>>(
                self,
                mut m: A,
            ) -> std::result::Result<Entries, A::Error> {
                let mut v = Vec::new();
                while let Some(kv) = m.next_entry::<String, serde_json::Value>()? {
                    v.push(kv);
                }
                Ok(Entries(v))
            }
        }
        d.deserialize_map(V)
    }
}

/// Parses the text of a landmark file; `path` is used in errors only.
pub fn parse(text: &str, path: &Path) -> Result<LandmarkFile> {
    // (A struct also deserializes from a JSON array; only objects are wanted,
    // which the check after parsing enforces.)
    let raw: Raw = serde_json::from_str(text).map_err(|e| {
        let msg = e.to_string();
        // serde_json appends " at line L column C"; keep the column only.
        let msg = match msg.rfind(" at line ") {
            Some(i) => msg[..i].to_string(),
            None => msg,
        };
        let line = e.line();
        Error::format(
            path,
            if line > 0 {
                Location::Line(line)
            } else {
                Location::File
            },
            "a JSON object {\"units\": \"mm\", \"landmarks\": {\"<name>\": [x, y, z], ...}}",
            format!("{msg} (column {})", e.column()),
            "fix the JSON syntax; see schemas/landmarks.md",
        )
    })?;

    if !text.trim_start().starts_with('{') {
        return Err(Error::format(
            path,
            Location::Line(1),
            "a JSON object `{...}`",
            "an array",
            "the file must be one object with `units` and `landmarks`",
        ));
    }

    let units = match raw.units {
        None => {
            return Err(Error::format(
                path,
                Location::Key("units".into()),
                "a `units` field: \"mm\", \"cm\" or \"m\"",
                "no `units` field",
                "add \"units\": \"mm\" (or the unit the coordinates are in)",
            ))
        }
        Some(v) => serde_json::from_value::<Units>(v.clone()).map_err(|_| {
            Error::format(
                path,
                Location::Key("units".into()),
                "\"mm\", \"cm\" or \"m\"",
                v.to_string(),
                "write the unit in lower case, as one of the three",
            )
        })?,
    };
    let Some(Entries(entries)) = raw.landmarks else {
        return Err(Error::format(
            path,
            Location::Key("landmarks".into()),
            "a `landmarks` object mapping names to [x, y, z]",
            "no `landmarks` field",
            "add \"landmarks\": {\"pronasal\": [x, y, z], ...} (it may be empty)",
        ));
    };
    let mut landmarks = Landmarks::new();
    for (name, value) in entries {
        let key = Location::Key(format!("landmarks.{name}"));
        let lm: LandmarkName = name.parse().map_err(|_| {
            Error::format(
                path,
                key.clone(),
                format!("one of the landmark names {}", LandmarkName::all_names()),
                format!("`{name}`"),
                "rename the entry to one of these names (right and left are the subject's) or remove it",
            )
        })?;
        if landmarks.get(lm).is_some() {
            return Err(Error::format(
                path,
                key,
                "each landmark at most once",
                format!("`{name}` a second time"),
                "remove one of the two entries",
            ));
        }
        let p = value.as_array().filter(|a| a.len() == 3).and_then(|a| {
            let v: Vec<f64> = a.iter().filter_map(|x| x.as_f64()).collect();
            (v.len() == 3 && v.iter().all(|x| x.is_finite())).then(|| [v[0], v[1], v[2]])
        });
        let Some(p) = p else {
            return Err(Error::format(
                path,
                key,
                "[x, y, z]: an array of 3 finite numbers",
                value.to_string(),
                "give the point's three coordinates",
            ));
        };
        landmarks.insert(lm, p);
    }
    // serde_json (without its `float_roundtrip` feature) may round the last
    // bit of some numbers; take the coordinates again from their text with
    // Rust's correctly rounded parser, so that values round-trip exactly.
    if let Some(exact) = exact_coordinates(text) {
        for (name, p) in exact {
            if let Ok(lm) = name.parse::<LandmarkName>() {
                if landmarks.get(lm).is_some() {
                    landmarks.insert(lm, p);
                }
            }
        }
    }
    Ok(LandmarkFile { units, landmarks })
}

/// The `[x, y, z]` entries of the top-level `landmarks` object of `text`
/// (which serde_json has already accepted), parsed from their digits.
/// `None` if the text does not have the expected shape.
fn exact_coordinates(text: &str) -> Option<Vec<(String, [f64; 3])>> {
    let mut w = Walk {
        s: text.as_bytes(),
        i: 0,
    };
    let mut out = Vec::new();
    w.expect(b'{')?;
    loop {
        w.ws();
        if w.eat(b'}') {
            return Some(out);
        }
        let key = w.string()?;
        w.expect(b':')?;
        w.ws();
        if key == "landmarks" && w.peek() == Some(b'{') {
            w.i += 1;
            loop {
                w.ws();
                if w.eat(b'}') {
                    break;
                }
                let name = w.string()?;
                w.expect(b':')?;
                w.ws();
                if w.peek() == Some(b'[') {
                    w.i += 1;
                    let mut p = [0f64; 3];
                    let mut k = 0;
                    loop {
                        w.ws();
                        if w.eat(b']') {
                            break;
                        }
                        let v = w.number()?;
                        if k < 3 {
                            p[k] = v;
                        }
                        k += 1;
                        w.ws();
                        w.eat(b',');
                    }
                    if k == 3 {
                        out.push((name, p));
                    }
                } else {
                    w.skip_value()?;
                }
                w.ws();
                w.eat(b',');
            }
        } else {
            w.skip_value()?;
        }
        w.ws();
        w.eat(b',');
    }
}

/// A minimal walker over JSON text that serde_json has already validated.
struct Walk<'a> {
    s: &'a [u8],
    i: usize,
}

impl Walk<'_> {
    fn peek(&self) -> Option<u8> {
        self.s.get(self.i).copied()
    }

    fn ws(&mut self) {
        while matches!(self.peek(), Some(b' ' | b'\t' | b'\n' | b'\r')) {
            self.i += 1;
        }
    }

    fn eat(&mut self, c: u8) -> bool {
        let hit = self.peek() == Some(c);
        if hit {
            self.i += 1;
        }
        hit
    }

    fn expect(&mut self, c: u8) -> Option<()> {
        self.ws();
        self.eat(c).then_some(())
    }

    /// A string token, decoded (escapes through serde_json).
    fn string(&mut self) -> Option<String> {
        let start = self.i;
        if !self.eat(b'"') {
            return None;
        }
        loop {
            match self.peek()? {
                b'\\' => self.i += 2,
                b'"' => {
                    self.i += 1;
                    break;
                }
                _ => self.i += 1,
            }
        }
        let raw = std::str::from_utf8(self.s.get(start..self.i)?).ok()?;
        serde_json::from_str(raw).ok()
    }

    /// A number token, parsed with Rust's correctly rounded parser.
    fn number(&mut self) -> Option<f64> {
        let start = self.i;
        while matches!(
            self.peek(),
            Some(b'-' | b'+' | b'.' | b'e' | b'E' | b'0'..=b'9')
        ) {
            self.i += 1;
        }
        std::str::from_utf8(self.s.get(start..self.i)?)
            .ok()?
            .parse()
            .ok()
    }

    /// Skips any value.
    fn skip_value(&mut self) -> Option<()> {
        self.ws();
        match self.peek()? {
            b'"' => {
                self.string()?;
            }
            b'{' | b'[' => {
                let mut depth = 0usize;
                loop {
                    match self.peek()? {
                        b'{' | b'[' => {
                            depth += 1;
                            self.i += 1;
                        }
                        b'}' | b']' => {
                            depth -= 1;
                            self.i += 1;
                            if depth == 0 {
                                break;
                            }
                        }
                        b'"' => {
                            self.string()?;
                        }
                        _ => self.i += 1,
                    }
                }
            }
            _ => {
                while !matches!(self.peek(), None | Some(b',' | b'}' | b']')) {
                    self.i += 1;
                }
            }
        }
        Some(())
    }
}

/// The canonical JSON of a landmark set: `units` first, then `landmarks` in
/// [`LandmarkName::ALL`] order, coordinates in shortest round-trip form,
/// two-space indentation, a final newline. Non-finite coordinates (which
/// JSON cannot hold) are written as `null`, which [`parse`] refuses; use
/// [`write()`] to have them rejected up front.
pub fn to_json(units: Units, lm: &Landmarks) -> String {
    let units = serde_json::to_string(&units).unwrap_or_else(|_| "\"mm\"".into());
    let mut s = String::new();
    let _ = write!(s, "{{\n  \"units\": {units},\n  \"landmarks\": {{");
    let mut first = true;
    for name in LandmarkName::ALL {
        let Some(p) = lm.get(name) else { continue };
        let num = |x: f64| serde_json::to_string(&x).unwrap_or_else(|_| "null".into());
        let _ = write!(
            s,
            "{}\n    \"{}\": [{}, {}, {}]",
            if first { "" } else { "," },
            name.as_str(),
            num(p[0]),
            num(p[1]),
            num(p[2])
        );
        first = false;
    }
    s.push_str(if first { "}\n}\n" } else { "\n  }\n}\n" });
    s
}

/// Writes a landmark file (atomically, see [`crate::io::write_atomic`]).
/// Fails on a non-finite coordinate.
pub fn write(path: &Path, units: Units, lm: &Landmarks) -> Result<()> {
    if let Some((name, p)) = lm.0.iter().find(|(_, p)| !p.iter().all(|c| c.is_finite())) {
        return Err(Error::input(
            path.display().to_string(),
            format!("landmark {name} has a non-finite coordinate {p:?}; JSON cannot store it"),
        ));
    }
    crate::io::write_atomic(path, to_json(units, lm).as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn samples() -> PathBuf {
        let dir = std::env::var("FACECORPUS_SAMPLES")
            .map(PathBuf::from)
            .unwrap_or_else(|_| {
                PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data"))
            });
        assert!(
            dir.is_dir(),
            "sample data not found at {} (set FACECORPUS_SAMPLES to the shared data folder)",
            dir.display()
        );
        dir
    }

    fn p() -> PathBuf {
        PathBuf::from("/scans/face.landmarks.json")
    }

    fn err(s: &str) -> String {
        let e = parse(s, &p()).expect_err("expected an error").to_string();
        assert!(e.contains("/scans/face.landmarks.json"), "no path in: {e}");
        e
    }

    #[test]
    fn real_files_read() {
        let d = samples();
        let t = read(&d.join("meshmonk/Template.landmarks.json")).unwrap();
        assert_eq!(t.units, Units::Mm);
        assert_eq!(t.landmarks.len(), 5);
        assert_eq!(
            t.landmarks.get(LandmarkName::Pronasal),
            Some([1.9291, 18.14, 53.572])
        );
        let f = read(&d.join("meshmonk/DemoFace.landmarks.json")).unwrap();
        assert_eq!(f.landmarks.len(), 5);
        assert_eq!(
            f.landmarks.get(LandmarkName::CheilionLeft),
            Some([45.325, -16.024, 89.936])
        );
        // james has `approximate` and `ljson_index`, which are ignored.
        let j = read(&d.join("menpo3d/james.landmarks.json")).unwrap();
        assert_eq!(j.landmarks.len(), 12);
        assert_eq!(
            j.landmarks.get(LandmarkName::Pogonion),
            Some([-15.907, -114.396, -13.5651])
        );
        assert!(j.landmarks.get(LandmarkName::ForeheadTop).is_none());
    }

    #[test]
    fn round_trip_is_exact_and_ordered() {
        let mut lm = Landmarks::new();
        lm.insert(LandmarkName::AlareLeft, [0.1, -1e-300, 1e300]);
        lm.insert(
            LandmarkName::ForeheadTop,
            [1.0 / 3.0, -0.0, 123_456_789.123_456_79],
        );
        lm.insert(LandmarkName::Pronasal, [2f64.sqrt(), 0.0, -7.0]);
        // 17 significant digits: where a best-effort float parser can slip.
        lm.insert(
            LandmarkName::Nasion,
            [0.12345678901234566, 9007199254740993.0, 5e-324],
        );
        lm.insert(
            LandmarkName::Subnasal,
            [
                2.2250738585072014e-308,
                1.7976931348623157e308,
                0.30000000000000004,
            ],
        );
        let s = to_json(Units::Cm, &lm);
        let back = parse(&s, &p()).unwrap();
        assert_eq!(back.units, Units::Cm);
        assert_eq!(back.landmarks, lm);
        for (a, b) in back.landmarks.0.values().zip(lm.0.values()) {
            for k in 0..3 {
                assert_eq!(a[k].to_bits(), b[k].to_bits());
            }
        }
        // Canonical order and form.
        let f = s.find("forehead_top").unwrap();
        let n = s.find("pronasal").unwrap();
        let a = s.find("alare_left").unwrap();
        assert!(f < n && n < a, "{s}");
        assert!(
            s.starts_with("{\n  \"units\": \"cm\",\n  \"landmarks\": {\n    \"forehead_top\": ["),
            "{s}"
        );
        assert_eq!(to_json(Units::Cm, &lm), s);
        // Empty sets are fine.
        let e = to_json(Units::M, &Landmarks::new());
        let back = parse(&e, &p()).unwrap();
        assert!(back.landmarks.is_empty());
        assert_eq!(back.units, Units::M);
    }

    #[test]
    fn write_and_read_a_file() {
        let dir = std::env::temp_dir().join(format!("facecorpus-lm-{}", std::process::id()));
        let path = dir.join("x.landmarks.json");
        let mut lm = Landmarks::new();
        lm.insert(LandmarkName::Nasion, [1.5, 2.5, -3.25]);
        write(&path, Units::Mm, &lm).unwrap();
        let back = read(&path).unwrap();
        assert_eq!(back.landmarks, lm);
        lm.insert(LandmarkName::Subnasal, [f64::NAN, 0.0, 0.0]);
        let e = write(&path, Units::Mm, &lm).unwrap_err().to_string();
        assert!(
            e.contains("subnasal") && e.contains("x.landmarks.json"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn bad_files_are_explained() {
        let e = err(r#"{"units": "mm", "landmarks": {"nose": [1, 2, 3]}}"#);
        assert!(
            e.contains("landmarks.nose") && e.contains("pronasal") && e.contains("alare_left"),
            "{e}"
        );
        let e = err(r#"{"units": "mm", "landmarks": {"pronasal": [1, 2]}}"#);
        assert!(
            e.contains("landmarks.pronasal") && e.contains("3 finite numbers"),
            "{e}"
        );
        let e = err(r#"{"units": "mm", "landmarks": {"pronasal": [1, "2", 3]}}"#);
        assert!(e.contains("landmarks.pronasal"), "{e}");
        let e = err(r#"{"units": "mm", "landmarks": {"pronasal": [1, 2, null]}}"#);
        assert!(e.contains("landmarks.pronasal"), "{e}");
        let e = err(r#"{"units": "mm", "landmarks": {"pronasal": {"x": 1}}}"#);
        assert!(e.contains("landmarks.pronasal"), "{e}");
        let e = err(r#"{"units": "mm", "landmarks": {"nasion": [1, 2, 3], "nasion": [1, 2, 3]}}"#);
        assert!(
            e.contains("landmarks.nasion") && e.contains("second time"),
            "{e}"
        );
        let e = err(r#"{"units": "mm"}"#);
        assert!(e.contains("`landmarks`"), "{e}");
        let e = err(r#"{"landmarks": {}}"#);
        assert!(e.contains("`units`"), "{e}");
        let e = err(r#"{"units": "inch", "landmarks": {}}"#);
        assert!(e.contains("\"inch\"") && e.contains("\"cm\""), "{e}");
        let e = err(r#"{"units": "MM", "landmarks": {}}"#);
        assert!(e.contains("key `units`"), "{e}");
        let e = err("{\n \"units\": \"mm\",\n \"landmarks\": {\n  \"pronasal\": [1, 2, 3],\n }\n}");
        assert!(e.contains("line 5"), "{e}");
        let e = err("{\n \"units\": \"mm\",\n \"landmarks\": [1, 2]\n}");
        assert!(e.contains("line 3"), "{e}");
        let e = err("{\n \"units\": \"mm\",\n \"landmarks\": {\n");
        assert!(e.contains("line 4") || e.contains("line 3"), "{e}");
        let e = err("[1, 2, 3]");
        assert!(e.contains("line 1"), "{e}");
        let e = err(r#"["mm", {"pronasal": [1, 2, 3]}]"#);
        assert!(e.contains("line 1") && e.contains("object"), "{e}");
        let e = err("");
        assert!(e.contains("/scans/face.landmarks.json"), "{e}");
        let e = err(r#"{"units": "mm", "units": "cm", "landmarks": {}}"#);
        assert!(e.contains("duplicate"), "{e}");
        let e = err(r#"{"units": "mm", "landmarks": {"pronasal": [1, 2, 1e999]}}"#);
        assert!(e.contains("line 1"), "{e}");
    }

    /// The example in `schemas/landmarks.md` reads as the document says.
    #[test]
    fn schema_example_parses() {
        let doc_path = concat!(env!("CARGO_MANIFEST_DIR"), "/schemas/landmarks.md");
        let doc = std::fs::read_to_string(doc_path)
            .unwrap_or_else(|e| panic!("cannot read {doc_path}: {e}"));
        let start = doc.find("```json\n").expect("no json block") + 8;
        let len = doc[start..].find("```").expect("unterminated block");
        let f = parse(&doc[start..start + len], &p()).unwrap();
        assert_eq!(f.units, Units::Mm);
        assert_eq!(f.landmarks.len(), 2);
        assert_eq!(
            f.landmarks.get(LandmarkName::Pronasal),
            Some([1.9291, 18.14, 53.572])
        );
    }

    #[test]
    fn extra_fields_are_ignored() {
        let s = r#"{"source": "x", "approximate": ["nasion (...)"], "ljson_index": {"nasion": 3},
                    "units": "m", "landmarks": {"nasion": [1, 2, 3]}, "anything": null}"#;
        let f = parse(s, &p()).unwrap();
        assert_eq!(f.units, Units::M);
        assert_eq!(f.landmarks.get(LandmarkName::Nasion), Some([1.0, 2.0, 3.0]));
    }

    #[test]
    fn read_reports_missing_and_binary_files() {
        let e = read(Path::new("/nonexistent/a.landmarks.json"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/a.landmarks.json"), "{e}");
        let dir = std::env::temp_dir().join(format!("facecorpus-lmbin-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("b.landmarks.json");
        std::fs::write(&path, b"{\"units\": \xff}").unwrap();
        let e = read(&path).unwrap_err().to_string();
        assert!(
            e.contains("byte 10") && e.contains("b.landmarks.json"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
