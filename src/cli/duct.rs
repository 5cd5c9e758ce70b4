//! `ductbench duct`: generate one duct and write it as JSON, SVG or OBJ.

use crate::base::error::{Error, Result};
use crate::experiment::spec::Spec;
use crate::sim::duct::{Duct, DuctRecord};
use std::path::PathBuf;

/// Output format of `ductbench duct`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum DuctFormat {
    /// Segments (start, end, dir, cross-section axes u, w), waypoints, spec hash, seed, index.
    Json,
    /// Top view and side view with walls, centerline and numbered waypoints.
    Svg,
    /// Wavefront OBJ mesh of the wall faces plus the centerline polyline.
    Obj,
}

/// Arguments of `ductbench duct`.
#[derive(Debug, clap::Args)]
#[command(
    long_about = "Generate one duct of a bench-spec and write it as JSON, SVG or OBJ.\n\n\
The duct of --index K for --seed S is the one drawn from the seed stream \
(S, DuctGen, env K, episode 0): the first duct training env K gets. Same inputs give \
byte-identical output. Bad input (missing or invalid spec, bad option) exits with code 2 and \
writes nothing.",
    after_help = "Example:\n  ductbench duct --spec bench-spec/paper-ppo.toml --seed 1 --index 0 --format svg --out duct.svg"
)]
pub struct DuctArgs {
    /// Bench-spec TOML file (its [duct] section is used).
    #[arg(long, value_name = "FILE")]
    pub spec: PathBuf,
    /// Master seed.
    #[arg(long, value_name = "N")]
    pub seed: u64,
    /// Duct index K (the env index of the stream), 0..=65535.
    #[arg(long, value_name = "K", default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..65536))]
    pub index: u32,
    /// Override a spec field before validation, `section.field=value` (repeatable; TOML
    /// values, a bare word is a string), e.g. `--set env.episode_steps=1500`. The spec hash
    /// and the run folder's spec.toml are of the result.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Output format.
    #[arg(long, value_enum)]
    pub format: DuctFormat,
    /// Output file (written atomically; parent folders are created).
    #[arg(long, value_name = "PATH")]
    pub out: PathBuf,
}

/// Runs `ductbench duct`.
pub fn run(args: DuctArgs) -> Result<()> {
    let spec = Spec::load_with(&args.spec, &args.set)?;
    let bytes = render(&spec, args.seed, args.index, args.format).map_err(|e| match e {
        Error::Usage(m) => Error::Invalid {
            path: args.spec.clone(),
            field: "duct".into(),
            value: format!("seed {} index {}", args.seed, args.index),
            allowed: m,
        },
        e => e,
    })?;
    crate::base::io::write_atomic(&args.out, bytes.as_bytes())?;
    eprintln!("wrote {}", args.out.display());
    Ok(())
}

/// The file contents of duct `index` of `seed` under `spec` in `format`. A duct that cannot be
/// generated is an [`Error::Usage`] holding the reason.
pub fn render(spec: &Spec, seed: u64, index: u32, format: DuctFormat) -> Result<String> {
    let duct = Duct::for_index(&spec.duct, seed, index).map_err(|e| Error::Usage(e.to_string()))?;
    let hash = spec.hash();
    Ok(match format {
        DuctFormat::Json => DuctRecord::new(&duct, &hash, seed, index).to_json(),
        DuctFormat::Svg => {
            let opts = crate::experiment::svg::SvgOptions {
                title: format!(
                    "duct: spec {} ({}), seed {seed}, index {index}, {} segments, {} m, side {} m",
                    spec.name,
                    hash,
                    duct.segments().len(),
                    crate::base::io::fixed(duct.length_m(), 2),
                    duct.side_m()
                ),
                ..Default::default()
            };
            crate::experiment::svg::duct_svg(&duct, &opts, &[])
        }
        DuctFormat::Obj => duct.to_obj(&[
            format!("ductbench {} duct", env!("CARGO_PKG_VERSION")),
            format!("spec {} hash {hash}", spec.name),
            format!("seed {seed} index {index} side_m {}", duct.side_m()),
        ]),
    })
}
