//! One localization step: prediction (eq. 1), observation update (eq. 2),
//! and the decision between a known place and a new one.

use std::collections::{BTreeMap, HashMap};

use nalgebra::{Point2, Vector2};
use serde::{Deserialize, Serialize};

use super::{
    Belief, ClosureCheck, DecisionRule, EngineParams, Leg, Odometry, OdometryError, ParamError, Place, PlaceId,
    TopoMap, Transition, WalkedStep, optimise,
};
use crate::semantics::{ClassId, ClassRelations, LikelihoodModel, Relation};

/// A session's whole localization state.
#[derive(Clone, Debug, Default)]
pub struct MapState {
    /// The map built so far.
    pub map: TopoMap,
    /// The belief after the last step.
    pub belief: Belief,
    /// The place the last step ended at.
    pub current: Option<PlaceId>,
    /// Steps taken.
    pub steps: u64,
    /// ψ̂, the estimated rotation, radians in (−π, π], from the walker's
    /// dead-reckoning frame to the map's, by which every step's legs are
    /// turned (see [`EngineParams::heading_gain`]). 0 at the start, and
    /// never changed or used while `heading_gain` is 0 and
    /// `map_optimisation` is off.
    pub heading_offset_rad: f64,
    /// The steps walked since map optimisation was on, in order (see
    /// [`EngineParams::map_optimisation`]); empty while it is off.
    pub trajectory: Vec<WalkedStep>,
}

impl MapState {
    /// An empty map, no belief.
    pub fn new() -> Self {
        MapState { map: TopoMap::new(), ..Default::default() }
    }
}

/// One thing the walker says she sees.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObservedLabel {
    /// The class it resolved to.
    pub class: ClassId,
    /// The words as said.
    pub word: String,
}

/// The input of a step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepInput {
    /// Dead reckoning since the last place.
    pub odometry: Odometry,
    /// What is seen here (at least one).
    pub labels: Vec<ObservedLabel>,
}

/// Why a step was refused. A refused step changes nothing.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    /// Engine parameters are invalid.
    #[error(transparent)]
    Params(#[from] ParamError),
    /// The odometry is unusable.
    #[error(transparent)]
    Odometry(#[from] OdometryError),
    /// No label was given: the method updates only when something is seen.
    #[error("labels is empty: a step needs at least one observed label")]
    NoLabels,
    /// A number the step computed is not finite, or out of the range the map
    /// can hold (a new place beyond [`super::MAX_COORDINATE_M`], a
    /// normaliser that underflowed to 0): the step is refused and changes
    /// nothing.
    #[error("the step is refused: {what} = {} is not usable ({why}); the session is unchanged", super::show_number(*.value))]
    NotFinite {
        /// The quantity.
        what: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        why: &'static str,
    },
    /// A counter of the map would overflow (a class's or word's count or a
    /// place's visits at u32::MAX, the next place id past
    /// [`super::MAX_PLACE_ID`]): the step is refused and changes nothing.
    #[error("the step is refused: {what} is at its maximum {max}; the session is unchanged")]
    CountOverflow {
        /// The counter, e.g. `place 3 visits`.
        what: String,
        /// Its maximum.
        max: u64,
    },
    /// A class id outside the ontology.
    #[error("labels[{index}].class = {class} is not a class of the ontology (it has {class_count})")]
    UnknownClass {
        /// Position in `labels`.
        index: usize,
        /// The id given.
        class: u32,
        /// Number of classes.
        class_count: usize,
    },
}

/// How one observed label scored at a place.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LabelMatch {
    /// The observed class.
    pub observed: ClassId,
    /// The class seen at the place that gave the best likelihood.
    pub matched: Option<ClassId>,
    /// What the observed class is to the matched one.
    pub relation: Relation,
    /// Its likelihood.
    pub likelihood: f64,
}

/// One place's share of the posterior.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Hypothesis {
    /// The place.
    pub place: PlaceId,
    /// P(place | everything so far).
    pub posterior: f64,
    /// The predicted prior P̄(place), from the motion model.
    pub motion_factor: f64,
    /// P(observation | place).
    pub observation_factor: f64,
    /// The match behind the observation factor, per observed label.
    pub matches: Vec<LabelMatch>,
}

