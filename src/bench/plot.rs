//! The paper's Fig. 3 style plots as hand-built SVG: success rate vs N (with 95 % Wilson
//! intervals) and planning time vs N on a log axis (median, min–max whiskers), one
//! coloured polyline per planner with its own marker shape and dash pattern (so lines that
//! lie on top of each other, e.g. every planner at 0 %, still show), and a legend.

use svg::Document;
use svg::node::element::{Circle, Group, Line, Polygon, Polyline, Rectangle, Text, Title};

use super::stats::{SummaryRow, fmt_seconds};
use crate::planner::PlannerKind;

const W: f64 = 680.0;
const H: f64 = 460.0;
const LEFT: f64 = 70.0;
const RIGHT: f64 = 170.0;
const TOP: f64 = 66.0;
const BOTTOM: f64 = 64.0;

/// Colour of a series label: a planner (DMBD red, baselines in the usual categorical
/// palette), or `planner (variant)` (the same planner under other settings, e.g.
/// `dmbd (paper)`), drawn in the planner's paired darker shade.
pub fn planner_colour(label: &str) -> &'static str {
    let (planner, variant) = split_label(label);
    match (planner, variant) {
        ("dmbd", false) => "#d62728",
        ("dmbd", true) => "#7b1113",
        ("mbd", false) => "#1f77b4",
        ("mbd", true) => "#0b3c61",
        ("cem", false) => "#2ca02c",
        ("cem", true) => "#145214",
        ("mppi", false) => "#9467bd",
        ("mppi", true) => "#4f2f73",
        ("d4orm", false) => "#ff7f0e",
        ("d4orm", true) => "#8a4200",
        _ => "#555555",
    }
}

/// Dash pattern of a series' line (`None`: solid): one per planner, a variant its own.
pub fn planner_dash(label: &str) -> Option<&'static str> {
    const DASHES: [&str; 9] = [
        "9,4",
        "2,3",
        "9,3,2,3",
        "14,4",
        "5,3",
        "9,3,2,3,2,3",
        "1,5",
        "14,3,4,3",
        "4,6",
    ];
    let r = rank(label);
    (r > 0).then(|| DASHES[(r - 1) % DASHES.len()])
}

/// `("dmbd", true)` for `dmbd (paper)`, `("cem", false)` for `cem`.
fn split_label(label: &str) -> (&str, bool) {
    match label.split_once(" (") {
        Some((planner, _)) => (planner, true),
        None => (label, false),
    }
}

/// Legend order: the planners' order, a planner's variants after it.
fn rank(label: &str) -> usize {
    let (planner, variant) = split_label(label);
    let base = PlannerKind::ALL
        .iter()
        .position(|p| p.name() == planner)
        .unwrap_or(PlannerKind::ALL.len());
    2 * base + usize::from(variant)
}

struct Point {
    n: usize,
    y: f64,
    lo: f64,
    hi: f64,
    tip: String,
}

struct Series {
    planner: String,
    points: Vec<Point>,
    /// Why the series has no points.
    note: Option<String>,
}

#[derive(Clone, Copy)]
enum Scale {
    Linear {
        min: f64,
        max: f64,
    },
    /// Decades `10^lo … 10^hi`.
    Log {
        lo: i32,
        hi: i32,
    },
}

impl Scale {
    /// 0 at the bottom of the plot area, 1 at the top.
    fn frac(&self, v: f64) -> f64 {
        match *self {
            Scale::Linear { min, max } => (v - min) / (max - min),
            Scale::Log { lo, hi } => (v.max(1e-12).log10() - lo as f64) / (hi - lo) as f64,
        }
    }
}

fn group_series(rows: &[&SummaryRow], point: impl Fn(&SummaryRow) -> Option<Point>) -> Vec<Series> {
    let mut planners: Vec<&str> = rows.iter().map(|r| r.planner.as_str()).collect();
    planners.sort_by_key(|p| (rank(p), p.to_string()));
    planners.dedup();
    planners
        .into_iter()
        .map(|p| {
            let mine: Vec<&&SummaryRow> = rows.iter().filter(|r| r.planner == p).collect();
            let mut points: Vec<Point> = mine.iter().filter_map(|r| point(r)).collect();
            points.sort_by_key(|q| q.n);
            let note = points.is_empty().then(|| {
                let reasons: Vec<&str> = mine
                    .iter()
                    .flat_map(|r| r.notes.iter().map(|s| s.as_str()))
                    .collect();
                match reasons.first() {
                    Some(r) => format!("no trials ran ({r})"),
                    None => "no trials ran".to_string(),
                }
            });
            Series {
                planner: p.to_string(),
                points,
                note,
            }
        })
        .collect()
}

