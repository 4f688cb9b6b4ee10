//! How good a built map is, against the truth.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

/// The scores of one run.
///
/// With visits v = 1..V, true place t(v) and node n(v), and the contingency
/// counts c(n, t):
/// * `ratio` = |nodes| / |true places visited| (the paper's metric; 1.0 is
///   perfect, more means missed loop closures). Only places the walk reached
///   count, so a perfect map scores exactly 1.0 whatever the coverage.
/// * `purity` = Σₙ maxₜ c(n, t) / V: the share of visits on a node whose
///   majority true place is theirs. A ratio near 1.0 with a low purity means
///   different places were merged.
/// * pairwise association, over all pairs of visits: TP = Σ C(c(n,t), 2)
///   (same node, same place), `precision` = TP / Σₙ C(aₙ, 2) (pairs on one
///   node), `recall` = TP / Σₜ C(bₜ, 2) (pairs at one place); 1.0 when the
///   denominator is 0.
/// * `final_error_m`: distance between the last node's position and the
///   last true place, both relative to the start (no rotation fitted).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunMetrics {
    /// Nodes in the map.
    pub nodes: usize,
    /// Distinct true places visited.
    pub true_places: usize,
    /// nodes / true_places.
    pub ratio: f64,
    /// Majority-place share of visits.
    pub purity: f64,
    /// Pairwise association precision.
    pub precision: f64,
    /// Pairwise association recall.
    pub recall: f64,
    /// Final position error, metres.
    pub final_error_m: f64,
}

fn pairs(k: u64) -> u64 {
    k * k.saturating_sub(1) / 2
}

/// Score a run from its visits (true place, node) in order and the final
/// position error. O(V).
pub fn score(visits: &[(usize, u64)], final_error_m: f64) -> RunMetrics {
    let mut c: HashMap<(u64, usize), u64> = HashMap::new();
    let mut a: HashMap<u64, u64> = HashMap::new();
    let mut b: HashMap<usize, u64> = HashMap::new();
    for &(t, n) in visits {
        *c.entry((n, t)).or_default() += 1;
        *a.entry(n).or_default() += 1;
        *b.entry(t).or_default() += 1;
    }
    let mut majority: HashMap<u64, u64> = HashMap::new();
    for (&(n, _), &k) in &c {
        let m = majority.entry(n).or_default();
        *m = (*m).max(k);
    }
    let v = visits.len().max(1) as f64;
    let tp: u64 = c.values().map(|&k| pairs(k)).sum();
    let same_node: u64 = a.values().map(|&k| pairs(k)).sum();
    let same_place: u64 = b.values().map(|&k| pairs(k)).sum();
    let frac = |num: u64, den: u64| if den == 0 { 1.0 } else { num as f64 / den as f64 };
    RunMetrics {
        nodes: a.len(),
        true_places: b.len(),
        ratio: a.len() as f64 / b.len().max(1) as f64,
        purity: majority.values().sum::<u64>() as f64 / v,
        precision: frac(tp, same_node),
        recall: frac(tp, same_place),
        final_error_m,
    }
}

/// Mean and sample standard deviation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MeanStd {
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (n − 1); 0 for one value.
    pub std: f64,
}

impl MeanStd {
    /// Of a list of values.
    pub fn of(values: impl IntoIterator<Item = f64>) -> MeanStd {
        let v: Vec<f64> = values.into_iter().collect();
        if v.is_empty() {
            return MeanStd::default();
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = if v.len() > 1 { v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0) } else { 0.0 };
        MeanStd { mean, std: var.sqrt() }
    }
}

impl std::fmt::Display for MeanStd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:.2}±{:.2}", self.mean, self.std)
    }
}