/// What a step found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepOutcome {
    /// Where the walker is now.
    pub place: PlaceId,
    /// Its position, metres, map frame.
    pub position_in_map: Point2<f64>,
    /// Whether the place was added by this step.
    pub created: bool,
    /// Whether a known place other than the previous one was recognised.
    pub loop_closed: bool,
    /// Posterior of the "not yet mapped" hypothesis.
    pub new_place_probability: f64,
    /// The most probable existing places, best first (ties by id).
    pub top: Vec<Hypothesis>,
    /// The places the step's map optimisation moved, by id, with their new
    /// positions (map frame, metres); empty when nothing moved.
    pub moved: Vec<(PlaceId, Point2<f64>)>,
    /// The χ² test of the loop this step closed, when it optimised the map.
    pub closure: Option<ClosureCheck>,
}

/// What a step changed, as it was before: enough for storage to replace
/// exactly the stored triples without reading them back.
#[derive(Clone, Debug, PartialEq)]
pub struct StepChanges {
    /// The chosen place before the step (None when the step created it).
    pub place_before: Option<Place>,
    /// The walked transition before the step (None when first walked, or
    /// for the first step).
    pub transition_before: Option<Transition>,
    /// The transition's ends, if a transition was walked.
    pub transition: Option<(PlaceId, PlaceId)>,
    /// The belief before the step.
    pub belief_before: Belief,
    /// The current place before the step.
    pub current_before: Option<PlaceId>,
    /// The step count before the step.
    pub steps_before: u64,
    /// The heading offset estimate before the step.
    pub heading_offset_before: f64,
    /// Whether the step appended to the trajectory.
    pub trajectory_pushed: bool,
    /// Every step's heading offset before an optimisation changed them
    /// (empty when none ran or it was refused).
    pub headings_before: Vec<f64>,
    /// The places an optimisation moved, with their positions before.
    pub positions_before: Vec<(PlaceId, Point2<f64>)>,
}

/// Take back a step that [`localize_recorded`] made (its outcome and
/// changes): afterwards the state is the one the step started from, bit for
/// bit, id counter included. This is how a step whose commit failed changes
/// nothing without copying the whole state before every step.
pub fn undo_step(state: &mut MapState, outcome: &StepOutcome, changes: StepChanges) {
    // Positions first: the places' counts are restored below from copies
    // taken before the optimisation moved them.
    for &(id, at) in &changes.positions_before {
        state.map.move_place(id, at);
    }
    for (step, &h) in state.trajectory.iter_mut().zip(&changes.headings_before) {
        step.heading_offset_rad = h;
    }
    if changes.trajectory_pushed {
        state.trajectory.pop();
    }
    if let Some((from, to)) = changes.transition {
        state.map.restore_transition(from, to, changes.transition_before);
    }
    match changes.place_before {
        Some(place) => state.map.restore_place(place),
        None => {
            // The step created the place: it had the counter's id.
            state.map.remove_place(outcome.place);
            state.map.set_next_id(outcome.place.0);
        }
    }
    state.belief = changes.belief_before;
    state.current = changes.current_before;
    state.steps = changes.steps_before;
    state.heading_offset_rad = changes.heading_offset_before;
}

/// The predicted prior: mass per existing place and for "not yet mapped".
#[derive(Clone, Debug, PartialEq)]
pub struct Prediction {
    /// P̄(i), sorted by id, zero entries omitted.
    pub existing: Vec<(PlaceId, f64)>,
    /// P̄(new).
    pub new_place: f64,
}

/// The shortest |A′| a heading update is made from: below it the angle is
/// mostly position noise.
const HEADING_MIN_DISPLACEMENT_M: f64 = 10.0;

/// An angle wrapped into (−π, π]; unchanged (bit for bit) when already in it.
fn wrap_angle(x: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if x > -PI && x <= PI {
        return x;
    }
    let y = (x + PI).rem_euclid(TAU) - PI;
    if y <= -PI { y + TAU } else { y }
}

/// A′, the step's displacement turned by ψ̂: each leg's heading + ψ̂ (so the
/// legs integrate exactly as the walker's would in the corrected frame), or
/// an integrated displacement rotated by ψ̂.
fn rotated_displacement(odometry: &Odometry, psi: f64) -> Vector2<f64> {
    match odometry {
        Odometry::Legs(_) => Odometry::Legs(turned_legs(odometry, psi)).displacement_in_map(),
        Odometry::Displacement { .. } => {
            let a = odometry.displacement_in_map();
            let (s, c) = psi.sin_cos();
            Vector2::new(c * a.x - s * a.y, s * a.x + c * a.y)
        }
    }
}

