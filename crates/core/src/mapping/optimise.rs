//! Map optimisation on loop closure: the session's walked steps as a pose
//! graph over the positions of the places it created and one heading
//! offset per step, solved by Gauss–Newton (the chord method: one sparse
//! Cholesky factor, faer, AMD ordering, reused while it lowers the cost),
//! with a χ² test before a closure may move the map.
//!
//! # The model
//!
//! Step k walked from place fₖ to place tₖ and dead reckoning reported the
//! displacement aₖ in the walker's frame (legs integrated, not turned). That
//! frame is rotated against the map's by ψₖ, which drifts as a random walk
//! over the legs walked (the heading error of a compass-free pedestrian
//! dead reckoning accumulates; a recognition does not reset it):
//!
//! - odometry factor: X(tₖ) − X(fₖ) − R(ψₖ)·aₖ ~ N(0, σₖ²·I), with
//!   σₖ² = `sigma0_m`² + (`length_sd`·Lₖ)² for a path of length Lₖ (the
//!   floor is where a place is, the slope the odometry's length error);
//! - heading factor: ψₖ − ψₖ₋₁ ~ N(0, nₖ·`heading_drift_sd_rad`²) over the
//!   nₖ legs of step k, with ψ₀ = 0 (the session starts in the map's frame).
//!
//! A step whose legs report their accuracy (σθ,ₗ, σ_d,ₗ per leg) uses it
//! instead of the priors ([`ReportedVariance`]): the heading factor's
//! variance is Σₗ σθ,ₗ², and the odometry factor's σₖ² = `sigma0_m`² +
//! Σₗ σ_d,ₗ² + ½ Σ_{l ≥ 2} σθ,ₗ² |tₗ|², the last term the heading increments
//! inside the step (which one ψₖ per step cannot follow), tₗ the rest of
//! the step from leg l on, its cross-track variance shared isotropically.
//!
//! The unknowns are ψ₁…ψₘ and the positions of the places a step of the
//! trajectory created; every other place (the first one, which fixes the
//! gauge, and any place of an imported map) stays where it is. The cost is
//! F(θ) = Σ rᵀ W r over all factors; Gauss–Newton solves
//! (Jᵀ W J) δ = −Jᵀ W r, whose matrix has one 5×5 block per odometry factor
//! and one 2×2 per heading factor, so it is sparse: a chain along the
//! steps plus one off-chain entry per revisit.
//!
//! # The test
//!
//! A closure that the map can absorb raises the minimum cost by
//! ΔF = F*(with it) − F(without it), χ²-distributed with 2 degrees of
//! freedom when the model holds (exactly so for the linearised problem,
//! where ΔF = νᵀS⁻¹ν for the closure's innovation ν and its covariance S).
//! A closure with ΔF above [`CLOSURE_CHI2`] (the 99 % quantile) is refused:
//! the map stays as it was and the step's factor is marked `rejected`, so
//! no later optimisation uses it. The step's place is still where the
//! walker is: the test judges the geometry, the posterior judged the place.

use std::collections::BTreeMap;

use faer::Side;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{Argsort, Pair, SparseColMat, SymbolicSparseColMat, Triplet};
use nalgebra::{Point2, Vector2};
use serde::{Deserialize, Serialize};

use super::{EngineParams, PlaceId, TopoMap};

/// The 99 % quantile of χ² with 2 degrees of freedom, −2·ln(0.01): a
/// closure raising the optimised cost by more is refused.
pub const CLOSURE_CHI2: f64 = 9.210_340_371_976_184;

/// A closure whose factor is already within this many σ² of the current
/// map (its whitened squared residual) is kept without optimising: the
/// map would move by a fraction of a σ. It is used by the next closure
/// that does optimise.
const SKIP_BELOW_WHITENED: f64 = 1.0;

