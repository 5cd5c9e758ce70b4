//! Bench-spec loading: every shipped spec parses and validates; bad input gives one clear
//! error naming the file and field; the content hash ignores formatting and description.

use ductbench::base::error::Error;
use ductbench::experiment::spec::Spec;
use std::path::Path;

fn parse(text: &str) -> Result<Spec, Error> {
    Spec::from_toml(text, Path::new("x.toml"))
}

#[test]
fn every_shipped_spec_loads() {
    let mut n = 0;
    for e in std::fs::read_dir("bench-spec").unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") && p.file_name().unwrap() != "profiles.toml" {
            let s = Spec::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            assert_eq!(
                p.file_stem().unwrap().to_str().unwrap(),
                s.name,
                "file name = spec name"
            );
            n += 1;
        }
    }
    assert!(n >= 1);
}

#[test]
fn defaults_are_the_spec_values() {
    let s = parse("name = \"a\"").unwrap();
    assert_eq!(s.duct.side_m, 0.5);
    assert_eq!(s.duct.segments, 7);
    assert_eq!(s.vehicle.mass_kg, 0.027);
    assert_eq!(s.vehicle.hover_rpm, 14468.429183500699);
    assert_eq!(s.dynamics.dt_s, 0.01);
    assert_eq!(s.env.episode_steps, 2000);
    assert_eq!(s.reward.progress, 25.0);
    assert_eq!(s.ppo.num_envs, 4096);
    assert_eq!(s.sac.batch_size, 512);
}

#[test]
fn hash_ignores_formatting_order_comments_and_description() {
    let a = parse("name = \"a\"\n[duct]\nside_m = 0.5\nsegments = 7\n").unwrap();
    let b =
        parse("# c\nname = \"a\"\ndescription = \"x\"\n[duct]\nsegments=7\nside_m=5e-1\n").unwrap();
    let c = parse("name = \"a\"\n[duct]\nside_m = 0.6\n").unwrap();
    assert_eq!(a.hash(), b.hash());
    assert_ne!(a.hash(), c.hash());
    assert_eq!(a.hash().len(), 16);
}

#[test]
fn hash_covers_the_own_learner_section_only() {
    let h = |algo: &str, extra: &str| {
        parse(&format!("name = \"a\"\nalgo = \"{algo}\"\n{extra}"))
            .unwrap()
            .hash()
    };
    let (sac_change, ppo_change) = ("[sac]\nbatch_size = 256\n", "[ppo]\nlearning_epochs = 4\n");
    // The learner that does not run: no hash moves.
    assert_eq!(h("ppo", ""), h("ppo", sac_change));
    assert_eq!(h("sac", ""), h("sac", ppo_change));
    assert_eq!(h("scripted", ""), h("scripted", sac_change));
    assert_eq!(h("scripted", ""), h("scripted", ppo_change));
    // The own learner's section moves it.
    assert_ne!(h("ppo", ""), h("ppo", ppo_change));
    assert_ne!(h("sac", ""), h("sac", sac_change));
    let json = parse("name = \"a\"\nalgo = \"ppo\"")
        .unwrap()
        .canonical_json();
    assert!(
        json.contains("\"ppo\":{") && !json.contains("\"sac\":"),
        "{json}"
    );
}

#[test]
fn fnv1a_matches_the_published_test_vectors() {
    use ductbench::base::hash::fnv1a64;
    assert_eq!(fnv1a64(b""), 0xcbf29ce484222325);
    assert_eq!(fnv1a64(b"a"), 0xaf63dc4c8601ec8c);
    assert_eq!(fnv1a64(b"foobar"), 0x85944171f73967e8);
}

#[test]
fn hash_of_the_default_spec_is_pinned() {
    // Moves whenever a default or a field changes: that is intended (every output carries the
    // hash, so the goldens move too). Re-derive with `parse("name = \"a\"").unwrap().hash()`
    // when you change a default on purpose, and bless the goldens in the same commit.
    let s = parse("name = \"a\"").unwrap();
    assert!(s
        .canonical_json()
        .starts_with("{\"name\":\"a\",\"description\":\"\",\"algo\":\"scripted\""));
    assert_eq!(s.hash(), PINNED_DEFAULT_HASH);
}

