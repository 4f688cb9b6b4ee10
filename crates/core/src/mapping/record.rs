//! A session's state and steps as plain, serialisable data: what a step log
//! keeps. A [`StateSnapshot`] is a whole [`MapState`] (restored with every
//! check an import gets); a [`StepRecord`] is one step as the engine saw it
//! and what it decided, so that [`replay`] from the state before it gives
//! the state after it, bit for bit (the engine is deterministic), and a
//! replay that decides differently is an error instead of a silent fork.

use serde::{Deserialize, Serialize};

use super::{Belief, EngineParams, MapError, MapState, Place, PlaceId, StepError, StepInput, StepOutcome, TopoMap};
use super::{MAX_HEADING_RAD, MAX_STEP_M, Transition, WalkedStep, localize};
use crate::semantics::ClassRelations;

/// A [`MapState`] as plain data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StateSnapshot {
    /// Every place, by id.
    pub places: Vec<Place>,
    /// Every walked transition, by (from, to).
    pub transitions: Vec<(PlaceId, PlaceId, Transition)>,
    /// The id the next new place gets.
    pub next_id: u64,
    /// The belief's entries, by id.
    pub belief: Vec<(PlaceId, f64)>,
    /// The place the last step ended at.
    pub current: Option<PlaceId>,
    /// Steps taken.
    pub steps: u64,
    /// The heading offset estimate, radians.
    pub heading_offset_rad: f64,
    /// The steps the map optimiser keeps (absent when it was never on, so
    /// snapshots of other sessions are as they were).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub trajectory: Vec<WalkedStep>,
}

/// Why a snapshot cannot be a state.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SnapshotError {
    /// A place or transition is refused by the map's checks.
    #[error(transparent)]
    Map(#[from] MapError),
    /// A transition is listed twice.
    #[error("transition {from} -> {to} is listed twice")]
    DuplicateTransition {
        /// Its source.
        from: PlaceId,
        /// Its target.
        to: PlaceId,
    },
    /// The belief, the current place or the id counter does not fit the map.
    #[error("{0}")]
    Inconsistent(String),
}

/// Why [`rebind_classes`] refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RebindError {
    /// Classes observed at places that the new binding does not have,
    /// sorted.
    #[error("{} observed classes have no counterpart", .0.len())]
    Missing(Vec<crate::semantics::ClassId>),
    /// The rebound state fails the checks a restored state gets (a bug).
    #[error(transparent)]
    Snapshot(#[from] SnapshotError),
}

/// The state with every class observed at a place renamed by `rename`
/// (e.g. from one ontology version's ids to another's, by IRI). Two classes
/// renamed to one have their counts added. Nothing else depends on class
/// ids (the belief, transitions and trajectory are by place), so the map,
/// the belief and the step count stay as they were. Refused, with every
/// class `rename` has no counterpart for, if there is one.
pub fn rebind_classes(
    state: &MapState,
    rename: impl Fn(crate::semantics::ClassId) -> Option<crate::semantics::ClassId>,
) -> Result<MapState, RebindError> {
    let mut snapshot = StateSnapshot::from(state);
    let mut missing = Vec::new();
    for place in &mut snapshot.places {
        let mut classes = std::collections::BTreeMap::new();
        for (&class, &count) in &place.classes {
            match rename(class) {
                Some(to) => *classes.entry(to).or_insert(0) += count,
                None => missing.push(class),
            }
        }
        place.classes = classes;
    }
    missing.sort_unstable();
    missing.dedup();
    if !missing.is_empty() {
        return Err(RebindError::Missing(missing));
    }
    Ok(MapState::try_from(snapshot)?)
}

impl From<&MapState> for StateSnapshot {
    fn from(s: &MapState) -> Self {
        StateSnapshot {
            places: s.map.places().cloned().collect(),
            transitions: s.map.transitions().into_iter().map(|(f, t, tr)| (f, t, tr.clone())).collect(),
            next_id: s.map.next_id().0,
            belief: s.belief.entries().to_vec(),
            current: s.current,
            steps: s.steps,
            heading_offset_rad: s.heading_offset_rad,
            trajectory: s.trajectory.clone(),
        }
    }
}