/// Success rate (%) vs N with 95 % Wilson intervals; `subtitle` may be empty.
pub fn success_svg(title: &str, subtitle: &str, rows: &[&SummaryRow]) -> String {
    let series = group_series(rows, |r| {
        let (p, (lo, hi)) = (r.success_rate?, r.ci?);
        Some(Point {
            n: r.n,
            y: 100.0 * p,
            lo: 100.0 * lo,
            hi: 100.0 * hi,
            tip: format!(
                "{} N = {}: {}/{} successes ({:.0} %), 95 % CI {:.0}–{:.0} %",
                r.planner,
                r.n,
                r.successes,
                r.run - r.infeasible,
                100.0 * p,
                100.0 * lo,
                100.0 * hi
            ),
        })
    });
    chart(
        title,
        subtitle,
        "success rate (%)",
        Scale::Linear {
            min: 0.0,
            max: 100.0,
        },
        &series,
        rows,
        "bars: 95 % Wilson interval",
    )
}

/// Median planning time vs N on a log axis, min–max whiskers; `subtitle` may be empty.
pub fn time_svg(title: &str, subtitle: &str, rows: &[&SummaryRow]) -> String {
    let series = group_series(rows, |r| {
        let (m, lo, hi) = (r.time_median_s?, r.time_min_s?, r.time_max_s?);
        Some(Point {
            n: r.n,
            y: m,
            lo,
            hi,
            tip: format!(
                "{} N = {}: median {} s (min {} s, max {} s) over {} trials",
                r.planner,
                r.n,
                fmt_seconds(m),
                fmt_seconds(lo),
                fmt_seconds(hi),
                r.run
            ),
        })
    });
    let values: Vec<f64> = series
        .iter()
        .flat_map(|s| s.points.iter().flat_map(|p| [p.lo, p.hi]))
        .filter(|v| *v > 0.0)
        .collect();
    let (lo, hi) = if values.is_empty() {
        (-2, 1)
    } else {
        let min = values.iter().copied().fold(f64::INFINITY, f64::min);
        let max = values.iter().copied().fold(0.0, f64::max);
        let lo = min.log10().floor() as i32;
        let hi = (max.log10().ceil() as i32).max(lo + 1);
        (lo, hi)
    };
    chart(
        title,
        subtitle,
        "planning time (s, log scale)",
        Scale::Log { lo, hi },
        &series,
        rows,
        "bars: min–max over trials",
    )
}

fn decade_label(k: i32) -> String {
    if (-4..=4).contains(&k) {
        let v = 10f64.powi(k);
        if k < 0 {
            format!("{v:.*}", (-k) as usize)
        } else {
            format!("{v:.0}")
        }
    } else {
        format!("1e{k}")
    }
}

fn text(s: impl Into<String>, x: f64, y: f64) -> Text {
    Text::new(s.into()).set("x", x).set("y", y)
}

fn marker(planner: &str, x: f64, y: f64, colour: &str) -> Group {
    let r = 4.5;
    let g = Group::new()
        .set("fill", colour)
        .set("stroke", "white")
        .set("stroke-width", 1);
    let pts = |v: &[(f64, f64)]| {
        v.iter()
            .map(|(a, b)| format!("{:.1},{:.1}", x + a, y + b))
            .collect::<Vec<_>>()
            .join(" ")
    };
    // the planners keep one shape each; a variant takes the shape two further on
    let (base, variant) = split_label(planner);
    let shape = rank(base) / 2 + if variant { 2 } else { 0 };
    match shape % 5 {
        0 => g.add(Circle::new().set("cx", x).set("cy", y).set("r", r)),
        1 => g.add(
            Rectangle::new()
                .set("x", x - r * 0.9)
                .set("y", y - r * 0.9)
                .set("width", 1.8 * r)
                .set("height", 1.8 * r),
        ),
        2 => g.add(Polygon::new().set(
            "points",
            pts(&[(0.0, -1.2 * r), (1.1 * r, 0.8 * r), (-1.1 * r, 0.8 * r)]),
        )),
        3 => g.add(Polygon::new().set(
            "points",
            pts(&[
                (0.0, -1.25 * r),
                (1.1 * r, 0.0),
                (0.0, 1.25 * r),
                (-1.1 * r, 0.0),
            ]),
        )),
        _ => g.add(Polygon::new().set(
            "points",
            pts(&[(0.0, 1.2 * r), (1.1 * r, -0.8 * r), (-1.1 * r, -0.8 * r)]),
        )),
    }
}

