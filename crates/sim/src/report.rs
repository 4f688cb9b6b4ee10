//! Table 1 in the paper's layout, beside the paper's figures, and the CSV
//! and JSON outputs.

use std::fmt::Write as _;

use super::experiment::{Cell, Outcome};
use super::world::Difficulty;

/// The paper's Table 1: rows ±1, ±3, ±5, ±7 degrees; columns simple,
/// medium, hard; each (semantic, non-semantic) ratio of nodes created to
/// true places after S = 5N steps.
pub const PAPER_TABLE_1: [(f64, [(f64, f64); 3]); 4] = [
    (1.0, [(1.09, 1.72), (1.07, 1.40), (1.05, 1.21)]),
    (3.0, [(1.29, 2.33), (1.36, 2.40), (1.55, 3.85)]),
    (5.0, [(1.36, 2.79), (1.69, 3.44), (2.52, 4.84)]),
    (7.0, [(1.57, 3.26), (2.87, 4.65), (3.20, 4.89)]),
];

/// The paper's (semantic, non-semantic) figure for a cell, if it has one.
pub fn paper_figure(difficulty: Difficulty, error_deg: f64) -> Option<(f64, f64)> {
    let col = Difficulty::BUILT_IN.iter().position(|&d| d == difficulty)?;
    PAPER_TABLE_1.iter().find(|r| r.0 == error_deg).map(|r| r.1[col])
}

fn difficulties(o: &Outcome, variant: &str) -> Vec<Difficulty> {
    let mut d: Vec<Difficulty> = o.cells.iter().filter(|c| c.variant == variant).map(|c| c.difficulty).collect();
    d.sort();
    d.dedup();
    d
}

/// Table 1 for one variant: per error level and difficulty, ours (mean ±
/// std, semantic / non-semantic) and the paper's; then the same layout for
/// purity, pairwise precision/recall/F1, the adjusted Rand index, split and
/// merge rates and the final position error (see [`crate::RunMetrics`]).
pub fn table(o: &Outcome, variant: &str) -> String {
    let mut s = String::new();
    let ds = difficulties(o, variant);
    let runs = o.cells.iter().find(|c| c.variant == variant).map(|c| c.runs).unwrap_or(0);
    let shape = o.sim.noise.heading;
    let sigma = o.variants.iter().find(|v| v.name == variant).map(|v| format!("{:?}", v.sigma)).unwrap_or_default();
    let _ = writeln!(
        s,
        "Table 1, variant {variant:?} (σ: {sigma}; heading error {shape:?}): nodes created / true places after \
         S = {}·N steps, semantic / non-semantic, mean±std over {runs} runs per cell; [paper]",
        o.sim.steps_per_place
    );
    let w = 32;
    let _ = write!(s, "{:<8}", "error");
    for d in &ds {
        let _ = write!(s, "| {:<w$}", d.name());
    }
    s.push('\n');
    let levels = &o.sim.error_levels_deg;
    for &e in levels {
        let _ = write!(s, "{:<8}", shape.level_label(e));
        for &d in &ds {
            let (Some(a), Some(b)) = (o.cell(variant, d, e, true), o.cell(variant, d, e, false)) else {
                let _ = write!(s, "| {:<w$}", "-");
                continue;
            };
            let paper = paper_figure(d, e).map(|(x, y)| format!(" [{x:.2}/{y:.2}]")).unwrap_or_default();
            let _ = write!(s, "| {:<w$}", format!("{} / {}{paper}", a.ratio, b.ratio));
        }
        s.push('\n');
    }
    let sub = |s: &mut String, title: &str, f: &dyn Fn(&Cell) -> String| {
        let _ = writeln!(s, "{title}, semantic / non-semantic:");
        for &e in levels {
            let _ = write!(s, "{:<8}", shape.level_label(e));
            for &d in &ds {
                match (o.cell(variant, d, e, true), o.cell(variant, d, e, false)) {
                    (Some(a), Some(b)) => {
                        let _ = write!(s, "| {:<w$}", format!("{} / {}", f(a), f(b)));
                    }
                    _ => {
                        let _ = write!(s, "| {:<w$}", "-");
                    }
                }
            }
            s.push('\n');
        }
    };
    sub(&mut s, "Purity", &|c| format!("{}", c.purity));
    sub(&mut s, "Pairwise precision, recall, F1", &|c| {
        format!("{:.2},{:.2},{:.2}", c.precision.mean, c.recall.mean, c.f1.mean)
    });
    sub(&mut s, "Adjusted Rand index", &|c| format!("{}", c.ari));
    sub(&mut s, "Split rate (nodes per true place), merge rate (true places per node)", &|c| {
        format!("{:.2},{:.2}", c.split_rate.mean, c.merge_rate.mean)
    });
    sub(&mut s, "Final position error, m", &|c| format!("{:.0}", c.final_error_m.mean));
    if let Some(against) = o.reference.as_deref().filter(|&r| r != variant) {
        type Pick = fn(&crate::VsReference) -> &crate::PairedDiff;
        let picks: [(&str, Pick); 3] = [("F1", |p| &p.f1), ("purity", |p| &p.purity), ("ratio", |p| &p.ratio)];
        for (name, pick) in picks {
            let title = format!(
                "Δ {name} against {against:?}, paired by walk (mean ± 95 % half-width; * the interval excludes 0)"
            );
            sub(&mut s, &title, &|c| {
                c.vs_reference.as_ref().map(|p| diff_short(pick(p))).unwrap_or_else(|| "-".into())
            });
        }
    }
    s
}

