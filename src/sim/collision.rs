//! Collision of the drone with the duct walls: a fast analytic sphere test and the
//! parry3d reference, behind one entry point [`Duct::collides`].
//!
//! # Analytic sphere test (`collision = "sphere"`)
//! The drone collides when `signed_distance(p) <= r_b`, with `r_b` the radius of the sphere
//! bounding the collision cylinder ([`DroneShape::bounding_radius`]). Why this is conservative:
//! let segment `i` give the maximum in [`Duct::signed_distance`], so the ball `B(p, r_b)` lies in
//! segment `i`'s infinite square tube `Q_i`. A part of the ball beyond a mitre plane, point `y`,
//! reflects in that plane to a point `H(y)` on `p`'s side that is no farther from `p`, so
//! `H(y) ∈ Q_i`, and `H(Q_i) = Q_{i+1}` (the reflection maps the axis and the cross-section
//! frame of one segment onto the next's), hence `y ∈ Q_{i+1}` beyond the mitre: inside the next
//! prism. So the ball lies in the free space of segments `i − 1, i, i + 1` (ends: in the
//! extension up to the virtual cap), and generation guarantees that no wall solid of a
//! non-adjacent segment reaches into that free space. The cylinder lies in the ball.
//! (The argument needs each segment's mitre planes at least `2 r_b` apart at its corners; the
//! generator's non-degeneracy check gives ≥ 0.46 m at the default spec.)
//!
//! # Exact test (`collision = "exact"`)
//! Each wall of each segment is a convex polyhedron (parry3d `ConvexPolyhedron`, f32): the slab
//! `a ∈ [R_d/2, R_d/2 + t]`, `b ∈ [−(R_d/2 + t), R_d/2 + t]` in that wall's cross-section
//! coordinates, cut by the segment's two mitre planes (t = [`WALL_THICKNESS_M`]). The four slabs
//! overlap along the tube's edges, and at a joint the slabs of both segments end on the same
//! mitre plane, so the walls are closed. The drone's cylinder (r 0.06 m, length 0.025 m, axis =
//! body z, posed with the attitude) is tested with GJK against the walls of the segments whose
//! broad-phase bound is within reach. The drone also collides when its centre is
//! [`Location::Outside`] (so a wall cannot be tunnelled through). Precision: parry3d is f32;
//! positions are made relative to the drone (in f64) before the cast, so the error is ~1e-7 m.

use crate::base::math::{Quat, Vec3};
use crate::sim::duct::{Duct, Location, Walls};
use parry3d::math::{Pose, Rotation};
use parry3d::query::details::{
    distance_support_map_support_map, intersection_test_support_map_support_map,
};
use parry3d::shape::{ConvexPolyhedron, Cylinder};
use serde::{Deserialize, Serialize};

/// How the drone's collision with the walls is tested.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CollisionMode {
    /// Analytic bounding sphere against the prism walls (fast, conservative). Default.
    #[default]
    Sphere,
    /// parry3d: the URDF cylinder posed with the attitude against the wall cuboids.
    Exact,
}

/// The drone's collision shape: a cylinder along body z (CF2X URDF).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DroneShape {
    /// Cylinder radius, m.
    pub radius_m: f64,
    /// Cylinder length (along body z), m.
    pub length_m: f64,
}

impl DroneShape {
    /// The CF2X URDF collision cylinder: r = 0.06 m, length = 0.025 m.
    pub const CF2X: DroneShape = DroneShape {
        radius_m: 0.06,
        length_m: 0.025,
    };

    /// Radius of the sphere around the centre that bounds the cylinder,
    /// `√(r² + (length/2)²)`, m (0.0612883… for the CF2X).
    #[inline]
    pub fn bounding_radius(&self) -> f64 {
        let h = 0.5 * self.length_m;
        (self.radius_m * self.radius_m + h * h).sqrt()
    }
}

impl Default for DroneShape {
    fn default() -> Self {
        DroneShape::CF2X
    }
}

/// A GJK distance at or below this counts as touching, m. parry3d 0.31.1's boolean
/// `intersection_test` reports flat cylinder faces up to ~1e-4 m from a wall as intersecting
/// (GJK stalls and answers "intersection"), so a positive answer is confirmed with the GJK
/// distance, which is accurate to ~1e-7 m there.
pub const EXACT_TOUCH_M: f64 = 1e-6;

/// Rotation taking parry's cylinder axis (local y) to body z: +90° about x.
const Y_TO_Z: Quat = Quat {
    w: core::f64::consts::FRAC_1_SQRT_2,
    x: core::f64::consts::FRAC_1_SQRT_2,
    y: 0.0,
    z: 0.0,
};

impl Duct {
    /// Does the drone at position `p` (m, world) with attitude `q` (body→world) touch a wall?
    ///
    /// `Sphere`: `signed_distance(p) <= shape.bounding_radius()` (fast, allocation-free,
    /// conservative: never "free" where `Exact` says "collides"). `Exact`: parry3d cylinder vs
    /// wall solids, or the centre outside the free space. Leaving through an open end is not a
    /// collision: callers check [`Duct::locate`] first (`BeforeEntrance`/`PastExit`); the sphere
    /// test reports a collision once the drone is more than `side_m − r_b` beyond an end (the
    /// virtual cap), the exact test never there.
    #[inline]
    pub fn collides(&self, p: Vec3, q: Quat, shape: &DroneShape, mode: CollisionMode) -> bool {
        match mode {
            CollisionMode::Sphere => self.collides_sphere(p, shape.bounding_radius()),
            CollisionMode::Exact => self.collides_exact(p, q, shape),
        }
    }

    /// The analytic test: the sphere of radius `radius_m` at `c` is not strictly inside the free
    /// space (`signed_distance(c) <= radius_m`).
    #[inline]
    pub fn collides_sphere(&self, c: Vec3, radius_m: f64) -> bool {
        self.signed_distance(c) <= radius_m
    }

    /// The parry3d test (see the module docs). Builds the wall solids on first use.
    pub fn collides_exact(&self, p: Vec3, q: Quat, shape: &DroneShape) -> bool {
        if self.locate(p) == Location::Outside {
            return true;
        }
        let walls = self.walls.get_or_init(|| Walls::new(self));
        let reach = shape.bounding_radius();
        let qc = q.normalize().mul(Y_TO_Z).normalize();
        let qi = qc.conj();
        let rot = Rotation::from_xyzw(qi.x as f32, qi.y as f32, qi.z as f32, qi.w as f32);
        let cyl = Cylinder::new((0.5 * shape.length_m) as f32, shape.radius_m as f32);
        for (i, s) in self.segments().iter().enumerate() {
            if crate::sim::duct::point_segment_distance(p, s.start, s.end) > walls.reach[i] + reach
            {
                continue;
            }
            // Pose of the wall frame (origin at the segment start) in the cylinder frame.
            let t = crate::sim::duct::walls::to_f32(qi.rotate(s.start - p));
            let pos12 = Pose::from_parts(t, rot);
            let hit = |w: &ConvexPolyhedron| {
                intersection_test_support_map_support_map(&pos12, &cyl, w)
                    && distance_support_map_support_map(&pos12, &cyl, w) as f64 <= EXACT_TOUCH_M
            };
            if walls.walls[i].iter().any(hit) {
                return true;
            }
        }
        false
    }
}