/// Gauss–Newton stops when no unknown moves by more than this (metres or
/// radians), when an iteration lowers the cost by less than
/// [`COST_SETTLED`], or after [`MAX_ITERATIONS`].
const CONVERGED: f64 = 1e-4;

/// An iteration that lowers F by less than this (in χ² units, a ten-
/// thousandth of the test's 9.21) ends the optimisation: on a map with
/// inconsistent closures Gauss–Newton converges only linearly along the
/// flat directions, moving places by millimetres for nothing.
const COST_SETTLED: f64 = 1e-3;

/// Iterations at most. The problem is nearly linear (only the rotations
/// are not), so a few suffice from the previous optimum.
const MAX_ITERATIONS: usize = 10;

/// Numeric factorisations of JᵀWJ at most per optimisation: the one at
/// the starting point and one more where a chord iteration first fails to
/// lower the cost. A closure that would need a third is one whose rotations
/// keep moving the linearisation away (a large heading correction); the
/// iterate reached, the lowest cost seen, is taken, so that one closure
/// costs at most one ordering, two factorisations and [`MAX_ITERATIONS`]
/// solves (without the cap, one closure of the 5,000-step bench walk took
/// four factorisations and 1.6 times as long as the next slowest).
const MAX_FACTORISATIONS: usize = 2;

/// A place moves (its position is rewritten and reported) only when the
/// optimum puts it at least this far from where it is, metres.
pub const MOVE_AT_LEAST_M: f64 = 1e-3;

/// One walked step as the optimiser keeps it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WalkedStep {
    /// The place the step started at.
    pub from: PlaceId,
    /// The place it ended at.
    pub to: PlaceId,
    /// aₖ, the displacement dead reckoning reported, in the walker's frame
    /// (not turned by any heading estimate), metres.
    pub displacement_in_walker: Vector2<f64>,
    /// Lₖ, the distance walked, metres.
    pub path_length_m: f64,
    /// nₖ, the heading random walk's increments in this step (its legs; 1
    /// for an integrated displacement).
    pub legs: u32,
    /// ψₖ, the current estimate of the rotation from the walker's frame to
    /// the map's during this step, radians, not wrapped (consecutive steps
    /// differ by the drift, never by 2π).
    pub heading_offset_rad: f64,
    /// Whether the step created `to` (then `to` is an unknown of the
    /// optimisation: it moves with the map).
    pub created: bool,
    /// Whether the step closed a loop the χ² test refused: its odometry
    /// factor is left out of every optimisation.
    pub rejected: bool,
    /// The variances the step's reported accuracy gives its factors; None
    /// when it reported none (the priors of [`EngineParams`] apply).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reported: Option<ReportedVariance>,
}

/// The variances of one step's factors from its legs' reported accuracy.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReportedVariance {
    /// Added to `sigma0_m`² in the odometry factor, m²: Σₗ σ_d,ₗ² +
    /// ½ Σ_{l ≥ 2} σθ,ₗ² |tₗ|².
    pub odometry_m2: f64,
    /// The heading factor's variance, rad²: Σₗ σθ,ₗ².
    pub heading_rad2: f64,
}

/// The smallest heading-factor variance used, rad² ((1 mrad)²): a walker
/// that reports σθ = 0 claims a perfect compass, and an infinite weight
/// would make the normal equations singular.
const MIN_HEADING_VAR_RAD2: f64 = 1e-6;

