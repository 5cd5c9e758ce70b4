//! Little-endian binary encoding of checkpoint files, with an FNV-1a trailer, and an exact
//! encoding of serde values (env states) that never round-trips a float through text.

use crate::base::error::{Error, Result};
use crate::base::hash::fnv1a64;
use std::path::Path;

/// Appends little-endian values to a byte buffer.
#[derive(Default)]
pub(crate) struct Writer {
    pub buf: Vec<u8>,
}

impl Writer {
    pub fn magic(&mut self, m: &[u8; 8]) {
        self.buf.extend_from_slice(m);
    }
    pub fn u8(&mut self, x: u8) {
        self.buf.push(x);
    }
    pub fn u32(&mut self, x: u32) {
        self.buf.extend_from_slice(&x.to_le_bytes());
    }
    pub fn u64(&mut self, x: u64) {
        self.buf.extend_from_slice(&x.to_le_bytes());
    }
    pub fn f64(&mut self, x: f64) {
        self.buf.extend_from_slice(&x.to_le_bytes());
    }
    pub fn f32s(&mut self, xs: &[f32]) {
        self.u64(xs.len() as u64);
        for x in xs {
            self.buf.extend_from_slice(&x.to_le_bytes());
        }
    }
    pub fn f64s(&mut self, xs: &[f64]) {
        self.u64(xs.len() as u64);
        for &x in xs {
            self.f64(x);
        }
    }
    pub fn u64s(&mut self, xs: &[u64]) {
        self.u64(xs.len() as u64);
        for &x in xs {
            self.u64(x);
        }
    }
    pub fn bytes(&mut self, b: &[u8]) {
        self.u64(b.len() as u64);
        self.buf.extend_from_slice(b);
    }
    pub fn str(&mut self, s: &str) {
        self.bytes(s.as_bytes());
    }
    /// Appends the FNV-1a 64 of everything so far and returns the bytes.
    pub fn finish(mut self) -> Vec<u8> {
        let h = fnv1a64(&self.buf);
        self.u64(h);
        self.buf
    }
}

/// Reads what [`Writer`] wrote; every error names the file.
#[derive(Clone)]
pub(crate) struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    path: &'a Path,
}

impl<'a> Reader<'a> {
    /// Checks the trailer digest and the magic.
    pub fn new(buf: &'a [u8], path: &'a Path, magic: &[u8; 8]) -> Result<Self> {
        let bad = |m: &str| Error::Parse {
            path: path.to_path_buf(),
            message: m.to_string(),
        };
        if buf.len() < 16 {
            return Err(bad("file too short"));
        }
        let (body, tail) = buf.split_at(buf.len() - 8);
        if fnv1a64(body) != u64::from_le_bytes(tail.try_into().unwrap()) {
            return Err(bad("checksum mismatch (truncated or corrupt file)"));
        }
        if &body[..8] != magic {
            return Err(bad(&format!(
                "bad magic, expected {:?}",
                String::from_utf8_lossy(magic)
            )));
        }
        Ok(Reader {
            buf: body,
            pos: 8,
            path,
        })
    }
    pub fn err(&self, m: &str) -> Error {
        Error::Parse {
            path: self.path.to_path_buf(),
            message: format!("at byte {}: {m}", self.pos),
        }
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        if self.buf.len() - self.pos < n {
            return Err(self.err("unexpected end of data"));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    pub fn u8(&mut self) -> Result<u8> {
        Ok(self.take(1)?[0])
    }
    pub fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }
    pub fn u64(&mut self) -> Result<u64> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    pub fn f64(&mut self) -> Result<f64> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    fn len(&mut self, elem: usize) -> Result<usize> {
        let n = self.u64()? as usize;
        if n.checked_mul(elem)
            .is_none_or(|b| b > self.buf.len() - self.pos)
        {
            return Err(self.err("length out of range"));
        }
        Ok(n)
    }
    pub fn f32s(&mut self) -> Result<Vec<f32>> {
        let n = self.len(4)?;
        Ok(self
            .take(n * 4)?
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect())
    }
    pub fn f64s(&mut self) -> Result<Vec<f64>> {
        let n = self.len(8)?;
        Ok(self
            .take(n * 8)?
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect())
    }
    pub fn u64s(&mut self) -> Result<Vec<u64>> {
        let n = self.len(8)?;
        Ok(self
            .take(n * 8)?
            .chunks_exact(8)
            .map(|c| u64::from_le_bytes(c.try_into().unwrap()))
            .collect())
    }
    pub fn bytes(&mut self) -> Result<&'a [u8]> {
        let n = self.len(1)?;
        self.take(n)
    }
    pub fn string(&mut self) -> Result<String> {
        let b = self.bytes()?;
        String::from_utf8(b.to_vec()).map_err(|_| self.err("invalid UTF-8"))
    }
    pub fn end(&self) -> Result<()> {
        if self.pos != self.buf.len() {
            return Err(self.err("trailing data"));
        }
        Ok(())
    }
}