/// The legs with their headings turned by ψ̂ (the frame the prediction is
/// made in); empty for a displacement.
fn turned_legs(odometry: &Odometry, psi: f64) -> Vec<super::Leg> {
    match odometry {
        Odometry::Legs(legs) => legs.iter().map(|l| super::Leg { heading_rad: l.heading_rad + psi, ..*l }).collect(),
        Odometry::Displacement { .. } => Vec::new(),
    }
}

/// The motion spread σ of a step whose legs report their accuracy:
///
/// σ² = (σ0 + (s/q)·L·σ̄θ)² + Σₗ σ_d,ₗ²,  σ̄θ² = (1/n) Σₗ σθ,ₗ²
///
/// over the step's n legs of total length L, with s = `sigma_per_m` and
/// q = `heading_drift_sd_rad`. The fixed slope s is read as the spread of
/// a walker whose heading drifts by q per leg: a step's cross-track error
/// grows with its length and with the heading error, and the heading error
/// that matters is the drift between when the map there was drawn and now
/// — several legs of it, the same number for every walker — so it scales
/// with the walker's drift per leg, σ̄θ (the random walk's variance per
/// leg, so that a bias that moves once per step, reported on its first
/// leg, counts as half the rate over a two-leg step). A walker reporting
/// σθ = q on every leg gets the slope s; one reporting q/5 gets s/5. The
/// length errors add in quadrature. A leg that leaves a number out takes
/// the prior (q, `length_sd` × d).
fn reported_spread(legs: &[Leg], params: &EngineParams) -> f64 {
    let q = params.heading_drift_sd_rad;
    let (mut length, mut heading2, mut along2) = (0.0, 0.0, 0.0);
    for l in legs {
        length += l.distance_m;
        heading2 += l.heading_sd_rad.unwrap_or(q).powi(2);
        let sd = l.distance_sd_m.unwrap_or(params.length_sd * l.distance_m);
        along2 += sd * sd;
    }
    let drift = if legs.is_empty() { 0.0 } else { (heading2 / legs.len() as f64).sqrt() };
    let s = params.sigma0_m + params.sigma_per_m / q * length * drift;
    (s * s + along2).sqrt()
}

fn spread(params: &EngineParams, path_length_m: f64) -> f64 {
    params.sigma0_m + params.sigma_per_m * path_length_m
}

/// Eq. 1 with the gate: P̄(i) = Σⱼ P(j) wᵢⱼ / Zⱼ with wᵢⱼ = exp(−dᵢⱼ²/2σ²),
/// dᵢⱼ = |Xᵢ − (Xⱼ + A)|, over the places i within `gate_sigmas`·σ of Xⱼ + A
/// only (an R-tree query), and Zⱼ = Σᵢ wᵢⱼ + w₀ where w₀ = exp(−k²/2)
/// ([`EngineParams::new_place_weight`], k the gate unless
/// `new_place_sigmas` is set) is the "not yet mapped" weight, which gets
/// P(j) w₀ / Zⱼ. Cost O(|belief| · k) for k places per gate.
///
/// The truncation drops, for each origin j, only places with
/// wᵢⱼ < exp(−gate²/2), so at most (N − 1)·exp(−gate²/2) / Zⱼ of that
/// origin's mass moves between hypotheses.
pub fn predict_sparse(
    map: &TopoMap,
    belief: &Belief,
    a: Vector2<f64>,
    path_length_m: f64,
    params: &EngineParams,
) -> Prediction {
    if extended(params) {
        return predict_extended(map, belief, a, path_length_m, params, false);
    }
    let sigma = spread(params, path_length_m);
    let radius = params.gate_sigmas * sigma;
    let w0 = params.new_place_weight();
    predict_with(map, belief, a, sigma, w0, |q| map.places_within(q, radius))
}

/// Eq. 1 without the gate: every place contributes (O(|belief| · N)); the
/// "not yet mapped" weight is the same w₀. The reference for
/// [`predict_sparse`].
pub fn predict_dense(
    map: &TopoMap,
    belief: &Belief,
    a: Vector2<f64>,
    path_length_m: f64,
    params: &EngineParams,
) -> Prediction {
    if extended(params) {
        return predict_extended(map, belief, a, path_length_m, params, true);
    }
    let sigma = spread(params, path_length_m);
    let all: Vec<PlaceId> = map.places().map(|p| p.id).collect();
    predict_with(map, belief, a, sigma, params.new_place_weight(), |_| all.clone())
}

