//! A saved mean policy ([`MeanPolicy`], `ckpt-<k>.policy`) as C source for the Crazyflie
//! firmware (an STM32F405, Cortex-M4F), or for any host with a C99 compiler.
//!
//! The exported `ductbench_policy_eval(obs, action)` repeats the operations of
//! [`MeanPolicy::act`] followed by the env's action clipping, in the same order:
//!
//! - the observation scaler in f32, `clamp((x − mean) / (sd + 1e-8), −5, 5)` with the f32
//!   `mean` and `sd = sqrt(var)` the Rust transform uses (stored as constants);
//! - each layer `y_j = b_j + s_j`, where `s_j` is one `fmaf` chain over the inputs in index
//!   order, started from 0 and restarted every [`KC`] inputs (the chains added to `y_j` in
//!   order): the reduction order of [`crate::nn`]'s kernels;
//! - ELU (α = 1) on the hidden layers through the kernels' own `expm1` (a Taylor polynomial
//!   after a range reduction, all `fmaf` and bit operations), not the platform's;
//! - `tanh` (C's double `tanh`, then rounded to float) only for a tanh-squashed SAC actor;
//! - each action NaN → 0, then clipped to [−1, 1] (the env's rule).
//!
//! Every parameter is written as a C99 hexadecimal float literal, so the C constants are the
//! Rust f32 values bit for bit. Compiled without contraction of `a*b+c` (`-ffp-contract=off`;
//! `fmaf` is IEEE's correctly rounded fused multiply-add, in hardware on the Cortex-M4F's
//! FPv4-SP and on x86-64 with FMA, else the C library's exact routine), the C actions equal the
//! Rust ones bit for bit. Only a tanh-squashed actor may differ, by the platform `tanh`'s last
//! ulp before the rounding to float.

use crate::base::error::{Error, Result};
use crate::learn::policy::MeanPolicy;
use crate::learn::scaler::{CLIP, EPSILON};
use crate::nn::kernels::{KC, LN2_HI, LN2_LO, LOG2E, ROUND_MAGIC};
use std::fmt::Write as _;

/// Where a policy came from, for the header comment.
#[derive(Clone, Debug, Default)]
pub struct Provenance {
    /// The policy file as given.
    pub policy_path: String,
    /// The checkpoint (PPO updates or SAC timesteps), from the file name `ckpt-<k>.policy`.
    pub checkpoint: Option<u64>,
    /// The content hash of the spec that trained it (from the run's `checkpoints.csv`).
    pub spec_hash: Option<String>,
}

/// The exported files.
#[derive(Clone, Debug)]
pub struct CExport {
    /// `ductbench_policy.h`.
    pub header: String,
    /// `ductbench_policy.c`.
    pub source: String,
}

/// The name stem of the exported files and function.
pub const C_NAME: &str = "ductbench_policy";

/// A C99 hexadecimal float literal with exactly the value `x` (finite `x`).
pub fn c_float(x: f32) -> String {
    let b = x.to_bits();
    let sign = if b >> 31 == 1 { "-" } else { "" };
    let exp = (b >> 23) & 0xff;
    let man = (b & 0x7f_ffff) << 1; // 24 bits: six hex digits
    match exp {
        0 if man == 0 => format!("{sign}0.0f"),
        0 => format!("{sign}0x0.{man:06x}p-126f"),
        _ => format!("{sign}0x1.{man:06x}p{}f", exp as i32 - 127),
    }
}

fn array(out: &mut String, name: &str, values: &[f32]) {
    let _ = writeln!(out, "static const float {name}[{}] = {{", values.len());
    for row in values.chunks(6) {
        let cells: Vec<String> = row.iter().map(|&v| c_float(v)).collect();
        let _ = writeln!(out, "    {},", cells.join(", "));
    }
    out.push_str("};\n");
}

/// The C files for `policy`. Fails on a non-finite parameter or scaler statistic (a C
/// literal could not hold it, and such a policy acts as NaN).
pub fn to_c(policy: &MeanPolicy, prov: &Provenance) -> Result<CExport> {
    let scaler = policy.scaler.as_ref().map(|s| s.f32_stats());
    check_finite(policy, scaler.as_ref(), prov)?;
    let comment = header_comment(policy, prov);
    let header = header_file(&comment, policy.actor.sizes());
    let mut c = comment;
    let _ = write!(
        c,
        "#include \"{C_NAME}.h\"\n\n#include <math.h>\n#include <stdint.h>\n#include <string.h>\n\n"
    );
    write_constants(&mut c, policy, scaler.as_ref());
    c.push_str(&kernels_source());
    write_eval(&mut c, policy, scaler.is_some());
    Ok(CExport { header, source: c })
}

/// `Err` where a parameter of `policy` or a statistic of its `scaler` (f32 mean and sd) is
/// not finite.
fn check_finite(
    policy: &MeanPolicy,
    scaler: Option<&(Vec<f32>, Vec<f32>)>,
    prov: &Provenance,
) -> Result<()> {
    if let Some(i) = policy.params.iter().position(|p| !p.is_finite()) {
        return Err(Error::Usage(format!(
            "{}: parameter {i} is {}: cannot export a non-finite policy",
            prov.policy_path, policy.params[i]
        )));
    }
    if let Some((m, sd)) = scaler {
        if m.iter().chain(sd.iter()).any(|v| !v.is_finite()) {
            return Err(Error::Usage(format!(
                "{}: the observation scaler has non-finite statistics",
                prov.policy_path
            )));
        }
    }
    Ok(())
}

