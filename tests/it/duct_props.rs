//! Properties of the duct generator, its queries and the collision tests (issue 2).

use ductbench::base::math::{Quat, Vec3};
use ductbench::base::seed::{stream, Component, Stream};
use ductbench::sim::collision::CollisionMode;
use ductbench::sim::collision::DroneShape;
use ductbench::sim::duct::{segment_distance, Duct, DuctRecord, DuctSpec, Location, TurnAxis};
use proptest::prelude::*;

fn spec_strategy() -> impl Strategy<Value = DuctSpec> {
    (
        0.3f64..0.7,
        1u32..10,
        0.9f64..1.6,
        0.0f64..1.5,
        5.0f64..=90.0,
        prop::bool::ANY,
        0.5f64..1.5,
    )
        .prop_map(|(side, n, lo, extra, turn, random, sep)| {
            // Feasible specs only: two near-90° turns make a U whose arms are one segment
            // apart, so the shortest segment must exceed the required separation.
            let lo = lo.max((sep + 0.5) * side);
            (side, n, lo, extra, turn, random, sep)
        })
        .prop_map(|(side, n, lo, extra, turn, random, sep)| DuctSpec {
            side_m: side,
            segments: n,
            segment_length_m: [lo, lo + extra],
            max_turn_deg: turn,
            axis: if random {
                TurnAxis::Random
            } else {
                TurnAxis::Plane
            },
            separation_factor: sep,
            ..DuctSpec::default()
        })
}

fn gen(spec: &DuctSpec, seed: u64, index: u32) -> Duct {
    Duct::for_index(spec, seed, index).expect("duct generates")
}

/// Cross-section offsets along the mitre plane: the axial coordinate of `(a, b)` on segment
/// `i`'s entry and exit planes (relative to its start).
fn mitre_t(duct: &Duct, i: usize, a: f64, b: f64) -> (f64, f64) {
    let s = &duct.segments()[i];
    let (mi, mo) = duct.mitre_normals(i);
    let off = s.u * a + s.w * b;
    (
        -off.dot(mi) / s.dir.dot(mi),
        s.length_m - off.dot(mo) / s.dir.dot(mo),
    )
}