const PINNED_DEFAULT_HASH: &str = "9f3e47b041c32680";

fn err(text: &str) -> String {
    let e = parse(text).unwrap_err();
    assert_eq!(e.exit_code(), 2, "{e}");
    e.to_string()
}

#[test]
fn syntax_error_names_the_file_and_line() {
    let m = err("name = \"a\"\n[duct\n");
    assert!(m.starts_with("x.toml:"), "{m}");
    assert!(m.contains("line 2"), "{m}");
}

#[test]
fn unknown_field_names_the_field_and_the_allowed_ones() {
    let m = err("name = \"a\"\n[duct]\nsides = 3\n");
    assert!(m.contains("unknown field `sides`"), "{m}");
    assert!(m.contains("side_m"), "{m}");
    let m = err("name = \"a\"\n[dcut]\n");
    assert!(m.contains("unknown field `dcut`"), "{m}");
}

#[test]
fn out_of_range_names_field_value_and_range() {
    let m = err("name = \"a\"\n[duct]\nside_m = -1\n");
    assert!(m.contains("`duct.side_m` = -1"), "{m}");
    assert!(m.contains("allowed (0, 10] m"), "{m}");
    let m = err("name = \"a\"\n[duct]\nsegment_length_m = [2.0, 1.0]\n");
    assert!(m.contains("duct.segment_length_m"), "{m}");
    let m = err(
        "name = \"a\"\nalgo = \"ppo\"\n[ppo]\nnum_envs = 3\nrollout_steps = 1\nmini_batches = 2\n",
    );
    assert!(
        m.contains("ppo.mini_batches") && m.contains("divide"),
        "{m}"
    );
    let m = err("name = \"a\"\nalgo = \"ppo\"\n[ppo]\nupdates = 10\ncheckpoints = [5, 20]\n");
    assert!(m.contains("ppo.checkpoints"), "{m}");
    let m = err("name = \"A b\"");
    assert!(m.contains("`name`"), "{m}");
    let m = err("name = \"a\"\nalgo = \"dqn\"\n");
    assert!(m.contains("dqn") && m.contains("ppo"), "{m}");
}

#[test]
fn missing_file_is_a_read_error_with_exit_2() {
    let e = Spec::load(Path::new("bench-spec/nope.toml")).unwrap_err();
    assert_eq!(e.exit_code(), 2);
    assert!(e.to_string().contains("bench-spec/nope.toml"));
}

/// A frame the duct generator cannot use is refused when the spec loads, not when a run starts
/// (where it used to panic in `train` and `fly`).
#[test]
fn unusable_duct_frames_are_rejected_at_load() {
    let e = err("name = \"a\"\n[duct]\nplane_normal = [0.0, 0.0, 0.0]\n");
    assert!(e.contains("duct.plane_normal"), "{e}");
    let e = err("name = \"a\"\n[duct]\ninitial_direction = [0.0, 0.0, 2.0]\n");
    assert!(e.contains("duct.initial_direction"), "{e}");
    let e = err("name = \"a\"\n[duct]\nplane_normal = [1.0, 0.0, 0.0]\n");
    assert!(e.contains("duct.initial_direction"), "{e}");
    assert!(parse("name = \"a\"\n[duct]\nplane_normal = [0.0, 0.0, 5.0]\n").is_ok());
}

/// What a run could never use is still checked: the other learner's section, non-finite
/// bounds, and a PPO batch too large to hold (it used to abort on allocation).
#[test]
fn unused_sections_infinite_bounds_and_oversized_batches_are_rejected() {
    let e = err("name = \"a\"\nalgo = \"ppo\"\n[sac]\nbatch_size = 0\n");
    assert!(e.contains("sac.batch_size"), "{e}");
    let e = err("name = \"a\"\nalgo = \"sac\"\n[ppo]\nlog_std_bounds = [-inf, inf]\n");
    assert!(e.contains("ppo.log_std_bounds"), "{e}");
    let e = err("name = \"a\"\nalgo = \"ppo\"\n[ppo]\nnum_envs = 65535\nrollout_steps = 100000\nmini_batches = 1\n");
    assert!(
        e.contains("ppo.rollout_steps") && e.contains("16777216"),
        "{e}"
    );
}
