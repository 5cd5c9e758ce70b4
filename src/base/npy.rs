//! NumPy's `.npy` format (version 1.0), little-endian, C order: the exchange format of the
//! reference fixtures that scripts in Python write and tests in Rust read.
//!
//! Supported element types: `<f4`, `<f8`, `<i8` and `|b1`. A file holds one array: the magic
//! `\x93NUMPY`, version `1 0`, a `u16` header length, a Python-dict header padded with spaces
//! to a multiple of 64 bytes and ending in `\n`, then the data.

use crate::base::error::{Error, Result};
use std::path::Path;

/// The data of one array, flat in C order.
#[derive(Clone, Debug, PartialEq)]
pub enum Data {
    /// `<f4`.
    F32(Vec<f32>),
    /// `<f8`.
    F64(Vec<f64>),
    /// `<i8`.
    I64(Vec<i64>),
    /// `|b1`.
    Bool(Vec<bool>),
}

/// An n-dimensional array: its shape and flat data.
#[derive(Clone, Debug, PartialEq)]
pub struct Array {
    /// Dimensions (empty for a scalar).
    pub shape: Vec<usize>,
    /// Elements in C order (`shape.iter().product()` of them).
    pub data: Data,
}

impl Data {
    fn len(&self) -> usize {
        match self {
            Data::F32(v) => v.len(),
            Data::F64(v) => v.len(),
            Data::I64(v) => v.len(),
            Data::Bool(v) => v.len(),
        }
    }
}

impl Array {
    /// An array of `shape` holding `data`. Panics if the shape does not hold its length.
    pub fn new(shape: &[usize], data: Data) -> Array {
        assert_eq!(shape.iter().product::<usize>(), data.len(), "npy shape");
        Array {
            shape: shape.to_vec(),
            data,
        }
    }
    /// An f32 array ([`Array::new`]).
    pub fn f32(shape: &[usize], data: Vec<f32>) -> Array {
        Array::new(shape, Data::F32(data))
    }
    /// An f64 array ([`Array::new`]).
    pub fn f64(shape: &[usize], data: Vec<f64>) -> Array {
        Array::new(shape, Data::F64(data))
    }
    /// An i64 array ([`Array::new`]).
    pub fn i64(shape: &[usize], data: Vec<i64>) -> Array {
        Array::new(shape, Data::I64(data))
    }
    /// A bool array ([`Array::new`]).
    pub fn bool(shape: &[usize], data: Vec<bool>) -> Array {
        Array::new(shape, Data::Bool(data))
    }

