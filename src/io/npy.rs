//! A reader for NumPy `.npy` arrays (format 1.0 and 2.0, little-endian,
//! C order) of `f4`, `f8`, `u4` or `i4`, enough for the shape models in the
//! sample data (the Surrey Face Model ships as `.npy` files).

use crate::error::{Error, Location, Result};
use std::path::Path;

/// An array read from a `.npy` file, as f64 values with its shape.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    /// The values in C order.
    pub data: Vec<f64>,
    /// The shape.
    pub shape: Vec<usize>,
}

/// Reads `path`.
pub fn read(path: &Path) -> Result<NpyArray> {
    let b = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse(&b, path)
}

/// Parses the bytes of a `.npy` file; `path` names it in errors.
pub fn parse(b: &[u8], path: &Path) -> Result<NpyArray> {
    let bad = |at: u64, expected: &str, found: String| {
        Error::format(
            path,
            Location::Byte(at),
            expected,
            found,
            "is this a NumPy .npy file?",
        )
    };
    if b.len() < 10 || &b[..6] != b"\x93NUMPY" {
        return Err(bad(
            0,
            "the magic string \\x93NUMPY",
            "something else".into(),
        ));
    }
    let (hlen, start) = match b[6] {
        1 => (u16::from_le_bytes([b[8], b[9]]) as usize, 10),
        2 | 3 if b.len() >= 12 => (u32::from_le_bytes([b[8], b[9], b[10], b[11]]) as usize, 12),
        v => return Err(bad(6, "format version 1, 2 or 3", format!("version {v}"))),
    };
    let header = b
        .get(start..start + hlen)
        .and_then(|h| std::str::from_utf8(h).ok())
        .ok_or_else(|| {
            bad(
                start as u64,
                "a text header",
                "a truncated or binary header".into(),
            )
        })?;
    let field = |name: &str| header.split(&format!("'{name}':")).nth(1).map(str::trim);
    let descr = field("descr")
        .and_then(|d| d.split('\'').nth(1))
        .ok_or_else(|| bad(start as u64, "a 'descr' entry", header.to_string()))?;
    if field("fortran_order").is_some_and(|f| f.starts_with("True")) {
        return Err(bad(start as u64, "C order", "Fortran order".into()));
    }
    let shape: Vec<usize> = field("shape")
        .and_then(|s| s.strip_prefix('('))
        .and_then(|s| s.split(')').next())
        .ok_or_else(|| bad(start as u64, "a 'shape' entry", header.to_string()))?
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| s.trim().parse::<usize>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| bad(start as u64, "integer dimensions", header.to_string()))?;
    let data = &b[start + hlen..];
    let width = match descr {
        "<f4" | "<u4" | "<i4" => 4,
        "<f8" => 8,
        d => {
            return Err(bad(
                start as u64,
                "dtype <f4, <f8, <u4 or <i4",
                d.to_string(),
            ))
        }
    };
    // Checked: a header may claim any shape.
    let n = shape
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .filter(|n| {
            n.checked_mul(width)
                .is_some_and(|bytes| bytes <= data.len())
        })
        .ok_or_else(|| {
            bad(
                (start + hlen) as u64,
                &format!("the values of shape {shape:?}, {width} bytes each"),
                format!("{} bytes", data.len()),
            )
        })?;
    let w = |c: &[u8]| -> [u8; 4] { [c[0], c[1], c[2], c[3]] };
    let values = data[..n * width].chunks_exact(width);
    let data = match descr {
        "<f4" => values.map(|c| f32::from_le_bytes(w(c)) as f64).collect(),
        "<u4" => values.map(|c| u32::from_le_bytes(w(c)) as f64).collect(),
        "<i4" => values.map(|c| i32::from_le_bytes(w(c)) as f64).collect(),
        _ => values
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect(),
    };
    Ok(NpyArray { data, shape })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn npy(descr: &str, shape: &str, payload: &[u8]) -> Vec<u8> {
        let mut h = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
        while (10 + h.len() + 1) % 64 != 0 {
            h.push(' ');
        }
        h.push('\n');
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend((h.len() as u16).to_le_bytes());
        b.extend(h.as_bytes());
        b.extend(payload);
        b
    }

    #[test]
    fn reads_f4_and_u4_arrays_and_refuses_truncation() {
        let payload: Vec<u8> = [1.5f32, -2.0, 3.25, 0.0, 7.0, 8.0]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let a = parse(&npy("<f4", "(2, 3)", &payload), Path::new("a.npy")).unwrap();
        assert_eq!(a.shape, vec![2, 3]);
        assert_eq!(a.data, vec![1.5, -2.0, 3.25, 0.0, 7.0, 8.0]);
        let p: Vec<u8> = [4u32, 5].iter().flat_map(|v| v.to_le_bytes()).collect();
        assert_eq!(
            parse(&npy("<u4", "(2,)", &p), Path::new("b.npy"))
                .unwrap()
                .data,
            vec![4.0, 5.0]
        );
        let e = parse(&npy("<f4", "(2, 3)", &payload[..8]), Path::new("c.npy")).unwrap_err();
        assert!(
            e.to_string().contains("c.npy") && e.to_string().contains("byte"),
            "{e}"
        );
        assert!(parse(b"not numpy", Path::new("d.npy")).is_err());
    }
}