/// Split `s` into lines of at most `width` characters at spaces.
fn wrap(s: &str, width: usize) -> Vec<String> {
    let mut lines = Vec::new();
    let mut cur = String::new();
    for w in s.split_whitespace() {
        if !cur.is_empty() && cur.chars().count() + 1 + w.chars().count() > width {
            lines.push(std::mem::take(&mut cur));
        }
        if !cur.is_empty() {
            cur.push(' ');
        }
        cur.push_str(w);
    }
    if !cur.is_empty() {
        lines.push(cur);
    }
    lines
}

#[allow(clippy::too_many_arguments)]
fn chart(
    title: &str,
    subtitle: &str,
    y_label: &str,
    scale: Scale,
    series: &[Series],
    rows: &[&SummaryRow],
    bars: &str,
) -> String {
    let (x0, x1, y0, y1) = (LEFT, W - RIGHT, TOP, H - BOTTOM);
    let mut ns: Vec<usize> = rows.iter().map(|r| r.n).collect();
    ns.sort_unstable();
    ns.dedup();
    let (n_min, n_max) = match (ns.first(), ns.last()) {
        (Some(&a), Some(&b)) => (a as f64, b as f64),
        _ => (1.0, 3.0),
    };
    let gap = ns
        .windows(2)
        .map(|w| (w[1] - w[0]) as f64)
        .fold(f64::INFINITY, f64::min);
    let pad = if gap.is_finite() { 0.5 * gap } else { 1.0 };
    let (n_lo, n_hi) = (n_min - pad, n_max + pad);
    let px = |n: f64| x0 + (n - n_lo) / (n_hi - n_lo) * (x1 - x0);
    let py = |v: f64| y1 - scale.frac(v).clamp(-0.02, 1.02) * (y1 - y0);

    let mut doc = Document::new()
        .set("viewBox", (0.0, 0.0, W, H))
        .set("width", W)
        .set("height", H)
        .set("font-family", "sans-serif")
        .set("font-size", 13);
    doc = doc.add(
        Rectangle::new()
            .set("width", W)
            .set("height", H)
            .set("fill", "white"),
    );
    doc = doc.add(
        text(title, W / 2.0, 24.0)
            .set("text-anchor", "middle")
            .set("font-size", 16)
            .set("font-weight", "bold"),
    );
    // the subtitle (the overrides) on at most two lines across the whole width
    let mut lines = wrap(subtitle, ((W - 20.0) / 6.2) as usize);
    if lines.len() > 2 {
        lines.truncate(2);
        lines[1].push('…');
    }
    for (i, line) in lines.into_iter().enumerate() {
        doc = doc.add(
            text(line, W / 2.0, 42.0 + 14.0 * i as f64)
                .set("text-anchor", "middle")
                .set("font-size", 11.5)
                .set("fill", "#555"),
        );
    }

    // Horizontal grid and y tick labels.
    let mut grid = Group::new().set("stroke", "#e3e3e3").set("stroke-width", 1);
    let mut labels = Group::new().set("text-anchor", "end").set("fill", "#333");
    match scale {
        Scale::Linear { min, max } => {
            let mut v = min;
            while v <= max + 1e-9 {
                let y = py(v);
                grid = grid.add(
                    Line::new()
                        .set("x1", x0)
                        .set("x2", x1)
                        .set("y1", y)
                        .set("y2", y),
                );
                labels = labels.add(text(format!("{v:.0}"), x0 - 8.0, y + 4.5));
                v += (max - min) / 5.0;
            }
        }
        Scale::Log { lo, hi } => {
            for k in lo..=hi {
                let y = py(10f64.powi(k));
                grid = grid.add(
                    Line::new()
                        .set("x1", x0)
                        .set("x2", x1)
                        .set("y1", y)
                        .set("y2", y)
                        .set("stroke", "#d0d0d0"),
                );
                labels = labels.add(text(decade_label(k), x0 - 8.0, y + 4.5));
                if k < hi {
                    for m in 2..10 {
                        let y = py(m as f64 * 10f64.powi(k));
                        grid = grid.add(
                            Line::new()
                                .set("x1", x0)
                                .set("x2", x1)
                                .set("y1", y)
                                .set("y2", y)
                                .set("stroke", "#f2f2f2"),
                        );
                    }
                }
            }
        }
    }
    // Vertical ticks at every N that has data (every other one when crowded).
    let every = if ns.len() > 12 { 2 } else { 1 };
    let mut xlabels = Group::new()
        .set("text-anchor", "middle")
        .set("fill", "#333");
    for (i, &n) in ns.iter().enumerate() {
        let x = px(n as f64);
        grid = grid.add(
            Line::new()
                .set("x1", x)
                .set("x2", x)
                .set("y1", y0)
                .set("y2", y1),
        );
        if i % every == 0 {
            xlabels = xlabels.add(text(n.to_string(), x, y1 + 20.0));
        }
    }
    doc = doc.add(grid).add(labels).add(xlabels);
    doc = doc.add(
        Rectangle::new()
            .set("x", x0)
            .set("y", y0)
            .set("width", x1 - x0)
            .set("height", y1 - y0)
            .set("fill", "none")
            .set("stroke", "#333"),
    );
    doc = doc.add(
        text("number of robots N", (x0 + x1) / 2.0, H - 18.0)
            .set("text-anchor", "middle")
            .set("font-size", 14),
    );
    let (lx, ly) = (22.0, (y0 + y1) / 2.0);
    doc = doc.add(
        text(y_label, lx, ly)
            .set("text-anchor", "middle")
            .set("font-size", 14)
            .set("transform", format!("rotate(-90 {lx} {ly})")),
    );

    // Series: whiskers, line, markers; a small horizontal offset per planner keeps the
    // whiskers of equal values apart.
    let count = series.len().max(1) as f64;
    for (i, s) in series.iter().enumerate() {
        let colour = planner_colour(&s.planner);
        let dx = (i as f64 - (count - 1.0) / 2.0) * 5.0;
        let mut g = Group::new();
        for p in &s.points {
            let x = px(p.n as f64) + dx;
            let (ya, yb) = (py(p.lo), py(p.hi));
            let bar = Group::new()
                .set("stroke", colour)
                .set("stroke-width", 1.3)
                .set("opacity", 0.55)
                .add(
                    Line::new()
                        .set("x1", x)
                        .set("x2", x)
                        .set("y1", ya)
                        .set("y2", yb),
                )
                .add(
                    Line::new()
                        .set("x1", x - 3.0)
                        .set("x2", x + 3.0)
                        .set("y1", ya)
                        .set("y2", ya),
                )
                .add(
                    Line::new()
                        .set("x1", x - 3.0)
                        .set("x2", x + 3.0)
                        .set("y1", yb)
                        .set("y2", yb),
                );
            g = g.add(bar);
        }
        if s.points.len() > 1 {
            let pts: Vec<String> = s
                .points
                .iter()
                .map(|p| format!("{:.1},{:.1}", px(p.n as f64) + dx, py(p.y)))
                .collect();
            let mut line = Polyline::new()
                .set("points", pts.join(" "))
                .set("fill", "none")
                .set("stroke", colour)
                .set("stroke-width", 2.2)
                .set("stroke-linejoin", "round");
            if let Some(d) = planner_dash(&s.planner) {
                line = line.set("stroke-dasharray", d);
            }
            g = g.add(line);
        }
        for p in &s.points {
            let m = marker(&s.planner, px(p.n as f64) + dx, py(p.y), colour)
                .add(Title::new(p.tip.clone()));
            g = g.add(m);
        }
        doc = doc.add(g);
    }
    if series.iter().all(|s| s.points.is_empty()) {
        doc = doc.add(
            text("no trials ran", (x0 + x1) / 2.0, (y0 + y1) / 2.0)
                .set("text-anchor", "middle")
                .set("fill", "#888")
                .set("font-size", 15),
        );
    }

    // Legend to the right of the plot.
    let lx = x1 + 18.0;
    let mut y = y0 + 10.0;
    let mut legend = Group::new();
    for s in series {
        let colour = planner_colour(&s.planner);
        let faded = s.points.is_empty();
        let mut entry = Group::new().set("opacity", if faded { 0.45 } else { 1.0 });
        let mut sample = Line::new()
            .set("x1", lx)
            .set("x2", lx + 34.0)
            .set("y1", y)
            .set("y2", y)
            .set("stroke", colour)
            .set("stroke-width", 2.2);
        if let Some(d) = planner_dash(&s.planner) {
            sample = sample.set("stroke-dasharray", d);
        }
        entry = entry
            .add(sample)
            .add(marker(&s.planner, lx + 17.0, y, colour))
            .add(text(s.planner.clone(), lx + 40.0, y + 4.5).set("font-size", 14));
        y += 18.0;
        if let Some(note) = &s.note {
            let mut lines = wrap(note, 20);
            if lines.len() > 4 {
                lines.truncate(4);
                lines[3].push('…');
            }
            for line in lines {
                entry = entry.add(
                    text(line, lx + 40.0, y + 2.0)
                        .set("font-size", 11)
                        .set("fill", "#555"),
                );
                y += 14.0;
            }
        }
        legend = legend.add(entry);
        y += 8.0;
    }
    legend = legend.add(
        text(bars, lx, y + 6.0)
            .set("font-size", 11)
            .set("fill", "#555"),
    );
    doc = doc.add(legend);
    doc.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decade_labels_are_plain_numbers_near_one() {
        assert_eq!(decade_label(-3), "0.001");
        assert_eq!(decade_label(0), "1");
        assert_eq!(decade_label(2), "100");
        assert_eq!(decade_label(-4), "0.0001");
        assert_eq!(decade_label(-5), "1e-5");
    }

    #[test]
    fn variants_follow_their_planner_in_their_own_colour() {
        assert_eq!(planner_colour("dmbd"), "#d62728");
        assert_ne!(planner_colour("dmbd (paper)"), planner_colour("dmbd"));
        assert_ne!(planner_colour("dmbd (paper)"), planner_colour("mbd"));
        let mut labels = vec!["cem", "dmbd (paper)", "mbd", "dmbd"];
        labels.sort_by_key(|l| rank(l));
        assert_eq!(labels, ["dmbd", "dmbd (paper)", "mbd", "cem"]);
    }

    #[test]
    fn every_series_but_dmbds_has_its_own_dash_pattern() {
        assert_eq!(planner_dash("dmbd"), None);
        let labels = ["dmbd (paper)", "mbd", "mbd (x)", "cem", "mppi", "d4orm"];
        let dashes: Vec<&str> = labels.iter().map(|l| planner_dash(l).unwrap()).collect();
        for (i, a) in dashes.iter().enumerate() {
            assert!(!dashes[i + 1..].contains(a), "{} shares {a}", labels[i]);
        }
    }

    fn row(planner: &str, n: usize, successes: u64) -> SummaryRow {
        SummaryRow {
            family: "circ_swap".into(),
            world: format!("circ_swap_{n}"),
            n,
            planner: planner.into(),
            overrides: Default::default(),
            trials: 4,
            run: 4,
            skipped: 0,
            errors: 0,
            infeasible: 0,
            successes,
            success_rate: Some(successes as f64 / 4.0),
            ci: crate::bench::stats::wilson(successes, 4, 1.96),
            time_median_s: Some(0.5),
            time_min_s: Some(0.4),
            time_max_s: Some(0.6),
            peak_rss_median_mb: None,
            planner_heap_median_mb: None,
            ess_median: None,
            notes: Vec::new(),
        }
    }

    #[test]
    fn lines_on_top_of_each_other_differ_in_dashes() {
        // every planner at 0 % (and at the same time): one line over the other
        let rows: Vec<SummaryRow> = ["dmbd", "mbd", "cem"]
            .iter()
            .flat_map(|p| [row(p, 2, 0), row(p, 4, 0)])
            .collect();
        let refs: Vec<&SummaryRow> = rows.iter().collect();
        for svg in [success_svg("t", "", &refs), time_svg("t", "", &refs)] {
            let lines: Vec<&str> = svg.split("<polyline").skip(1).collect();
            assert_eq!(lines.len(), 3);
            let dash = |l: &str| {
                l.split("stroke-dasharray=\"")
                    .nth(1)
                    .and_then(|d| d.split('"').next())
                    .map(str::to_string)
            };
            let dashes: Vec<Option<String>> = lines.iter().map(|l| dash(l)).collect();
            assert_eq!(dashes[0], None, "dmbd is solid");
            assert!(dashes[1].is_some() && dashes[2].is_some() && dashes[1] != dashes[2]);
        }
    }

    #[test]
    fn wrap_splits_at_spaces() {
        assert_eq!(wrap("a bb ccc dddd", 6), vec!["a bb", "ccc", "dddd"]);
    }
}
