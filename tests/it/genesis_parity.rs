//! Parity with Genesis 1.4.5, the paper's simulator: the default dynamics against Genesis' own
//! trajectories (tests/fixtures/genesis/, whose README gives their source and settings).
//!
//! - f64 Genesis is the reference: `ductbench dynamics` with `bench-spec/paper-ppo.toml` (the
//!   defaults) must stay within 1e-6 m, 1e-4°, 1e-6 m/s and 1e-6 rad/s of it at every step of
//!   all nine sequences, the five single-axis ones and the four multi-axis ones.
//! - f32 Genesis (as the paper ran it) is held to what f32 explains, see
//!   [`f32_trajectories_sit_within_the_f32_solvers_own_bounds`].

use ductbench::base::math::{Quat, Vec3};
use ductbench::sim::dynamics::{DynamicsSpec, Model, QuadrotorParams, State};
use std::path::{Path, PathBuf};
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_ductbench");
/// Rotation about one body axis at a time.
const SINGLE_AXIS: [&str; 5] = ["hover", "climb", "roll", "pitch", "yaw"];
/// Rotation that mixes axes: the gyroscopic term `ω × Jω` is not zero.
const MULTI_AXIS: [&str; 4] = ["tumble", "random-a", "random-b", "sine"];

fn sequences() -> impl Iterator<Item = &'static str> {
    SINGLE_AXIS.into_iter().chain(MULTI_AXIS)
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn fixture(dir: &str, name: &str) -> PathBuf {
    root().join("tests/fixtures/genesis").join(dir).join(name)
}

/// The numeric rows of a CSV (header skipped), every cell parsed as f64.
fn rows(path: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
    text.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            l.split(',')
                .map_while(|c| c.trim().parse::<f64>().ok())
                .collect()
        })
        .collect()
}

/// Position, attitude, velocity and body rate of a trajectory row
/// (`t,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz,…`).
fn state(r: &[f64]) -> (Vec3, Quat, Vec3, Vec3) {
    (
        Vec3::new(r[1], r[2], r[3]),
        Quat::new(r[4], r[5], r[6], r[7]),
        Vec3::new(r[8], r[9], r[10]),
        Vec3::new(r[11], r[12], r[13]),
    )
}

/// The angle of the rotation between two attitudes, degrees (from the vector part of
/// `a* ⊗ b`, which keeps its precision near zero where `acos` of the dot product does not).
fn angle_deg(a: Quat, b: Quat) -> f64 {
    let d = a.conj().mul(b);
    let s = (d.x * d.x + d.y * d.y + d.z * d.z).sqrt().min(1.0);
    (2.0 * libm::asin(s)).to_degrees()
}

/// Worst differences over a whole trajectory.
#[derive(Debug, Default, Clone, Copy)]
struct Gap {
    pos_m: f64,
    att_deg: f64,
    vel_m_s: f64,
    rate_rad_s: f64,
}

fn gap(a: &[Vec<f64>], b: &[Vec<f64>]) -> Gap {
    assert_eq!(a.len(), b.len(), "row counts");
    let mut g = Gap::default();
    for (ra, rb) in a.iter().zip(b) {
        assert!((ra[0] - rb[0]).abs() < 1e-9, "time {} vs {}", ra[0], rb[0]);
        let (pa, qa, va, wa) = state(ra);
        let (pb, qb, vb, wb) = state(rb);
        g.pos_m = g.pos_m.max((pa - pb).norm());
        g.att_deg = g.att_deg.max(angle_deg(qa, qb));
        g.vel_m_s = g.vel_m_s.max((va - vb).norm());
        g.rate_rad_s = g.rate_rad_s.max((wa - wb).norm());
    }
    g
}

/// `ductbench dynamics --spec bench-spec/paper-ppo.toml` on one action file.
fn replay_cli(name: &str, dir: &Path) -> Vec<Vec<f64>> {
    let out = dir.join(format!("{name}.csv"));
    let o = Command::new(BIN)
        .arg("dynamics")
        .arg("--spec")
        .arg(root().join("bench-spec/paper-ppo.toml"))
        .arg("--actions")
        .arg(fixture("actions", &format!("{name}.csv")))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    rows(&out)
}

/// The same replay through the library with other vehicle constants.
fn replay_lib(name: &str, params: &QuadrotorParams) -> Vec<Vec<f64>> {
    replay_model(name, params, Model::new(params, &DynamicsSpec::default()))
}

/// A replay through `m` (actions read as f64, as `ductbench dynamics` and Genesis read them).
fn replay_model(name: &str, params: &QuadrotorParams, m: Model) -> Vec<Vec<f64>> {
    let mut s = State::at_rest(Vec3::ZERO, params);
    let row = |t: f64, s: &State| {
        let mut r = vec![t];
        r.extend(s.p.to_array());
        r.extend(s.q.to_array());
        r.extend(s.v.to_array());
        r.extend(s.w.to_array());
        r
    };
    let mut out = vec![row(0.0, &s)];
    for (k, a) in rows(&fixture("actions", &format!("{name}.csv")))
        .iter()
        .enumerate()
    {
        s = m.step(s, m.action_to_rpm_f64([a[0], a[1], a[2], a[3]]), &[]);
        out.push(row((k + 1) as f64 * 0.01, &s));
    }
    out
}