/// The variants side by side: ratio, purity and F1 per cell, then each
/// variant against the reference ([`paired_comparison`]).
pub fn comparison(o: &Outcome) -> String {
    let mut s = String::new();
    let shape = o.sim.noise.heading;
    let _ = writeln!(s, "Comparison: semantic ratio (purity) F1 / non-semantic ratio (purity) F1, per cell");
    let _ = write!(s, "{:<16}{:<8}", "variant", "error");
    let ds = o.variants.first().map(|v| difficulties(o, &v.name)).unwrap_or_default();
    for d in &ds {
        let _ = write!(s, "| {:<40}", d.name());
    }
    s.push('\n');
    for v in &o.variants {
        for &e in &o.sim.error_levels_deg {
            let _ = write!(s, "{:<16}{:<8}", v.name, shape.level_label(e));
            for &d in &ds {
                match (o.cell(&v.name, d, e, true), o.cell(&v.name, d, e, false)) {
                    (Some(a), Some(b)) => {
                        let _ = write!(
                            s,
                            "| {:<40}",
                            format!(
                                "{:.2} ({:.3}) {:.3} / {:.2} ({:.3}) {:.3}",
                                a.ratio.mean, a.purity.mean, a.f1.mean, b.ratio.mean, b.purity.mean, b.f1.mean
                            )
                        );
                    }
                    _ => {
                        let _ = write!(s, "| {:<40}", "-");
                    }
                }
            }
            s.push('\n');
        }
    }
    s.push_str(&paired_comparison(o));
    s
}

/// `+0.012±0.008*`: a paired difference and its 95 % half-width, starred
/// when the interval excludes 0.
fn diff_short(d: &crate::PairedDiff) -> String {
    match d.half_width_95 {
        Some(h) => format!("{:+.3}±{h:.3}{}", d.mean, if d.sign() != 0 { "*" } else { " " }),
        None => format!("{:+.3}", d.mean),
    }
}

/// Each variant against the reference, run by run on the same walks: the
/// mean difference in F1 and in purity with its 95 % interval, per cell and
/// mode; `*` marks an interval that excludes 0. Empty with one variant.
pub fn paired_comparison(o: &Outcome) -> String {
    let mut s = String::new();
    let Some(reference) = &o.reference else { return s };
    let others: Vec<_> = o.variants.iter().filter(|v| &v.name != reference).collect();
    if others.is_empty() {
        return s;
    }
    let shape = o.sim.noise.heading;
    let _ = writeln!(
        s,
        "Against {reference:?}, paired by walk: Δ F1, Δ purity (mean ± 95 % half-width; * the interval excludes 0)"
    );
    let ds = difficulties(o, reference);
    let _ = write!(s, "{:<16}{:<8}{:<14}", "variant", "error", "mode");
    for d in &ds {
        let _ = write!(s, "| {:<31}", d.name());
    }
    s.push('\n');
    for v in others {
        for &e in &o.sim.error_levels_deg {
            for semantic in [true, false] {
                let mode = if semantic { "semantic" } else { "non-semantic" };
                let _ = write!(s, "{:<16}{:<8}{mode:<14}", v.name, shape.level_label(e));
                for &d in &ds {
                    match o.cell(&v.name, d, e, semantic).and_then(|c| c.vs_reference.as_ref()) {
                        Some(p) => {
                            let _ = write!(s, "| {:<31}", format!("{} {}", diff_short(&p.f1), diff_short(&p.purity)));
                        }
                        None => {
                            let _ = write!(s, "| {:<31}", "-");
                        }
                    }
                }
                s.push('\n');
            }
        }
    }
    s
}