impl ReportedVariance {
    /// The variances of a step's odometry; a leg that leaves a number out
    /// takes the prior (`heading_drift_sd_rad`, `length_sd` × length).
    pub fn of(odometry: &super::Odometry, params: &EngineParams) -> ReportedVariance {
        let legs: &[super::Leg] = match odometry {
            super::Odometry::Legs(l) => l,
            super::Odometry::Displacement { .. } => &[],
        };
        let (mut odometry_m2, mut heading_rad2) = (0.0, 0.0);
        // tₗ, the displacement from leg l to the step's end, built backwards.
        let mut tail = Vector2::zeros();
        for (l, leg) in legs.iter().enumerate().rev() {
            tail += Vector2::new(leg.heading_rad.cos(), leg.heading_rad.sin()) * leg.distance_m;
            let sh = leg.heading_sd_rad.unwrap_or(params.heading_drift_sd_rad);
            let sd = leg.distance_sd_m.unwrap_or(params.length_sd * leg.distance_m);
            heading_rad2 += sh * sh;
            odometry_m2 += sd * sd;
            if l > 0 {
                odometry_m2 += 0.5 * sh * sh * tail.norm_squared();
            }
        }
        ReportedVariance { odometry_m2, heading_rad2 }
    }
}

/// What one optimisation concluded.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClosureCheck {
    /// ΔF, the rise of the optimised cost the closure caused (χ², 2 dof).
    pub delta_chi2: f64,
    /// Whether it passed ([`CLOSURE_CHI2`]) and moved the map.
    pub accepted: bool,
}

/// The optimum, to be applied by the engine.
pub(crate) struct Solution {
    /// New positions of the unknown places, by id.
    pub positions: Vec<(PlaceId, Point2<f64>)>,
    /// New ψₖ, one per step of the trajectory.
    pub headings: Vec<f64>,
    /// The closure's test.
    pub check: ClosureCheck,
}

/// Whether the newest step, a closure, is already within
/// [`SKIP_BELOW_WHITENED`] of the map, so no optimisation is due.
pub(crate) fn closure_fits(map: &TopoMap, steps: &[WalkedStep], params: &EngineParams) -> bool {
    let Some(last) = steps.last() else { return true };
    match residual_on_map(map, last, params) {
        Some((r, w)) => w * r.norm_squared() < SKIP_BELOW_WHITENED,
        None => true,
    }
}

fn rotate(psi: f64, a: Vector2<f64>) -> Vector2<f64> {
    let (s, c) = psi.sin_cos();
    Vector2::new(c * a.x - s * a.y, s * a.x + c * a.y)
}

/// σₖ⁻² of a step's odometry factor.
fn odometry_weight(step: &WalkedStep, params: &EngineParams) -> f64 {
    if let Some(r) = step.reported {
        return 1.0 / (params.sigma0_m * params.sigma0_m + r.odometry_m2);
    }
    let along = params.length_sd * step.path_length_m;
    1.0 / (params.sigma0_m * params.sigma0_m + along * along)
}

/// 1/(nₖ σ_h²) of a step's heading factor.
fn heading_weight(step: &WalkedStep, params: &EngineParams) -> f64 {
    if let Some(r) = step.reported {
        return 1.0 / r.heading_rad2.max(MIN_HEADING_VAR_RAD2);
    }
    let q = params.heading_drift_sd_rad;
    1.0 / (f64::from(step.legs.max(1)) * q * q)
}

/// rₖ = X(t) − X(f) − R(ψ)aₖ and its weight, at the heading `psi`, for a
/// step whose ends are at `xf` and `xt`.
fn residual_between(
    xf: Point2<f64>,
    xt: Point2<f64>,
    step: &WalkedStep,
    psi: f64,
    params: &EngineParams,
) -> (Vector2<f64>, f64) {
    let ra = rotate(psi, step.displacement_in_walker);
    (xt - xf - ra, odometry_weight(step, params))
}

/// The newest step's residual against the map as it is (no unknowns);
/// None for a step that stays at one place or names a missing place.
fn residual_on_map(map: &TopoMap, step: &WalkedStep, params: &EngineParams) -> Option<(Vector2<f64>, f64)> {
    if step.from == step.to {
        return None;
    }
    let xf = map.place(step.from)?.position_in_map;
    let xt = map.place(step.to)?.position_in_map;
    Some(residual_between(xf, xt, step, step.heading_offset_rad, params))
}