/// Encodes a serde value exactly: via `serde_json::Value` (floats held as f64 in memory), then a
/// tagged binary tree with floats as raw bits. Non-finite floats become null (serde_json).
pub(crate) fn put_value<T: serde::Serialize>(w: &mut Writer, x: &T) -> Result<()> {
    let v = serde_json::to_value(x)
        .map_err(|e| Error::CheckFailed(format!("cannot encode state: {e}")))?;
    put_tree(w, &v);
    Ok(())
}

fn put_tree(w: &mut Writer, v: &serde_json::Value) {
    use serde_json::Value::*;
    match v {
        Null => w.u8(0),
        Bool(b) => {
            w.u8(1);
            w.u8(*b as u8)
        }
        Number(n) => {
            if let Some(u) = n.as_u64() {
                w.u8(2);
                w.u64(u)
            } else if let Some(i) = n.as_i64() {
                w.u8(3);
                w.u64(i as u64)
            } else {
                w.u8(4);
                w.f64(n.as_f64().unwrap())
            }
        }
        String(s) => {
            w.u8(5);
            w.str(s)
        }
        Array(a) => {
            w.u8(6);
            w.u64(a.len() as u64);
            for x in a {
                put_tree(w, x);
            }
        }
        Object(m) => {
            w.u8(7);
            w.u64(m.len() as u64);
            for (k, x) in m {
                w.str(k);
                put_tree(w, x);
            }
        }
    }
}

/// Decodes what [`put_value`] wrote.
pub(crate) fn get_value<T: serde::de::DeserializeOwned>(r: &mut Reader) -> Result<T> {
    let v = get_tree(r, 0)?;
    serde_json::from_value(v).map_err(|e| r.err(&format!("cannot decode state: {e}")))
}

fn get_tree(r: &mut Reader, depth: u32) -> Result<serde_json::Value> {
    use serde_json::Value;
    if depth > 256 {
        return Err(r.err("nesting too deep"));
    }
    Ok(match r.u8()? {
        0 => Value::Null,
        1 => Value::Bool(r.u8()? != 0),
        2 => Value::from(r.u64()?),
        3 => Value::from(r.u64()? as i64),
        4 => {
            let x = r.f64()?;
            serde_json::Number::from_f64(x)
                .map(Value::Number)
                .ok_or_else(|| r.err("non-finite float"))?
        }
        5 => Value::String(r.string()?),
        6 => {
            let n = r.u64()? as usize;
            let mut a = Vec::with_capacity(n.min(1 << 20));
            for _ in 0..n {
                a.push(get_tree(r, depth + 1)?);
            }
            Value::Array(a)
        }
        7 => {
            let n = r.u64()? as usize;
            let mut m = serde_json::Map::new();
            for _ in 0..n {
                let k = r.string()?;
                m.insert(k, get_tree(r, depth + 1)?);
            }
            Value::Object(m)
        }
        t => return Err(r.err(&format!("bad value tag {t}"))),
    })
}