impl TryFrom<StateSnapshot> for MapState {
    type Error = SnapshotError;
    /// Rebuild the state, refusing anything a step could not compute with
    /// (the checks of [`TopoMap::try_insert_place`] and
    /// [`TopoMap::try_insert_transition`], a belief of probabilities on
    /// places of the map, a current place on the map, an id counter above
    /// every id).
    fn try_from(s: StateSnapshot) -> Result<Self, SnapshotError> {
        let mut map = TopoMap::new();
        for p in s.places {
            map.try_insert_place(p)?;
        }
        for (from, to, t) in s.transitions {
            if map.transition(from, to).is_some() {
                return Err(SnapshotError::DuplicateTransition { from, to });
            }
            map.try_insert_transition(from, to, t)?;
        }
        let inconsistent = |m: String| Err(SnapshotError::Inconsistent(m));
        if s.next_id < map.next_id().0 || s.next_id > super::MAX_PLACE_ID + 1 {
            return inconsistent(format!("next id {} is not above every place id and at most 2^53", s.next_id));
        }
        for &(id, p) in &s.belief {
            if map.place(id).is_none() || !(p.is_finite() && p > 0.0 && p <= 1.0) {
                return inconsistent(format!("belief entry ({id}, {p}) is not a probability on a place of the map"));
            }
        }
        if let Some(c) = s.current
            && map.place(c).is_none()
        {
            return inconsistent(format!("current place {c} is not on the map"));
        }
        if !(s.heading_offset_rad.is_finite() && s.heading_offset_rad.abs() <= std::f64::consts::PI) {
            return inconsistent(format!("heading offset {} is not an angle in [-pi, pi]", s.heading_offset_rad));
        }
        check_trajectory(&map, &s.trajectory)?;
        // Ids go on from the snapshot's counter, not from the largest id
        // (the same unless a place was never kept, which the engine never
        // does; the counter is what the state said).
        map.set_next_id(s.next_id);
        Ok(MapState {
            map,
            belief: Belief::from_stored(s.belief),
            current: s.current,
            steps: s.steps,
            heading_offset_rad: s.heading_offset_rad,
            trajectory: s.trajectory,
        })
    }
}

/// A restored trajectory must be one the optimiser can compute with: steps
/// between places of the map, finite numbers within the odometry's bounds,
/// each place created at most once.
fn check_trajectory(map: &TopoMap, steps: &[WalkedStep]) -> Result<(), SnapshotError> {
    let mut created = std::collections::BTreeSet::new();
    for (k, s) in steps.iter().enumerate() {
        let bad = |what: String| Err(SnapshotError::Inconsistent(format!("trajectory[{k}]: {what}")));
        if map.place(s.from).is_none() || map.place(s.to).is_none() {
            return bad(format!("step {} -> {} names a place that is not on the map", s.from, s.to));
        }
        let a = s.displacement_in_walker;
        let bounded = |v: f64, limit: f64| v.is_finite() && v.abs() <= limit;
        if !(bounded(a.x, 1e4 * MAX_STEP_M) && bounded(a.y, 1e4 * MAX_STEP_M)) {
            return bad(format!("displacement ({}, {}) is not usable", a.x, a.y));
        }
        if !(bounded(s.path_length_m, 1e4 * MAX_STEP_M) && s.path_length_m >= 0.0) {
            return bad(format!("path length {} is not usable", s.path_length_m));
        }
        if !bounded(s.heading_offset_rad, MAX_HEADING_RAD) {
            return bad(format!("heading offset {} is not usable", s.heading_offset_rad));
        }
        if let Some(r) = s.reported
            && !(r.odometry_m2.is_finite()
                && r.odometry_m2 >= 0.0
                && r.heading_rad2.is_finite()
                && r.heading_rad2 >= 0.0)
        {
            return bad(format!("reported variances {r:?} are not usable"));
        }
        if s.created && !created.insert(s.to) {
            return bad(format!("place {} is created twice", s.to));
        }
    }
    Ok(())
}

/// One step as a log keeps it: the input as the engine saw it (labels
/// already resolved to classes) and what it decided.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// The session's step count after this step (1 for the first).
    pub step: u64,
    /// The engine's input.
    pub input: StepInput,
    /// The place the step ended at.
    pub place: PlaceId,
    /// Whether it created that place.
    pub created: bool,
}

impl StepRecord {
    /// The record of a step that `localize` answered with `outcome`, the
    /// state's step count being `step` after it.
    pub fn new(step: u64, input: StepInput, outcome: &StepOutcome) -> StepRecord {
        StepRecord { step, input, place: outcome.place, created: outcome.created }
    }
}

