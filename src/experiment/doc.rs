//! Report documents: a CSV read by column name, and the blocks of a report rendered as
//! Markdown and as a self-contained HTML page.

use crate::base::error::Result;
use std::fmt::Write;
use std::path::Path;

/// A CSV read as header + rows of cells.
#[derive(Clone, Debug, Default)]
pub struct Csv {
    /// Column names.
    pub header: Vec<String>,
    /// Rows of cells.
    pub rows: Vec<Vec<String>>,
}

impl Csv {
    /// Reads a CSV file (the `csv` crate; blank lines skipped, rows may be shorter than the
    /// header). Errors name the file (exit 2).
    pub fn read(path: &Path) -> Result<Csv> {
        let text = crate::base::io::read_to_string(path)?;
        Csv::parse(&text).map_err(|message| crate::base::error::Error::Parse {
            path: path.to_path_buf(),
            message,
        })
    }
    /// Parses CSV text (see [`Csv::read`]).
    pub fn parse(text: &str) -> std::result::Result<Csv, String> {
        let mut r = csv::ReaderBuilder::new()
            .has_headers(true)
            .flexible(true)
            .from_reader(text.as_bytes());
        let header = r
            .headers()
            .map_err(|e| e.to_string())?
            .iter()
            .map(str::to_string)
            .collect();
        let mut rows = Vec::new();
        for rec in r.records() {
            let rec = rec.map_err(|e| e.to_string())?;
            rows.push(rec.iter().map(str::to_string).collect());
        }
        Ok(Csv { header, rows })
    }
    /// The cell of column `name` in row `row`, if both exist.
    pub fn cell(&self, row: usize, name: &str) -> Option<&str> {
        let i = self.header.iter().position(|h| h == name)?;
        self.rows.get(row)?.get(i).map(String::as_str)
    }
    /// The numeric column `name` (NaN where unparsable); empty when absent.
    pub fn col(&self, name: &str) -> Vec<f64> {
        match self.header.iter().position(|h| h == name) {
            Some(i) => self
                .rows
                .iter()
                .map(|r| r.get(i).and_then(|c| c.parse().ok()).unwrap_or(f64::NAN))
                .collect(),
            None => Vec::new(),
        }
    }
}

/// A block of the report.
#[derive(Clone, Debug)]
pub enum Block {
    /// A heading (level 1–3).
    Heading(u8, String),
    /// A paragraph (plain text; `**bold**` allowed).
    Para(String),
    /// A table: header cells and rows.
    Table(Vec<String>, Vec<Vec<String>>),
    /// A figure: relative path and caption.
    Figure(String, String),
    /// A bullet list.
    List(Vec<String>),
}

/// Renders blocks as Markdown.
pub fn to_markdown(blocks: &[Block]) -> String {
    let mut s = String::new();
    for b in blocks {
        match b {
            Block::Heading(l, t) => {
                let _ = writeln!(s, "{} {t}\n", "#".repeat(*l as usize));
            }
            Block::Para(t) => {
                let _ = writeln!(s, "{t}\n");
            }
            Block::Table(h, rows) => {
                let _ = writeln!(s, "| {} |", h.join(" | "));
                let _ = writeln!(s, "|{}", h.iter().map(|_| "---|").collect::<String>());
                for r in rows {
                    let _ = writeln!(s, "| {} |", r.join(" | "));
                }
                s.push('\n');
            }
            Block::Figure(p, c) => {
                let _ = writeln!(s, "![{c}]({p})\n\n*{c}*\n");
            }
            Block::List(items) => {
                for i in items {
                    let _ = writeln!(s, "- {i}");
                }
                s.push('\n');
            }
        }
    }
    s
}

fn html_escape(t: &str) -> String {
    let e = crate::experiment::svg::xml_escape(t);
    // **bold** → <b>bold</b>
    let mut out = String::new();
    for (i, part) in e.split("**").enumerate() {
        if i % 2 == 1 {
            let _ = write!(out, "<b>{part}</b>");
        } else {
            out.push_str(part);
        }
    }
    out.replace("&lt;br&gt;", "<br>")
}

/// Renders blocks as a self-contained HTML page (figures referenced by relative path).
pub fn to_html(title: &str, blocks: &[Block]) -> String {
    let mut s = format!(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{}</title>\n<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}}table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #ccc;padding:4px 8px;text-align:right}}td:first-child,th:first-child{{text-align:left}}img{{max-width:100%;border:1px solid #eee}}</style></head><body>\n",
        html_escape(title)
    );
    for b in blocks {
        match b {
            Block::Heading(l, t) => {
                let _ = writeln!(s, "<h{l}>{}</h{l}>", html_escape(t));
            }
            Block::Para(t) => {
                let _ = writeln!(s, "<p>{}</p>", html_escape(t));
            }
            Block::Table(h, rows) => {
                s.push_str("<table><tr>");
                for c in h {
                    let _ = write!(s, "<th>{}</th>", html_escape(c));
                }
                s.push_str("</tr>\n");
                for r in rows {
                    s.push_str("<tr>");
                    for c in r {
                        let _ = write!(s, "<td>{}</td>", html_escape(c));
                    }
                    s.push_str("</tr>\n");
                }
                s.push_str("</table>\n");
            }
            Block::Figure(p, c) => {
                let _ = writeln!(
                    s,
                    "<figure><img src=\"{p}\" alt=\"{0}\"><figcaption>{0}</figcaption></figure>",
                    html_escape(c)
                );
            }
            Block::List(items) => {
                s.push_str("<ul>");
                for i in items {
                    let _ = write!(s, "<li>{}</li>", html_escape(i));
                }
                s.push_str("</ul>\n");
            }
        }
    }
    s.push_str("</body></html>\n");
    s
}