#[test]
fn default_dynamics_match_f64_genesis_on_all_nine_sequences_at_every_step() {
    let dir = tempfile::tempdir().unwrap();
    for name in sequences() {
        let ours = replay_cli(name, dir.path());
        let genesis = rows(&fixture("genesis-f64-substeps2", &format!("{name}.csv")));
        assert_eq!(ours.len(), 301, "{name}: 300 steps + t = 0");
        let g = gap(&ours, &genesis);
        eprintln!("{name}: {g:?}");
        assert!(g.pos_m <= 1e-6, "{name}: position off by {} m", g.pos_m);
        assert!(g.att_deg <= 1e-4, "{name}: attitude off by {}°", g.att_deg);
        assert!(
            g.vel_m_s <= 1e-6,
            "{name}: velocity off by {} m/s",
            g.vel_m_s
        );
        assert!(
            g.rate_rad_s <= 1e-6,
            "{name}: rate off by {} rad/s",
            g.rate_rad_s
        );
    }
}

/// The multi-axis sequences tell the midpoint gyroscopic term from the old-rate one: taken at
/// the substep's old rate, the model misses `tumble` by more than 1° (and still meets the
/// single-axis sequences, where `ω × Jω` is zero, within the parity tolerance).
#[test]
fn old_rate_gyroscopic_term_misses_tumble_by_more_than_a_degree() {
    let p = QuadrotorParams::crazyflie2();
    let old = Model::new(&p, &DynamicsSpec::default()).with_old_rate_gyroscopic_term();
    let tumble = gap(
        &replay_model("tumble", &p, old),
        &rows(&fixture("genesis-f64-substeps2", "tumble.csv")),
    );
    assert!(tumble.att_deg > 1.0, "{tumble:?}");
    assert!(tumble.pos_m > 1e-2, "{tumble:?}");
    for name in MULTI_AXIS {
        let g = gap(
            &replay_model(name, &p, old),
            &rows(&fixture("genesis-f64-substeps2", &format!("{name}.csv"))),
        );
        eprintln!("old rate, {name}: {g:?}");
        assert!(g.att_deg > 1e-2 && g.pos_m > 1e-3, "{name}: {g:?}");
    }
    for name in ["roll", "pitch", "yaw"] {
        let g = gap(
            &replay_model(name, &p, old),
            &rows(&fixture("genesis-f64-substeps2", &format!("{name}.csv"))),
        );
        assert!(g.pos_m <= 1e-6 && g.att_deg <= 1e-4, "{name}: {g:?}");
    }
}

/// The reference discriminates the model: the legacy update (`euler`, body-frame hold, no
/// damping) misses it by far more than the tolerance on every sequence that turns.
#[test]
fn legacy_euler_model_misses_the_f64_reference() {
    let p = QuadrotorParams {
        angular_damping_n_m_s_rad: 0.0,
        ..QuadrotorParams::crazyflie2()
    };
    let sp = DynamicsSpec {
        integrator: ductbench::sim::dynamics::Integrator::Euler,
        ..DynamicsSpec::default()
    };
    let m = Model::new(&p, &sp);
    for name in ["roll", "pitch", "yaw"] {
        let acts = rows(&fixture("actions", &format!("{name}.csv")));
        let genesis = rows(&fixture("genesis-f64-substeps2", &format!("{name}.csv")));
        let mut s = State::at_rest(Vec3::ZERO, &p);
        for a in &acts {
            s = m.step(s, m.action_to_rpm_f64([a[0], a[1], a[2], a[3]]), &[]);
        }
        let (_, q, _, _) = state(genesis.last().unwrap());
        assert!(angle_deg(s.q, q) > 1.0, "{name}: {}°", angle_deg(s.q, q));
    }
}

