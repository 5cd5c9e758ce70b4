//! Field validation for bench-spec sections: each section validates itself into a
//! [`Validator`], which keeps the first problem as an error naming the file, the dotted field,
//! the value and what is allowed (exit code 2).

use crate::base::error::{Error, Result};
use std::fmt::Display;
use std::path::{Path, PathBuf};

/// Collects validation problems with their dotted field paths.
#[derive(Debug)]
pub struct Validator {
    path: PathBuf,
    first: Option<Error>,
}

impl Validator {
    /// A validator for the file at `path` (used in messages).
    pub fn new(path: &Path) -> Self {
        Validator {
            path: path.to_path_buf(),
            first: None,
        }
    }

    /// Records a problem at `field` unless `ok`.
    pub fn check(
        &mut self,
        field: &str,
        ok: bool,
        value: impl Display,
        allowed: impl Into<String>,
    ) {
        if !ok && self.first.is_none() {
            self.first = Some(Error::Invalid {
                path: self.path.clone(),
                field: field.to_string(),
                value: value.to_string(),
                allowed: allowed.into(),
            });
        }
    }

    /// `lo <= x <= hi` and finite.
    pub fn range(&mut self, field: &str, x: f64, lo: f64, hi: f64, unit: &str) {
        self.check(
            field,
            x.is_finite() && x >= lo && x <= hi,
            x,
            format!("allowed [{lo}, {hi}] {unit}"),
        );
    }

    /// `lo < x <= hi` and finite.
    pub fn range_open_lo(&mut self, field: &str, x: f64, lo: f64, hi: f64, unit: &str) {
        self.check(
            field,
            x.is_finite() && x > lo && x <= hi,
            x,
            format!("allowed ({lo}, {hi}] {unit}"),
        );
    }

    /// `x > 0` and finite.
    pub fn positive(&mut self, field: &str, x: f64, unit: &str) {
        self.check(
            field,
            x.is_finite() && x > 0.0,
            x,
            format!("must be > 0 {unit}"),
        );
    }

    /// `x >= 0` and finite.
    pub fn non_negative(&mut self, field: &str, x: f64, unit: &str) {
        self.check(
            field,
            x.is_finite() && x >= 0.0,
            x,
            format!("must be >= 0 {unit}"),
        );
    }

    /// Integer in `lo..=hi`.
    pub fn int_range(&mut self, field: &str, x: u64, lo: u64, hi: u64) {
        self.check(
            field,
            x >= lo && x <= hi,
            x,
            format!("allowed integers {lo}..={hi}"),
        );
    }

    /// A non-empty, strictly increasing list of values in `1..=max` (checkpoint schedules).
    pub fn increasing_in(&mut self, field: &str, list: &[u64], max: u64, unit: &str) {
        let sorted = list.windows(2).all(|w| w[0] < w[1]);
        let inside = list.iter().all(|&c| c >= 1 && c <= max);
        self.check(
            field,
            !list.is_empty() && sorted && inside,
            format!("{list:?}"),
            format!("a non-empty, strictly increasing list of {unit} in 1..={max}"),
        );
    }

    /// A non-empty list of hidden-layer sizes in `1..=4096`.
    pub fn layer_sizes(&mut self, field: &str, sizes: &[u32]) {
        self.check(
            field,
            !sizes.is_empty() && sizes.iter().all(|&h| (1..=4096).contains(&h)),
            format!("{sizes:?}"),
            "a non-empty list of layer sizes in 1..=4096",
        );
    }

    /// Finite.
    pub fn finite(&mut self, field: &str, x: f64) {
        self.check(field, x.is_finite(), x, "must be a finite number");
    }

    /// The section `name` of the spec: its checks take field names relative to it
    /// (`v.section("ppo").positive("learning_rate", …)` reports `ppo.learning_rate`).
    pub fn section<'a>(&'a mut self, name: &str) -> Section<'a> {
        Section {
            v: self,
            at: name.to_string(),
        }
    }

    /// The first problem, if any.
    pub fn finish(self) -> Result<()> {
        match self.first {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

/// A [`Validator`] scoped to one section: every field name is relative to it.
#[derive(Debug)]
pub struct Section<'a> {
    v: &'a mut Validator,
    at: String,
}

impl Section<'_> {
    fn path(&self, field: &str) -> String {
        format!("{}.{field}", self.at)
    }
    /// [`Validator::check`] of `field` in this section.
    pub fn check(
        &mut self,
        field: &str,
        ok: bool,
        value: impl Display,
        allowed: impl Into<String>,
    ) {
        let f = self.path(field);
        self.v.check(&f, ok, value, allowed);
    }
    /// [`Validator::range`].
    pub fn range(&mut self, field: &str, x: f64, lo: f64, hi: f64, unit: &str) {
        let f = self.path(field);
        self.v.range(&f, x, lo, hi, unit);
    }
    /// [`Validator::range_open_lo`].
    pub fn range_open_lo(&mut self, field: &str, x: f64, lo: f64, hi: f64, unit: &str) {
        let f = self.path(field);
        self.v.range_open_lo(&f, x, lo, hi, unit);
    }
    /// [`Validator::positive`].
    pub fn positive(&mut self, field: &str, x: f64, unit: &str) {
        let f = self.path(field);
        self.v.positive(&f, x, unit);
    }
    /// [`Validator::non_negative`].
    pub fn non_negative(&mut self, field: &str, x: f64, unit: &str) {
        let f = self.path(field);
        self.v.non_negative(&f, x, unit);
    }
    /// [`Validator::int_range`].
    pub fn int_range(&mut self, field: &str, x: u64, lo: u64, hi: u64) {
        let f = self.path(field);
        self.v.int_range(&f, x, lo, hi);
    }
    /// [`Validator::increasing_in`].
    pub fn increasing_in(&mut self, field: &str, list: &[u64], max: u64, unit: &str) {
        let f = self.path(field);
        self.v.increasing_in(&f, list, max, unit);
    }
    /// [`Validator::layer_sizes`].
    pub fn layer_sizes(&mut self, field: &str, sizes: &[u32]) {
        let f = self.path(field);
        self.v.layer_sizes(&f, sizes);
    }
    /// [`Validator::finite`].
    pub fn finite(&mut self, field: &str, x: f64) {
        let f = self.path(field);
        self.v.finite(&f, x);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_section_names_its_fields_with_the_section_path() {
        let mut v = Validator::new(Path::new("x.toml"));
        v.section("ppo").positive("learning_rate", 1e-3, "");
        v.section("ppo").int_range("updates", 0, 1, 10);
        v.section("sac").positive("tau", -1.0, "");
        let e = v.finish().unwrap_err().to_string();
        assert_eq!(
            e,
            "x.toml: field `ppo.updates` = 0: allowed integers 1..=10"
        );
    }
}
