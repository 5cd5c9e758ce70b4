//! Dynamics steps per second on one core, per integrator (`genesis` is the default; the
//! learning-to-fly C++ reference does ~3.3 M steps/s per core). Each iteration replays 1000 control steps of a
//! fixed small-action sequence from hover (dt 0.01 s, 2 substeps); throughput is in steps.
//! `flying`: the differential part of the actions flips sign every step, so body rates stay
//! at a few rad/s as under a stabilising policy (exp map by its series). `tumbling`: i.i.d.
//! actions, rates random-walk to tens of rad/s (exp map via `libm::sincos`).
//!
//! `cargo bench --bench dynamics -- --warm-up-time 1 --measurement-time 3`

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use ductbench::base::math::Vec3;
use ductbench::sim::dynamics::{
    DynamicsSpec, Integrator, Model, QuadrotorParams, State, WallPlane,
};
use std::hint::black_box;

const STEPS: usize = 1000;

fn bench(c: &mut Criterion) {
    let p = QuadrotorParams::crazyflie2();
    // A deterministic pseudo-random action sequence in [-0.2, 0.2] (LCG).
    let mut x: u64 = 0x2545F4914F6CDD1D;
    let tumbling: Vec<[f32; 4]> = (0..STEPS)
        .map(|_| {
            [0; 4].map(|_| {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((x >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.4
            })
        })
        .collect();
    let flying: Vec<[f32; 4]> = tumbling
        .iter()
        .enumerate()
        .map(|(k, a)| {
            let mean = 0.25 * (a[0] + a[1] + a[2] + a[3]);
            let sign = if k % 2 == 0 { 0.1 } else { -0.1 };
            a.map(|ai| mean + sign * (ai - mean))
        })
        .collect();
    let walls = [
        WallPlane::new(Vec3::new(0.0, 0.0, 0.75), Vec3::Z),
        WallPlane::new(Vec3::new(0.0, 0.0, 1.25), -Vec3::Z),
        WallPlane::new(Vec3::new(0.0, -0.25, 0.0), Vec3::Y),
        WallPlane::new(Vec3::new(0.0, 0.25, 0.0), -Vec3::Y),
    ];
    let mut g = c.benchmark_group("dynamics_step");
    g.throughput(Throughput::Elements(STEPS as u64));
    let with = |integrator: Integrator| DynamicsSpec {
        integrator,
        ..DynamicsSpec::default()
    };
    let effects = |integrator: Integrator| DynamicsSpec {
        motor_lag: true,
        drag: true,
        wall_effect: true,
        ..with(integrator)
    };
    let cases = [
        ("genesis", with(Integrator::Genesis), &flying),
        ("euler", with(Integrator::Euler), &flying),
        ("rk4", with(Integrator::Rk4), &flying),
        ("genesis_tumbling", with(Integrator::Genesis), &tumbling),
        ("euler_tumbling", with(Integrator::Euler), &tumbling),
        ("rk4_tumbling", with(Integrator::Rk4), &tumbling),
        ("genesis_all_effects", effects(Integrator::Genesis), &flying),
        ("euler_all_effects", effects(Integrator::Euler), &flying),
        ("rk4_all_effects", effects(Integrator::Rk4), &flying),
    ];
    for (name, spec, acts) in cases {
        let m = Model::new(&p, &spec);
        let w: &[WallPlane] = if spec.wall_effect { &walls } else { &[] };
        g.bench_function(name, |b| {
            b.iter(|| {
                let mut s = State::at_rest(Vec3::new(0.0, 0.0, 1.0), &p);
                for a in acts.iter() {
                    s = m.step(s, m.action_to_rpm(black_box(*a)), black_box(w));
                }
                black_box(s)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