/// Why a record could not be replayed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReplayError {
    /// The record is not the state's next step.
    #[error("record of step {record} does not follow step {state}")]
    OutOfOrder {
        /// The state's step count.
        state: u64,
        /// The record's step.
        record: u64,
    },
    /// The engine refused the step now.
    #[error("replaying step {step}: {source}")]
    Step {
        /// The step.
        step: u64,
        /// Why.
        #[source]
        source: StepError,
    },
    /// The engine decided otherwise than recorded: different parameters,
    /// relations or engine than the ones the step was taken with.
    #[error(
        "replaying step {step} ended at {got} (created: {got_created}), the record says {want} (created: {want_created})"
    )]
    Diverged {
        /// The step.
        step: u64,
        /// Where the record ended.
        want: PlaceId,
        /// Whether it created it.
        want_created: bool,
        /// Where the replay ended.
        got: PlaceId,
        /// Whether it created it.
        got_created: bool,
    },
}

/// Apply a recorded step to the state it was taken from. On an error the
/// state is as it was (the engine changes nothing on a refusal; a
/// divergence is checked on a copy first).
pub fn replay<R: ClassRelations>(
    params: &EngineParams,
    relations: &R,
    state: &mut MapState,
    record: &StepRecord,
) -> Result<StepOutcome, ReplayError> {
    if record.step != state.steps + 1 {
        return Err(ReplayError::OutOfOrder { state: state.steps, record: record.step });
    }
    let mut next = state.clone();
    let outcome = localize(params, relations, &mut next, &record.input)
        .map_err(|source| ReplayError::Step { step: record.step, source })?;
    if outcome.place != record.place || outcome.created != record.created {
        return Err(ReplayError::Diverged {
            step: record.step,
            want: record.place,
            want_created: record.created,
            got: outcome.place,
            got_created: outcome.created,
        });
    }
    *state = next;
    Ok(outcome)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::{Leg, ObservedLabel, Odometry};
    use crate::semantics::{ClassId, RelationTable};

    /// 0 ⊃ {1, 2}, 1 ⊃ {3, 4}, 2 ⊃ {5, 6}.
    fn relations() -> RelationTable {
        let c = ClassId;
        RelationTable::new(7, &[(c(1), c(0)), (c(2), c(0)), (c(3), c(1)), (c(4), c(1)), (c(5), c(2)), (c(6), c(2))])
    }

    /// A walk that creates places and comes back to them: a square of 100 m
    /// sides walked three times, each corner its own class, with a little
    /// deterministic jitter; every third step reports its accuracy.
    fn walk() -> Vec<StepInput> {
        let mut steps = Vec::new();
        for i in 0..12u32 {
            let heading = f64::from(i % 4) * std::f64::consts::FRAC_PI_2 + 0.01 * f64::from(i % 3);
            let leg = Leg::new(heading, 100.0 + f64::from(i % 2));
            let leg = if i % 3 == 1 { leg.with_sd(0.02, 1.5) } else { leg };
            let legs = if i == 0 { vec![] } else { vec![leg] };
            let class = ClassId(3 + (i + 1) % 4);
            steps.push(StepInput {
                odometry: Odometry::Legs(legs),
                labels: vec![ObservedLabel { class, word: format!("w{}", class.0) }],
            });
        }
        steps
    }

    fn json(s: &MapState) -> String {
        serde_json::to_string(&StateSnapshot::from(s)).unwrap()
    }

    #[test]
    fn an_undone_step_leaves_the_state_as_it_was_bit_for_bit() {
        use crate::mapping::{localize_recorded, undo_step};
        for params in [
            EngineParams::default(),
            EngineParams { heading_gain: 0.3, keep_belief_on_create: true, ..Default::default() },
            EngineParams { map_optimisation: true, heading_drift_sd_rad: 0.001, ..Default::default() },
        ] {
            let r = relations();
            let mut state = MapState::new();
            let (mut created, mut revisited) = (0, 0);
            for input in walk() {
                let before = json(&state);
                let next_id = state.map.next_id();
                let (outcome, changes) = localize_recorded(&params, &r, &mut state, &input).unwrap();
                if outcome.created {
                    created += 1
                } else {
                    revisited += 1
                }
                let after = json(&state);
                assert_ne!(after, before);
                undo_step(&mut state, &outcome, changes);
                assert_eq!(json(&state), before, "undo after {outcome:?}");
                assert_eq!(state.map.next_id(), next_id);
                // The undone state steps on exactly as before.
                let again = localize(&params, &r, &mut state, &input).unwrap();
                assert_eq!(again.place, outcome.place);
                assert_eq!(json(&state), after);
            }
            assert!(created > 0 && revisited > 0, "both kinds of step are undone");
        }
    }

    #[test]
    fn a_replayed_log_is_the_state_bit_for_bit() {
        for params in [
            EngineParams::default(),
            EngineParams { heading_gain: 0.3, keep_belief_on_create: true, ..Default::default() },
            EngineParams { map_optimisation: true, heading_drift_sd_rad: 0.001, ..Default::default() },
        ] {
            let r = relations();
            let mut live = MapState::new();
            let mut log = Vec::new();
            for input in walk() {
                let outcome = localize(&params, &r, &mut live, &input).unwrap();
                log.push(StepRecord::new(live.steps, input, &outcome));
            }
            assert!(log.iter().any(|s| !s.created), "the walk closes loops");
            // Through the wire format, as a log would keep it.
            let log: Vec<StepRecord> = serde_json::from_str(&serde_json::to_string(&log).unwrap()).unwrap();
            let mut replayed = MapState::new();
            for rec in &log {
                replay(&params, &r, &mut replayed, rec).unwrap();
            }
            assert_eq!(json(&replayed), json(&live));
            assert_eq!(replayed.heading_offset_rad.to_bits(), live.heading_offset_rad.to_bits());
        }
    }

    #[test]
    fn a_snapshot_restores_a_state_that_goes_on_identically() {
        let (params, r) = (EngineParams { heading_gain: 0.3, ..Default::default() }, relations());
        let steps = walk();
        let mut live = MapState::new();
        for input in &steps[..7] {
            localize(&params, &r, &mut live, input).unwrap();
        }
        let snap: StateSnapshot =
            serde_json::from_str(&serde_json::to_string(&StateSnapshot::from(&live)).unwrap()).unwrap();
        let mut restored = MapState::try_from(snap).unwrap();
        assert_eq!(json(&restored), json(&live));
        for input in &steps[7..] {
            let a = localize(&params, &r, &mut live, input).unwrap();
            let b = localize(&params, &r, &mut restored, input).unwrap();
            assert_eq!(a, b);
        }
        assert_eq!(json(&restored), json(&live));
    }

    /// Doubles read back from JSON are the doubles written: these five,
    /// from a walk, came back 1 ULP off before serde_json's
    /// `float_roundtrip` (and so would stored engine parameters).
    #[test]
    fn doubles_survive_json_bit_for_bit() {
        let values: [f64; 5] =
            [-1.0099831667508279, 100.99495004208319, 98.99508337274989, 100.98417056436087, 99.99500004166653];
        let back: Vec<f64> = serde_json::from_str(&serde_json::to_string(&values).unwrap()).unwrap();
        for (a, b) in values.iter().zip(&back) {
            assert_eq!(a.to_bits(), b.to_bits(), "{a} came back as {b}");
        }
        let p = EngineParams { sigma_per_m: values[3] / 1000.0, heading_gain: 0.1 + 0.2, ..Default::default() };
        let q: EngineParams = serde_json::from_str(&serde_json::to_string(&p).unwrap()).unwrap();
        assert_eq!(
            (p.sigma_per_m.to_bits(), p.heading_gain.to_bits()),
            (q.sigma_per_m.to_bits(), q.heading_gain.to_bits())
        );
    }

    #[test]
    fn a_bad_snapshot_is_refused() {
        let (params, r) = (EngineParams::default(), relations());
        let mut s = MapState::new();
        for input in &walk()[..4] {
            localize(&params, &r, &mut s, input).unwrap();
        }
        let good = StateSnapshot::from(&s);
        let mut bad = good.clone();
        bad.places[0].position_in_map.x = f64::NAN;
        assert!(matches!(MapState::try_from(bad), Err(SnapshotError::Map(MapError::Position { .. }))));
        let mut bad = good.clone();
        bad.transitions.push(bad.transitions[0].clone());
        assert!(matches!(MapState::try_from(bad), Err(SnapshotError::DuplicateTransition { .. })));
        let mut bad = good.clone();
        bad.next_id = 1;
        assert!(matches!(MapState::try_from(bad), Err(SnapshotError::Inconsistent(_))));
        let mut bad = good.clone();
        bad.belief = vec![(PlaceId(99), 1.0)];
        assert!(matches!(MapState::try_from(bad), Err(SnapshotError::Inconsistent(_))));
        let mut bad = good.clone();
        bad.current = Some(PlaceId(99));
        assert!(matches!(MapState::try_from(bad), Err(SnapshotError::Inconsistent(_))));
        let mut bad = good;
        bad.heading_offset_rad = f64::INFINITY;
        assert!(matches!(MapState::try_from(bad), Err(SnapshotError::Inconsistent(_))));
    }

    #[test]
    fn a_record_that_decides_otherwise_is_refused_and_changes_nothing() {
        let (params, r) = (EngineParams::default(), relations());
        let mut live = MapState::new();
        let mut log = Vec::new();
        for input in walk() {
            let outcome = localize(&params, &r, &mut live, &input).unwrap();
            log.push(StepRecord::new(live.steps, input, &outcome));
        }
        let mut s = MapState::new();
        replay(&params, &r, &mut s, &log[0]).unwrap();
        let before = json(&s);
        // Out of order.
        assert!(matches!(replay(&params, &r, &mut s, &log[2]), Err(ReplayError::OutOfOrder { state: 1, record: 3 })));
        // A record whose decision the engine does not make (as one taken
        // with other parameters or relations would be).
        let mut forged = log[1].clone();
        forged.created = !forged.created;
        assert!(matches!(replay(&params, &r, &mut s, &forged), Err(ReplayError::Diverged { step: 2, .. })));
        assert_eq!(json(&s), before);
    }
}