fn predict_with(
    map: &TopoMap,
    belief: &Belief,
    a: Vector2<f64>,
    sigma: f64,
    w0: f64,
    candidates: impl Fn(Point2<f64>) -> Vec<PlaceId>,
) -> Prediction {
    if belief.is_empty() || map.is_empty() {
        return Prediction { existing: Vec::new(), new_place: 1.0 };
    }
    let inv_two_var = 1.0 / (2.0 * sigma * sigma);
    // Sums into each entry happen in belief order (sorted ids), so the result
    // is bit-identical whatever the hash map's iteration order.
    let mut acc: HashMap<PlaceId, f64> = HashMap::new();
    let mut new_place = 0.0;
    let mut weights = Vec::new();
    for &(j, pj) in belief.entries() {
        let Some(origin) = map.place(j) else { continue };
        let q = origin.position_in_map + a;
        weights.clear();
        for i in candidates(q) {
            let d2 = (map.place(i).expect("indexed place exists").position_in_map - q).norm_squared();
            weights.push((i, (-d2 * inv_two_var).exp()));
        }
        let z: f64 = weights.iter().map(|w| w.1).sum::<f64>() + w0;
        for &(i, w) in &weights {
            *acc.entry(i).or_insert(0.0) += pj * w / z;
        }
        new_place += pj * w0 / z;
    }
    let mut existing: Vec<(PlaceId, f64)> = acc.into_iter().filter(|e| e.1 > 0.0).collect();
    existing.sort_unstable_by_key(|e| e.0);
    Prediction { existing, new_place }
}

/// Whether an opt-in motion model (`heading_sd_rad` or `run_sigma_scale`)
/// is on; with both at 0 the isotropic model runs, bit for bit as before.
fn extended(params: &EngineParams) -> bool {
    params.heading_sd_rad > 0.0 || params.run_sigma_scale > 0.0
}

/// The longest run of created places followed back from an origin.
const MAX_RUN_LINKS: usize = 10_000;

/// Σₗ σ(|Dₗ|)² over the run of created places ending at `j` (see
/// [`EngineParams::run_sigma_scale`]): while place k was visited once and
/// the transition (k − 1 → k) was walked, place k was created by the step
/// right after the one that created or recognised k − 1 (ids are handed out
/// in creation order, and any other step ending at k − 1 or k would have
/// added a visit). The run stops at a place visited more than once (a
/// recognised place: a fix) or without that transition.
fn run_variance(map: &TopoMap, j: PlaceId, params: &EngineParams) -> f64 {
    let mut var = 0.0;
    let mut k = j;
    for _ in 0..MAX_RUN_LINKS {
        let Some(place) = map.place(k) else { break };
        if place.visits > 1 || k.0 <= 1 {
            break;
        }
        let prev = PlaceId(k.0 - 1);
        let Some(t) = map.transition(prev, k) else { break };
        var += spread(params, t.displacement_in_map.norm()).powi(2);
        k = prev;
    }
    var
}