fn random_quat(rng: &mut Stream) -> Quat {
    Quat::new(rng.normal(), rng.normal(), rng.normal(), rng.normal()).normalize()
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 128,
        // Fixed seed: CI runs the same cases every time (a failure reproduces exactly).
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x6475_6374),
        ..ProptestConfig::default()
    })]

    #[test]
    fn structure(spec in spec_strategy(), seed in any::<u64>(), index in 0u32..1000) {
        let duct = gen(&spec, seed, index);
        let segs = duct.segments();
        let max = spec.max_turn_deg.to_radians();
        let n = Vec3::from_array(spec.plane_normal);
        prop_assert_eq!(segs.len(), spec.segments as usize);
        prop_assert_eq!(segs[0].start, Vec3::ZERO);
        prop_assert!((segs[0].dir - Vec3::from_array(spec.initial_direction)).norm() < 1e-15);
        let mut arc = 0.0;
        for (i, s) in segs.iter().enumerate() {
            // lengths in range, end = start + L dir, arc bookkeeping
            prop_assert!(s.length_m >= spec.segment_length_m[0] && s.length_m <= spec.segment_length_m[1]);
            prop_assert!((s.end - s.start - s.dir * s.length_m).norm() < 1e-12);
            prop_assert!((s.arc_start_m - arc).abs() < 1e-12);
            arc += s.length_m;
            // orthonormal, right-handed frame
            for (x, y) in [(s.dir, s.u), (s.dir, s.w), (s.u, s.w)] {
                prop_assert!(x.dot(y).abs() < 1e-12);
            }
            for x in [s.dir, s.u, s.w] {
                prop_assert!((x.norm() - 1.0).abs() < 1e-12);
            }
            prop_assert!((s.dir.cross(s.u) - s.w).norm() < 1e-12);
            if i > 0 {
                let p = &segs[i - 1];
                prop_assert_eq!(p.end, s.start); // consecutive segments share their end point
                prop_assert!(s.turn_rad > -max && s.turn_rad < max);
                let geo = p.dir.dot(s.dir).clamp(-1.0, 1.0).acos();
                prop_assert!((geo - s.turn_rad.abs()).abs() < 1e-7, "geometric turn {} vs drawn {}", geo, s.turn_rad);
                // the cross-section frame is carried by the same rotation
                prop_assert!((p.u.dot(p.dir) - s.u.dot(s.dir)).abs() < 1e-12);
            } else {
                prop_assert_eq!(s.turn_rad, 0.0);
            }
            if spec.axis == TurnAxis::Plane {
                prop_assert!(s.end.dot(n).abs() < 1e-9, "planar duct left its plane");
                prop_assert!(s.dir.dot(n).abs() < 1e-12);
                prop_assert!((s.w - n).norm() < 1e-12);
            }
        }
        // watertight mitred joints: segment i's exit corners are segment i+1's entry corners,
        // and both lie on the bisector plane of the two directions
        let h = 0.5 * spec.side_m;
        for i in 1..segs.len() {
            let (a, b) = (duct.prism_vertices(i - 1, h, 0.0), duct.prism_vertices(i, h, 0.0));
            let m = (segs[i - 1].dir + segs[i].dir).normalize();
            for k in 0..4 {
                prop_assert!((a[k + 4] - b[k]).norm() < 1e-12, "joint {} corner {} open", i, k);
                prop_assert!((b[k] - segs[i].start).dot(m).abs() < 1e-12);
            }
        }
        // waypoints: one per segment end
        prop_assert_eq!(duct.waypoints().len(), segs.len());
        for (w, s) in duct.waypoints().iter().zip(segs) {
            prop_assert_eq!(*w, s.end);
        }
    }

    #[test]
    fn separation(spec in spec_strategy(), seed in any::<u64>()) {
        let duct = gen(&spec, seed, 0);
        let segs = duct.segments();
        let min = spec.separation_factor * spec.side_m;
        for i in 0..segs.len() {
            for j in i + 2..segs.len() {
                let (a, b) = (&segs[i], &segs[j]);
                prop_assert!(segment_distance(a.start, a.end, b.start, b.end) >= min);
                // independent check by sampling both centerlines
                let mut best = f64::INFINITY;
                for k in 0..=40 {
                    let p = a.start + a.dir * (a.length_m * k as f64 / 40.0);
                    for l in 0..=40 {
                        let q = b.start + b.dir * (b.length_m * l as f64 / 40.0);
                        best = best.min((p - q).norm());
                    }
                }
                prop_assert!(best >= min - 1e-9, "segments {} and {} sampled {} apart < {}", i, j, best, min);
            }
        }
    }

    #[test]
    fn waypoints_and_centerline_inside(spec in spec_strategy(), seed in any::<u64>(), index in 0u32..1000) {
        let duct = gen(&spec, seed, index);
        let h = 0.5 * spec.side_m;
        for w in duct.waypoints() {
            let c = duct.closest_centerline(*w);
            prop_assert!(c.distance < 1e-12);
            prop_assert!((duct.signed_distance(*w) - h).abs() < 1e-9, "waypoint clearance {} != {}", duct.signed_distance(*w), h);
            prop_assert!(duct.contains(*w));
        }
        // Centerline samples, including right at and around each joint.
        let mut arcs: Vec<f64> = (0..=200).map(|k| duct.length_m() * k as f64 / 200.0).collect();
        for s in duct.segments() {
            for d in [-1e-6, 0.0, 1e-6, 0.01, -0.01] {
                arcs.push(s.arc_start_m + d);
            }
        }
        arcs.retain(|&a| a >= 0.0 && a <= duct.length_m());
        arcs.sort_by(f64::total_cmp);
        let mut prev = -1.0;
        for &a in &arcs {
            let (p, _) = duct.centerline_point(a);
            let sd = duct.signed_distance(p);
            prop_assert!((sd - h).abs() < 1e-9, "centerline at arc {} has clearance {}", a, sd);
            prop_assert!(duct.contains(p), "centerline at arc {} not inside", a);
            let c = duct.closest_centerline(p);
            prop_assert!(c.distance < 1e-9);
            prop_assert!((c.arc_m - a).abs() < 1e-9);
            prop_assert!(c.arc_m >= prev, "closest arc not monotone: {} after {}", c.arc_m, prev);
            prev = c.arc_m;
        }
    }

    #[test]
    fn just_outside_walls_is_outside(spec in spec_strategy(), seed in any::<u64>(), pick in any::<u64>()) {
        let duct = gen(&spec, seed, 0);
        let h = 0.5 * spec.side_m;
        let mut rng = stream(pick, Component::Test, 0, 0);
        for _ in 0..64 {
            let i = rng.below(duct.segments().len() as u64) as usize;
            let s = duct.segments()[i];
            let face = rng.below(4);
            let b = rng.range(-h, h) * 0.999;
            for (depth, outside) in [(h + 1e-6, true), (h - 1e-6, false)] {
                let (a, bb) = match face { 0 => (depth, b), 1 => (-depth, b), 2 => (b, depth), _ => (b, -depth) };
                let (t0, t1) = mitre_t(&duct, i, a, bb);
                let t = t0 + (t1 - t0) * (0.001 + 0.998 * rng.uniform());
                let p = s.start + s.u * a + s.w * bb + s.dir * t;
                let sd = duct.signed_distance(p);
                if outside {
                    prop_assert!(sd < 0.0, "point 1 µm outside wall {} of segment {} has sd {}", face, i, sd);
                    prop_assert_eq!(duct.locate(p), Location::Outside);
                    prop_assert!(duct.collides(p, Quat::IDENTITY, &DroneShape::CF2X, CollisionMode::Exact));
                } else {
                    prop_assert!(sd > 0.0 && sd < 2e-6, "point 1 µm inside has sd {}", sd);
                    prop_assert!(duct.contains(p));
                }
            }
        }
    }

    #[test]
    fn closest_point_matches_brute_force(spec in spec_strategy(), seed in any::<u64>(), pick in any::<u64>()) {
        let duct = gen(&spec, seed, 0);
        let mut rng = stream(pick, Component::Test, 1, 0);
        for _ in 0..16 {
            let (c0, _) = duct.centerline_point(rng.range(0.0, duct.length_m()));
            let p = c0 + Vec3::new(rng.normal(), rng.normal(), rng.normal()) * (0.5 * spec.side_m);
            let c = duct.closest_centerline(p);
            prop_assert!(((c.point - p).norm() - c.distance).abs() < 1e-12);
            prop_assert!((duct.centerline_point(c.arc_m).0 - c.point).norm() < 1e-9);
            let steps = 4000;
            let mut best = f64::INFINITY;
            for k in 0..=steps {
                best = best.min((duct.centerline_point(duct.length_m() * k as f64 / steps as f64).0 - p).norm());
            }
            let h = duct.length_m() / steps as f64;
            prop_assert!(c.distance <= best + 1e-12 && c.distance >= best - h);
        }
    }

    /// The env's one-pass probe equals the three single queries bit for bit, near the walls,
    /// across them, and near and behind the open ends (where `BeforeEntrance` is decided); the
    /// step-query accessors equal the segment fields.
    #[test]
    fn probe_equals_the_single_queries(spec in spec_strategy(), seed in any::<u64>(), pick in any::<u64>()) {
        let duct = gen(&spec, seed, 0);
        let mut rng = stream(pick, Component::Test, 2, 0);
        let first = duct.segments()[0];
        for k in 0..64 {
            let base = if k % 4 == 0 {
                first.start - first.dir * rng.range(0.0, 1.5 * spec.side_m)
            } else {
                duct.centerline_point(rng.range(-0.2, duct.length_m() + 0.2)).0
            };
            let p = base + Vec3::new(rng.normal(), rng.normal(), rng.normal()) * (0.4 * spec.side_m);
            let pr = duct.probe(p);
            prop_assert_eq!(pr.closest, duct.closest_centerline(p));
            prop_assert_eq!(pr.signed_distance.to_bits(), duct.signed_distance(p).to_bits());
            prop_assert_eq!(pr.before_entrance, duct.locate(p) == Location::BeforeEntrance);
            // Any segment guess (it only orders and skips blocks) gives the same bits.
            for guess in [k % (duct.num_segments() + 2), duct.num_segments() - 1, usize::MAX] {
                let pn = duct.probe_near(p, guess);
                prop_assert_eq!(pn.closest, pr.closest);
                prop_assert_eq!(pn.signed_distance.to_bits(), pr.signed_distance.to_bits());
                prop_assert_eq!(pn.before_entrance, pr.before_entrance);
            }
        }
        for (i, s) in duct.segments().iter().enumerate() {
            prop_assert_eq!(duct.frame(i), (s.start, s.dir, s.u, s.w));
            prop_assert_eq!(duct.waypoint(i), duct.waypoints()[i]);
        }
        prop_assert_eq!(duct.num_segments(), duct.segments().len());
    }
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 48,
        // Fixed seed: CI runs the same cases every time (a failure reproduces exactly).
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x6475_6374),
        ..ProptestConfig::default()
    })]

    /// The analytic sphere test never says "free" where parry3d says "collides" (poses near
    /// walls and joints; slack 1e-6 m for parry3d's f32).
    #[test]
    fn sphere_is_conservative(spec in spec_strategy(), seed in any::<u64>(), pick in any::<u64>()) {
        let duct = gen(&spec, seed, 0);
        let shape = DroneShape::CF2X;
        let rb = shape.bounding_radius();
        let h = 0.5 * spec.side_m;
        let mut rng = stream(pick, Component::Test, 2, 0);
        for k in 0..200 {
            let i = rng.below(duct.segments().len() as u64) as usize;
            let s = duct.segments()[i];
            // lateral: near a face (sd ≈ r_b) or anywhere; axial: near a joint or anywhere
            let (mut a, mut b) = (rng.range(-h - 0.05, h + 0.05), rng.range(-h - 0.05, h + 0.05));
            if k % 2 == 0 {
                let near = h - rb + rng.range(-0.05, 0.05);
                match rng.below(4) { 0 => a = near, 1 => a = -near, 2 => b = near, _ => b = -near }
            }
            let t = if k % 3 != 2 {
                let (t0, t1) = mitre_t(&duct, i, a, b);
                if rng.uniform() < 0.5 { t0 + rng.range(-0.1, 0.1) } else { t1 + rng.range(-0.1, 0.1) }
            } else {
                rng.range(-0.2, s.length_m + 0.2)
            };
            let p = s.start + s.u * a + s.w * b + s.dir * t;
            let q = random_quat(&mut rng);
            let exact = duct.collides(p, q, &shape, CollisionMode::Exact);
            let sphere = duct.collides(p, q, &shape, CollisionMode::Sphere);
            if exact && !sphere {
                let margin = duct.sphere_signed_distance(p, rb);
                prop_assert!(margin < 1e-6, "sphere says free by {} m where parry3d collides: p={:?} q={:?}", margin, p, q);
            }
        }
    }
}

