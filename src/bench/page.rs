//! The bench sweep's `index.html`: the success-rate and planning-time plots inline and one
//! table per configuration (family and override set), in one file that loads nothing.

use std::fmt::Write;

use super::stats::{RunInfo, SummaryRow, fmt_seconds};
use crate::viewer::page::{CSP, fill, html_escape};

const TEMPLATE: &str = include_str!("../../assets/viewer/bench.html");
const CSS: &str = include_str!("../../assets/viewer/viewer.css");

/// SVG text without an XML declaration, ready to sit inside HTML.
fn inline_svg(svg: &str) -> &str {
    let s = svg.trim_start();
    match s
        .strip_prefix("<?xml")
        .and_then(|r| r.find("?>").map(|i| &r[i + 2..]))
    {
        Some(rest) => rest.trim_start(),
        None => s,
    }
}

fn seconds(v: Option<f64>) -> String {
    v.map(fmt_seconds).unwrap_or_else(|| "—".into())
}

/// The page: `title`, the two plots (SVG text) and a table per configuration of `rows`.
pub fn bench_html(
    title: &str,
    info: &RunInfo,
    success_svg: &str,
    time_svg: &str,
    rows: &[&SummaryRow],
) -> String {
    let mut tables = String::new();
    let mut sections: Vec<(&str, String)> = Vec::new();
    for r in rows {
        let key = (r.family.as_str(), r.overrides.describe());
        if !sections.contains(&key) {
            sections.push(key);
        }
    }
    for (family, ov) in &sections {
        let _ = writeln!(
            tables,
            "<h2>{} <small>overrides: {}</small></h2>",
            html_escape(family),
            html_escape(ov)
        );
        tables.push_str(
            "<table class=\"bench\"><thead><tr><th>N</th><th>planner</th><th>trials</th>\
             <th>success</th><th>95 % CI</th><th>median time (s)</th><th>min (s)</th>\
             <th>max (s)</th><th>median peak RSS (MB)</th><th>notes</th></tr></thead><tbody>\n",
        );
        for r in rows
            .iter()
            .filter(|r| r.family == *family && r.overrides.describe() == *ov)
        {
            let (succ, ci) = match (r.success_rate, r.ci) {
                (Some(p), Some((lo, hi))) => (
                    format!("{}/{} ({:.0} %)", r.successes, r.run, 100.0 * p),
                    format!("{:.0}–{:.0} %", 100.0 * lo, 100.0 * hi),
                ),
                _ => ("—".into(), "—".into()),
            };
            let _ = writeln!(
                tables,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>\
                 <td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                r.n,
                html_escape(&r.planner),
                r.trials,
                succ,
                ci,
                seconds(r.time_median_s),
                seconds(r.time_min_s),
                seconds(r.time_max_s),
                r.peak_rss_median_mb
                    .map(|m| format!("{m:.0}"))
                    .unwrap_or_else(|| "—".into()),
                html_escape(&r.notes.join("; ")),
            );
        }
        tables.push_str("</tbody></table>\n");
    }
    if sections.is_empty() {
        tables.push_str("<p>No finished trials yet.</p>\n");
    }
    fill(
        TEMPLATE,
        &[
            ("CSP", CSP),
            ("TITLE", &html_escape(title)),
            ("CSS", CSS),
            ("COMMAND", &html_escape(&info.command)),
            ("MACHINE", &html_escape(&info.machine)),
            ("SUCCESS_SVG", inline_svg(success_svg)),
            ("TIME_SVG", inline_svg(time_svg)),
            ("TABLES", &tables),
        ],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xml_declaration_is_dropped_from_inline_svg() {
        assert_eq!(
            inline_svg("<?xml version=\"1.0\"?>\n<svg></svg>"),
            "<svg></svg>"
        );
        assert_eq!(inline_svg("<svg/>"), "<svg/>");
    }

    #[test]
    fn empty_bench_page_says_so_and_loads_nothing() {
        let info = RunInfo {
            command: "dmbd bench x <y>".into(),
            machine: "m".into(),
        };
        let html = bench_html("t", &info, "<svg/>", "<svg/>", &[]);
        assert!(html.contains("No finished trials"));
        assert!(html.contains("dmbd bench x &lt;y&gt;"));
        assert!(html.contains(CSP));
        assert!(!html.contains("src=\"http"));
    }
}
