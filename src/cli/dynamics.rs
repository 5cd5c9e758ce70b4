//! `ductbench dynamics`: replay an action sequence through the quadrotor dynamics.
//!
//! Input and output formats (all CSV, comma-separated, one header line, blank lines ignored,
//! surrounding spaces trimmed):
//! - actions: header `a0,a1,a2,a3`, one row per control step; finite values, clipped to
//!   [−1, 1] and mapped by the paper's Eq. 3 (`ω_i = (1 + gain·a_i)·ω_hover`). Parsed as f64
//!   decimals, as Genesis reads them (the env's own actions are f32; an f32 value written out
//!   in full replays to the same bits).
//! - init (optional): header `x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz`, optionally followed by
//!   `rpm0,rpm1,rpm2,rpm3` (initial rotor speeds, default hover; they matter only with motor
//!   lag), exactly one data row. The quaternion must be unit to 1e-6 and is renormalised (kept
//!   as it is when already unit to rounding, as in this command's own output).
//!   Default: at rest at the origin, level, rotors at hover.
//! - walls (optional, used only with `dynamics.wall_effect = true`): header
//!   `px,py,pz,nx,ny,nz`, one plane per row (a point and the normal pointing into free space),
//!   held fixed for the whole replay.
//! - output: header `t,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz,rpm0,rpm1,rpm2,rpm3,spec_hash,
//!   crate_version`; the first row is the initial state at t = 0, then one row after each
//!   control step (N actions → N + 1 rows). Every number is printed as `{:.16e}` (17
//!   significant digits, so every f64 round-trips exactly: a row's state columns can be fed
//!   back as an init state), `-0` as `0`; the last two columns name what produced the file.

use crate::base::error::{Error, Result};
use crate::base::math::{Quat, Vec3};
use crate::experiment::spec::Spec;
use crate::sim::dynamics::{Model, State, WallPlane};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Arguments of `ductbench dynamics`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Output columns: t,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz,rpm0,rpm1,rpm2,rpm3 \
(SI units, world frame with z up for position and velocity, body frame for angular velocity, \
quaternion w first rotating body vectors into the world frame, rotor speeds in rpm), then \
spec_hash,crate_version (the spec's content hash and the ductbench version). The first \
row is the initial state at t = 0, then one row per action. Numbers are printed with 17 \
significant digits ({:.16e}), so they round-trip exactly."
)]
pub struct DynamicsArgs {
    /// Bench-spec TOML; its `[vehicle]` and `[dynamics]` sections are used.
    #[arg(long, value_name = "FILE")]
    pub spec: PathBuf,
    /// Actions CSV: header `a0,a1,a2,a3`, one row per control step (values clipped to [-1, 1]).
    #[arg(long, value_name = "ACTIONS.csv")]
    pub actions: PathBuf,
    /// Initial state CSV: header `x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz[,rpm0,rpm1,rpm2,rpm3]`,
    /// one row [default: at rest at the origin, level, rotors at hover rpm].
    #[arg(long, value_name = "STATE.csv")]
    pub init: Option<PathBuf>,
    /// Wall planes CSV for the wall effect: header `px,py,pz,nx,ny,nz`, one plane per row
    /// (normal into free space) [default: none].
    #[arg(long, value_name = "WALLS.csv")]
    pub walls: Option<PathBuf>,
    /// Output trajectory CSV (written atomically; not created on error).
    #[arg(long, value_name = "TRAJ.csv")]
    pub out: PathBuf,
}

const ACTION_COLS: [&str; 4] = ["a0", "a1", "a2", "a3"];
const INIT_COLS: [&str; 17] = [
    "x", "y", "z", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz", "rpm0", "rpm1",
    "rpm2", "rpm3",
];
const WALL_COLS: [&str; 6] = ["px", "py", "pz", "nx", "ny", "nz"];
const OUT_HEADER: &str =
    "t,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz,rpm0,rpm1,rpm2,rpm3,spec_hash,crate_version";

/// Runs `ductbench dynamics`.
pub fn run(args: DynamicsArgs) -> Result<()> {
    let spec = Spec::load(&args.spec)?;
    let actions = read_actions(&args.actions)?;
    let mut state = match &args.init {
        Some(p) => read_init(p, spec.vehicle.hover_rpm)?,
        None => State::at_rest(Vec3::ZERO, &spec.vehicle),
    };
    let walls = match &args.walls {
        Some(p) => read_walls(p)?,
        None => Vec::new(),
    };
    let model = Model::new(&spec.vehicle, &spec.dynamics);
    let dt = spec.dynamics.dt_s;
    let mut out = String::with_capacity(64 + (actions.len() + 1) * 18 * 24);
    out.push_str(OUT_HEADER);
    out.push('\n');
    let prov = crate::base::io::provenance(&spec.hash());
    write_row(&mut out, 0.0, &state, &prov);
    for (k, a) in actions.iter().enumerate() {
        state = model.step(state, model.action_to_rpm_f64(*a), &walls);
        write_row(&mut out, (k + 1) as f64 * dt, &state, &prov);
    }
    crate::base::io::write_atomic(&args.out, out.as_bytes())?;
    println!(
        "wrote {} ({} steps, spec {} hash {}, ductbench {})",
        args.out.display(),
        actions.len(),
        spec.name,
        spec.hash(),
        env!("CARGO_PKG_VERSION")
    );
    Ok(())
}

/// `{:.16e}` with `-0` as `0` and non-finite values as `nan`, `inf`, `-inf`.
fn e16(out: &mut String, x: f64) {
    if x.is_nan() {
        out.push_str("nan");
    } else if x.is_infinite() {
        out.push_str(if x > 0.0 { "inf" } else { "-inf" });
    } else {
        let x = if x == 0.0 { 0.0 } else { x };
        let _ = write!(out, "{x:.16e}");
    }
}