/// Where one end of a step is during an optimisation: an unknown (the
/// index of its x in the unknowns, y after it) or a fixed place.
#[derive(Clone, Copy, Debug)]
enum End {
    Unknown(usize),
    Fixed(Point2<f64>),
}

impl End {
    fn at(self, x: &[f64]) -> Point2<f64> {
        match self {
            End::Unknown(i) => Point2::new(x[i], x[i + 1]),
            End::Fixed(p) => p,
        }
    }
}

/// The unknowns' layout: 2 per created place (in id order), then one ψ per
/// step; and every step's two ends resolved against it once, so that the
/// cost and the normal equations, evaluated several times per
/// optimisation, look no place up.
struct Layout {
    index: BTreeMap<PlaceId, usize>,
    places: usize,
    /// Step k's (from, to), or None when its odometry factor says nothing
    /// of the geometry: it stays at one place or names a missing place.
    ends: Vec<Option<(End, End)>>,
}

impl Layout {
    fn new(map: &TopoMap, steps: &[WalkedStep]) -> Layout {
        let mut ids: Vec<PlaceId> =
            steps.iter().filter(|s| s.created && map.place(s.to).is_some()).map(|s| s.to).collect();
        ids.sort_unstable();
        ids.dedup();
        let index: BTreeMap<PlaceId, usize> = ids.iter().enumerate().map(|(i, &id)| (id, i)).collect();
        let end = |id: PlaceId| match index.get(&id) {
            Some(&i) => Some(End::Unknown(2 * i)),
            None => map.place(id).map(|p| End::Fixed(p.position_in_map)),
        };
        let ends = steps.iter().map(|s| if s.from == s.to { None } else { Some((end(s.from)?, end(s.to)?)) }).collect();
        Layout { places: index.len(), index, ends }
    }

    fn psi(&self, k: usize) -> usize {
        2 * self.places + k
    }

    fn len(&self, steps: usize) -> usize {
        2 * self.places + steps
    }

    /// Step k's odometry residual and weight at the unknowns `x`.
    fn residual(
        &self,
        x: &[f64],
        k: usize,
        step: &WalkedStep,
        psi: f64,
        params: &EngineParams,
    ) -> Option<(Vector2<f64>, f64)> {
        let (from, to) = self.ends[k]?;
        Some(residual_between(from.at(x), to.at(x), step, psi, params))
    }
}

/// The state as a vector of unknowns: created places' positions, then ψₖ.
fn unknowns(map: &TopoMap, layout: &Layout, steps: &[WalkedStep]) -> Vec<f64> {
    let mut x = vec![0.0; layout.len(steps.len())];
    for (&id, &i) in &layout.index {
        let p = map.place(id).expect("layout holds places of the map").position_in_map;
        x[2 * i] = p.x;
        x[2 * i + 1] = p.y;
    }
    for (k, s) in steps.iter().enumerate() {
        x[layout.psi(k)] = s.heading_offset_rad;
    }
    x
}

/// F(θ): every factor's whitened squared residual, the odometry factor of
/// step `leave_out` (if any) excepted.
fn cost(layout: &Layout, steps: &[WalkedStep], x: &[f64], params: &EngineParams, leave_out: Option<usize>) -> f64 {
    let mut f = 0.0;
    let mut prev_psi = 0.0;
    for (k, s) in steps.iter().enumerate() {
        let psi = x[layout.psi(k)];
        f += heading_weight(s, params) * (psi - prev_psi).powi(2);
        prev_psi = psi;
        if s.rejected || leave_out == Some(k) {
            continue;
        }
        if let Some((r, w)) = layout.residual(x, k, s, psi, params) {
            f += w * r.norm_squared();
        }
    }
    f
}