/// Eq. 1 with the opt-in motion model: per origin j the spread
/// σⱼ² = σ(L)² + k²·`run_variance`(j), and, with σ_h = `heading_sd_rad`,
/// the polar weight of [`EngineParams::heading_sd_rad`]:
/// m² = (ρ − |A|)²/σⱼ² + (|A|·φ)²/σₜ², σₜ² = σⱼ² + σ_h²|A|², wᵢⱼ = exp(−m²/2)
/// for m ≤ gate. With σ_h = 0 this is the isotropic Gaussian in
/// |Xᵢ − (Xⱼ + A)| with spread σⱼ. The gate's candidates come from the
/// R-tree: within gate·σⱼ of Xⱼ + A when the arc is narrow, else within
/// |A| + gate·σⱼ of Xⱼ (a superset of the arc), then filtered by m. The
/// "not yet mapped" weight is w₀ of [`EngineParams::new_place_weight`], as
/// in the default model.
fn predict_extended(
    map: &TopoMap,
    belief: &Belief,
    a: Vector2<f64>,
    path_length_m: f64,
    params: &EngineParams,
    dense: bool,
) -> Prediction {
    if belief.is_empty() || map.is_empty() {
        return Prediction { existing: Vec::new(), new_place: 1.0 };
    }
    let gate = params.gate_sigmas;
    let w0 = params.new_place_weight();
    let step_var = spread(params, path_length_m).powi(2);
    let a_len = a.norm();
    let k2 = params.run_sigma_scale * params.run_sigma_scale;
    let all: Vec<PlaceId> = if dense { map.places().map(|p| p.id).collect() } else { Vec::new() };
    let mut acc: HashMap<PlaceId, f64> = HashMap::new();
    let mut new_place = 0.0;
    let mut weights = Vec::new();
    for &(j, pj) in belief.entries() {
        let Some(origin) = map.place(j) else { continue };
        let xj = origin.position_in_map;
        let var = if k2 > 0.0 { step_var + k2 * run_variance(map, j, params) } else { step_var };
        let sigma = var.sqrt();
        let tangential_var = var + (params.heading_sd_rad * a_len).powi(2);
        let polar = params.heading_sd_rad > 0.0 && a_len > 0.0;
        let candidates = if dense {
            all.clone()
        } else if polar {
            map.places_within(xj, a_len + gate * sigma)
        } else {
            map.places_within(xj + a, gate * sigma)
        };
        weights.clear();
        for i in candidates {
            let e = map.place(i).expect("indexed place exists").position_in_map - xj;
            let m2 = if polar {
                let rho = e.norm();
                let phi = if rho > 0.0 { (a.x * e.y - a.y * e.x).atan2(a.dot(&e)) } else { 0.0 };
                (rho - a_len).powi(2) / var + (a_len * phi).powi(2) / tangential_var
            } else {
                (e - a).norm_squared() / var
            };
            if m2 <= gate * gate {
                weights.push((i, (-0.5 * m2).exp()));
            }
        }
        let z: f64 = weights.iter().map(|w| w.1).sum::<f64>() + w0;
        for &(i, w) in &weights {
            *acc.entry(i).or_insert(0.0) += pj * w / z;
        }
        new_place += pj * w0 / z;
    }
    let mut existing: Vec<(PlaceId, f64)> = acc.into_iter().filter(|e| e.1 > 0.0).collect();
    existing.sort_unstable_by_key(|e| e.0);
    Prediction { existing, new_place }
}

/// P(O | place) for the observed labels: the product over labels of the best
/// likelihood between the label's class and any class seen at the place
/// (paper: {Pizzeria, Pizzeria, Clinic} observed as "Pizzeria" gives 1.0).
/// In non-semantic mode every factor is 1 (the relation is still reported).
pub fn observation_likelihood<R: ClassRelations>(
    place: &Place,
    labels: &[ObservedLabel],
    relations: &R,
    params: &EngineParams,
) -> (f64, Vec<LabelMatch>) {
    let mut product = 1.0;
    let mut matches = Vec::with_capacity(labels.len());
    for label in labels {
        let mut best = LabelMatch {
            observed: label.class,
            matched: None,
            relation: Relation::Unrelated,
            likelihood: params.likelihoods.unrelated(),
        };
        for &seen in place.classes.keys() {
            let relation = relations.relate(label.class, seen);
            let l = params.likelihoods.likelihood(relation);
            if best.matched.is_none() || l > best.likelihood {
                best = LabelMatch { observed: label.class, matched: Some(seen), relation, likelihood: l };
            }
        }
        if !params.semantic {
            best.likelihood = 1.0;
        }
        product *= best.likelihood;
        matches.push(best);
    }
    (product, matches)
}

fn finite(what: &'static str, value: f64, why: &'static str) -> Result<(), StepError> {
    if value.is_finite() { Ok(()) } else { Err(StepError::NotFinite { what, value, why }) }
}

