//! The duct: a procedurally generated square tube (SPEC §3, paper §III-B). Pure geometry.

use crate::spec::Validator;
use serde::{Deserialize, Serialize};

/// How the turn axis between segments is chosen.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TurnAxis {
    /// The plane normal `duct.plane_normal` (planar ducts, the paper). Default.
    #[default]
    Plane,
    /// A random unit vector perpendicular to the current direction (3D ducts; our extension).
    Random,
}

/// `[duct]`: duct generation parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DuctSpec {
    /// Side of the square cross-section R_d, m (default 0.5; paper).
    pub side_m: f64,
    /// Number of straight segments N_s = number of waypoints (default 7).
    pub segments: u32,
    /// Segment length range [min, max], m, drawn uniformly (default [1.0, 2.5]; our choice).
    pub segment_length_m: [f64; 2],
    /// Turn angles are uniform in the open interval (−max, max), degrees (default 90; paper).
    pub max_turn_deg: f64,
    /// Turn axis: `"plane"` (default) or `"random"`.
    pub axis: TurnAxis,
    /// Plane normal for planar ducts, world frame (default [0, 0, 1], world up).
    pub plane_normal: [f64; 3],
    /// Direction of the first segment, world frame, ⟂ plane_normal (default [1, 0, 0]).
    pub initial_direction: [f64; 3],
    /// Non-adjacent segments' centerlines must stay this many `side_m` apart (default 1.0).
    pub separation_factor: f64,
    /// Redraws allowed before generation gives up (default 10000).
    pub max_redraws: u32,
}

impl Default for DuctSpec {
    fn default() -> Self {
        DuctSpec {
            side_m: 0.5,
            segments: 7,
            segment_length_m: [1.0, 2.5],
            max_turn_deg: 90.0,
            axis: TurnAxis::Plane,
            plane_normal: [0.0, 0.0, 1.0],
            initial_direction: [1.0, 0.0, 0.0],
            separation_factor: 1.0,
            max_redraws: 10_000,
        }
    }
}

impl DuctSpec {
    /// Checks ranges and consistency; `at` is the section's dotted path.
    pub fn validate(&self, v: &mut Validator, at: &str) {
        v.range_open_lo(&format!("{at}.side_m"), self.side_m, 0.0, 10.0, "m");
        v.int_range(&format!("{at}.segments"), self.segments as u64, 1, 64);
        let [lo, hi] = self.segment_length_m;
        v.check(
            &format!("{at}.segment_length_m"),
            lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi && hi <= 100.0,
            format!("[{lo}, {hi}]"),
            "allowed [min, max] with 0 < min <= max <= 100 m",
        );
        v.range_open_lo(&format!("{at}.max_turn_deg"), self.max_turn_deg, 0.0, 90.0, "degrees");
        v.range(&format!("{at}.separation_factor"), self.separation_factor, 0.0, 10.0, "× side_m");
        v.int_range(&format!("{at}.max_redraws"), self.max_redraws as u64, 1, 1_000_000);
    }
}
