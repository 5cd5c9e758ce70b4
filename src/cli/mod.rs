//! Command-line interface: one file per subcommand, each with its clap `Args` and `run`.

pub mod bench;
pub mod cluster;
pub mod duct;
pub mod dynamics;
pub mod evaluate;
pub mod export;
pub mod fly;
pub mod reproduce;
pub mod skrl;
pub mod spot;
pub mod train;

use clap::{Parser, Subcommand};

/// ductbench: reproduce Tayar et al.'s duct-flight PPO/SAC experiments, deterministically.
#[derive(Debug, Parser)]
#[command(name = "ductbench", version, about, long_about = None)]
pub struct Cli {
    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Generate one duct and write it as JSON, SVG or OBJ.
    Duct(duct::DuctArgs),
    /// Replay an action sequence through the quadrotor dynamics and write the trajectory.
    Dynamics(dynamics::DynamicsArgs),
    /// Export a saved policy as C for the Crazyflie firmware.
    Export(export::ExportArgs),
    /// Fly a policy (scripted pilot or a saved checkpoint) on the evaluation ducts.
    Fly(fly::FlyArgs),
    /// Train PPO or SAC on a spec, writing checkpoints and metrics.
    Train(train::TrainArgs),
    /// Re-fly every saved checkpoint policy of a run folder (more episodes, other settings).
    Evaluate(evaluate::EvaluateArgs),
    /// Fly one policy under the robustness suite of named perturbations.
    Robustness(evaluate::RobustnessArgs),
    /// Measure speed: `bench env|dynamics|nn|ppo|sac`.
    Bench(bench::BenchArgs),
    /// Run a whole profile (every spec × seed) and write the report.
    Reproduce(reproduce::ReproduceArgs),
    /// Re-derive the golden CSVs of a profile and compare byte for byte.
    Verify(reproduce::VerifyArgs),
    /// Rewrite the golden CSVs of a profile (never run by tests or CI).
    Bless(reproduce::BlessArgs),
    /// Write a profile's task manifest (one line per spec × seed run folder) for a scheduler.
    Plan(cluster::PlanArgs),
    /// Run (or resume) one task of a manifest; the task defaults to `$SLURM_ARRAY_TASK_ID`.
    Run(cluster::RunArgs),
    /// Write (and with --submit, submit) a profile as a Slurm job array plus a report job.
    Slurm(cluster::SlurmArgs),
    /// (Re)build the report of a run folder from the runs that are complete.
    Report(cluster::ReportArgs),
    /// Write the inputs of the skrl reference fixtures (for maintainers).
    SkrlInputs(skrl::SkrlInputsArgs),
}

/// Runs the parsed command.
pub fn run(cli: Cli) -> crate::base::error::Result<()> {
    match cli.command {
        Command::Duct(a) => duct::run(a),
        Command::Dynamics(a) => dynamics::run(a),
        Command::Export(a) => export::run(a),
        Command::Fly(a) => fly::run(a),
        Command::Train(a) => train::run(a),
        Command::Evaluate(a) => evaluate::run_evaluate(a),
        Command::Robustness(a) => evaluate::run_robustness(a),
        Command::Bench(a) => bench::run(a),
        Command::Reproduce(a) => reproduce::run_reproduce(a),
        Command::Verify(a) => reproduce::run_verify(a),
        Command::Bless(a) => reproduce::run_bless(a),
        Command::Plan(a) => cluster::run_plan(a),
        Command::Run(a) => cluster::run_run(a),
        Command::Slurm(a) => cluster::run_slurm(a),
        Command::Report(a) => cluster::run_report(a),
        Command::SkrlInputs(a) => skrl::run(a),
    }
}
