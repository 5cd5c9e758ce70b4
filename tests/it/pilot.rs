//! The scripted pilot as a test oracle: the default ducts are flyable.

use ductbench::experiment::eval::{evaluate, fly, Metrics};
use ductbench::experiment::spec::Spec;
use ductbench::flight::pilot::Pilot;
use ductbench::flight::DuctFlight;
use std::path::Path;

#[test]
fn scripted_pilot_finishes_95_percent_of_100_eval_ducts_without_collision() {
    let mut spec = Spec::from_toml(
        "name = \"pilot\"\n[eval]\nepisodes = 100\n",
        Path::new("t.toml"),
    )
    .unwrap();
    spec.eval.episodes = 100;
    let env = DuctFlight::new(&spec.flight());
    let pilot = Pilot::new(&env);
    let (m, res) = evaluate(&env, &pilot, 20250822);
    let clean = res.iter().filter(|r| r.finished && !r.crashed()).count();
    eprintln!("{}\n{}", Metrics::header(), m.csv("x"));
    for (i, r) in res.iter().enumerate() {
        if !r.finished {
            eprintln!("episode {i}: {r:?}");
        }
    }
    assert!(clean >= 95, "pilot finished {clean}/100 without collision");
    let _ = fly;
}
