//! Golden CSVs: byte-for-byte comparison with a precise first-difference report.

use crate::base::error::{Error, Result};
use std::path::Path;

/// The first difference between two CSV files.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mismatch {
    /// 1-based line number (line 1 is the header).
    pub row: usize,
    /// Column name from the header (or `#<index>` past the header's width).
    pub column: String,
    /// The golden cell (or `<missing>`).
    pub expected: String,
    /// The re-derived cell (or `<missing>`).
    pub actual: String,
}

/// Compares two CSV texts byte for byte; on a difference, locates the first differing
/// row and column. Returns `None` when the bytes are identical.
pub fn diff_csv(expected: &str, actual: &str) -> Option<Mismatch> {
    if expected == actual {
        return None;
    }
    let header: Vec<&str> = expected.lines().next().unwrap_or("").split(',').collect();
    let (mut e, mut a) = (expected.lines(), actual.lines());
    let mut row = 0;
    loop {
        row += 1;
        match (e.next(), a.next()) {
            (None, None) => {
                // Same lines, different bytes: line endings or the final newline differ.
                return Some(Mismatch {
                    row,
                    column: "<line ending>".into(),
                    expected: format!("{:?}", &expected[expected.len().saturating_sub(2)..]),
                    actual: format!("{:?}", &actual[actual.len().saturating_sub(2)..]),
                });
            }
            (Some(x), Some(y)) if x == y => continue,
            (x, y) => {
                let xs: Vec<&str> = x.map(|l| l.split(',').collect()).unwrap_or_default();
                let ys: Vec<&str> = y.map(|l| l.split(',').collect()).unwrap_or_default();
                let n = xs.len().max(ys.len()).max(1);
                for c in 0..n {
                    let (ex, ac) = (xs.get(c).copied(), ys.get(c).copied());
                    if ex != ac || x.is_none() || y.is_none() {
                        let column = header
                            .get(c)
                            .map(|s| s.to_string())
                            .unwrap_or(format!("#{c}"));
                        let miss = |s: Option<&str>, line: Option<&str>| match (s, line) {
                            (_, None) => "<missing row>".to_string(),
                            (None, _) => "<missing>".to_string(),
                            (Some(v), _) => v.to_string(),
                        };
                        return Some(Mismatch {
                            row,
                            column,
                            expected: miss(ex, x),
                            actual: miss(ac, y),
                        });
                    }
                }
                unreachable!("lines differ but no cell differs");
            }
        }
    }
}

/// Compares `actual` with the golden file at `golden`; `Err(CheckFailed)` names the file,
/// row, column and both values.
pub fn check_file(golden: &Path, actual: &Path) -> Result<()> {
    let g = crate::base::io::read_to_string(golden)
        .map_err(|_| Error::CheckFailed(format!("{}: golden file missing", golden.display())))?;
    let a = crate::base::io::read_to_string(actual).map_err(|_| {
        Error::CheckFailed(format!("{}: re-derived file missing", actual.display()))
    })?;
    match diff_csv(&g, &a) {
        None => Ok(()),
        Some(m) => Err(Error::CheckFailed(format!(
            "{}: differs at row {}, column `{}`: golden {} vs re-derived {}",
            golden.display(),
            m.row,
            m.column,
            m.expected,
            m.actual
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locates_the_first_difference() {
        let g = "a,b,c\n1,2,3\n4,5,6\n";
        assert_eq!(diff_csv(g, g), None);
        let m = diff_csv(g, "a,b,c\n1,2,3\n4,5.5,6\n").unwrap();
        assert_eq!(
            (
                m.row,
                m.column.as_str(),
                m.expected.as_str(),
                m.actual.as_str()
            ),
            (3, "b", "5", "5.5")
        );
        let m = diff_csv(g, "a,b,c\n1,2,3\n").unwrap();
        assert_eq!((m.row, m.actual.as_str()), (3, "<missing row>"));
        let m = diff_csv(g, "a,b,c\n1,2,3\n4,5,6,7\n").unwrap();
        assert_eq!(
            (m.row, m.column.as_str(), m.expected.as_str()),
            (3, "#3", "<missing>")
        );
    }
}