/// The comment that opens both files: provenance, network, observation and action layout.
fn header_comment(policy: &MeanPolicy, prov: &Provenance) -> String {
    let sizes = policy.actor.sizes();
    let flops: usize = sizes.windows(2).map(|w| 2 * w[0] * w[1]).sum();
    let layers = sizes
        .iter()
        .map(|s| s.to_string())
        .collect::<Vec<_>>()
        .join(" -> ");
    let mut comment = String::new();
    let _ = writeln!(
        comment,
        "/* ductbench policy, exported by ductbench {} (`ductbench export`).",
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(comment, " *");
    let _ = writeln!(comment, " * policy file: {}", prov.policy_path);
    let _ = writeln!(
        comment,
        " * checkpoint:  {}",
        prov.checkpoint.map_or("unknown".into(), |k| k.to_string())
    );
    let _ = writeln!(
        comment,
        " * spec hash:   {}",
        prov.spec_hash.as_deref().unwrap_or("unknown")
    );
    let _ = writeln!(
        comment,
        " * network:     {layers} (ELU hidden layers, linear output{}), {} parameters, \
         {flops} FLOP per evaluation",
        if policy.tanh { ", then tanh" } else { "" },
        policy.params.len()
    );
    comment.push_str(OBS_DOC);
    comment.push_str(" */\n");
    comment
}

/// `ductbench_policy.h`: `comment`, then the dimensions and the prototype of the network of
/// layer `sizes`.
fn header_file(comment: &str, sizes: &[usize]) -> String {
    let (obs, act) = (sizes[0], *sizes.last().unwrap());
    let up = C_NAME.to_uppercase();
    let mut h = comment.to_string();
    let _ = write!(
        h,
        "#ifndef {up}_H\n#define {up}_H\n\n\
         #define {up}_OBS_DIM {obs}\n#define {up}_ACT_DIM {act}\n\n\
         #ifdef __cplusplus\nextern \"C\" {{\n#endif\n\n\
         /* The mean action for one observation (layout above), each value clipped to [-1, 1]\n \
         * (NaN -> 0) as the env clips. Reentrant; uses about {} bytes of stack. */\n\
         void {C_NAME}_eval(const float obs[{obs}], float action[{act}]);\n\n\
         #ifdef __cplusplus\n}}\n#endif\n\n#endif\n",
        4 * 2 * sizes.iter().max().unwrap()
    );
    h
}

/// The constant arrays: the scaler's statistics (f32 mean and sd, where it has a scaler),
/// then each layer's weights and bias.
fn write_constants(c: &mut String, policy: &MeanPolicy, scaler: Option<&(Vec<f32>, Vec<f32>)>) {
    if let Some((m, sd)) = scaler {
        c.push_str(
            "/* Observation scaler: f32 mean and sqrt(var) (skrl RunningStandardScaler). */\n",
        );
        array(c, "SCALER_MEAN", m);
        array(c, "SCALER_SD", sd);
        c.push('\n');
    }
    let mut at = 0;
    for (l, w) in policy.actor.sizes().windows(2).enumerate() {
        let n_w = w[0] * w[1];
        let _ = writeln!(
            c,
            "/* Layer {l}: {} -> {}, weights [out][in] row-major. */",
            w[0], w[1]
        );
        array(c, &format!("W{l}"), &policy.params[at..at + n_w]);
        array(
            c,
            &format!("B{l}"),
            &policy.params[at + n_w..at + n_w + w[1]],
        );
        c.push('\n');
        at += n_w + w[1];
    }
}

/// [`KERNELS`] with the kernels' constants filled in as C float literals.
fn kernels_source() -> String {
    KERNELS
        .replace("@KC@", &KC.to_string())
        .replace("@LOG2E@", &c_float(LOG2E))
        .replace("@ROUND_MAGIC@", &c_float(ROUND_MAGIC))
        .replace("@LN2_HI@", &c_float(LN2_HI))
        .replace("@LN2_LO@", &c_float(LN2_LO))
        .replace("@C8@", &c_float(1.0 / 40320.0))
        .replace("@C7@", &c_float(1.0 / 5040.0))
        .replace("@C6@", &c_float(1.0 / 720.0))
        .replace("@C5@", &c_float(1.0 / 120.0))
        .replace("@C4@", &c_float(1.0 / 24.0))
        .replace("@C3@", &c_float(1.0 / 6.0))
}

/// `ductbench_policy_eval`: the scaler (where `scaled`), the layers, the squash and the
/// env's clipping.
fn write_eval(c: &mut String, policy: &MeanPolicy, scaled: bool) {
    let sizes = policy.actor.sizes();
    let (obs, act) = (sizes[0], *sizes.last().unwrap());
    let width = *sizes.iter().max().unwrap();
    let _ = writeln!(
        c,
        "void {C_NAME}_eval(const float obs[{obs}], float action[{act}])\n{{"
    );
    let _ = writeln!(c, "    float a[{width}], b[{width}];");
    if scaled {
        let _ = writeln!(
            c,
            "    for (int j = 0; j < {obs}; j++) {{\n        \
             float v = (obs[j] - SCALER_MEAN[j]) / (SCALER_SD[j] + {});\n        \
             v = v < -{clip} ? -{clip} : v;\n        \
             a[j] = v > {clip} ? {clip} : v;\n    }}",
            c_float(EPSILON),
            clip = c_float(CLIP)
        );
    } else {
        let _ = writeln!(c, "    memcpy(a, obs, sizeof(float) * {obs});");
    }
    let n_layers = sizes.len() - 1;
    for (l, w) in sizes.windows(2).enumerate() {
        let (src, dst) = if l % 2 == 0 { ("a", "b") } else { ("b", "a") };
        let elu = if l + 1 < n_layers { 1 } else { 0 };
        let _ = writeln!(
            c,
            "    dense(W{l}, B{l}, {src}, {}, {}, {dst}, {elu});",
            w[0], w[1]
        );
    }
    let last = if n_layers % 2 == 1 { "b" } else { "a" };
    let squash = if policy.tanh {
        format!("(float)tanh((double){last}[j])")
    } else {
        format!("{last}[j]")
    };
    let _ = writeln!(
        c,
        "    for (int j = 0; j < {act}; j++) action[j] = clip_action({squash});\n}}"
    );
}

const OBS_DOC: &str = " *
 * Observation (20 floats, in this order; the env's defaults for the scales):
 *   [0..3)   p_rel: world-frame vector from the vehicle to the next waypoint (m), times 1/3,
 *            each clipped to [-1, 1] (world z up)
 *   [3..6)   the unit vector to that waypoint in the body frame (x forward, z up)
 *   [6..10)  attitude quaternion w, x, y, z (unit; rotates body vectors into the world frame)
 *   [10..13) linear velocity in the body frame (m/s), times 1/3, clipped to [-1, 1]
 *   [13..16) body rates (rad/s), times 1/pi, clipped to [-1, 1]
 *   [16..20) the previous action as executed (this function's last output)
 * Action (4 floats in [-1, 1]): rotor i at (1 + 0.8 a_i) * 14468.43 rpm (the paper's Eq. 3);
 *   rotors 0..3 at body (+x,-y), (-x,-y), (-x,+y), (+x,+y), spin -1, +1, -1, +1 (CF2X).
 *
 * Numerics: compile with -ffp-contract=off; fmaf must be the IEEE fused multiply-add (it is
 * on the Cortex-M4F and in any C99 library). The actions then equal ductbench's bit for bit.
";

const KERNELS: &str = r#"/* expm1 for x <= 0, the operations of ductbench's NN kernels (not the platform's). */
static float expm1_nonpos(float x)
{
    x = x < -20.0f ? -20.0f : x;
    const float magic = @ROUND_MAGIC@;
    float t = x * @LOG2E@ + magic;
    float nf = t - magic;
    float r = fmaf(nf, -@LN2_HI@, x);
    r = fmaf(nf, -@LN2_LO@, r);
    float q = fmaf(@C8@, r, @C7@);
    q = fmaf(q, r, @C6@);
    q = fmaf(q, r, @C5@);
    q = fmaf(q, r, @C4@);
    q = fmaf(q, r, @C3@);
    q = fmaf(q, r, 0.5f);
    float p = fmaf(r * r, q, r);
    uint32_t tb, mb;
    memcpy(&tb, &t, sizeof tb);
    memcpy(&mb, &magic, sizeof mb);
    uint32_t nb = ((tb - mb) + 127u) << 23;
    float two_n;
    memcpy(&two_n, &nb, sizeof two_n);
    return fmaf(two_n, p, two_n - 1.0f);
}

static float elu1(float z)
{
    float e = expm1_nonpos(z > 0.0f ? 0.0f : z);
    return z > 0.0f ? z : e;
}

/* y[j] = b[j] + sum_k x[k] w[j][k]: one fmaf chain per block of @KC@ inputs, blocks added in order. */
static void dense(const float *w, const float *bias, const float *x, int n_in, int n_out,
                  float *y, int elu)
{
    for (int j = 0; j < n_out; j++) {
        const float *row = w + (long)j * n_in;
        float c = bias[j];
        for (int p = 0; p < n_in; p += @KC@) {
            int end = p + @KC@ < n_in ? p + @KC@ : n_in;
            float s = 0.0f;
            for (int k = p; k < end; k++) s = fmaf(x[k], row[k], s);
            c = c + s;
        }
        y[j] = elu ? elu1(c) : c;
    }
}

/* The env's clipping: NaN -> 0, then [-1, 1]. */
static float clip_action(float v)
{
    v = v != v ? 0.0f : v;
    v = v < -1.0f ? -1.0f : v;
    return v > 1.0f ? 1.0f : v;
}

"#;
