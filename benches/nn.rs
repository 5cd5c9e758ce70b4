//! Criterion benchmark of the NN engine: forward+backward of the paper's actor and critic
//! (20 → 256 → 128 → 4 / 1) at batch 512 and 4096 on one and two threads, and Adam.
//! `ductbench bench nn` prints the GFLOP/s table with the faer reference.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use ductbench::base::seed::{stream, Component};
use ductbench::bench::nn::{fwd_bwd_flops, NETS};
use ductbench::nn::{Adam, Mlp, Workspace};

fn fwd_bwd(c: &mut Criterion) {
    for (name, sizes) in NETS {
        let mlp = Mlp::new(&sizes, &mut stream(1, Component::PolicyInit, 0, 0));
        for batch in [512usize, 4096] {
            let mut s = stream(1, Component::Test, 0, batch as u64);
            let x: Vec<f32> = (0..batch * sizes[0])
                .map(|_| s.range_f32(-1.0, 1.0))
                .collect();
            let dout: Vec<f32> = (0..batch * sizes[3])
                .map(|_| s.range_f32(-1.0, 1.0))
                .collect();
            let mut ws = Workspace::new();
            let mut grads = mlp.zero_grads();
            let mut g = c.benchmark_group(format!("nn_fwd_bwd_{name}_{batch}"));
            g.throughput(Throughput::Elements(fwd_bwd_flops(&sizes, batch) as u64));
            for threads in [1usize, 2] {
                g.bench_function(format!("threads_{threads}"), |b| {
                    b.iter(|| {
                        mlp.forward(&mut ws, &x, batch, threads);
                        mlp.backward(&mut ws, &dout, &mut grads, None, threads);
                    })
                });
            }
            g.finish();
        }
    }
}

fn adam(c: &mut Criterion) {
    let mut mlp = Mlp::new(&NETS[0].1, &mut stream(1, Component::PolicyInit, 0, 0));
    let grads = vec![1e-3f32; mlp.num_params()];
    let mut opt = Adam::new(mlp.num_params(), 1e-3);
    c.bench_function("nn_adam_step_actor", |b| {
        b.iter(|| opt.step(mlp.params_mut(), &grads))
    });
}

criterion_group!(benches, fwd_bwd, adam);
criterion_main!(benches);
