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
/// purity, and pairwise precision/recall.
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
    let sub = |s: &mut String, title: &str, f: fn(&Cell) -> String| {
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
    sub(&mut s, "Purity", |c| format!("{}", c.purity));
    sub(&mut s, "Pairwise precision, recall", |c| format!("{:.2},{:.2}", c.precision.mean, c.recall.mean));
    sub(&mut s, "Final position error, m", |c| format!("{:.0}", c.final_error_m.mean));
    s
}

/// The variants side by side: semantic ratio and purity per cell.
pub fn comparison(o: &Outcome) -> String {
    let mut s = String::new();
    let shape = o.sim.noise.heading;
    let _ = writeln!(s, "Comparison: semantic ratio (purity) / non-semantic ratio (purity), per cell");
    let _ = write!(s, "{:<16}{:<8}", "variant", "error");
    let ds = o.variants.first().map(|v| difficulties(o, &v.name)).unwrap_or_default();
    for d in &ds {
        let _ = write!(s, "| {:<26}", d.name());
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
                            "| {:<26}",
                            format!(
                                "{:.2} ({:.3}) / {:.2} ({:.3})",
                                a.ratio.mean, a.purity.mean, b.ratio.mean, b.purity.mean
                            )
                        );
                    }
                    _ => {
                        let _ = write!(s, "| {:<26}", "-");
                    }
                }
            }
            s.push('\n');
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
        "variant,world,difficulty,error_deg,run,mode,steps,nodes,true_places,ratio,purity,precision,recall,final_error_m\n",
    );
    for r in &o.runs {
        let m = &r.metrics;
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{:.6},{:.6},{:.6},{:.6},{:.3}",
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
            m.final_error_m
        );
    }
    s
}

/// One CSV line per cell, with the paper's figure where it has one.
pub fn cells_csv(o: &Outcome) -> String {
    let mut s = String::from(
        "variant,difficulty,error_deg,mode,runs,ratio_mean,ratio_std,paper_ratio,purity_mean,purity_std,\
         precision_mean,recall_mean,final_error_m_mean\n",
    );
    for c in &o.cells {
        let paper = paper_figure(c.difficulty, c.error_deg)
            .map(|(a, b)| format!("{}", if c.semantic { a } else { b }))
            .unwrap_or_default();
        let _ = writeln!(
            s,
            "{},{},{},{},{},{:.4},{:.4},{},{:.4},{:.4},{:.4},{:.4},{:.2}",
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
            c.final_error_m.mean
        );
    }
    s
}