fn write_row(out: &mut String, t: f64, s: &State, prov: &str) {
    let vals = [
        t, s.p.x, s.p.y, s.p.z, s.q.w, s.q.x, s.q.y, s.q.z, s.v.x, s.v.y, s.v.z, s.w.x, s.w.y,
        s.w.z, s.rpm[0], s.rpm[1], s.rpm[2], s.rpm[3],
    ];
    for (i, v) in vals.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        e16(out, *v);
    }
    out.push(',');
    out.push_str(prov);
    out.push('\n');
}

fn parse_err(path: &Path, message: String) -> Error {
    Error::Parse {
        path: path.to_path_buf(),
        message,
    }
}

/// Reads a numeric CSV whose header is the first `n` names of `cols` for some `n` in
/// `lengths`; each cell is parsed by `parse` (None: not a finite number). Returns, per data
/// row, its line number (the header is line 1) and values.
fn read_table<T: Copy>(
    path: &Path,
    cols: &[&str],
    lengths: &[usize],
    parse: impl Fn(&str) -> Option<T>,
) -> Result<Vec<(u64, Vec<T>)>> {
    let text = crate::base::io::read_to_string(path)?;
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let mut records = rdr.records();
    let expected: Vec<String> = lengths
        .iter()
        .map(|n| format!("`{}`", cols[..*n].join(",")))
        .collect();
    let expected = expected.join(" or ");
    let header = match records.next() {
        None => {
            return Err(parse_err(
                path,
                format!("empty file: expected the header {expected}"),
            ))
        }
        Some(r) => r.map_err(|e| parse_err(path, e.to_string()))?,
    };
    let names: Vec<&str> = header.iter().collect();
    let ncols = names.len();
    if !lengths.contains(&ncols) || names.iter().zip(cols).any(|(a, b)| a != b) {
        return Err(parse_err(
            path,
            format!("line 1: header `{}`, expected {expected}", names.join(",")),
        ));
    }
    let mut rows = Vec::new();
    for rec in records {
        let rec = rec.map_err(|e| parse_err(path, e.to_string()))?;
        let line = rec.position().map_or(0, |p| p.line());
        if rec.len() != ncols {
            return Err(parse_err(
                path,
                format!(
                    "line {line}: {} columns, expected {ncols} ({})",
                    rec.len(),
                    names.join(",")
                ),
            ));
        }
        let mut vals = Vec::with_capacity(ncols);
        for (c, field) in rec.iter().enumerate() {
            match parse(field) {
                Some(x) => vals.push(x),
                None => {
                    return Err(parse_err(
                        path,
                        format!(
                            "line {line}, column {} (`{}`): `{field}` is not a finite number",
                            c + 1,
                            names[c]
                        ),
                    ))
                }
            }
        }
        rows.push((line, vals));
    }
    Ok(rows)
}

fn f64_cell(s: &str) -> Option<f64> {
    s.parse::<f64>().ok().filter(|x| x.is_finite())
}

/// Actions are parsed as f64 (finite values only).
fn read_actions(path: &Path) -> Result<Vec<[f64; 4]>> {
    let rows = read_table(path, &ACTION_COLS, &[4], f64_cell)?;
    Ok(rows
        .into_iter()
        .map(|(_, r)| [r[0], r[1], r[2], r[3]])
        .collect())
}

fn read_init(path: &Path, hover_rpm: f64) -> Result<State> {
    let rows = read_table(path, &INIT_COLS, &[13, 17], f64_cell)?;
    if rows.len() != 1 {
        return Err(parse_err(
            path,
            format!("{} data rows, expected exactly 1", rows.len()),
        ));
    }
    let (line, r) = &rows[0];
    let q = Quat::new(r[3], r[4], r[5], r[6]);
    if (q.norm() - 1.0).abs() > 1e-6 {
        return Err(parse_err(
            path,
            format!(
                "line {line}: quaternion (qw,qx,qy,qz) has norm {}, expected 1 (to 1e-6)",
                q.norm()
            ),
        ));
    }
    let rpm = if r.len() == 17 {
        [r[13], r[14], r[15], r[16]]
    } else {
        [hover_rpm; 4]
    };
    if let Some(i) = rpm.iter().position(|x| *x < 0.0) {
        return Err(parse_err(
            path,
            format!(
                "line {line}, column {} (`{}`): rotor speed must be >= 0",
                14 + i,
                INIT_COLS[13 + i]
            ),
        ));
    }
    Ok(State {
        p: Vec3::new(r[0], r[1], r[2]),
        // A quaternion already unit to rounding (a row of this command's output) is kept as
        // it is, so the replay continues bit for bit; otherwise it is renormalised.
        q: if (q.norm() - 1.0).abs() <= 4.0 * f64::EPSILON {
            q
        } else {
            q.normalize()
        },
        v: Vec3::new(r[7], r[8], r[9]),
        w: Vec3::new(r[10], r[11], r[12]),
        rpm,
    })
}

fn read_walls(path: &Path) -> Result<Vec<WallPlane>> {
    let rows = read_table(path, &WALL_COLS, &[6], f64_cell)?;
    let mut walls = Vec::with_capacity(rows.len());
    for (line, r) in rows {
        let n = Vec3::new(r[3], r[4], r[5]);
        if n.norm() == 0.0 {
            return Err(parse_err(
                path,
                format!("line {line}: the normal (nx,ny,nz) is zero"),
            ));
        }
        walls.push(WallPlane::new(Vec3::new(r[0], r[1], r[2]), n));
    }
    Ok(walls)
}