/// The exact test is meaningful: it sees the cylinder's shape (flat drone close to the floor
/// is free, a tilted one there collides), and the sphere test is strictly more conservative.
#[test]
fn exact_sees_the_cylinder() {
    let duct = gen(&DuctSpec::default(), 1, 0);
    let s = duct.segments()[0];
    let h = 0.5 * duct.side_m();
    let shape = DroneShape::CF2X;
    let mid = s.start + s.dir * (0.5 * s.length_m);
    // level drone (body z = world up = w), 1 mm above the floor's contact height
    let p = mid - s.w * (h - 0.0125 - 0.001);
    assert!(!duct.collides(p, Quat::IDENTITY, &shape, CollisionMode::Exact));
    assert!(duct.collides(p, Quat::IDENTITY, &shape, CollisionMode::Sphere));
    // 1 mm into the floor
    let p = mid - s.w * (h - 0.0125 + 0.001);
    assert!(duct.collides(p, Quat::IDENTITY, &shape, CollisionMode::Exact));
    // level drone 1 mm from a side wall: the disc's rim (r 0.06) decides
    let p = mid + s.u * (h - 0.061);
    assert!(!duct.collides(p, Quat::IDENTITY, &shape, CollisionMode::Exact));
    let p = mid + s.u * (h - 0.059);
    assert!(duct.collides(p, Quat::IDENTITY, &shape, CollisionMode::Exact));
    // rolled 90°: the thin side faces the wall
    let roll = Quat::from_axis_angle(s.dir, core::f64::consts::FRAC_PI_2);
    let p = mid + s.u * (h - 0.0135);
    assert!(!duct.collides(p, roll, &shape, CollisionMode::Exact));
    assert!(duct.collides(p, Quat::IDENTITY, &shape, CollisionMode::Exact));
    // centre well inside: free in both modes
    assert!(!duct.collides(mid, roll, &shape, CollisionMode::Exact));
    assert!(!duct.collides(mid, roll, &shape, CollisionMode::Sphere));
    // centre outside the duct, far from any wall: exact still collides
    let far = mid + s.u * (3.0 * duct.side_m() + 0.3);
    if duct.locate(far) == Location::Outside {
        assert!(duct.collides(far, Quat::IDENTITY, &shape, CollisionMode::Exact));
    }
}

