//! Seed streams (SPEC §2): value stability, address independence, distribution sanity.
//!
//! The pinned values below are the contract: if a dependency bump or a change to
//! `src/seed.rs` moves them, every number the harness produces moves too. Change them only
//! together with a deliberate `ductbench bless` of the goldens, and say why in the commit.

use ductbench::base::seed::{stream, Component, Stream, StreamId};

const ALL: [Component; 11] = [
    Component::DuctGen,
    Component::InitState,
    Component::PolicyInit,
    Component::ActionSample,
    Component::Minibatch,
    Component::ReplaySample,
    Component::EvalDuct,
    Component::EvalInit,
    Component::RandomAction,
    Component::Bootstrap,
    Component::Test,
];

#[test]
fn first_values_of_every_component_are_pinned() {
    let expected: [(u64, u64); 11] = [
        (0x220f11869cb16b49, 0x8a39519b46f9be6e),
        (0xf3ac78bea4cda6e8, 0x6b8fec556acd1407),
        (0x8a88df18ea9689a0, 0x42a5e6d7b77e3599),
        (0x054906e7f1e623b7, 0x3947157f6dcdf2b8),
        (0x48f0db8bb1208733, 0x94fc56d12bce14a3),
        (0x554d82aa53a15d88, 0xc339eb55cfa89493),
        (0xcd46bc902d5dac1f, 0xeae9f9722ca3cb9d),
        (0xf651562920e2effa, 0x8bc0e405d076b4f8),
        (0x6fab6f0a27ff5fc1, 0x06f988a06b807f37),
        (0xef02559188d83415, 0x3f86718367d98778),
        (0x893086705182565d, 0xcf7a5db16c15ffc8),
    ];
    for (c, (a, b)) in ALL.iter().zip(expected) {
        let mut s = stream(42, *c, 3, 7);
        assert_eq!((s.next_u64(), s.next_u64()), (a, b), "component {c:?}");
    }
    let mut s = stream(0, Component::Test, 0, 0);
    assert_eq!(s.uniform(), 0.7933638770739176);
    assert_eq!(s.normal(), NORMAL_PIN);
}

const NORMAL_PIN: f64 = 0.6769868854237487;

#[test]
fn drawing_more_from_one_stream_changes_no_other() {
    let reference: Vec<u64> = {
        let mut s = stream(9, Component::EvalDuct, 0, 5);
        (0..16).map(|_| s.next_u64()).collect()
    };
    for extra in [0usize, 1, 1000] {
        let mut a = stream(9, Component::DuctGen, 0, 5);
        for _ in 0..extra {
            a.next_u64();
        }
        let mut b = stream(9, Component::EvalDuct, 0, 5);
        let got: Vec<u64> = (0..16).map(|_| b.next_u64()).collect();
        assert_eq!(got, reference);
    }
}

#[test]
fn every_address_field_selects_a_different_stream() {
    let first = |m, c, e, k| stream(m, c, e, k).next_u64();
    let base = first(1, Component::DuctGen, 0, 0);
    assert_ne!(base, first(2, Component::DuctGen, 0, 0), "master seed");
    assert_ne!(base, first(1, Component::InitState, 0, 0), "component");
    assert_ne!(base, first(1, Component::DuctGen, 1, 0), "env index");
    assert_ne!(base, first(1, Component::DuctGen, 0, 1), "episode index");
    // env and episode fields do not alias: (env 1, ep 0) != (env 0, ep 2^40 - 1)
    assert_ne!(
        first(1, Component::DuctGen, 1, 0),
        first(1, Component::DuctGen, 0, (1 << 40) - 1)
    );
}

#[test]
fn pack_layout_is_component_env_episode() {
    let id = StreamId {
        component: Component::EvalDuct,
        env: 0xabcd,
        episode: 0x12_3456_789a,
    };
    assert_eq!(id.pack(), (7u64 << 56) | (0xabcd << 40) | 0x12_3456_789a);
}

#[test]
#[should_panic(expected = "env index")]
fn env_index_out_of_range_panics() {
    let _ = stream(0, Component::DuctGen, 1 << 16, 0);
}

#[test]
fn uniform_normal_and_below_have_the_right_moments() {
    let mut s = Stream::new(
        3,
        StreamId {
            component: Component::Test,
            env: 0,
            episode: 0,
        },
    );
    let n = 200_000;
    let (mut su, mut sn, mut sn2) = (0.0, 0.0, 0.0);
    let mut counts = [0u32; 7];
    for _ in 0..n {
        let u = s.uniform();
        assert!((0.0..1.0).contains(&u));
        su += u;
        let z = s.normal();
        sn += z;
        sn2 += z * z;
        counts[s.below(7) as usize] += 1;
    }
    let n = n as f64;
    assert!((su / n - 0.5).abs() < 0.005);
    assert!((sn / n).abs() < 0.01);
    assert!((sn2 / n - 1.0).abs() < 0.02);
    for c in counts {
        assert!((c as f64 / n - 1.0 / 7.0).abs() < 0.005, "{counts:?}");
    }
    let mut buf = vec![0.0f32; 10_001];
    s.fill_normal_f32(&mut buf);
    let m: f64 = buf.iter().map(|&x| x as f64).sum::<f64>() / buf.len() as f64;
    assert!(m.abs() < 0.05);
    let r = s.range(2.0, 3.0);
    assert!((2.0..3.0).contains(&r));
}
