//! The batch's per-env record (`step_with`) and its restart under a master seed (`reset_all`)
//! give the bytes of the plain `step` path, for 1 and 2 threads.

use ductbench::env::batch::VecEnv;
use ductbench::env::Env;

fn digest<E: Env>(v: &VecEnv<'_, E>) -> Vec<u64> {
    let mut d: Vec<u64> = v.obs().iter().map(|x| x.to_bits() as u64).collect();
    d.extend(v.final_obs().iter().map(|x| x.to_bits() as u64));
    for s in v.steps() {
        d.extend([s.reward.to_bits(), s.terminated as u64, s.truncated as u64]);
    }
    d.extend(v.episodes());
    d
}

#[test]
fn step_with_and_reset_all_give_steps_and_news_bytes() {
    use ductbench::flight::{DuctFlight, StepInfo};
    let spec =
        ductbench::experiment::spec::Spec::load(std::path::Path::new("bench-spec/ci-ppo.toml"))
            .expect("the ci spec loads");
    let env = DuctFlight::new(&spec.flight());
    let n = 37;
    let actions: Vec<f32> = (0..n * 4 * 50)
        .map(|i| ((i * 7919 % 2001) as f32 / 1000.0) - 1.0)
        .collect();
    let act = |k: usize| &actions[(k % 50) * n * 4..(k % 50 + 1) * n * 4];
    for threads in [1, 2] {
        let mut plain = VecEnv::new(&env, n, 5, threads);
        // Another master first, then back to 5's episode 0 of every env.
        let mut with = VecEnv::new(&env, n, 9, threads);
        with.step(act(0));
        with.reset_all(5, &vec![0; n]);
        assert_eq!(with.master(), 5);
        assert_eq!(digest(&with)[..n * 20], digest(&plain)[..n * 20]);
        let mut info = vec![StepInfo::default(); n];
        let mut ends = 0;
        for k in 0..1500 {
            plain.step(act(k));
            with.step_with(act(k), &mut info, &|s, a, o, x| {
                env.step_many_info(s, a, o, x)
            });
            assert_eq!(digest(&with), digest(&plain), "{threads} threads, step {k}");
            for (i, s) in info.iter().zip(plain.steps()) {
                assert_eq!(i.step.reward.to_bits(), s.reward.to_bits());
                assert_eq!(
                    (i.step.terminated, i.step.truncated),
                    (s.terminated, s.truncated)
                );
                ends += (s.terminated || s.truncated) as usize;
            }
        }
        assert!(ends > n, "{ends} episode ends: the test covers auto-resets");
    }
}