    fn descr(&self) -> &'static str {
        match self.data {
            Data::F32(_) => "<f4",
            Data::F64(_) => "<f8",
            Data::I64(_) => "<i8",
            Data::Bool(_) => "|b1",
        }
    }

    /// The file's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let shape = match self.shape.len() {
            1 => format!("({},)", self.shape[0]),
            _ => {
                let s: Vec<String> = self.shape.iter().map(|d| d.to_string()).collect();
                format!("({})", s.join(", "))
            }
        };
        let mut header = format!(
            "{{'descr': '{}', 'fortran_order': False, 'shape': {shape}, }}",
            self.descr()
        );
        while !(10 + header.len() + 1).is_multiple_of(64) {
            header.push(' ');
        }
        header.push('\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend_from_slice(&(header.len() as u16).to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        match &self.data {
            Data::F32(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
            Data::F64(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
            Data::I64(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
            Data::Bool(v) => out.extend(v.iter().map(|&b| b as u8)),
        }
        out
    }

    /// Parses a file's bytes; `path` names the file in errors.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Array> {
        let bad = |why: &str| Error::Parse {
            path: path.to_path_buf(),
            message: format!("not a supported .npy file: {why}"),
        };
        if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
            return Err(bad("no NUMPY magic"));
        }
        if bytes[6] != 1 {
            return Err(bad("only format version 1.0 is read"));
        }
        let hlen = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        let header = bytes
            .get(10..10 + hlen)
            .and_then(|h| std::str::from_utf8(h).ok())
            .ok_or_else(|| bad("truncated header"))?;
        let field = |key: &str| -> Option<&str> {
            let at = header.find(&format!("'{key}':"))? + key.len() + 3;
            Some(header[at..].trim_start())
        };
        let descr = field("descr")
            .and_then(|s| s.strip_prefix('\''))
            .and_then(|s| s.split('\'').next())
            .ok_or_else(|| bad("no descr"))?;
        if !field("fortran_order").is_some_and(|s| s.starts_with("False")) {
            return Err(bad("only C order is read"));
        }
        let shape_s = field("shape")
            .and_then(|s| s.strip_prefix('('))
            .and_then(|s| s.split(')').next())
            .ok_or_else(|| bad("no shape"))?;
        let shape = shape_s
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|s| s.parse::<usize>().map_err(|_| bad("bad shape")))
            .collect::<Result<Vec<usize>>>()?;
        let n: usize = shape.iter().product();
        let body = &bytes[10 + hlen..];
        let width = match descr {
            "<f4" => 4,
            "<f8" | "<i8" => 8,
            "|b1" => 1,
            other => {
                return Err(bad(&format!(
                    "element type {other} (allowed: <f4, <f8, <i8, |b1)"
                )))
            }
        };
        if body.len() != n * width {
            return Err(bad(&format!(
                "{} data bytes for {n} elements of {width}",
                body.len()
            )));
        }
        let data = match descr {
            "<f4" => Data::F32(
                body.chunks_exact(4)
                    .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
                    .collect(),
            ),
            "<f8" => Data::F64(
                body.chunks_exact(8)
                    .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
                    .collect(),
            ),
            "<i8" => Data::I64(
                body.chunks_exact(8)
                    .map(|c| i64::from_le_bytes(c.try_into().unwrap()))
                    .collect(),
            ),
            _ => Data::Bool(body.iter().map(|&b| b != 0).collect()),
        };
        Ok(Array { shape, data })
    }

    /// Reads a `.npy` file.
    pub fn read(path: &Path) -> Result<Array> {
        let bytes = std::fs::read(path).map_err(|source| Error::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Array::from_bytes(&bytes, path)
    }

    /// Writes a `.npy` file.
    pub fn write(&self, path: &Path) -> Result<()> {
        std::fs::write(path, self.to_bytes()).map_err(|source| Error::Write {
            path: path.to_path_buf(),
            source,
        })
    }

    /// The elements as f64 (any type; bools as 0/1).
    pub fn to_f64(&self) -> Vec<f64> {
        match &self.data {
            Data::F32(v) => v.iter().map(|&x| x as f64).collect(),
            Data::F64(v) => v.clone(),
            Data::I64(v) => v.iter().map(|&x| x as f64).collect(),
            Data::Bool(v) => v.iter().map(|&b| b as u8 as f64).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_numpy_header() {
        let a = Array::f32(&[2, 3], vec![1.0, -2.5, 3.0, 0.0, f32::MIN_POSITIVE, 7.0]);
        let b = a.to_bytes();
        assert_eq!(b.len(), 128 + 24); // the header padded to 128 bytes, then 6 × 4 data bytes
        assert!(std::str::from_utf8(&b[10..74])
            .unwrap()
            .starts_with("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }"));
        assert_eq!(b[127], b'\n');
        assert_eq!(Array::from_bytes(&b, Path::new("x")).unwrap(), a);
        for a in [
            Array::f64(&[3], vec![1.0, 2.0, 3.0]),
            Array::i64(&[1, 2], vec![-4, 9]),
            Array::bool(&[2], vec![true, false]),
        ] {
            assert_eq!(Array::from_bytes(&a.to_bytes(), Path::new("x")).unwrap(), a);
        }
    }

    #[test]
    fn rejects_bad_files_naming_them() {
        let e = Array::from_bytes(b"hello world", Path::new("f.npy")).unwrap_err();
        assert!(e.to_string().contains("f.npy"));
        let mut b = Array::f32(&[2], vec![1.0, 2.0]).to_bytes();
        b.pop();
        assert!(Array::from_bytes(&b, Path::new("g.npy")).is_err());
    }
}
