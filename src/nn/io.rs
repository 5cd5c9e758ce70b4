//! Parameter (and optimiser-state) files.
//!
//! **Format `DBNNPARM` version 1**, all integers and floats little-endian:
//!
//! | bytes | field |
//! | --- | --- |
//! | 8 | magic `DBNNPARM` |
//! | 4 | u32 version = 1 |
//! | 4 | u32 flags: bit 0 = Adam state present (other bits 0) |
//! | 4 | u32 activation: 1 = ELU(α=1) on hidden layers, linear output |
//! | 4 | u32 number of layer sizes `S` (≥ 2) |
//! | 4·S | u32 layer sizes `[in, hidden…, out]` |
//! | 8 | u64 parameter count `P` (must equal the count implied by the sizes) |
//! | 4·P | f32 parameters in [`Mlp`]'s flat layout |
//! | if Adam: 8·4 + 8 + 8·P | f64 lr, β1, β2, ε; u64 step t; f32 m\[P\]; f32 v\[P\] |
//! | 8 | u64 FNV-1a 64 of every preceding byte |

use super::adam::Adam;
use super::mlp::Mlp;
use crate::base::error::{Error, Result};
use crate::base::hash::fnv1a64;
use std::path::Path;

/// File magic.
pub const MAGIC: &[u8; 8] = b"DBNNPARM";
/// Format version written and accepted.
pub const VERSION: u32 = 1;
const ACT_ELU: u32 = 1;
const MAX_SIZES: usize = 64;
const MAX_WIDTH: usize = 1 << 20;

/// Encodes a network and optionally its optimiser state (format in the module docs).
///
/// # Panics
/// If `adam` is for a different number of parameters.
pub fn encode(mlp: &Mlp, adam: Option<&Adam>) -> Vec<u8> {
    let p = mlp.num_params();
    let mut out = Vec::with_capacity(64 + 4 * p * 3);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&(adam.is_some() as u32).to_le_bytes());
    out.extend_from_slice(&ACT_ELU.to_le_bytes());
    out.extend_from_slice(&(mlp.sizes().len() as u32).to_le_bytes());
    for &s in mlp.sizes() {
        out.extend_from_slice(&(s as u32).to_le_bytes());
    }
    out.extend_from_slice(&(p as u64).to_le_bytes());
    for x in mlp.params() {
        out.extend_from_slice(&x.to_le_bytes());
    }
    if let Some(a) = adam {
        assert_eq!(a.len(), p, "optimiser state does not match the network");
        let (b1, b2, eps) = a.hyper();
        for x in [a.lr(), b1, b2, eps] {
            out.extend_from_slice(&x.to_le_bytes());
        }
        out.extend_from_slice(&a.t().to_le_bytes());
        for x in a.m().iter().chain(a.v()) {
            out.extend_from_slice(&x.to_le_bytes());
        }
    }
    let h = fnv1a64(&out);
    out.extend_from_slice(&h.to_le_bytes());
    out
}

struct Reader<'a> {
    b: &'a [u8],
    pos: usize,
    path: &'a Path,
}

impl Reader<'_> {
    fn err(&self, msg: impl Into<String>) -> Error {
        Error::Parse {
            path: self.path.to_path_buf(),
            message: format!("nn parameter file: {}", msg.into()),
        }
    }
    fn take(&mut self, n: usize, what: &str) -> Result<&[u8]> {
        if self.b.len() - self.pos < n {
            return Err(self.err(format!("truncated at byte {} reading {what}", self.pos)));
        }
        let s = &self.b[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    fn u32(&mut self, what: &str) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take(4, what)?.try_into().unwrap()))
    }
    fn u64(&mut self, what: &str) -> Result<u64> {
        Ok(u64::from_le_bytes(self.take(8, what)?.try_into().unwrap()))
    }
    fn f64(&mut self, what: &str) -> Result<f64> {
        Ok(f64::from_le_bytes(self.take(8, what)?.try_into().unwrap()))
    }
    fn f32s(&mut self, n: usize, what: &str) -> Result<Vec<f32>> {
        let bytes = self.take(
            n.checked_mul(4).ok_or_else(|| self.err("size overflow"))?,
            what,
        )?;
        Ok(bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect())
    }
}

