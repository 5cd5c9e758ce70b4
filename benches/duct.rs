//! Criterion benchmarks of the duct: generation, the analytic sphere test, the parry3d test and
//! the closest-centerline query (default spec, seed 1, index 0).

use criterion::{criterion_group, criterion_main, Criterion};
use ductbench::base::math::{Quat, Vec3};
use ductbench::base::seed::{stream, Component};
use ductbench::sim::collision::CollisionMode;
use ductbench::sim::collision::DroneShape;
use ductbench::sim::duct::{Duct, DuctSpec};
use std::hint::black_box;

/// Query points near the walls along the duct, with tilted attitudes.
fn poses(duct: &Duct) -> Vec<(Vec3, Quat)> {
    let mut rng = stream(9, Component::Test, 0, 0);
    (0..256)
        .map(|_| {
            let (c, i) = duct.centerline_point(rng.range(0.0, duct.length_m()));
            let s = duct.segments()[i];
            let h = 0.5 * duct.side_m();
            let p = c + s.u * rng.range(-h, h) * 0.9 + s.w * rng.range(-h, h) * 0.9;
            let q = Quat::from_axis_angle(s.dir, rng.range(-0.5, 0.5));
            (p, q)
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let spec = DuctSpec::default();
    c.bench_function("duct_generate", |b| {
        let mut k = 0u32;
        b.iter(|| {
            k = (k + 1) % 1024;
            black_box(Duct::for_index(&spec, 1, k).unwrap())
        })
    });
    let duct = Duct::for_index(&spec, 1, 0).unwrap();
    let ps = poses(&duct);
    let shape = DroneShape::CF2X;
    let _ = duct.collides(ps[0].0, ps[0].1, &shape, CollisionMode::Exact); // build walls
    let mut k = 0usize;
    c.bench_function("collides_sphere", |b| {
        b.iter(|| {
            k = (k + 1) & 255;
            let (p, q) = ps[k];
            black_box(duct.collides(black_box(p), q, &shape, CollisionMode::Sphere))
        })
    });
    c.bench_function("collides_exact_parry3d", |b| {
        b.iter(|| {
            k = (k + 1) & 255;
            let (p, q) = ps[k];
            black_box(duct.collides(black_box(p), q, &shape, CollisionMode::Exact))
        })
    });
    c.bench_function("closest_centerline", |b| {
        b.iter(|| {
            k = (k + 1) & 255;
            black_box(duct.closest_centerline(black_box(ps[k].0)))
        })
    });
    c.bench_function("locate", |b| {
        b.iter(|| {
            k = (k + 1) & 255;
            black_box(duct.locate(black_box(ps[k].0)))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