/// Checks of the paper's qualitative shape for a variant: semantic below
/// non-semantic in every cell, the ratio non-decreasing in the error, and
/// hard ≥ simple at the largest error. One line per failed check; empty
/// when all hold.
pub fn shape_checks(o: &Outcome, variant: &str) -> Vec<String> {
    let mut bad = Vec::new();
    let ds = difficulties(o, variant);
    let levels = &o.sim.error_levels_deg;
    for &d in &ds {
        for &e in levels {
            if let (Some(a), Some(b)) = (o.cell(variant, d, e, true), o.cell(variant, d, e, false))
                && a.ratio.mean >= b.ratio.mean
            {
                bad.push(format!(
                    "{d} {e}°: semantic {:.2} is not below non-semantic {:.2}",
                    a.ratio.mean, b.ratio.mean
                ));
            }
        }
        for semantic in [true, false] {
            for pair in levels.windows(2) {
                if let (Some(a), Some(b)) =
                    (o.cell(variant, d, pair[0], semantic), o.cell(variant, d, pair[1], semantic))
                    && b.ratio.mean < a.ratio.mean
                {
                    bad.push(format!(
                        "{d} {} : ratio falls from {:.2} at {}° to {:.2} at {}°",
                        if semantic { "semantic" } else { "non-semantic" },
                        a.ratio.mean,
                        pair[0],
                        b.ratio.mean,
                        pair[1]
                    ));
                }
            }
        }
    }
    if let Some(&e) = levels.last() {
        for semantic in [true, false] {
            if let (Some(a), Some(b)) =
                (o.cell(variant, Difficulty::Simple, e, semantic), o.cell(variant, Difficulty::Hard, e, semantic))
                && b.ratio.mean < a.ratio.mean
            {
                bad.push(format!(
                    "{e}° {}: hard {:.2} below simple {:.2}",
                    if semantic { "semantic" } else { "non-semantic" },
                    b.ratio.mean,
                    a.ratio.mean
                ));
            }
        }
    }
    bad
}

/// One CSV line per run.
pub fn runs_csv(o: &Outcome) -> String {
    let mut s = String::from(
        "variant,world,difficulty,error_deg,run,mode,steps,nodes,true_places,ratio,purity,precision,recall,f1,ari,\
         split_rate,merge_rate,final_error_m\n",
    );
    for r in &o.runs {
        let m = &r.metrics;
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.3}",
            r.variant,
            r.world,
            r.difficulty,
            r.error_deg,
            r.run,
            if r.semantic { "semantic" } else { "non_semantic" },
            r.steps,
            m.nodes,
            m.true_places,
            m.ratio,
            m.purity,
            m.precision,
            m.recall,
            m.f1,
            m.ari,
            m.split_rate,
            m.merge_rate,
            m.final_error_m
        );
    }
    s
}

/// One CSV line per cell, with the paper's figure where it has one, and
/// the paired differences against the reference variant: for each of
/// ratio, purity, f1, ari, split_rate and merge_rate, `d_<m>` (mean of
/// this − reference) and `d_<m>_lo`, `d_<m>_hi` (its 95 % interval); empty
/// for the reference itself.
pub fn cells_csv(o: &Outcome) -> String {
    let mut s = String::from(
        "variant,difficulty,error_deg,mode,runs,ratio_mean,ratio_std,paper_ratio,purity_mean,purity_std,\
         precision_mean,recall_mean,f1_mean,f1_std,ari_mean,ari_std,split_rate_mean,merge_rate_mean,\
         final_error_m_mean,reference",
    );
    for m in crate::VsReference::METRICS {
        let _ = write!(s, ",d_{m},d_{m}_lo,d_{m}_hi");
    }
    s.push('\n');
    for c in &o.cells {
        let paper = paper_figure(c.difficulty, c.error_deg)
            .map(|(a, b)| format!("{}", if c.semantic { a } else { b }))
            .unwrap_or_default();
        let _ = write!(
            s,
            "{},{},{},{},{},{:.4},{:.4},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.2},{}",
            c.variant,
            c.difficulty,
            c.error_deg,
            if c.semantic { "semantic" } else { "non_semantic" },
            c.runs,
            c.ratio.mean,
            c.ratio.std,
            paper,
            c.purity.mean,
            c.purity.std,
            c.precision.mean,
            c.recall.mean,
            c.f1.mean,
            c.f1.std,
            c.ari.mean,
            c.ari.std,
            c.split_rate.mean,
            c.merge_rate.mean,
            c.final_error_m.mean,
            c.vs_reference.as_ref().map(|p| p.against.as_str()).unwrap_or("")
        );
        match &c.vs_reference {
            Some(p) => {
                for d in p.diffs() {
                    let (lo, hi) =
                        d.interval().map(|(l, h)| (format!("{l:.4}"), format!("{h:.4}"))).unwrap_or_default();
                    let _ = write!(s, ",{:.4},{lo},{hi}", d.mean);
                }
            }
            None => s.push_str(&",,,".repeat(6)),
        }
        s.push('\n');
    }
    s
}