/// Decodes [`encode`]'s bytes; `path` is only used in error messages. Never panics: every
/// malformed input (bad magic, version, sizes, count, truncation, trailing bytes, checksum)
/// is an [`Error::Parse`].
pub fn decode(bytes: &[u8], path: &Path) -> Result<(Mlp, Option<Adam>)> {
    let mut r = Reader {
        b: bytes,
        pos: 0,
        path,
    };
    if r.take(8, "magic")? != MAGIC {
        return Err(r.err("bad magic (not a DBNNPARM file)"));
    }
    if bytes.len() < 16 {
        return Err(r.err("truncated header"));
    }
    let body = bytes.len() - 8;
    let want = u64::from_le_bytes(bytes[body..].try_into().unwrap());
    if fnv1a64(&bytes[..body]) != want {
        return Err(r.err("checksum mismatch (file truncated or corrupted)"));
    }
    r.b = &bytes[..body];
    let version = r.u32("version")?;
    if version != VERSION {
        return Err(r.err(format!(
            "unsupported version {version} (expected {VERSION})"
        )));
    }
    let flags = r.u32("flags")?;
    if flags > 1 {
        return Err(r.err(format!("unknown flags {flags:#x}")));
    }
    let act = r.u32("activation")?;
    if act != ACT_ELU {
        return Err(r.err(format!("unknown activation id {act}")));
    }
    let ns = r.u32("size count")? as usize;
    if !(2..=MAX_SIZES).contains(&ns) {
        return Err(r.err(format!(
            "layer-size count {ns} out of range 2..={MAX_SIZES}"
        )));
    }
    let mut sizes = Vec::with_capacity(ns);
    for _ in 0..ns {
        let s = r.u32("layer size")? as usize;
        if s == 0 || s > MAX_WIDTH {
            return Err(r.err(format!("layer size {s} out of range 1..={MAX_WIDTH}")));
        }
        sizes.push(s);
    }
    let expect: usize = sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum();
    let count = r.u64("parameter count")?;
    if count != expect as u64 {
        return Err(r.err(format!(
            "parameter count {count} does not match sizes {sizes:?} ({expect})"
        )));
    }
    let params = r.f32s(expect, "parameters")?;
    let mlp = Mlp::from_params(&sizes, params).ok_or_else(|| r.err("inconsistent network"))?;
    let adam = if flags & 1 == 1 {
        let lr = r.f64("lr")?;
        let b1 = r.f64("beta1")?;
        let b2 = r.f64("beta2")?;
        let eps = r.f64("eps")?;
        let t = r.u64("step")?;
        let m = r.f32s(expect, "Adam m")?;
        let v = r.f32s(expect, "Adam v")?;
        Some(
            Adam::from_state(lr, b1, b2, eps, t, m, v)
                .ok_or_else(|| r.err("inconsistent Adam state"))?,
        )
    } else {
        None
    };
    if r.pos != r.b.len() {
        return Err(r.err(format!("{} unexpected trailing bytes", r.b.len() - r.pos)));
    }
    Ok((mlp, adam))
}

/// Writes a network (and optional optimiser state) to `path` atomically.
pub fn save(path: &Path, mlp: &Mlp, adam: Option<&Adam>) -> Result<()> {
    crate::base::io::write_atomic(path, &encode(mlp, adam))
}

/// Reads a file written by [`save`]: [`Error::Read`] if it cannot be read, [`Error::Parse`]
/// if it is malformed.
pub fn load(path: &Path) -> Result<(Mlp, Option<Adam>)> {
    let bytes = std::fs::read(path).map_err(|source| Error::Read {
        path: path.to_path_buf(),
        source,
    })?;
    decode(&bytes, path)
}