/// Refuse a step whose counts at a known place would overflow u32: its
/// visits, and each class's and word's count plus this step's occurrences.
fn check_counts(place: &Place, input: &StepInput) -> Result<(), StepError> {
    let max = u64::from(u32::MAX);
    let overflow = |what: String| Err(StepError::CountOverflow { what, max });
    if u64::from(place.visits) + 1 > max {
        return overflow(format!("place {} visits", place.id));
    }
    let mut classes: BTreeMap<ClassId, u64> = BTreeMap::new();
    let mut words: BTreeMap<&str, u64> = BTreeMap::new();
    for l in &input.labels {
        *classes.entry(l.class).or_insert(0) += 1;
        *words.entry(l.word.as_str()).or_insert(0) += 1;
    }
    for (c, n) in classes {
        if u64::from(place.classes.get(&c).copied().unwrap_or(0)) + n > max {
            return overflow(format!("place {} class {} count", place.id, c.0));
        }
    }
    for (w, n) in words {
        if u64::from(place.words.get(w).copied().unwrap_or(0)) + n > max {
            return overflow(format!("place {} word {w:?} count", place.id));
        }
    }
    Ok(())
}

/// One step of Markov localization and mapping. Validates everything first:
/// on error `state` is unchanged; on success the whole step is applied.
///
/// 1. Prediction ([`predict_sparse`]).
/// 2. Update: P(i) ∝ P(O | i) P̄(i), and P(new) ∝ Lₙᵉʷ^m P̄(new) for m labels,
///    with Lₙᵉʷ the new-place likelihood (the unrelated value by default).
/// 3. Decision: a new place at Xⱼ* + A (j* the most probable previous place,
///    the origin for the first step) if the map is empty or the rule's
///    posterior is below τ; else the most probable existing place.
/// 4. The chosen place records the labels, the words and a visit, and the
///    edge from the previous place records A. After a new place the belief
///    is certain of it (or, with `keep_belief_on_create`, the posterior with
///    the "new" mass on the new place); after recognition it is the
///    existing posterior, renormalised without the "new" mass.
///
/// With `heading_gain` > 0, A is A′ (the legs turned by the state's
/// heading offset) throughout, and a recognition of a place other than the
/// previous one updates the offset (see [`EngineParams::heading_gain`]).
pub fn localize<R: ClassRelations>(
    params: &EngineParams,
    relations: &R,
    state: &mut MapState,
    input: &StepInput,
) -> Result<StepOutcome, StepError> {
    localize_recorded(params, relations, state, input).map(|(outcome, _)| outcome)
}

