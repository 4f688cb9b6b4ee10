//! How good a built map is, against the truth.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, StudentsT};

/// The scores of one run.
///
/// With visits v = 1..V, true place t(v) and node n(v), the contingency
/// counts c(n, t), node sizes aₙ = Σₜ c(n, t) and place sizes bₜ = Σₙ c(n, t):
/// * `ratio` = |nodes| / |true places visited| (the paper's metric; 1.0 is
///   perfect, more means missed loop closures). Only places the walk reached
///   count, so a perfect map scores exactly 1.0 whatever the coverage. It
///   can be gamed: a mapper that merges everything scores 1/|places|.
/// * `purity` = Σₙ maxₜ c(n, t) / V: the share of visits on a node whose
///   majority true place is theirs. A ratio near 1.0 with a low purity means
///   different places were merged.
/// * pairwise association, over all pairs of visits: TP = Σ C(c(n,t), 2)
///   (same node, same place), `precision` = TP / Σₙ C(aₙ, 2) (pairs on one
///   node), `recall` = TP / Σₜ C(bₜ, 2) (pairs at one place); 1.0 when the
///   denominator is 0. `f1` = 2·P·R / (P + R), 0 when both are 0: merging
///   everything gives recall 1 and a precision near 1/|places|; never
///   recognising a place gives recall 0. Neither can score well.
/// * `ari`, the adjusted Rand index (Hubert and Arabie 1985): the pair
///   agreement corrected for chance, (TP − E) / (½(A + B) − E) with
///   A = Σₙ C(aₙ, 2), B = Σₜ C(bₜ, 2) and E = A·B / C(V, 2); 1 for the
///   true partition, about 0 for a random one; 1 when the denominator is 0
///   (both partitions all singletons, or both one block: they agree).
/// * `split_rate` = Σₜ |{n : c(n, t) > 0}| / |places|: nodes per true place
///   (1.0 perfect; more means a place was mapped more than once).
/// * `merge_rate` = Σₙ |{t : c(n, t) > 0}| / |nodes|: true places per node
///   (1.0 perfect; more means distinct places were merged).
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
    /// Pairwise F1.
    pub f1: f64,
    /// Adjusted Rand index.
    pub ari: f64,
    /// Nodes per true place.
    pub split_rate: f64,
    /// True places per node.
    pub merge_rate: f64,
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
    let (precision, recall) = (frac(tp, same_node), frac(tp, same_place));
    let f1 = if precision + recall > 0.0 { 2.0 * precision * recall / (precision + recall) } else { 0.0 };
    let all = pairs(visits.len() as u64) as f64;
    let (sa, sb) = (same_node as f64, same_place as f64);
    let expected = if all > 0.0 { sa * sb / all } else { 0.0 };
    let span = 0.5 * (sa + sb) - expected;
    // |span| is a difference of sums of integers and their products over an
    // integer: below 1e-9 it is zero up to rounding.
    let ari = if span.abs() < 1e-9 { 1.0 } else { (tp as f64 - expected) / span };
    // Each key of `c` is one (node, place) pair that occurs.
    let occurring = c.len() as f64;
    RunMetrics {
        nodes: a.len(),
        true_places: b.len(),
        ratio: a.len() as f64 / b.len().max(1) as f64,
        purity: majority.values().sum::<u64>() as f64 / v,
        precision,
        recall,
        f1,
        ari,
        split_rate: occurring / b.len().max(1) as f64,
        merge_rate: occurring / a.len().max(1) as f64,
        final_error_m,
    }
}

/// A paired comparison of one metric: the mean of the per-run differences
/// dᵢ = xᵢ − yᵢ (this variant's run minus the reference's run on the same
/// walk, words and noise) and Student's t 95 % interval of that mean,
/// d̄ ± t₀.₉₇₅,ₙ₋₁ · s_d / √n. Pairing removes the walk-to-walk variance the
/// two share, so small real differences show; the interval is `None` for
/// fewer than two pairs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairedDiff {
    /// Pairs compared.
    pub n: usize,
    /// Mean difference d̄.
    pub mean: f64,
    /// Half-width of the 95 % interval, when n ≥ 2.
    pub half_width_95: Option<f64>,
}

impl PairedDiff {
    /// Of the pairs (this, reference).
    pub fn of(pairs: impl IntoIterator<Item = (f64, f64)>) -> PairedDiff {
        let d: Vec<f64> = pairs.into_iter().map(|(x, y)| x - y).collect();
        let MeanStd { mean, std } = MeanStd::of(d.iter().copied());
        let n = d.len();
        let half_width_95 = (n >= 2).then(|| {
            let t = StudentsT::new(0.0, 1.0, (n - 1) as f64).expect("n − 1 ≥ 1 degrees of freedom");
            t.inverse_cdf(0.975) * std / (n as f64).sqrt()
        });
        PairedDiff { n, mean: if n == 0 { 0.0 } else { mean }, half_width_95 }
    }

    /// The interval's ends, when it has one.
    pub fn interval(&self) -> Option<(f64, f64)> {
        self.half_width_95.map(|h| (self.mean - h, self.mean + h))
    }

    /// Whether the interval lies wholly above 0 (+1), below (−1), or
    /// covers it or is absent (0).
    pub fn sign(&self) -> i8 {
        match self.interval() {
            Some((lo, _)) if lo > 0.0 => 1,
            Some((_, hi)) if hi < 0.0 => -1,
            _ => 0,
        }
    }
}

impl std::fmt::Display for PairedDiff {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.interval() {
            Some((lo, hi)) => write!(f, "{:+.3} [{lo:+.3}, {hi:+.3}]", self.mean),
            None => write!(f, "{:+.3}", self.mean),
        }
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
