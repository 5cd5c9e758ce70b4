//! Export: a duct as OBJ (walls as quads) and as the JSON record of `ductbench duct`.

use super::*;

impl Duct {
    /// The duct as a Wavefront OBJ: the wall faces (4 quads per segment, vertices shared at the
    /// mitred joints) and the centerline as a polyline. `header` lines are written as comments.
    pub fn to_obj(&self, header: &[String]) -> String {
        use std::fmt::Write;
        let mut o = String::new();
        for h in header {
            let _ = writeln!(o, "# {h}");
        }
        o.push_str("o duct_walls\n");
        let segments = self.segments();
        let nseg = segments.len();
        let vtx = |o: &mut String, p: Vec3| {
            let _ = writeln!(o, "v {} {} {}", f(p.x), f(p.y), f(p.z));
        };
        for i in 0..nseg {
            let v = self.prism_vertices(i, self.half, 0.0);
            for &p in &v[..4] {
                vtx(&mut o, p);
            }
            if i + 1 == nseg {
                for &p in &v[4..] {
                    vtx(&mut o, p);
                }
            }
        }
        for i in 0..nseg {
            let a = 4 * i + 1; // 1-based: entry corners a..a+4, exit corners a+4..a+8
            for k in 0..4 {
                let k1 = (k + 1) % 4;
                let _ = writeln!(o, "f {} {} {} {}", a + k, a + 4 + k, a + 4 + k1, a + k1);
            }
        }
        o.push_str("o centerline\n");
        let base = 4 * (nseg + 1);
        vtx(&mut o, segments[0].start);
        for s in segments {
            vtx(&mut o, s.end);
        }
        o.push('l');
        for k in 0..=nseg {
            let _ = write!(o, " {}", base + 1 + k);
        }
        o.push('\n');
        o
    }
}

/// Fixed float format of OBJ/SVG coordinates: 6 decimals.
fn f(x: f64) -> String {
    crate::base::io::f6(x)
}

/// One segment in a [`DuctRecord`] (world frame, z up, metres).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SegmentRecord {
    /// Start point on the centerline, m.
    pub start: [f64; 3],
    /// End point on the centerline (waypoint), m.
    pub end: [f64; 3],
    /// Unit direction.
    pub dir: [f64; 3],
    /// Unit cross-section axis u.
    pub u: [f64; 3],
    /// Unit cross-section axis w = dir × u.
    pub w: [f64; 3],
    /// Length, m.
    pub length_m: f64,
    /// Turn from the previous segment, degrees (0 for the first).
    pub turn_deg: f64,
}

/// The JSON export of one duct (`ductbench duct --format json`; `ductbench fly` writes lists).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DuctRecord {
    /// Crate version that produced it.
    pub crate_version: String,
    /// Content hash of the spec ([`crate::experiment::spec::Spec::hash`]).
    pub spec_hash: String,
    /// Master seed.
    pub seed: u64,
    /// Duct index (env index of `stream(seed, DuctGen, index, 0)`).
    pub index: u32,
    /// Side of the square cross-section R_d, m.
    pub side_m: f64,
    /// Wall thickness of the exact-collision wall solids, m.
    pub wall_thickness_m: f64,
    /// Attempts rejected before this duct.
    pub redraws: u32,
    /// Centerline length, m.
    pub length_m: f64,
    /// The segments, from the entrance.
    pub segments: Vec<SegmentRecord>,
    /// Waypoints (segment ends), m.
    pub waypoints: Vec<[f64; 3]>,
}

/// `[x, y, z]` with `-0.0` written as `0.0` (`x + 0.0`), so the JSON shows no negative zeros.
fn arr(v: Vec3) -> [f64; 3] {
    [v.x + 0.0, v.y + 0.0, v.z + 0.0]
}

impl DuctRecord {
    /// The record of `duct` generated under `spec_hash`, `seed`, `index`.
    pub fn new(duct: &Duct, spec_hash: &str, seed: u64, index: u32) -> DuctRecord {
        DuctRecord {
            crate_version: env!("CARGO_PKG_VERSION").to_string(),
            spec_hash: spec_hash.to_string(),
            seed,
            index,
            side_m: duct.side_m,
            wall_thickness_m: WALL_THICKNESS_M,
            redraws: duct.redraws,
            length_m: duct.length_m(),
            segments: duct
                .segments()
                .iter()
                .map(|s| SegmentRecord {
                    start: arr(s.start),
                    end: arr(s.end),
                    dir: arr(s.dir),
                    u: arr(s.u),
                    w: arr(s.w),
                    length_m: s.length_m,
                    turn_deg: s.turn_rad * (180.0 / core::f64::consts::PI) + 0.0,
                })
                .collect(),
            waypoints: duct.waypoints().iter().map(|&p| arr(p)).collect(),
        }
    }

    /// Pretty JSON (serde_json's shortest round-trip floats; deterministic) with a final newline.
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).expect("record serialises");
        s.push('\n');
        s
    }
}
