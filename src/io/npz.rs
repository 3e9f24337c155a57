//! NumPy `.npz` archives: writing the shape model's arrays so that
//! `numpy.load` reads them, and reading them back.
//!
//! An `.npz` is a zip archive of `.npy` files, one per array (what
//! `numpy.savez` writes). The writer stores the entries uncompressed with
//! a fixed timestamp (1980-01-01 00:00), in the order given, so the same
//! arrays always give the same bytes. It writes no zip64 records: an
//! archive or entry of 4 GiB or more is refused with an error (a model of
//! 500 components over 65,000 vertices in float32 is 390 MB). The reader
//! takes what the writer and `numpy.savez` write (stored entries); a
//! compressed entry (`numpy.savez_compressed`) is refused with a message
//! that says so.
//!
//! Hand-written rather than through the `zip` crate: stored entries need
//! about a hundred lines (CRC-32 comes from `crc32fast`), while that crate
//! brings a dozen dependencies and a newer minimum Rust for features this
//! never uses.

use super::npy::{self, NpyArray};
use crate::error::{Error, Location, Result};
use std::path::Path;

/// The element type of an array to write.
#[derive(Debug, Clone, PartialEq)]
pub enum Values {
    /// `<f4`.
    F32(Vec<f32>),
    /// `<f8`.
    F64(Vec<f64>),
    /// `<u4`.
    U32(Vec<u32>),
}

impl Values {
    fn len(&self) -> usize {
        match self {
            Values::F32(v) => v.len(),
            Values::F64(v) => v.len(),
            Values::U32(v) => v.len(),
        }
    }
}

/// One named array of an archive: `name` without `.npy`, C order.
#[derive(Debug, Clone, PartialEq)]
pub struct Array {
    /// The key `numpy.load(...)[name]` finds it under.
    pub name: String,
    /// The shape (empty for a scalar).
    pub shape: Vec<usize>,
    /// The values in C order; their count is the product of the shape.
    pub values: Values,
}