/// Minimise F over the unknowns from the current map and headings, and test
/// the newest step's closure. None when the system cannot be factored (it
/// is positive definite whenever the trajectory is connected, which the
/// engine's steps always are; a restored state could hold anything).
pub(crate) fn optimise(map: &TopoMap, steps: &[WalkedStep], params: &EngineParams) -> Option<Solution> {
    let layout = Layout::new(map, steps);
    let n = layout.len(steps.len());
    let mut x = unknowns(map, &layout, steps);
    let newest = steps.len().checked_sub(1);
    let before = cost(&layout, steps, &x, params, newest);
    let mut triplets: Vec<Triplet<usize, usize, f64>> = Vec::new();
    let mut g = vec![0.0; n];
    // The chord method: JᵀWJ is factored at the starting point and kept;
    // an iteration re-evaluates only the gradient JᵀWr and solves with that
    // factor. The problem is linear but for the rotations R(ψₖ), which move
    // little from the previous optimum, so this usually converges (linearly,
    // not quadratically) for the price of one factorisation. An iteration
    // that raises the cost is taken back and the matrix re-factored where
    // the iterate is (a Gauss–Newton step), at most [`MAX_FACTORISATIONS`]
    // times; when even that step raises it, the iterate is the optimum to
    // the tolerances.
    let mut factor: Option<Llt<usize, f64>> = None;
    // The sparsity pattern is the same at every iterate (the same factors),
    // so a re-factorisation redoes only the numeric part: the ordering and
    // the symbolic analysis are made once per optimisation. The numbers are
    // those of a fresh factorisation (the same symbolic one), bit for bit.
    let mut symbolic: Option<SymbolicLlt<usize>> = None;
    // Likewise the matrix's own pattern, with the order that sums the
    // triplets into it (a sort of them by column and row): made once,
    // re-filled at each factorisation. `new_from_argsort` is what
    // `try_new_from_triplets` calls after making that order, so the sums
    // are the same bit for bit.
    let mut pattern: Option<(SymbolicSparseColMat<usize>, Argsort<usize>)> = None;
    let mut values: Vec<f64> = Vec::new();
    let mut fresh;
    let mut factorisations = 0;
    // F and JᵀWr at x: made by the pass that assembles JᵀWJ at the first
    // iteration (and at each re-factorisation), and by the pass that
    // evaluates each new iterate, so the next chord iteration has its
    // gradient without another pass.
    let mut cost_now = f64::NAN;
    let mut g_next = vec![0.0; n];
    let mut delta = vec![0.0; n];
    for iteration in 0..MAX_ITERATIONS {
        let llt = match &factor {
            Some(llt) => {
                fresh = false;
                llt
            }
            None => {
                triplets.clear();
                g.iter_mut().for_each(|v| *v = 0.0);
                let f = evaluate(&layout, steps, &x, params, Some(&mut triplets), &mut g);
                // After a rise x is back where it was, up to the rounding
                // of (x + δ) − δ; F stays the one evaluated there first.
                if iteration == 0 {
                    cost_now = f;
                }
                let (structure, order) = match &pattern {
                    Some(p) => p,
                    None => {
                        let pairs: Vec<Pair<usize, usize>> =
                            triplets.iter().map(|t| Pair { row: t.row, col: t.col }).collect();
                        pattern.insert(SymbolicSparseColMat::try_new_from_indices(n, n, &pairs).ok()?)
                    }
                };
                values.clear();
                values.extend(triplets.iter().map(|t| t.val));
                let h = SparseColMat::<usize, f64>::new_from_argsort(structure.clone(), order, &values).ok()?;
                fresh = true;
                factorisations += 1;
                let analysis = match &symbolic {
                    Some(s) => s.clone(),
                    None => symbolic.insert(SymbolicLlt::try_new(h.symbolic(), Side::Lower).ok()?).clone(),
                };
                factor.insert(Llt::try_new_with_symbolic(analysis, h.as_ref(), Side::Lower).ok()?)
            }
        };
        delta.iter_mut().zip(&g).for_each(|(d, gi)| *d = -gi);
        llt.solve_in_place(faer::MatMut::from_column_major_slice_mut(&mut delta, n, 1));
        let mut largest: f64 = 0.0;
        for (v, &d) in x.iter_mut().zip(&delta) {
            if !d.is_finite() {
                return None;
            }
            *v += d;
            largest = largest.max(d.abs());
        }
        g_next.iter_mut().for_each(|v| *v = 0.0);
        let cost_next = evaluate(&layout, steps, &x, params, None, &mut g_next);
        // NaN counts as a rise.
        if cost_next.is_nan() || cost_next > cost_now {
            for (v, &d) in x.iter_mut().zip(&delta) {
                *v -= d;
            }
            if fresh || factorisations == MAX_FACTORISATIONS {
                break;
            }
            factor = None;
            continue;
        }
        std::mem::swap(&mut g, &mut g_next);
        let settled = cost_now - cost_next < COST_SETTLED;
        cost_now = cost_next;
        if largest < CONVERGED || settled {
            break;
        }
    }
    let after = cost_now;
    if !after.is_finite() {
        return None;
    }
    let delta_chi2 = after - before;
    let positions = layout.index.iter().map(|(&id, &i)| (id, Point2::new(x[2 * i], x[2 * i + 1]))).collect();
    let headings = (0..steps.len()).map(|k| x[layout.psi(k)]).collect();
    Some(Solution { positions, headings, check: ClosureCheck { delta_chi2, accepted: delta_chi2 <= CLOSURE_CHI2 } })
}