#[test]
fn ends_are_open() {
    let duct = gen(&DuctSpec::default(), 3, 2);
    let first = duct.segments()[0];
    let last = *duct.segments().last().unwrap();
    let shape = DroneShape::CF2X;
    let before = first.start - first.dir * 0.02;
    assert_eq!(duct.locate(before), Location::BeforeEntrance);
    assert!(!duct.collides(before, Quat::IDENTITY, &shape, CollisionMode::Sphere));
    assert!(!duct.collides(before, Quat::IDENTITY, &shape, CollisionMode::Exact));
    let past = last.end + last.dir * 0.02;
    assert_eq!(duct.locate(past), Location::PastExit);
    assert!(!duct.collides(past, Quat::IDENTITY, &shape, CollisionMode::Sphere));
    assert!(!duct.collides(past, Quat::IDENTITY, &shape, CollisionMode::Exact));
    // straddling the entrance plane on the centerline: no wall there
    assert!(duct.signed_distance(first.start) > 0.2);
    assert_eq!(
        duct.locate(first.start + first.dir * 0.01),
        Location::Inside { segment: 0 }
    );
    // beyond the virtual cap (E = side_m): outside, and the sphere test calls it a collision
    let far = first.start - first.dir * (duct.side_m() + 0.01);
    assert!(duct.signed_distance(far) < 0.0);
    assert_eq!(duct.locate(far), Location::Outside);
    let near = first.start - first.dir * (duct.side_m() - 0.01);
    assert_eq!(duct.locate(near), Location::BeforeEntrance);
    let far = last.end + last.dir * (duct.side_m() + 0.01);
    assert_eq!(duct.locate(far), Location::Outside);
}