#[cfg(test)]
mod rebind_tests {
    use super::*;
    use crate::mapping::{EngineParams, ObservedLabel, Odometry, localize};
    use crate::semantics::{ClassId, RelationTable};

    fn walked() -> MapState {
        let relations = RelationTable::from_parent_edges(4, &[], 100).unwrap();
        let mut state = MapState::new();
        for (i, c) in [0u32, 1, 2, 1].iter().enumerate() {
            let input = StepInput {
                odometry: Odometry::Displacement { dx_m: if i == 0 { 0.0 } else { 100.0 }, dy_m: 0.0 },
                labels: vec![ObservedLabel { class: ClassId(*c), word: format!("w{c}") }],
            };
            localize(&EngineParams::default(), &relations, &mut state, &input).unwrap();
        }
        state
    }

    #[test]
    fn classes_are_renamed_and_nothing_else_changes() {
        let state = walked();
        let moved = rebind_classes(&state, |c| Some(ClassId(c.0 + 10))).unwrap();
        let (a, b) = (StateSnapshot::from(&state), StateSnapshot::from(&moved));
        assert_eq!(
            (a.belief, a.current, a.steps, a.transitions.len()),
            (b.belief, b.current, b.steps, b.transitions.len())
        );
        for (p, q) in a.places.iter().zip(&b.places) {
            let shifted: Vec<(ClassId, u32)> = p.classes.iter().map(|(c, n)| (ClassId(c.0 + 10), *n)).collect();
            assert_eq!(q.classes.iter().map(|(c, n)| (*c, *n)).collect::<Vec<_>>(), shifted);
            assert_eq!((p.position_in_map, &p.words, p.visits), (q.position_in_map, &q.words, q.visits));
        }
    }

    #[test]
    fn a_class_without_counterpart_refuses_and_merged_ones_add_up() {
        let state = walked();
        let e = rebind_classes(&state, |c| (c.0 != 2).then_some(c)).unwrap_err();
        assert_eq!(e, RebindError::Missing(vec![ClassId(2)]));
        let merged = rebind_classes(&state, |_| Some(ClassId(0))).unwrap();
        let total: u32 = merged.map.places().map(|p| p.classes.values().sum::<u32>()).sum();
        let before: u32 = state.map.places().map(|p| p.classes.values().sum::<u32>()).sum();
        assert_eq!(total, before);
        assert!(merged.map.places().all(|p| p.classes.keys().all(|c| *c == ClassId(0))));
    }
}