/// F(θ) at `x` (as [`cost`] with nothing left out), accumulating JᵀWr
/// into `g` and, when `triplets` is given, the lower triangle of JᵀWJ (as
/// triplets; faer sums duplicates). One pass over the factors, so that
/// each R(ψₖ)aₖ is computed once for the cost, the residual and its
/// Jacobian; every sum is taken in [`cost`]'s order, so F is the same bits.
fn evaluate(
    layout: &Layout,
    steps: &[WalkedStep],
    x: &[f64],
    params: &EngineParams,
    mut triplets: Option<&mut Vec<Triplet<usize, usize, f64>>>,
    g: &mut [f64],
) -> f64 {
    // One factor's Jacobian as (unknown, column of J) pairs.
    let mut add = |cols: &[(usize, Vector2<f64>)], r: Vector2<f64>, w: f64| {
        for (a, &(ia, ca)) in cols.iter().enumerate() {
            g[ia] += w * ca.dot(&r);
            let Some(triplets) = triplets.as_deref_mut() else { continue };
            for &(ib, cb) in &cols[..=a] {
                let (row, col) = if ia >= ib { (ia, ib) } else { (ib, ia) };
                triplets.push(Triplet::new(row, col, w * ca.dot(&cb)));
            }
        }
    };
    let mut f = 0.0;
    let mut prev: Option<usize> = None;
    for (k, s) in steps.iter().enumerate() {
        let ik = layout.psi(k);
        let psi = x[ik];
        // Heading factor r = ψₖ − ψₖ₋₁ (ψ₀ = 0 fixed), as a 1-D residual
        // in the first component.
        let w = heading_weight(s, params);
        let e1 = Vector2::new(1.0, 0.0);
        match prev {
            Some(ip) => {
                let d = psi - x[ip];
                f += w * d.powi(2);
                add(&[(ik, e1), (ip, -e1)], Vector2::new(d, 0.0), w);
            }
            None => {
                f += w * psi.powi(2);
                add(&[(ik, e1)], Vector2::new(psi, 0.0), w);
            }
        }
        prev = Some(ik);
        if s.rejected {
            continue;
        }
        let Some((from, to)) = layout.ends[k] else { continue };
        // r = X(t) − X(f) − R(ψ)a: ∂r/∂X(t) = I, ∂r/∂X(f) = −I,
        // ∂r/∂ψ = −R′(ψ)a = ((Ra)_y, −(Ra)_x).
        let ra = rotate(psi, s.displacement_in_walker);
        let r = to.at(x) - from.at(x) - ra;
        let w = odometry_weight(s, params);
        f += w * r.norm_squared();
        let mut cols = [(0, Vector2::zeros()); 5];
        let mut used = 0;
        for (end, sign) in [(to, 1.0), (from, -1.0)] {
            if let End::Unknown(i) = end {
                cols[used] = (i, Vector2::new(sign, 0.0));
                cols[used + 1] = (i + 1, Vector2::new(0.0, sign));
                used += 2;
            }
        }
        cols[used] = (ik, Vector2::new(ra.y, -ra.x));
        add(&cols[..=used], r, w);
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(from: u64, to: u64, a: (f64, f64), created: bool) -> WalkedStep {
        let d = Vector2::new(a.0, a.1);
        WalkedStep {
            from: PlaceId(from),
            to: PlaceId(to),
            displacement_in_walker: d,
            path_length_m: d.norm(),
            legs: 1,
            heading_offset_rad: 0.0,
            created,
            rejected: false,
            reported: None,
        }
    }

    /// The factors of a reported step by hand: legs of 30 m east and 40 m
    /// north with σθ 0.1 and 0.2 rad, σ_d 1 and 2 m: heading variance
    /// 0.01 + 0.04; odometry 1 + 4 + ½·0.04·40² (the second leg's increment
    /// turns only the 40 m after it). A leg without numbers takes the prior.
    #[test]
    fn reported_variances_by_hand() {
        let p = EngineParams::default();
        let legs = vec![
            super::super::Leg::new(0.0, 30.0).with_sd(0.1, 1.0),
            super::super::Leg::new(std::f64::consts::FRAC_PI_2, 40.0).with_sd(0.2, 2.0),
        ];
        let r = ReportedVariance::of(&super::super::Odometry::Legs(legs), &p);
        assert!((r.heading_rad2 - 0.05).abs() < 1e-15, "{r:?}");
        assert!((r.odometry_m2 - (5.0 + 0.5 * 0.04 * 1600.0)).abs() < 1e-9, "{r:?}");
        let prior = ReportedVariance::of(&super::super::Odometry::Legs(vec![super::super::Leg::new(0.0, 50.0)]), &p);
        assert!((prior.heading_rad2 - p.heading_drift_sd_rad.powi(2)).abs() < 1e-15);
        assert!((prior.odometry_m2 - (p.length_sd * 50.0).powi(2)).abs() < 1e-12);
    }

    /// A square walked with the heading drifting by 0.1 rad per side, the
    /// places laid down where dead reckoning put them, then the start
    /// recognised: the optimum puts the places back near the true square
    /// (100 m sides), and the closure passes the test.
    #[test]
    fn a_closed_square_is_straightened() {
        let params = EngineParams { sigma0_m: 1.0, length_sd: 0.01, heading_drift_sd_rad: 0.1, ..Default::default() };
        let mut map = TopoMap::new();
        let truth = [(0.0, 0.0), (100.0, 0.0), (100.0, 100.0), (0.0, 100.0)];
        map.add_place(Point2::new(0.0, 0.0));
        let mut steps = Vec::new();
        let mut at = Point2::new(0.0, 0.0);
        for k in 1..=4 {
            let (x0, y0) = truth[k - 1];
            let (x1, y1) = truth[k % 4];
            let drift = 0.1 * k as f64;
            let a = rotate(drift, Vector2::new(x1 - x0, y1 - y0));
            let to = if k < 4 {
                at += a;
                map.add_place(at).0
            } else {
                1
            };
            steps.push(step(k as u64, to, (a.x, a.y), k < 4));
        }
        assert!(!closure_fits(&map, &steps, &params), "the drifted square does not close");
        let s = optimise(&map, &steps, &params).expect("solvable");
        assert!(s.check.accepted, "{:?}", s.check);
        // Which side the drift happened on is not observable (a rotation of
        // the first side and of the whole square look alike), so the check
        // is the sum of the errors: the places the drift had carried
        // furthest come back most (here 59 m in all before, 41 m after).
        let (mut off, mut before) = (0.0, 0.0);
        for (id, p) in &s.positions {
            let (tx, ty) = truth[(id.0 - 1) as usize];
            off += (p - Point2::new(tx, ty)).norm();
            before += (map.place(*id).unwrap().position_in_map - Point2::new(tx, ty)).norm();
        }
        assert!(off < 0.8 * before, "{off} m from the truth in all, {before} m before");
        // The walker's frame drifted anticlockwise, so the rotation back to
        // the map's, ψ, comes out falling.
        assert!(s.headings.windows(2).all(|w| w[1] < w[0]), "{:?}", s.headings);
    }

    /// A closure 200 m from where the map can put it fails the test and
    /// would not be applied.
    #[test]
    fn an_impossible_closure_is_refused() {
        let params = EngineParams { sigma0_m: 1.0, length_sd: 0.01, heading_drift_sd_rad: 0.01, ..Default::default() };
        let mut map = TopoMap::new();
        map.add_place(Point2::new(0.0, 0.0));
        map.add_place(Point2::new(100.0, 0.0));
        map.add_place(Point2::new(200.0, 0.0));
        let steps =
            vec![step(1, 2, (100.0, 0.0), true), step(2, 3, (100.0, 0.0), true), step(3, 1, (100.0, 0.0), false)];
        let s = optimise(&map, &steps, &params).expect("solvable");
        assert!(!s.check.accepted && s.check.delta_chi2 > CLOSURE_CHI2, "{:?}", s.check);
    }

    /// The Gauss–Newton step agrees with a dense solve of the same normal
    /// equations (the triplets' duplicates are summed, the lower triangle
    /// is enough), and the pass that makes them gives F as [`cost`] does,
    /// bit for bit.
    #[test]
    fn the_sparse_solve_matches_a_dense_one() {
        let params = EngineParams { heading_drift_sd_rad: 0.05, length_sd: 0.02, ..Default::default() };
        let mut map = TopoMap::new();
        map.add_place(Point2::new(0.0, 0.0));
        map.add_place(Point2::new(50.0, 3.0));
        map.add_place(Point2::new(52.0, 48.0));
        let steps =
            vec![step(1, 2, (50.0, 0.0), true), step(2, 3, (0.0, 50.0), true), step(3, 1, (-49.0, -50.0), false)];
        let layout = Layout::new(&map, &steps);
        let n = layout.len(steps.len());
        let x = unknowns(&map, &layout, &steps);
        let (mut t, mut g) = (Vec::new(), vec![0.0; n]);
        let f = evaluate(&layout, &steps, &x, &params, Some(&mut t), &mut g);
        assert_eq!(f.to_bits(), cost(&layout, &steps, &x, &params, None).to_bits(), "one pass, the same F");
        let mut dense = nalgebra::DMatrix::<f64>::zeros(n, n);
        for e in &t {
            dense[(e.row, e.col)] += e.val;
            if e.row != e.col {
                dense[(e.col, e.row)] += e.val;
            }
        }
        let want = dense
            .cholesky()
            .expect("positive definite")
            .solve(&nalgebra::DVector::from_iterator(n, g.iter().map(|v| -v)));
        let h = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &t).unwrap();
        let got = h.sp_cholesky(Side::Lower).unwrap().solve(faer::Mat::from_fn(n, 1, |i, _| -g[i]));
        for i in 0..n {
            assert!(
                (got[(i, 0)] - want[i]).abs() < 1e-9 * (1.0 + want[i].abs()),
                "{i}: {} vs {}",
                got[(i, 0)],
                want[i]
            );
        }
    }
}