/// f32 Genesis against our f64 model. Two effects of the f32 solver, and the bound for each:
///
/// - Its scene is not the f64 scene: the propeller links' 1e-15 kg masses are clamped up to
///   f32's epsilon, 2⁻²³ kg each (`scene-info.txt`), so the drone is 4.8e-7 kg heavier and has
///   four more point masses at the rotor positions in its inertia (and its base mass and
///   inertia are the f32 values of the URDF's). Replayed with those
///   constants, our model meets f32 Genesis on `hover`, `climb` and `yaw` to f32 rounding:
///   Genesis keeps the position in f32 at z ≈ 10 m (one ulp = 2⁻²⁰ m ≈ 9.5e-7 m), so 600
///   substeps can lose at most 600 half-ulps ≈ 2.9e-4 m; the attitude at most 600 × f32
///   epsilon ≈ 7.2e-5 rad ≈ 4.1e-3°.
/// - On `roll` and `pitch` its solver keeps most of the roll rate that the angular damping
///   takes away in f64, so f32 and f64 Genesis themselves end ≈ 0.18 m and ≈ 12° apart. There
///   the bound is that gap: our distance to f32 equals f64 Genesis' distance to f32 to within
///   the f64 parity tolerance (the whole gap is the f32 solver's), and it stays below
///   0.2 m and 13°.
#[test]
fn f32_trajectories_sit_within_the_f32_solvers_own_bounds() {
    let mp = f64::from(f32::EPSILON); // clamped propeller-link mass, kg
    let r2 = 0.028 * 0.028;
    let cf2 = QuadrotorParams::crazyflie2();
    let f32 = |x: f64| f64::from(x as f32);
    let j = cf2.inertia_kg_m2.map(f32);
    let f32_scene = QuadrotorParams {
        mass_kg: f32(cf2.mass_kg) + 4.0 * mp,
        inertia_kg_m2: [
            j[0] + 4.0 * mp * r2,
            j[1] + 4.0 * mp * r2,
            j[2] + 4.0 * mp * 2.0 * r2,
        ],
        ..cf2.clone()
    };
    // The scene's own report of its mass.
    let info = std::fs::read_to_string(fixture("genesis-f32-substeps2", "scene-info.txt")).unwrap();
    let reported: f64 = info
        .split("'mass': [")
        .nth(1)
        .and_then(|s| s.split(']').next())
        .and_then(|s| s.parse().ok())
        .expect("mass in scene-info.txt");
    assert!((reported - f32_scene.mass_kg).abs() < 1e-12, "{reported}");

    let half_ulp_at_10m = f64::from(f32::EPSILON) * 8.0 / 2.0;
    let pos_bound = 600.0 * half_ulp_at_10m;
    let att_bound = (600.0 * f64::from(f32::EPSILON)).to_degrees();
    for name in ["hover", "climb", "yaw"] {
        let f32g = rows(&fixture("genesis-f32-substeps2", &format!("{name}.csv")));
        let g = gap(&replay_lib(name, &f32_scene), &f32g);
        eprintln!("{name} vs f32 (f32 scene constants): {g:?}");
        assert!(g.pos_m <= pos_bound, "{name}: {} m > {pos_bound}", g.pos_m);
        assert!(
            g.att_deg <= att_bound,
            "{name}: {}° > {att_bound}",
            g.att_deg
        );
        // With the f64 scene's constants the mass alone costs more than that on a hover.
        if name == "hover" {
            let g64 = gap(&replay_lib(name, &cf2), &f32g);
            assert!(g64.pos_m > 2.0 * pos_bound, "{name}: {g64:?}");
        }
    }
    for name in ["roll", "pitch"] {
        let f32g = rows(&fixture("genesis-f32-substeps2", &format!("{name}.csv")));
        let f64g = rows(&fixture("genesis-f64-substeps2", &format!("{name}.csv")));
        let ours = replay_lib(name, &cf2);
        let (g_ours, g_genesis) = (gap(&ours, &f32g), gap(&f64g, &f32g));
        eprintln!("{name}: ours vs f32 {g_ours:?}; f64 vs f32 Genesis {g_genesis:?}");
        assert!((g_ours.pos_m - g_genesis.pos_m).abs() <= 1e-5, "{name}");
        assert!((g_ours.att_deg - g_genesis.att_deg).abs() <= 1e-3, "{name}");
        assert!(
            g_ours.pos_m < 0.2 && g_ours.att_deg < 13.0,
            "{name}: {g_ours:?}"
        );
        // The f32 solver's roll rate at 3 s is above the damped f64 one.
        let (w32, w64) = (f32g.last().unwrap(), f64g.last().unwrap());
        let axis = if name == "roll" { 11 } else { 12 };
        assert!(
            w32[axis].abs() > w64[axis].abs() + 0.1,
            "{name}: {} vs {}",
            w32[axis],
            w64[axis]
        );
    }
    // The multi-axis sequences: the same bound as roll and pitch (the f32 solver's own gap to
    // f64 Genesis is the whole of ours).
    for name in MULTI_AXIS {
        let f32g = rows(&fixture("genesis-f32-substeps2", &format!("{name}.csv")));
        let f64g = rows(&fixture("genesis-f64-substeps2", &format!("{name}.csv")));
        let (g_ours, g_genesis) = (gap(&replay_lib(name, &cf2), &f32g), gap(&f64g, &f32g));
        eprintln!("{name}: ours vs f32 {g_ours:?}; f64 vs f32 Genesis {g_genesis:?}");
        assert!((g_ours.pos_m - g_genesis.pos_m).abs() <= 1e-5, "{name}");
        assert!((g_ours.att_deg - g_genesis.att_deg).abs() <= 1e-3, "{name}");
    }
}