#[test]
fn same_seed_same_bytes_different_seed_different_duct() {
    let spec = DuctSpec::default();
    let json = |seed, index| DuctRecord::new(&gen(&spec, seed, index), "h", seed, index).to_json();
    assert_eq!(json(7, 3), json(7, 3));
    let base = gen(&spec, 7, 3);
    for (seed, index) in [(8, 3), (7, 4), (7, 0), (0, 3)] {
        let other = gen(&spec, seed, index);
        assert_ne!(
            base.segments()[0].length_m,
            other.segments()[0].length_m,
            "seed {seed} index {index}"
        );
    }
    // the generator reads only the stream it is given
    let mut a = stream(5, Component::DuctGen, 0, 0);
    let mut b = stream(5, Component::DuctGen, 0, 0);
    let da = Duct::generate(&spec, &mut a).unwrap();
    let db = Duct::generate(&spec, &mut b).unwrap();
    assert_eq!(da.segments(), db.segments());
    assert_eq!(a.next_u64(), b.next_u64());
}

/// Pinned values: any change to the draw order or the geometry shows up here.
#[test]
fn pinned_first_values() {
    let d = gen(&DuctSpec::default(), 1, 0);
    let s = d.segments();
    println!(
        "seed 1: redraws {} len0 {:?} turn1 {:?} len1 {:?}",
        d.redraws(),
        s[0].length_m,
        s[1].turn_rad,
        s[1].length_m
    );
    assert_eq!(d.redraws(), PIN_REDRAWS);
    assert_eq!(s[0].length_m, PIN_LEN0);
    assert_eq!(s[1].turn_rad, PIN_TURN1);
    assert_eq!(s[1].length_m, PIN_LEN1);
    // the first attempt's first draw is the first segment length: range(1.0, 2.5) of word 0
    let mut r = stream(1, Component::DuctGen, 0, 0);
    let first = r.range(1.0, 2.5);
    if d.redraws() == 0 {
        assert_eq!(first, s[0].length_m);
    }
}

