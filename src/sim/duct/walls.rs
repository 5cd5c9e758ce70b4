//! The parry3d wall solids of a duct, built once per duct on first use by the exact collision
//! test (`crate::sim::collision`): four slabs of [`WALL_THICKNESS_M`] per segment, mitred at both
//! ends, vertices relative to the segment start (f32, near the origin).

use super::*;
use parry3d::math::Vector;
use parry3d::shape::ConvexPolyhedron;

/// The parry3d wall solids of a duct: four per segment, vertices relative to the segment start.
#[derive(Clone, Debug)]
pub struct Walls {
    pub(crate) walls: Vec<[ConvexPolyhedron; 4]>,
    /// Broad-phase bound per segment: the largest distance of its wall solid's corners from
    /// its centerline segment, m.
    pub(crate) reach: Vec<f64>,
}

impl Walls {
    /// Builds the wall solids of `duct` (see the module docs).
    pub fn new(duct: &Duct) -> Walls {
        let h = 0.5 * duct.side_m();
        let g = h + WALL_THICKNESS_M;
        let walls = (0..duct.segments().len())
            .map(|i| {
                // (a range, b range, axes swapped?, sign)
                let mk = |swap: bool, sign: f64| {
                    let mut pts = Vec::with_capacity(8);
                    for &a in &[h, g] {
                        for &b in &[-g, g] {
                            let (x, y) = if swap { (b, sign * a) } else { (sign * a, b) };
                            for exit in [false, true] {
                                pts.push(to_f32(
                                    mitre_point(duct, i, x, y, exit) - duct.segments()[i].start,
                                ));
                            }
                        }
                    }
                    ConvexPolyhedron::from_convex_hull(&pts).expect("wall slab hull")
                };
                [
                    mk(false, 1.0),
                    mk(false, -1.0),
                    mk(true, 1.0),
                    mk(true, -1.0),
                ]
            })
            .collect();
        // As the generator computed it before it switched to a cheaper bound: the same bits.
        let reach = duct
            .segments()
            .iter()
            .enumerate()
            .map(|(i, s)| {
                duct.prism_vertices(i, g, 0.0)
                    .iter()
                    .map(|&p| crate::sim::duct::point_segment_distance2(p, s.start, s.end))
                    .fold(0.0, f64::max)
                    .sqrt()
            })
            .collect();
        Walls { walls, reach }
    }
}

/// The point at cross-section coordinates `(a, b)` of segment `i` on its entry or exit mitre plane.
fn mitre_point(duct: &Duct, i: usize, a: f64, b: f64, exit: bool) -> Vec3 {
    let s = &duct.segments()[i];
    let (m_in, m_out) = duct.mitre_normals(i);
    let off = s.u * a + s.w * b;
    if exit {
        s.end + off - s.dir * (off.dot(m_out) / s.dir.dot(m_out))
    } else {
        s.start + off - s.dir * (off.dot(m_in) / s.dir.dot(m_in))
    }
}

#[inline]
pub(crate) fn to_f32(v: Vec3) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}
