//! Env steps per second of the batch env: 4096 duct-flight envs, random actions (pre-drawn),
//! no network, 1 and 2 threads (issue 4). Throughput is in env steps (one batch step = 4096).
//! Also one env step on its own and a reset (duct generation included).
//!
//! `cargo bench --bench env -- --warm-up-time 1 --measurement-time 3`

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use ductbench::base::seed::{stream, Component};
use ductbench::env::batch::VecEnv;
use ductbench::env::{Env, EpisodeKey};
use ductbench::experiment::spec::Spec;
use ductbench::flight::DuctFlight;
use std::hint::black_box;

const N: usize = 4096;

fn bench(c: &mut Criterion) {
    let spec = Spec::load(std::path::Path::new("bench-spec/paper-ppo.toml")).expect("spec");
    let env = DuctFlight::new(&spec.flight());
    let mut rng = stream(1, Component::RandomAction, 0, 0);
    let pool: Vec<f32> = (0..N * 4 * 8).map(|_| rng.range_f32(-1.0, 1.0)).collect();
    let mut g = c.benchmark_group("batch_env_4096_random_actions");
    g.throughput(Throughput::Elements(N as u64));
    for threads in [1usize, 2] {
        let mut v = VecEnv::new(&env, N, 1, threads);
        let mut k = 0usize;
        g.bench_function(format!("threads_{threads}"), |b| {
            b.iter(|| {
                k = (k + 1) % 8;
                v.step(&pool[k * N * 4..(k + 1) * N * 4]);
                black_box(v.obs()[0])
            })
        });
    }
    g.finish();
    let s = env.reset(&EpisodeKey::train(1, 0, 0));
    c.bench_function("single_env_step_hover", |b| {
        b.iter(|| black_box(env.step_info(black_box(&s), &[0.0; 4])))
    });
    let mut e = 0u64;
    c.bench_function("reset_with_duct_generation", |b| {
        b.iter(|| {
            e += 1;
            black_box(env.reset(&EpisodeKey::train(1, 0, e)))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