/// [`localize`], also returning what the step changed as it was before.
pub fn localize_recorded<R: ClassRelations>(
    params: &EngineParams,
    relations: &R,
    state: &mut MapState,
    input: &StepInput,
) -> Result<(StepOutcome, StepChanges), StepError> {
    params.validate()?;
    input.odometry.validate()?;
    if input.labels.is_empty() {
        return Err(StepError::NoLabels);
    }
    let class_count = relations.class_count();
    for (index, l) in input.labels.iter().enumerate() {
        if l.class.index() >= class_count {
            return Err(StepError::UnknownClass { index, class: l.class.0, class_count });
        }
    }

    let heading = params.heading_gain > 0.0 || params.map_optimisation;
    let a = if heading {
        rotated_displacement(&input.odometry, state.heading_offset_rad)
    } else {
        input.odometry.displacement_in_map()
    };
    let path_length_m = input.odometry.path_length_m();
    // Validated odometry integrates to finite numbers (each leg at most
    // MAX_STEP_M, at most 10,000 legs); a state restored from outside could
    // still hold anything, so every intermediate is checked before use.
    finite("displacement.x", a.x, "a finite number")?;
    finite("displacement.y", a.y, "a finite number")?;
    finite("path length", path_length_m, "a finite number")?;
    finite("heading offset", state.heading_offset_rad, "a finite number")?;
    // A step that reports its odometry's accuracy gets the spread of
    // `reported_spread`; any other the fixed slope σ(L) = σ0 + s·L.
    let reported = input.odometry.reports_accuracy();
    let prior = match &input.odometry {
        Odometry::Legs(legs) if reported => {
            let sigma = reported_spread(legs, params);
            finite("the reported motion spread", sigma, "a finite number")?;
            let radius = params.gate_sigmas * sigma;
            let w0 = params.new_place_weight();
            predict_with(&state.map, &state.belief, a, sigma, w0, |q| state.map.places_within(q, radius))
        }
        _ => predict_sparse(&state.map, &state.belief, a, path_length_m, params),
    };

    let mut posterior: Vec<Hypothesis> = Vec::with_capacity(prior.existing.len());
    for &(i, p) in &prior.existing {
        let place = state.map.place(i).expect("predicted place exists");
        let (l, matches) = observation_likelihood(place, &input.labels, relations, params);
        posterior.push(Hypothesis { place: i, posterior: l * p, motion_factor: p, observation_factor: l, matches });
    }
    let labels = i32::try_from(input.labels.len()).unwrap_or(i32::MAX);
    let new_weight = params.new_place_likelihood().powi(labels) * prior.new_place;
    let z: f64 = posterior.iter().map(|h| h.posterior).sum::<f64>() + new_weight;
    // z = Σ P(O|i) P̄(i) + L_new^m P̄(new): with tiny configured likelihoods
    // and many labels it can underflow to 0, and 0/0 is NaN.
    if !(z.is_finite() && z > 0.0) {
        return Err(StepError::NotFinite {
            what: "the posterior's normaliser",
            value: z,
            why: "a finite number > 0; fewer labels or larger likelihoods",
        });
    }
    for h in &mut posterior {
        h.posterior /= z;
    }
    let new_place_probability = new_weight / z;
    finite("new_place_probability", new_place_probability, "a probability")?;
    let existing_mass: f64 = posterior.iter().map(|h| h.posterior).sum();
    let best = posterior.iter().fold(None::<&Hypothesis>, |b, h| match b {
        Some(b) if b.posterior >= h.posterior => Some(b),
        _ => Some(h),
    });

    let create = match best {
        None => true,
        Some(b) => match params.rule {
            DecisionRule::BestPlace => b.posterior < params.threshold,
            DecisionRule::ExistingMass => existing_mass < params.threshold,
        },
    };

    // Everything that could fail is checked before the state is touched, so
    // a refused step leaves it exactly as it was.
    let previous = state.current;
    let new_position = if create {
        let origin = state
            .belief
            .argmax()
            .and_then(|j| state.map.place(j))
            .map(|p| p.position_in_map)
            .unwrap_or_else(Point2::origin);
        let at = origin + a;
        if let Err((axis, value)) = super::check_position(at) {
            return Err(StepError::NotFinite {
                what: if axis == "x" { "the new place's x" } else { "the new place's y" },
                value,
                why: "within 1e9 m of the origin",
            });
        }
        let next = state.map.next_id().0;
        if next > super::MAX_PLACE_ID {
            return Err(StepError::CountOverflow { what: "the next place id".into(), max: super::MAX_PLACE_ID });
        }
        Some(at)
    } else {
        None
    };
    if let Some(existing) = best.filter(|_| !create).and_then(|b| state.map.place(b.place)) {
        check_counts(existing, input)?;
    }
    if let Some(prev) = previous {
        let to = if create { state.map.next_id() } else { best.expect("not creating means a best place").place };
        if let Some(t) = state.map.transition(prev, to)
            && t.count == u32::MAX
        {
            return Err(StepError::CountOverflow {
                what: format!("transition {prev} -> {to} count"),
                max: u32::MAX.into(),
            });
        }
    }
    if state.steps == u64::MAX {
        return Err(StepError::CountOverflow { what: "the step count".into(), max: u64::MAX });
    }

    let belief_before = state.belief.clone();
    let place = if let Some(at) = new_position {
        let id = state.map.add_place(at);
        state.belief = if params.keep_belief_on_create {
            let mut w: Vec<(PlaceId, f64)> = posterior.iter().map(|h| (h.place, h.posterior)).collect();
            w.push((id, new_place_probability));
            Belief::from_weights(w, params.prune_below)
        } else {
            Belief::certain(id)
        };
        id
    } else {
        let id = best.expect("not creating means a best place").place;
        state.belief =
            Belief::from_weights(posterior.iter().map(|h| (h.place, h.posterior)).collect(), params.prune_below);
        id
    };

    let place_before = if create { None } else { state.map.place(place).cloned() };
    let transition_before = previous.and_then(|prev| state.map.transition(prev, place).cloned());
    let mut changes = StepChanges {
        place_before,
        transition_before,
        transition: previous.map(|prev| (prev, place)),
        belief_before,
        current_before: previous,
        steps_before: state.steps,
        heading_offset_before: state.heading_offset_rad,
        trajectory_pushed: false,
        headings_before: Vec::new(),
        positions_before: Vec::new(),
    };
    let p = state.map.place_mut(place).expect("chosen place exists");
    // check_counts proved none of these overflows.
    for l in &input.labels {
        *p.classes.entry(l.class).or_insert(0) += 1;
        *p.words.entry(l.word.clone()).or_insert(0) += 1;
    }
    p.visits += 1;
    let mut position_in_map = p.position_in_map;
    let (mut moved, mut closure) = (Vec::new(), None);
    if let Some(prev) = previous {
        if params.heading_gain > 0.0
            && !params.map_optimisation
            && !create
            && prev != place
            && a.norm() >= HEADING_MIN_DISPLACEMENT_M
            && let Some(xj) = state.map.place(prev).map(|p| p.position_in_map)
        {
            let d = position_in_map - xj;
            let phi = wrap_angle((a.x * d.y - a.y * d.x).atan2(a.dot(&d)));
            state.heading_offset_rad = wrap_angle(state.heading_offset_rad + params.heading_gain * phi);
        }
        state.map.record_transition(prev, place, a);
        if params.map_optimisation {
            let raw = input.odometry.displacement_in_map();
            let legs = match &input.odometry {
                Odometry::Legs(l) => u32::try_from(l.len()).unwrap_or(u32::MAX).max(1),
                Odometry::Displacement { .. } => 1,
            };
            // ψₖ continues the previous step's unwrapped offset, so the
            // optimiser's random walk never sees a 2π jump.
            let psi = match state.trajectory.last() {
                Some(last) => last.heading_offset_rad + wrap_angle(state.heading_offset_rad - last.heading_offset_rad),
                None => state.heading_offset_rad,
            };
            state.trajectory.push(WalkedStep {
                from: prev,
                to: place,
                displacement_in_walker: raw,
                path_length_m,
                legs,
                heading_offset_rad: psi,
                created: create,
                rejected: false,
                reported: reported.then(|| optimise::ReportedVariance::of(&input.odometry, params)),
            });
            changes.trajectory_pushed = true;
            if !create && prev != place && !optimise::closure_fits(&state.map, &state.trajectory, params) {
                closure = apply_optimum(state, params, &mut changes, &mut moved);
                if let Some(p) = state.map.place(place) {
                    position_in_map = p.position_in_map;
                }
            }
        }
    }
    state.current = Some(place);
    state.steps += 1;

    posterior.sort_by(|x, y| y.posterior.total_cmp(&x.posterior).then(x.place.cmp(&y.place)));
    posterior.truncate(params.top_k);
    let top = posterior;
    let outcome = StepOutcome {
        place,
        position_in_map,
        created: create,
        loop_closed: !create && previous != Some(place),
        new_place_probability,
        top,
        moved,
        closure,
    };
    Ok((outcome, changes))
}