/// The bytes of one `.npy` file (format 1.0, header padded to 64 bytes).
pub fn npy_bytes(a: &Array) -> Result<Vec<u8>> {
    let n: usize = a.shape.iter().product();
    if n != a.values.len() {
        return Err(Error::input(
            "npy",
            format!(
                "array `{}` has shape {:?} ({n} values) but {} values",
                a.name,
                a.shape,
                a.values.len()
            ),
        ));
    }
    let descr = match a.values {
        Values::F32(_) => "<f4",
        Values::F64(_) => "<f8",
        Values::U32(_) => "<u4",
    };
    let shape = match a.shape.as_slice() {
        [] => "()".to_string(),
        [d] => format!("({d},)"),
        ds => format!(
            "({})",
            ds.iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut h = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + h.len() + 1) % 64 != 0 {
        h.push(' ');
    }
    h.push('\n');
    let mut b = Vec::with_capacity(10 + h.len() + n * 8);
    b.extend_from_slice(b"\x93NUMPY\x01\x00");
    b.extend_from_slice(&(h.len() as u16).to_le_bytes());
    b.extend_from_slice(h.as_bytes());
    match &a.values {
        Values::F32(v) => v.iter().for_each(|x| b.extend_from_slice(&x.to_le_bytes())),
        Values::F64(v) => v.iter().for_each(|x| b.extend_from_slice(&x.to_le_bytes())),
        Values::U32(v) => v.iter().for_each(|x| b.extend_from_slice(&x.to_le_bytes())),
    }
    Ok(b)
}

const LOCAL: u32 = 0x0403_4b50;
const CENTRAL: u32 = 0x0201_4b50;
const END: u32 = 0x0605_4b50;
/// MS-DOS date of 1980-01-01 (day 1, month 1, year 0).
const DOS_DATE: u16 = (1 << 5) | 1;

/// The bytes of an `.npz` holding `arrays` in this order.
pub fn npz_bytes(arrays: &[Array]) -> Result<Vec<u8>> {
    let too_big = |what: &str| {
        Error::output(
            "npz",
            format!(
                "{what} is 4 GiB or more, which needs zip64 (not written); keep fewer components"
            ),
        )
    };
    let mut out = Vec::new();
    let mut central = Vec::new();
    for a in arrays {
        let data = npy_bytes(a)?;
        let name = format!("{}.npy", a.name);
        if name.len() > u16::MAX as usize {
            return Err(Error::output(
                "npz",
                format!("an array name of {} bytes; at most 65,531", a.name.len()),
            ));
        }
        let size =
            u32::try_from(data.len()).map_err(|_| too_big(&format!("array `{}`", a.name)))?;
        let offset = u32::try_from(out.len()).map_err(|_| too_big("the archive"))?;
        let crc = crc32fast::hash(&data);
        let head = |b: &mut Vec<u8>| {
            b.extend_from_slice(&20u16.to_le_bytes()); // version needed: 2.0
            b.extend_from_slice(&0u16.to_le_bytes()); // flags
            b.extend_from_slice(&0u16.to_le_bytes()); // stored
            b.extend_from_slice(&0u16.to_le_bytes()); // time 00:00
            b.extend_from_slice(&DOS_DATE.to_le_bytes());
            b.extend_from_slice(&crc.to_le_bytes());
            b.extend_from_slice(&size.to_le_bytes());
            b.extend_from_slice(&size.to_le_bytes());
            b.extend_from_slice(&(name.len() as u16).to_le_bytes());
            b.extend_from_slice(&0u16.to_le_bytes()); // extra length
        };
        out.extend_from_slice(&LOCAL.to_le_bytes());
        head(&mut out);
        out.extend_from_slice(name.as_bytes());
        out.extend_from_slice(&data);
        central.extend_from_slice(&CENTRAL.to_le_bytes());
        central.extend_from_slice(&20u16.to_le_bytes()); // made by: 2.0
        head(&mut central);
        central.extend_from_slice(&0u16.to_le_bytes()); // comment length
        central.extend_from_slice(&0u16.to_le_bytes()); // disk
        central.extend_from_slice(&0u16.to_le_bytes()); // internal attributes
        central.extend_from_slice(&0u32.to_le_bytes()); // external attributes
        central.extend_from_slice(&offset.to_le_bytes());
        central.extend_from_slice(name.as_bytes());
    }
    let cd_offset = u32::try_from(out.len()).map_err(|_| too_big("the archive"))?;
    let cd_size = u32::try_from(central.len()).map_err(|_| too_big("the directory"))?;
    let count = u16::try_from(arrays.len())
        .map_err(|_| Error::output("npz", "more than 65,535 arrays".to_string()))?;
    out.extend_from_slice(&central);
    out.extend_from_slice(&END.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes());
    out.extend_from_slice(&count.to_le_bytes());
    out.extend_from_slice(&count.to_le_bytes());
    out.extend_from_slice(&cd_size.to_le_bytes());
    out.extend_from_slice(&cd_offset.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes());
    Ok(out)
}

/// Writes `arrays` to `path` as an `.npz` (atomically, as every output).
pub fn write(path: &Path, arrays: &[Array]) -> Result<()> {
    super::write_atomic(path, &npz_bytes(arrays)?)
}

/// Reads every array of the `.npz` at `path`, in archive order.
pub fn read(path: &Path) -> Result<Vec<(String, NpyArray)>> {
    let b = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse(&b, path)
}

/// Parses the bytes of an `.npz`; `path` names it in errors.
pub fn parse(b: &[u8], path: &Path) -> Result<Vec<(String, NpyArray)>> {
    let bad = |at: usize, expected: &str, found: String| {
        Error::format(
            path,
            Location::Byte(at as u64),
            expected,
            found,
            "is this a NumPy .npz archive (numpy.savez)?",
        )
    };
    let u16_at = |at: usize| b.get(at..at + 2).map(|s| u16::from_le_bytes([s[0], s[1]]));
    let u32_at = |at: usize| {
        b.get(at..at + 4)
            .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    };
    // The end record: the last 22 bytes, or earlier when a comment follows.
    let lowest = b.len().saturating_sub(22 + 65_535);
    let end = (lowest..=b.len().saturating_sub(22))
        .rev()
        .find(|&i| u32_at(i) == Some(END))
        .ok_or_else(|| {
            bad(
                b.len(),
                "a zip end-of-directory record",
                "none (not a zip archive, or truncated)".into(),
            )
        })?;
    let field = |at: usize, what: &str| {
        u16_at(at).ok_or_else(|| bad(at, what, "the end of the file".into()))
    };
    let count = field(end + 10, "the entry count")? as usize;
    let mut at = u32_at(end + 16).ok_or_else(|| {
        bad(
            end + 16,
            "the directory offset",
            "the end of the file".into(),
        )
    })? as usize;
    let mut arrays = Vec::with_capacity(count.min(1024));
    for _ in 0..count {
        if u32_at(at) != Some(CENTRAL) {
            return Err(bad(at, "a zip directory entry", "something else".into()));
        }
        let method = field(at + 10, "a compression method")?;
        let size = u32_at(at + 20)
            .ok_or_else(|| bad(at + 20, "an entry size", "the end of the file".into()))?
            as usize;
        let name_len = field(at + 28, "a name length")? as usize;
        let extra_len = field(at + 30, "an extra length")? as usize;
        let comment_len = field(at + 32, "a comment length")? as usize;
        let local = u32_at(at + 42)
            .ok_or_else(|| bad(at + 42, "an entry offset", "the end of the file".into()))?
            as usize;
        let name = b
            .get(at + 46..at + 46 + name_len)
            .and_then(|n| std::str::from_utf8(n).ok())
            .ok_or_else(|| {
                bad(
                    at + 46,
                    "an entry name",
                    "a truncated or binary name".into(),
                )
            })?
            .to_string();
        if method != 0 {
            return Err(bad(
                at + 10,
                "stored (uncompressed) entries, as numpy.savez writes",
                format!("compression method {method} for `{name}` (numpy.savez_compressed?)"),
            ));
        }
        if u32_at(local) != Some(LOCAL) {
            return Err(bad(local, "a zip local header", "something else".into()));
        }
        let data_at = local
            + 30
            + field(local + 26, "a name length")? as usize
            + field(local + 28, "an extra length")? as usize;
        let data = b
            .get(data_at..data_at.saturating_add(size))
            .ok_or_else(|| {
                bad(
                    data_at,
                    &format!("{size} bytes of `{name}`"),
                    format!("{} bytes", b.len().saturating_sub(data_at)),
                )
            })?;
        let key = name.strip_suffix(".npy").unwrap_or(&name).to_string();
        let inner = path.join(&name);
        arrays.push((key, npy::parse(data, &inner)?));
        at += 46 + name_len + extra_len + comment_len;
    }
    Ok(arrays)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arrays() -> Vec<Array> {
        vec![
            Array {
                name: "mean".into(),
                shape: vec![2, 3],
                values: Values::F32(vec![1.5, -2.0, 3.25, 0.0, 7.0, 8.0]),
            },
            Array {
                name: "variances".into(),
                shape: vec![2],
                values: Values::F64(vec![4.0, 0.125]),
            },
            Array {
                name: "triangles".into(),
                shape: vec![1, 3],
                values: Values::U32(vec![0, 1, 2]),
            },
            Array {
                name: "n".into(),
                shape: vec![],
                values: Values::U32(vec![7]),
            },
        ]
    }

    #[test]
    fn an_archive_reads_back_exactly_and_is_deterministic() {
        let b = npz_bytes(&arrays()).unwrap();
        assert_eq!(b, npz_bytes(&arrays()).unwrap());
        let back = parse(&b, Path::new("m.npz")).unwrap();
        let names: Vec<&str> = back.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["mean", "variances", "triangles", "n"]);
        assert_eq!(back[0].1.shape, vec![2, 3]);
        assert_eq!(back[0].1.data, vec![1.5, -2.0, 3.25, 0.0, 7.0, 8.0]);
        assert_eq!(back[1].1.data, vec![4.0, 0.125]);
        assert_eq!(back[2].1.data, vec![0.0, 1.0, 2.0]);
        assert_eq!(back[3].1.shape, Vec::<usize>::new());
        assert_eq!(back[3].1.data, vec![7.0]);
    }

    #[test]
    fn every_npy_header_is_padded_to_64_bytes() {
        for a in arrays() {
            let b = npy_bytes(&a).unwrap();
            let h = u16::from_le_bytes([b[8], b[9]]) as usize;
            assert_eq!((10 + h) % 64, 0, "{}", a.name);
            assert_eq!(b[10 + h - 1], b'\n');
        }
    }

    #[test]
    fn a_shape_that_does_not_match_its_values_is_refused() {
        let mut a = arrays();
        a[0].shape = vec![4, 3];
        let e = npz_bytes(&a).unwrap_err().to_string();
        assert!(e.contains("mean") && e.contains("12 values"), "{e}");
    }

    #[test]
    fn truncated_compressed_and_foreign_archives_are_refused_with_the_place() {
        let b = npz_bytes(&arrays()).unwrap();
        let e = parse(&b[..b.len() - 30], Path::new("t.npz"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.npz") && e.contains("byte"), "{e}");
        let mut c = b.clone();
        // The first entry's method in its directory record.
        let cd = u32::from_le_bytes(b[b.len() - 6..b.len() - 2].try_into().unwrap()) as usize;
        c[cd + 10] = 8;
        let e = parse(&c, Path::new("c.npz")).unwrap_err().to_string();
        assert!(e.contains("savez_compressed"), "{e}");
        let e = parse(b"PK not really", Path::new("f.npz"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("end-of-directory"), "{e}");
        // A damaged array inside names the entry.
        let mut d = b.clone();
        d[30 + "mean.npy".len() + 1] = b'X';
        let e = parse(&d, Path::new("d.npz")).unwrap_err().to_string();
        assert!(e.contains("mean.npy"), "{e}");
    }
}
