//! `ductbench export`: a saved policy as C for the Crazyflie firmware ([`crate::learn::export`]).

use crate::base::error::{Error, Result};
use crate::learn::export::{to_c, Provenance, C_NAME};
use crate::learn::policy::MeanPolicy;
use std::path::{Path, PathBuf};

/// Output format of `ductbench export`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ExportFormat {
    /// `ductbench_policy.h` / `.c` (C99, float) and a Crazyflie out-of-tree app template.
    C,
}

/// Arguments of `ductbench export`.
#[derive(Debug, clap::Args)]
#[command(
    long_about = "Export a saved policy (RUN/ckpt-K.policy, the mean action) as C.\n\n\
Writes OUT/ductbench_policy.h and OUT/ductbench_policy.c: the weights as static const float \
arrays (C99 hex literals, the exact f32 values), the observation scaler, ELU, and \
`void ductbench_policy_eval(const float obs[20], float action[4])`, which returns the mean \
action clipped to [-1, 1] as the env clips. The header comment gives the observation layout, \
the action map, the spec hash and the checkpoint. Compiled with -ffp-contract=off, its actions \
equal ductbench's bit for bit.\n\n\
Also writes OUT/crazyflie-app/: an out-of-tree app for the Crazyflie firmware (Makefile \
including the firmware's tools/make/oot.mk, Kbuild, app-config, src/ with an appMain that \
calls the policy at 100 Hz; set CRAZYFLIE_BASE to a crazyflie-firmware checkout). \
Bad input (not a policy file, a damaged one, an --out that is a file or cannot be created) \
exits with code 2 and writes nothing.",
    after_help = "Example:\n  ductbench export --policy runs/ppo/ckpt-500.policy --format c --out export/"
)]
pub struct ExportArgs {
    /// Policy file written by `train` (`ckpt-K.policy`).
    #[arg(long, value_name = "FILE")]
    pub policy: PathBuf,
    /// Output format.
    #[arg(long, value_enum, default_value = "c")]
    pub format: ExportFormat,
    /// Output folder (created if missing; files of the same names are replaced).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// The provenance of `path`: the checkpoint from its name, the spec hash from the
/// `checkpoints.csv` beside it.
pub fn provenance(path: &Path) -> Provenance {
    let checkpoint = path
        .file_name()
        .and_then(|n| n.to_str())
        .and_then(|n| n.strip_prefix("ckpt-"))
        .and_then(|n| n.strip_suffix(".policy"))
        .and_then(|k| k.parse().ok());
    let spec_hash = path
        .parent()
        .and_then(|d| crate::experiment::doc::Csv::read(&d.join("checkpoints.csv")).ok())
        .and_then(|c| c.cell(0, "spec_hash").map(str::to_string));
    Provenance {
        policy_path: path.display().to_string(),
        checkpoint,
        spec_hash,
    }
}

/// Every file of the export, relative to `--out`, with its contents.
pub fn files(policy: &MeanPolicy, prov: &Provenance) -> Result<Vec<(PathBuf, String)>> {
    let c = to_c(policy, prov)?;
    let (h, src) = (format!("{C_NAME}.h"), format!("{C_NAME}.c"));
    let app = Path::new("crazyflie-app");
    Ok(vec![
        (PathBuf::from(&h), c.header.clone()),
        (PathBuf::from(&src), c.source.clone()),
        (app.join("Makefile"), APP_MAKEFILE.into()),
        (app.join("Kbuild"), "obj-y += src/\n".into()),
        (app.join("app-config"), APP_CONFIG.into()),
        (app.join("README.md"), APP_README.into()),
        (
            app.join("src/Kbuild"),
            format!("obj-y += ductbench_app.o\nobj-y += {C_NAME}.o\n"),
        ),
        (app.join("src/ductbench_app.c"), APP_MAIN.into()),
        (app.join("src").join(&h), c.header),
        (app.join("src").join(&src), c.source),
    ])
}

/// Runs `ductbench export`.
pub fn run(args: ExportArgs) -> Result<()> {
    let policy = MeanPolicy::load(&args.policy)?;
    let ExportFormat::C = args.format;
    let files = files(&policy, &provenance(&args.policy))?;
    let bad_out = |why: String| Error::Invalid {
        path: PathBuf::from("<command line>"),
        field: "--out".into(),
        value: args.out.display().to_string(),
        allowed: why,
    };
    if args.out.exists() && !args.out.is_dir() {
        return Err(bad_out("exists and is not a folder".into()));
    }
    // Everything is built; check that the folder takes files before writing the first one.
    std::fs::create_dir_all(args.out.join("crazyflie-app/src"))
        .map_err(|e| bad_out(format!("cannot create the folder: {e}")))?;
    let probe = args
        .out
        .join(format!(".ductbench-export-{}.probe", std::process::id()));
    std::fs::write(&probe, b"")
        .and_then(|_| std::fs::remove_file(&probe))
        .map_err(|e| bad_out(format!("cannot write there: {e}")))?;
    for (rel, text) in &files {
        crate::base::io::write_atomic(&args.out.join(rel), text.as_bytes())?;
    }
    eprintln!(
        "wrote {} ({C_NAME}.h/.c and crazyflie-app/)",
        args.out.display()
    );
    Ok(())
}

const APP_MAKEFILE: &str = "\
# Out-of-tree app for the Crazyflie 2.x firmware (bitcraze/crazyflie-firmware), built by the
# firmware's own build: `make` here, then `make cload` to flash over the radio.
CRAZYFLIE_BASE ?= ../../crazyflie-firmware

OOT_CONFIG := $(PWD)/app-config
EXTRA_CFLAGS += -ffp-contract=off

include $(CRAZYFLIE_BASE)/tools/make/oot.mk
";

// The app task's stack is in 32-bit words: the policy's two activation buffers take 2 KB.
const APP_CONFIG: &str = "\
CONFIG_APP_ENABLE=y
CONFIG_APP_PRIORITY=1
CONFIG_APP_STACKSIZE=1024
";

const APP_README: &str = "\
# ductbench policy as a Crazyflie app

Written by `ductbench export`. `src/ductbench_policy.c` is the trained policy (see the comment
at its top for the observation layout and the action map); `src/ductbench_app.c` calls it at
100 Hz. Filling the observation from the firmware's state estimate and the duct's next
waypoint, and sending the four rotor commands, is left to you: the marked places in
`ductbench_app.c`.

Build: point `CRAZYFLIE_BASE` at a crazyflie-firmware checkout (`make CRAZYFLIE_BASE=...`),
then `make` and `make cload`. Keep `-ffp-contract=off`: with it the policy's actions equal
ductbench's bit for bit.
";

const APP_MAIN: &str = "\
/* Crazyflie app-layer entry point calling the exported ductbench policy at 100 Hz. */
#include \"app.h\"
#include \"FreeRTOS.h\"
#include \"task.h\"
#include \"debug.h\"

#include \"ductbench_policy.h\"

void appMain(void)
{
    static float obs[DUCTBENCH_POLICY_OBS_DIM];
    static float action[DUCTBENCH_POLICY_ACT_DIM];
    TickType_t last = xTaskGetTickCount();
    DEBUG_PRINT(\"ductbench policy app started\\n\");
    for (;;) {
        vTaskDelayUntil(&last, M2T(10)); /* the policy's control step: 0.01 s */
        /* Fill obs[0..16) from the state estimate and the next waypoint (layout in
         * ductbench_policy.h); obs[16..20) is the previous action. */
        for (int i = 0; i < DUCTBENCH_POLICY_ACT_DIM; i++) obs[16 + i] = action[i];
        ductbench_policy_eval(obs, action);
        /* Map action[i] to rotor i: (1 + 0.8 * action[i]) * 14468.43 rpm. */
    }
}
";