const PIN_REDRAWS: u32 = 0;
const PIN_LEN0: f64 = 1.8782147957041986;
const PIN_TURN1: f64 = 1.116501137467515;
const PIN_LEN1: f64 = 1.8313141080644828;

#[test]
fn snapshots() {
    let spec = DuctSpec::default();
    let random = DuctSpec {
        axis: TurnAxis::Random,
        ..DuctSpec::default()
    };
    for (name, spec, seed, index) in [
        ("seed1_index0", &spec, 1, 0),
        ("seed1_index1", &spec, 1, 1),
        ("seed42_index7", &spec, 42, 7),
        ("random_seed1_index0", &random, 1, 0),
    ] {
        let rec = DuctRecord::new(&gen(spec, seed, index), "0000000000000000", seed, index);
        let json = rec
            .to_json()
            .replace(env!("CARGO_PKG_VERSION"), "<version>");
        insta::assert_snapshot!(name, json);
    }
}

#[test]
fn bad_frames_are_errors() {
    let spec = DuctSpec {
        plane_normal: [0.0, 0.0, 0.0],
        ..DuctSpec::default()
    };
    assert!(Duct::for_index(&spec, 1, 0).is_err());
    let spec = DuctSpec {
        initial_direction: [0.0, 0.0, 2.0],
        ..DuctSpec::default()
    };
    assert!(Duct::for_index(&spec, 1, 0).is_err());
    // impossible separation: gives up after max_redraws
    let spec = DuctSpec {
        separation_factor: 10.0,
        segment_length_m: [0.5, 0.5],
        max_redraws: 20,
        ..DuctSpec::default()
    };
    let e = Duct::for_index(&spec, 1, 0).unwrap_err();
    assert!(e.to_string().contains("21 attempts"), "{e}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    /// Redrawing a used duct in place (a batch env's reset) gives the duct `generate` draws,
    /// whatever the old one held (other segment counts, built parry3d walls).
    #[test]
    fn regenerate_in_place_equals_generate(a in spec_strategy(), b in spec_strategy(), seed in any::<u64>()) {
        let mut duct = gen(&a, seed, 0);
        let shape = DroneShape { radius_m: 0.06, length_m: 0.025 };
        let p0 = duct.segments()[0].start;
        let _ = duct.collides(p0, Quat::IDENTITY, &shape, CollisionMode::Exact);
        for (k, spec) in [&b, &a, &b].into_iter().enumerate() {
            let mut rng = stream(seed, Component::DuctGen, k as u32 + 1, 0);
            duct.regenerate(spec, &mut rng).expect("duct generates");
            let fresh = Duct::for_index(spec, seed, k as u32 + 1).expect("duct generates");
            let json = |d: &Duct| DuctRecord::new(d, "h", seed, 0).to_json();
            prop_assert_eq!(json(&duct), json(&fresh));
            prop_assert_eq!(duct.redraws(), fresh.redraws());
            let mut prng = stream(seed, Component::Test, k as u32, 1);
            for _ in 0..16 {
                let p = fresh.centerline_point(prng.range(0.0, fresh.length_m())).0
                    + Vec3::new(prng.normal(), prng.normal(), prng.normal()) * (0.3 * spec.side_m);
                let (x, y) = (duct.probe(p), fresh.probe(p));
                prop_assert_eq!(x.closest, y.closest);
                prop_assert_eq!(x.signed_distance.to_bits(), y.signed_distance.to_bits());
                prop_assert_eq!(x.before_entrance, y.before_entrance);
                let q = Quat::new(prng.normal(), prng.normal(), prng.normal(), prng.normal()).normalize();
                prop_assert_eq!(
                    duct.collides(p, q, &shape, CollisionMode::Exact),
                    fresh.collides(p, q, &shape, CollisionMode::Exact)
                );
            }
        }
    }
}

/// FNV-1a of the ends' bits, the redraw counts and the rejection messages of ducts drawn from
/// tight specs (rejections of every kind, also as final errors) and from 1-, 2- and 64-segment
/// specs: any change in what the generator accepts shows up here. The values were computed
/// before the generator's checks were vectorised (commit 8844eb7) and must never move.
#[test]
fn generator_decisions_are_pinned() {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
        }
    };
    // Final errors by reason: separation (a), too short (b), free space (c).
    let mut errors = [0u32; 3];
    let cases = [
        (12, [0.6, 1.2], 89.0, 0.5, 3, 4000),
        (64, [0.8, 2.5], 60.0, 1.0, 20, 150),
        (5, [0.4, 1.0], 89.9, 1.2, 0, 2000),
        (6, [0.5, 1.2], 89.0, 0.3, 0, 6000),
        (2, [0.2, 0.6], 89.9, 1.0, 0, 300),
        (1, [0.1, 0.5], 90.0, 1.0, 0, 50),
    ];
    for (c, &(segments, lengths, turn, sep, redraws, count)) in cases.iter().enumerate() {
        for (a, axis) in [TurnAxis::Plane, TurnAxis::Random].into_iter().enumerate() {
            let spec = DuctSpec {
                segments,
                segment_length_m: lengths,
                max_turn_deg: turn,
                separation_factor: sep,
                max_redraws: redraws,
                axis,
                ..DuctSpec::default()
            };
            for i in 0..count {
                let mut rng = stream(11 + (2 * c + a) as u64, Component::DuctGen, i, 0);
                match Duct::generate(&spec, &mut rng) {
                    Ok(d) => {
                        for s in d.segments() {
                            for x in s.end.to_array() {
                                eat(&x.to_bits().to_le_bytes());
                            }
                        }
                        eat(&d.redraws().to_le_bytes());
                    }
                    Err(e) => {
                        let m = e.to_string();
                        eat(m.as_bytes());
                        for (k, why) in ["apart", "too short", "free space"].iter().enumerate() {
                            errors[k] += u32::from(m.contains(why));
                        }
                    }
                }
            }
        }
    }
    println!("generator digest {h:#018x}, final errors {errors:?}");
    assert_eq!((h, errors), PIN_GENERATOR);
}

const PIN_GENERATOR: (u64, [u32; 3]) = (0x9ba0_e761_2027_ec87, [2831, 59, 163]);