/// Optimise the map for the closure the trajectory's newest step made and,
/// if it passes the χ² test, move every place the optimum moved by at least
/// [`optimise::MOVE_AT_LEAST_M`] and take the smoothed headings; if not,
/// mark the step refused. Records what it changed in `changes`. None when
/// the system could not be solved (nothing changes then).
fn apply_optimum(
    state: &mut MapState,
    params: &EngineParams,
    changes: &mut StepChanges,
    moved: &mut Vec<(PlaceId, Point2<f64>)>,
) -> Option<ClosureCheck> {
    let solution = optimise::optimise(&state.map, &state.trajectory, params)?;
    let usable = solution.positions.iter().all(|(_, p)| super::check_position(*p).is_ok())
        && solution.headings.iter().all(|h| h.is_finite() && h.abs() <= super::MAX_HEADING_RAD);
    if !usable {
        return None;
    }
    if !solution.check.accepted {
        if let Some(last) = state.trajectory.last_mut() {
            last.rejected = true;
        }
        return Some(solution.check);
    }
    for (id, at) in solution.positions {
        let Some(before) = state.map.place(id).map(|p| p.position_in_map) else { continue };
        if (at - before).norm() >= optimise::MOVE_AT_LEAST_M {
            state.map.move_place(id, at);
            changes.positions_before.push((id, before));
            moved.push((id, at));
        }
    }
    changes.headings_before = state.trajectory.iter().map(|s| s.heading_offset_rad).collect();
    for (step, h) in state.trajectory.iter_mut().zip(&solution.headings) {
        step.heading_offset_rad = *h;
    }
    if let Some(last) = solution.headings.last() {
        state.heading_offset_rad = wrap_angle(*last);
    }
    Some(solution.check)
}
