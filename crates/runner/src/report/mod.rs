//! Everything a results folder shows a person: Table 1 ([`table`]: Markdown,
//! CSV; here: the HTML page) and every figure: training curves
//! ([`curves`]), the Isomap of the latents
//! with planned trees ([`isomap`], [`figures`]), episode GIFs, the picture of
//! one plan over the scene ([`plan_picture`]), HTM's graph
//! ([`htm_figure`]), the figures of a whole run ([`run_figures`]), and
//! pictures of the inputs: dataset frames and test cases ([`inputs`]); and
//! the runs' model health reports ([`health`]).

pub mod curves;
pub mod figures;
pub mod health;
pub mod htm_figure;
pub mod inputs;
pub mod isomap;
pub mod plan_picture;
pub mod run_figures;
pub mod table;

use std::path::PathBuf;

use crate::grid::{Skipped, load_cells};
use crate::io::write_file;
use crate::layout::Results;
use crate::{Result, RunError};
use table::{summarize, table1_csv, table1_markdown};

/// Writes the report folder's `TABLE1.md`, `table1.csv` and `index.html`
/// from every readable cell, naming the files it left out; an error when no
/// cell is readable. Figures already in its `figures/` are linked.
pub fn write_report(out: &Results) -> Result<Written> {
    let (cells, skipped) = load_cells(out);
    if cells.is_empty() {
        let why = skipped
            .iter()
            .map(|s| format!("\n  skipped {}: {}", s.path.display(), s.reason))
            .collect::<String>();
        return Err(RunError::Invalid(format!(
            "no evaluated cells under {} (run `elast reproduce` or `elast eval` first){why}",
            out.runs().display()
        )));
    }
    let summaries = summarize(&cells);
    let dir = out.report();
    let md = table1_markdown(&summaries);
    let write = |name: &str, text: &str| write_file(&dir.join(name), text.as_bytes());
    write("TABLE1.md", &md)?;
    write("table1.csv", &table1_csv(&summaries))?;
    let mut figures: Vec<String> = std::fs::read_dir(out.figures())
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| n.ends_with(".png") || n.ends_with(".gif"))
        .collect();
    figures.sort();
    let mut html = String::from(
        "<!doctype html><meta charset=utf-8><title>elast: Table 1</title>\
         <style>body{font-family:sans-serif;max-width:1100px;margin:auto}table{border-collapse:collapse}\
         td,th{border:1px solid #ccc;padding:3px 6px}img{max-width:100%;margin:6px;border:1px solid #ddd}</style>\n<h1>elast: Table 1</h1>\n",
    );
    html.push_str(&markdown_tables_to_html(&md));
    html.push_str(&markdown_tables_to_html(&health::health_markdown(
        &health::load_health(out),
    )));
    if !figures.is_empty() {
        html.push_str("<h2>Figures</h2>\n");
        for f in &figures {
            html.push_str(&format!("<figure><img src=\"figures/{f}\" alt=\"{f}\"><figcaption>{f}</figcaption></figure>\n"));
        }
    }
    if !skipped.is_empty() {
        html.push_str("<h2>Left out</h2>\n<ul>\n");
        for s in &skipped {
            html.push_str(&format!(
                "<li><code>{}</code>: {}</li>\n",
                escape(&s.path.display().to_string()),
                escape(&s.reason)
            ));
        }
        html.push_str("</ul>\n");
    }
    write("index.html", &html)?;
    Ok(Written { dir, skipped })
}

/// What [`write_report`] wrote, and the results files it left out.
#[derive(Debug)]
pub struct Written {
    /// The report folder (TABLE1.md, table1.csv, index.html).
    pub dir: PathBuf,
    pub skipped: Vec<Skipped>,
}

/// Just enough Markdown for our own tables and headings.
fn markdown_tables_to_html(md: &str) -> String {
    let mut out = String::new();
    let mut in_table = false;
    for line in md.lines() {
        if let Some(h) = line.strip_prefix("## ") {
            out.push_str(&format!("<h2>{}</h2>\n", escape(h)));
        } else if let Some(h) = line.strip_prefix("# ") {
            out.push_str(&format!("<h2>{}</h2>\n", escape(h)));
        } else if line.starts_with('|') {
            if line.starts_with("|---") {
                continue;
            }
            if !in_table {
                out.push_str("<table>\n");
                in_table = true;
            }
            let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
            out.push_str("<tr>");
            for c in cells {
                out.push_str(&format!("<td>{}</td>", escape(c)));
            }
            out.push_str("</tr>\n");
        } else {
            if in_table {
                out.push_str("</table>\n");
                in_table = false;
            }
            if !line.trim().is_empty() {
                out.push_str(&format!("<p>{}</p>\n", escape(line)));
            }
        }
    }
    if in_table {
        out.push_str("</table>\n");
    }
    out
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
