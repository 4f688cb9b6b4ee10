//! SVG figures with plotters' SVG backend. It writes text as SVG `<text>`
//! and lays it out with plotters' built-in estimate, so no system font
//! library is needed.

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::experiment::Outcome;
use super::report::paper_figure;
use super::world::{Difficulty, World};

/// A figure could not be drawn or written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// Drawing or writing failed.
    #[error("plot {path}: {message}")]
    Draw {
        /// The file.
        path: String,
        /// Why.
        message: String,
    },
}

fn err(path: &Path) -> impl Fn(String) -> PlotError + use<> {
    let path = path.display().to_string();
    move |message| PlotError::Draw { path: path.clone(), message }
}

macro_rules! tri {
    ($e:expr, $f:expr) => {
        $e.map_err(|e| $f(e.to_string()))?
    };
}

fn bounds(points: impl Iterator<Item = [f64; 2]>) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in points {
        x0 = x0.min(p[0]);
        x1 = x1.max(p[0]);
        y0 = y0.min(p[1]);
        y1 = y1.max(p[1]);
    }
    if x0 > x1 {
        return (-1.0..1.0, -1.0..1.0);
    }
    let pad = 0.05 * (x1 - x0).max(y1 - y0).max(1.0);
    (x0 - pad..x1 + pad, y0 - pad..y1 + pad)
}

/// For each difficulty, `maps-<difficulty>.svg`: its first world's true
/// places and streets (relative to the start) beside the semantic and
/// non-semantic maps of run 0 of the first variant at `error_deg`.
pub fn plot_maps(o: &Outcome, worlds: &[World], error_deg: f64, dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    let mut written = Vec::new();
    let Some(variant) = o.variants.first() else { return Ok(written) };
    let mut kinds: Vec<Difficulty> = worlds.iter().map(|w| w.difficulty).collect();
    kinds.dedup();
    for d in kinds {
        let Some(world) = worlds.iter().find(|w| w.difficulty == d) else { continue };
        let path = dir.join(format!("maps-{d}.svg"));
        let e = err(&path);
        let start = &world.places[0];
        let truth: Vec<[f64; 2]> = world.places.iter().map(|p| [p.x_m - start.x_m, p.y_m - start.y_m]).collect();
        let snap = |semantic: bool| {
            o.snapshots
                .iter()
                .find(|s| {
                    s.variant == variant.name
                        && s.world == world.name
                        && s.error_deg == error_deg
                        && s.semantic == semantic
                })
                .map(|s| s.nodes.clone())
                .unwrap_or_default()
        };
        let panels = [
            ("true places and streets".to_string(), truth.clone(), true),
            {
                let n = snap(true);
                (format!("semantic map: {} nodes", n.len()), n, false)
            },
            {
                let n = snap(false);
                (format!("non-semantic map: {} nodes", n.len()), n, false)
            },
        ];
        let (xr, yr) = bounds(panels.iter().flat_map(|p| p.1.iter().copied()));
        let root = SVGBackend::new(&path, (1500, 520)).into_drawing_area();
        tri!(root.fill(&WHITE), e);
        let root = tri!(
            root.titled(
                &format!(
                    "{} ({} true places), variant {}, heading error {}",
                    world.name,
                    world.places.len(),
                    variant.name,
                    o.sim.noise.heading.level_label(error_deg)
                ),
                ("sans-serif", 20)
            ),
            e
        );
        for (area, (title, pts, is_truth)) in root.split_evenly((1, 3)).iter().zip(&panels) {
            let mut chart = tri!(
                ChartBuilder::on(area)
                    .caption(title, ("sans-serif", 16))
                    .margin(10)
                    .x_label_area_size(30)
                    .y_label_area_size(45)
                    .build_cartesian_2d(xr.clone(), yr.clone()),
                e
            );
            tri!(chart.configure_mesh().x_desc("x, m").y_desc("y, m").draw(), e);
            if *is_truth {
                tri!(
                    chart.draw_series(world.streets.iter().map(|&[a, b]| {
                        let (p, q) = (truth[a], truth[b]);
                        PathElement::new(vec![(p[0], p[1]), (q[0], p[1]), (q[0], q[1])], BLACK.mix(0.25))
                    })),
                    e
                );
            }
            let color = if *is_truth { BLACK } else { RED };
            tri!(chart.draw_series(pts.iter().map(|p| Circle::new((p[0], p[1]), 4, color.filled()))), e);
        }
        tri!(root.present(), e);
        written.push(path.clone());
    }
    Ok(written)
}

