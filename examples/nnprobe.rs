use ductbench::nn::{Mlp, Workspace};
use ductbench::seed::{stream, Component};
fn main() {
    let sizes = [20usize, 256, 128, 4];
    let batch = 4096;
    let mlp = Mlp::new(&sizes, &mut stream(1, Component::PolicyInit, 0, 0));
    let mut s = stream(1, Component::Test, 1, 7);
    let x: Vec<f32> = (0..batch * 20).map(|_| s.range_f32(-1.0, 1.0)).collect();
    let dout: Vec<f32> = (0..batch * 4).map(|_| s.range_f32(-1.0, 1.0)).collect();
    let chunk: usize = std::env::args()
        .nth(3)
        .map(|a| a.parse().unwrap())
        .unwrap_or(512);
    let mut ws = Workspace::with_chunk_rows(chunk);
    let mut g = mlp.zero_grads();
    let reps: usize = std::env::args()
        .nth(1)
        .map(|a| a.parse().unwrap())
        .unwrap_or(200);
    let threads: usize = std::env::args()
        .nth(2)
        .map(|a| a.parse().unwrap())
        .unwrap_or(1);
    let mut dt = f64::MAX;
    for _ in 0..reps / 10 {
        let t = std::time::Instant::now();
        for _ in 0..10 {
            mlp.forward(&mut ws, &x, batch, threads);
            mlp.backward(&mut ws, &dout, &mut g, None, threads);
        }
        dt = dt.min(t.elapsed().as_secs_f64() / 10.0);
    }
    let fl = ductbench::nn::bench::fwd_bwd_flops(&sizes, batch);
    println!(
        "{:.1} GFLOP/s  {:.3} ms  g0 {}",
        fl / dt / 1e9,
        dt * 1e3,
        g[0]
    );
}