/// `ratio-vs-error.svg`: per difficulty, the first variant's semantic and
/// non-semantic ratio (mean, with ±std whiskers) against the error level,
/// beside the paper's figures.
pub fn plot_ratio(o: &Outcome, dir: &Path) -> Result<PathBuf, PlotError> {
    let path = dir.join("ratio-vs-error.svg");
    let e = err(&path);
    let Some(variant) = o.variants.first() else { return Ok(path) };
    let levels = &o.sim.error_levels_deg;
    let mut kinds: Vec<Difficulty> = o.cells.iter().map(|c| c.difficulty).collect();
    kinds.sort();
    kinds.dedup();
    let ymax = o.cells.iter().map(|c| c.ratio.mean + c.ratio.std).fold(5.0f64, f64::max) * 1.05;
    let xmax = levels.iter().copied().fold(1.0f64, f64::max) + 1.0;
    let root = SVGBackend::new(&path, (1500, 500)).into_drawing_area();
    tri!(root.fill(&WHITE), e);
    let root = tri!(
        root.titled(
            &format!(
                "nodes created / true places vs heading error ({:?}), variant {}",
                o.sim.noise.heading, variant.name
            ),
            ("sans-serif", 20)
        ),
        e
    );
    for (area, &d) in root.split_evenly((1, kinds.len().max(1))).iter().zip(&kinds) {
        let mut chart = tri!(
            ChartBuilder::on(area)
                .caption(d.name(), ("sans-serif", 18))
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(40)
                .build_cartesian_2d(0.0..xmax, 0.0..ymax),
            e
        );
        tri!(chart.configure_mesh().x_desc("error e, degrees").y_desc("ratio").draw(), e);
        let series = [(true, BLUE, "semantic (ours)"), (false, RED, "non-semantic (ours)")];
        for (semantic, color, label) in series {
            let pts: Vec<(f64, f64, f64)> = levels
                .iter()
                .filter_map(|&x| o.cell(&variant.name, d, x, semantic).map(|c| (x, c.ratio.mean, c.ratio.std)))
                .collect();
            tri!(
                chart
                    .draw_series(LineSeries::new(pts.iter().map(|p| (p.0, p.1)), color.stroke_width(2)))
                    .map(|s| s.label(label).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color))),
                e
            );
            tri!(
                chart.draw_series(
                    pts.iter().map(|p| PathElement::new(vec![(p.0, p.1 - p.2), (p.0, p.1 + p.2)], color.mix(0.6)))
                ),
                e
            );
            let paper: Vec<(f64, f64)> = levels
                .iter()
                .filter_map(|&x| paper_figure(d, x).map(|f| (x, if semantic { f.0 } else { f.1 })))
                .collect();
            if !paper.is_empty() {
                let label = if semantic { "semantic (paper)" } else { "non-semantic (paper)" };
                tri!(
                    chart.draw_series(paper.iter().map(|&p| TriangleMarker::new(p, 6, color.mix(0.5).filled()))).map(
                        |s| s.label(label).legend(move |(x, y)| TriangleMarker::new(
                            (x + 10, y),
                            5,
                            color.mix(0.5).filled()
                        ))
                    ),
                    e
                );
            }
        }
        tri!(
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperLeft)
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw(),
            e
        );
    }
    tri!(root.present(), e);
    drop(root);
    Ok(path.clone())
}
