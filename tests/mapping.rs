//! The localization core: hand-computed steps, loop closure and new places,
//! the semantic/non-semantic difference, invariants on random walks,
//! sparse = dense prediction, refusal without change, and a golden walk.

use std::path::Path;

use nalgebra::{Point2, Vector2};
use oxigraph::model::NamedNode;
use oxigraph::store::Store;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use semmap_core::mapping::{
    Belief, EngineParams, Leg, MapState, ObservedLabel, Odometry, PlaceId, StepError, StepInput, StepOutcome, TopoMap,
    localize, localize_recorded, predict_dense, predict_sparse,
};
use semmap_core::semantics::{ClassId, RelationTable};
use semmap_ontology::Ontology;

/// 0 root; 1 Shop, 2 Worship under 0... with a non-root level: 0 root,
/// 1 Amenity; 2 Shop, 3 Worship under 1; 4 Bakery, 5 Supermarket under 2;
/// 6 Church under 3.
fn toy() -> RelationTable {
    let e = |c: u32, p: u32| (ClassId(c), ClassId(p));
    let edges = [e(1, 0), e(2, 1), e(3, 1), e(4, 2), e(5, 2), e(6, 3)];
    RelationTable::new(7, &edges)
}
const BAKERY: ClassId = ClassId(4);
const SUPERMARKET: ClassId = ClassId(5);
const CHURCH: ClassId = ClassId(6);

fn step(dx: f64, dy: f64, class: ClassId) -> StepInput {
    StepInput {
        odometry: Odometry::Displacement { dx_m: dx, dy_m: dy },
        labels: vec![ObservedLabel { class, word: format!("c{}", class.0) }],
    }
}

fn run(params: &EngineParams, state: &mut MapState, input: &StepInput) -> StepOutcome {
    localize(params, &toy(), state, input).unwrap()
}

#[test]
fn a_revisit_closes_the_loop_with_the_hand_computed_posterior() {
    let p = EngineParams::default();
    let mut s = MapState::new();
    let first = run(&p, &mut s, &step(0.0, 0.0, BAKERY));
    assert!(first.created && !first.loop_closed);
    assert_eq!(first.place, PlaceId(1));
    assert_eq!(first.position_in_map, Point2::new(0.0, 0.0));

    // 30 m east: p1 is 30 m from the prediction, beyond the 3σ gate (σ = 6 m).
    let second = run(&p, &mut s, &step(30.0, 0.0, CHURCH));
    assert!(second.created && !second.loop_closed);
    assert_eq!(second.position_in_map, Point2::new(30.0, 0.0));
    assert_eq!(second.new_place_probability, 1.0);

    // Back to (1, 0.5), a bakery again: p1 is recognised.
    let back = run(&p, &mut s, &step(-29.0, 0.5, BAKERY));
    let path = (29.0f64 * 29.0 + 0.25).sqrt();
    let sigma = 3.0 + 0.1 * path;
    let w1 = (-1.25 / (2.0 * sigma * sigma)).exp();
    let w0 = (-4.5f64).exp();
    let (prior1, prior_new) = (w1 / (w1 + w0), w0 / (w1 + w0));
    let posterior1 = prior1 * 1.0 / (prior1 * 1.0 + prior_new * 0.05);
    assert_eq!(back.place, PlaceId(1));
    assert!(!back.created && back.loop_closed);
    let h = &back.top[0];
    assert!((h.motion_factor - prior1).abs() < 1e-12, "{} vs {prior1}", h.motion_factor);
    assert_eq!(h.observation_factor, 1.0);
    assert!((h.posterior - posterior1).abs() < 1e-12);
    assert!((back.new_place_probability - (1.0 - posterior1)).abs() < 1e-12);
    assert_eq!(h.matches[0].matched, Some(BAKERY));

    // The map recorded it all: two visits at p1, edges p1→p2 and p2→p1.
    assert_eq!(s.map.place(PlaceId(1)).unwrap().visits, 2);
    assert_eq!(s.map.place(PlaceId(1)).unwrap().classes[&BAKERY], 2);
    assert_eq!(s.map.transitions().len(), 2);
    assert_eq!(s.map.transition(PlaceId(2), PlaceId(1)).unwrap().displacement_in_map, Vector2::new(-29.0, 0.5));
    assert_eq!(s.steps, 3);
}

#[test]
fn staying_at_the_same_place_is_not_a_loop_closure() {
    let p = EngineParams::default();
    let mut s = MapState::new();
    run(&p, &mut s, &step(0.0, 0.0, BAKERY));
    let again = run(&p, &mut s, &step(0.5, 0.0, SUPERMARKET));
    assert!(!again.created && !again.loop_closed);
    assert_eq!(again.top[0].matches[0].relation, semmap_core::semantics::Relation::Sibling);
}

/// Two places 15 m apart; the walker comes back between them and says
/// "church". Semantics picks the church; without it the two split the
/// belief, neither passes τ = 0.5, and a spurious place is added.
#[test]
fn semantics_resolves_what_motion_alone_cannot() {
    // p1 bakery at 0, p2 church at 15 m, p3 supermarket at 40 m (each beyond
    // the gate of the last), then back to 7.5 m: equidistant from p1 and p2.
    let walk =
        [step(0.0, 0.0, BAKERY), step(15.0, 0.0, CHURCH), step(25.0, 0.0, SUPERMARKET), step(-32.5, 0.3, CHURCH)];
    let last = |semantic| {
        let p = EngineParams { semantic, ..Default::default() };
        let mut s = MapState::new();
        let outs: Vec<StepOutcome> = walk.iter().map(|i| run(&p, &mut s, i)).collect();
        (outs.last().unwrap().clone(), s.map.len())
    };
    let (sem, sem_places) = last(true);
    assert_eq!(sem.place, PlaceId(2));
    assert!(sem.loop_closed);
    let (plain, plain_places) = last(false);
    assert!(plain.created, "{plain:?}");
    assert_eq!((sem_places, plain_places), (3, 4));
}

fn random_walk(seed: u64, steps: usize, params: &EngineParams) -> (Vec<StepOutcome>, MapState) {
    random_walk_from(seed, steps, params, MapState::new())
}

#[test]
fn the_belief_sums_to_one_after_every_step() {
    for semantic in [true, false] {
        let p = EngineParams { semantic, top_k: 100, ..Default::default() };
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut s = MapState::new();
        for k in 0..300 {
            let input =
                step(rng.random_range(-40.0..40.0), rng.random_range(-40.0..40.0), ClassId(rng.random_range(0..7)));
            let out = localize(&p, &toy(), &mut s, &input).unwrap();
            assert!((s.belief.total() - 1.0).abs() < 1e-9, "step {k}: {}", s.belief.total());
            let shown: f64 = out.top.iter().map(|h| h.posterior).sum::<f64>() + out.new_place_probability;
            assert!((shown - 1.0).abs() < 1e-9 || out.top.len() == 100, "step {k}: {shown}");
        }
    }
}

#[test]
fn the_same_inputs_give_bit_identical_outputs() {
    let p = EngineParams::default();
    let (a, sa) = random_walk(42, 200, &p);
    let (b, sb) = random_walk(42, 200, &p);
    assert_eq!(serde_json::to_string(&a).unwrap(), serde_json::to_string(&b).unwrap());
    for (x, y) in a.iter().zip(&b) {
        for (hx, hy) in x.top.iter().zip(&y.top) {
            assert_eq!(hx.posterior.to_bits(), hy.posterior.to_bits());
        }
    }
    assert_eq!(sa.belief, sb.belief);
    assert!(sa.map.len() < 200, "a walk over 15 spots must recognise places: {}", sa.map.len());
}

#[test]
fn sparse_and_dense_prediction_agree_within_the_truncation_bound() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut truncated_somewhere = false;
    for trial in 0..20 {
        let mut map = TopoMap::new();
        for _ in 0..200 {
            map.add_place(Point2::new(rng.random_range(0.0..400.0), rng.random_range(0.0..400.0)));
        }
        let weights: Vec<(PlaceId, f64)> =
            (0..10).map(|_| (PlaceId(rng.random_range(1..=200)), rng.random_range(0.1..1.0))).collect();
        let belief = Belief::from_weights(weights, 0.0);
        let a = Vector2::new(rng.random_range(-50.0..50.0), rng.random_range(-50.0..50.0));
        let path = a.norm();
        let params = EngineParams { sigma0_m: rng.random_range(2.0..15.0), ..Default::default() };
        let sparse = predict_sparse(&map, &belief, a, path, &params);
        let dense = predict_dense(&map, &belief, a, path, &params);

        // The documented bound, computed from geometry alone: for each origin
        // j the gate drops weight Dⱼ = Σ_{dᵢⱼ > r} wᵢⱼ, which moves at most
        // 2·Dⱼ / Zⱼ(dense) of total variation.
        let sigma = params.sigma0_m + params.sigma_per_m * path;
        let r = params.gate_sigmas * sigma;
        let mut bound = 0.0;
        for &(j, pj) in belief.entries() {
            let q = map.place(j).unwrap().position_in_map + a;
            let (mut dropped, mut z) = (0.0, params.new_place_weight());
            for pl in map.places() {
                let d = (pl.position_in_map - q).norm();
                let w = (-d * d / (2.0 * sigma * sigma)).exp();
                z += w;
                if d > r {
                    dropped += w;
                }
            }
            bound += pj * 2.0 * dropped / z;
        }
        let get = |v: &[(PlaceId, f64)], id: PlaceId| v.iter().find(|e| e.0 == id).map(|e| e.1).unwrap_or(0.0);
        let mut tv = (sparse.new_place - dense.new_place).abs();
        for pl in map.places() {
            tv += (get(&sparse.existing, pl.id) - get(&dense.existing, pl.id)).abs();
        }
        assert!(tv <= bound + 1e-12, "trial {trial}: tv {tv} > bound {bound}");
        let total: f64 = sparse.existing.iter().map(|e| e.1).sum::<f64>() + sparse.new_place;
        assert!((total - 1.0).abs() < 1e-12);
        truncated_somewhere |= tv > 0.0;
    }
    assert!(truncated_somewhere, "the test must exercise the truncation");
}

fn snapshot(s: &MapState) -> String {
    let places: Vec<_> = s.map.places().collect();
    let edges = s.map.transitions();
    serde_json::to_string(&(
        places,
        edges,
        &s.belief,
        s.current,
        s.steps,
        s.heading_offset_rad.to_bits(),
        &s.trajectory,
    ))
    .unwrap()
}

#[test]
fn a_refused_step_changes_nothing() {
    let p = EngineParams::default();
    let mut s = MapState::new();
    run(&p, &mut s, &step(0.0, 0.0, BAKERY));
    run(&p, &mut s, &step(10.0, 0.0, CHURCH));
    let before = snapshot(&s);
    let bad = [
        (step(f64::NAN, 0.0, BAKERY), "dx_m"),
        (step(0.0, f64::INFINITY, BAKERY), "dy_m"),
        (StepInput { odometry: Odometry::Displacement { dx_m: 1.0, dy_m: 1.0 }, labels: vec![] }, "labels"),
        (step(1.0, 1.0, ClassId(99)), "labels[0].class = 99"),
        (
            StepInput {
                odometry: Odometry::Legs(vec![Leg::new(0.0, -5.0)]),
                labels: vec![ObservedLabel { class: BAKERY, word: "b".into() }],
            },
            "legs[0].distance_m",
        ),
    ];
    for (input, field) in &bad {
        let err = localize(&p, &toy(), &mut s, input).unwrap_err();
        assert!(err.to_string().contains(field), "{err}");
        assert_eq!(snapshot(&s), before);
    }
    let bad_params = EngineParams { threshold: 1.5, ..Default::default() };
    assert!(matches!(localize(&bad_params, &toy(), &mut s, &step(1.0, 0.0, BAKERY)), Err(StepError::Params(_))));
    assert_eq!(snapshot(&s), before);
}

#[derive(serde::Serialize, serde::Deserialize)]
struct Golden {
    description: String,
    ontology: String,
    params: EngineParams,
    steps: Vec<GoldenStep>,
    expected: Option<Vec<GoldenExpected>>,
}

#[derive(serde::Serialize, serde::Deserialize)]
struct GoldenStep {
    legs: Vec<(f64, f64)>,
    labels: Vec<String>,
}

#[derive(serde::Serialize, serde::Deserialize, Debug)]
struct GoldenExpected {
    place: u64,
    created: bool,
    loop_closed: bool,
    position: (f64, f64),
    new_place_probability: f64,
    /// (place, posterior, motion factor, observation factor, relation)
    top: Vec<(u64, f64, f64, f64, String)>,
}

/// The committed walk gives the committed places and probabilities.
#[test]
fn golden_trajectory_on_urban() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let file = root.join("tests/golden/urban_walk.json");
    let mut golden: Golden = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    let store = Store::new().unwrap();
    let o = Ontology::load_file(
        &store,
        NamedNode::new("urn:semmap:test:urban").unwrap(),
        &root.join(&golden.ontology),
        None,
    )
    .unwrap();
    let mut s = MapState::new();
    let mut got = Vec::new();
    for st in &golden.steps {
        let input = StepInput {
            odometry: Odometry::Legs(st.legs.iter().map(|&(h, d)| Leg::new(h, d)).collect()),
            labels: st
                .labels
                .iter()
                .map(|w| ObservedLabel { class: o.resolve_one(w, Some("en")).unwrap(), word: w.clone() })
                .collect(),
        };
        let out = localize(&golden.params, o.relations(), &mut s, &input).unwrap();
        got.push(GoldenExpected {
            place: out.place.0,
            created: out.created,
            loop_closed: out.loop_closed,
            position: (out.position_in_map.x, out.position_in_map.y),
            new_place_probability: out.new_place_probability,
            top: out
                .top
                .iter()
                .map(|h| {
                    (h.place.0, h.posterior, h.motion_factor, h.observation_factor, h.matches[0].relation.to_string())
                })
                .collect(),
        });
    }
    if std::env::var_os("SEMMAP_BLESS").is_some() {
        golden.expected = Some(got);
        std::fs::write(&file, serde_json::to_string_pretty(&golden).unwrap() + "\n").unwrap();
        return;
    }
    let expected = golden.expected.expect("golden file has expected values (bless with SEMMAP_BLESS=1)");
    assert_eq!(expected.len(), got.len());
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * (1.0 + b.abs());
    for (k, (e, g)) in expected.iter().zip(&got).enumerate() {
        assert_eq!((e.place, e.created, e.loop_closed), (g.place, g.created, g.loop_closed), "step {k}");
        assert!(close(e.position.0, g.position.0) && close(e.position.1, g.position.1), "step {k}: {g:?}");
        assert!(close(e.new_place_probability, g.new_place_probability), "step {k}: {g:?}");
        assert_eq!(e.top.len(), g.top.len(), "step {k}");
        for (he, hg) in e.top.iter().zip(&g.top) {
            assert_eq!((he.0, &he.4), (hg.0, &hg.4), "step {k}");
            assert!(close(he.1, hg.1) && close(he.2, hg.2) && close(he.3, hg.3), "step {k}: {hg:?} vs {he:?}");
        }
    }
    // What the walk is about, independent of the numbers: 5 places, the
    // second lap recognises all four corners.
    assert_eq!(s.map.len(), 5);
    assert_eq!(got.iter().filter(|g| g.loop_closed).count(), 5);
}

#[test]
fn the_heading_model_accepts_a_rotated_revisit_the_isotropic_one_gates_out() {
    // Place 2 is 50 m east of place 1; the walker reports 50 m at 30° off.
    let mut map = TopoMap::new();
    let p1 = map.add_place(Point2::new(0.0, 0.0));
    let p2 = map.add_place(Point2::new(50.0, 0.0));
    let belief = Belief::certain(p1);
    let t = 30f64.to_radians();
    let a = Vector2::new(50.0 * t.cos(), 50.0 * t.sin());
    let iso = EngineParams::default();
    assert!(predict_sparse(&map, &belief, a, 50.0, &iso).existing.iter().all(|e| e.0 != p2));
    let polar = EngineParams { heading_sd_rad: 0.3, ..Default::default() };
    let sparse = predict_sparse(&map, &belief, a, 50.0, &polar);
    // m² = 0 + (50·π/6)² / (8² + (0.3·50)²) by hand.
    let m2 = (50.0 * t).powi(2) / (64.0 + 225.0);
    let w = (-0.5 * m2).exp();
    let z = w + polar.new_place_weight();
    let got = sparse.existing.iter().find(|e| e.0 == p2).expect("p2 in the gate").1;
    assert!((got - w / z).abs() < 1e-12, "{got} vs {}", w / z);
    assert!((sparse.new_place - polar.new_place_weight() / z).abs() < 1e-12);
    // Dense and sparse agree exactly in this model (the same explicit gate).
    assert_eq!(sparse, predict_dense(&map, &belief, a, 50.0, &polar));
}

#[test]
fn the_run_of_created_places_widens_the_spread() {
    let params = EngineParams { semantic: false, ..Default::default() };
    let mut state = MapState::new();
    // Three places 100 m apart, each new (nothing within the gate).
    for _ in 0..3 {
        run(&params, &mut state, &step(100.0, 0.0, ClassId(4)));
    }
    assert_eq!(state.map.len(), 3);
    let from_last = Belief::certain(state.current.unwrap());
    let a = Vector2::new(-65.0, 0.0);
    // Place 2 is 35 m from the prediction; σ(65) = 9.5 m, so the default
    // gate (28.5 m) drops it.
    assert!(predict_sparse(&state.map, &from_last, a, 65.0, &params).existing.is_empty());
    // The run 1 → 2 → 3 has two links of σ(100) = 13 m: σ² = 9.5² + 2·13²,
    // a gate of 62 m: place 2 is in, place 3 (65 m) is not.
    let wide = EngineParams { run_sigma_scale: 1.0, ..params.clone() };
    let var: f64 = 90.25 + 2.0 * 169.0;
    let w = (-0.5 * 1225.0 / var).exp();
    let got = predict_sparse(&state.map, &from_last, a, 65.0, &wide);
    assert_eq!(got.existing.len(), 1);
    assert!((got.existing[0].1 - w / (w + wide.new_place_weight())).abs() < 1e-12);
    // Walking back to place 2 recognises it: a fix, so the run from it is
    // empty and the spread is the step's alone again.
    let out = run(&wide, &mut state, &step(-100.0, 0.0, ClassId(4)));
    assert_eq!(out.place, PlaceId(2));
    let from_fix = Belief::certain(PlaceId(2));
    assert_eq!(
        predict_sparse(&state.map, &from_fix, a, 60.0, &wide),
        predict_sparse(&state.map, &from_fix, a, 60.0, &EngineParams { run_sigma_scale: 1e-300, ..params })
    );
}

#[test]
fn keeping_the_belief_on_create_keeps_the_outvoted_places() {
    // 12 m on, Church where a Bakery was: place 1 is in the gate (m = 2.86)
    // with posterior ≈ 0.6 < τ = 0.7, so a new place.
    let keep = EngineParams { keep_belief_on_create: true, threshold: 0.7, ..Default::default() };
    let mut state = MapState::new();
    run(&keep, &mut state, &step(0.0, 0.0, ClassId(4)));
    let out = run(&keep, &mut state, &step(12.0, 0.0, ClassId(6)));
    assert!(out.created);
    assert_eq!(state.belief.entries().len(), 2);
    assert!((state.belief.probability(out.place) - out.new_place_probability).abs() < 1e-12);
    assert!((state.belief.probability(PlaceId(1)) - out.top[0].posterior).abs() < 1e-12);
    // The default forgets place 1.
    let plain = EngineParams { threshold: 0.7, ..Default::default() };
    let mut state = MapState::new();
    run(&plain, &mut state, &step(0.0, 0.0, ClassId(4)));
    let out = run(&plain, &mut state, &step(12.0, 0.0, ClassId(6)));
    assert!(out.created);
    assert_eq!(state.belief, Belief::certain(out.place));
}

/// A walk over 15 random spots with noisy two-leg odometry, from state `s`.
fn random_walk_from(seed: u64, steps: usize, params: &EngineParams, mut s: MapState) -> (Vec<StepOutcome>, MapState) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let spots: Vec<(Point2<f64>, ClassId)> = (0..15)
        .map(|_| {
            (Point2::new(rng.random_range(0.0..300.0), rng.random_range(0.0..300.0)), ClassId(rng.random_range(2..7)))
        })
        .collect();
    let mut at = 0usize;
    let mut outs = Vec::new();
    for _ in 0..steps {
        let next = rng.random_range(0..spots.len());
        let d = spots[next].0 - spots[at].0;
        let noise: Vector2<f64> = Vector2::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0));
        let input = StepInput {
            odometry: Odometry::Legs(vec![
                Leg::new(if d.x >= 0.0 { 0.0 } else { std::f64::consts::PI }, d.x.abs() + noise.x.abs()),
                Leg::new(std::f64::consts::FRAC_PI_2 * d.y.signum(), d.y.abs() + noise.y.abs()),
            ]),
            labels: vec![ObservedLabel { class: spots[next].1, word: "w".into() }],
        };
        outs.push(localize(params, &toy(), &mut s, &input).unwrap());
        at = next;
    }
    (outs, s)
}

/// With `heading_gain` 0 (the default, and what a params file without the
/// field gives) the offset is neither updated nor used: a walk is bit for
/// bit the same even from a state whose offset is not 0.
#[test]
fn heading_gain_zero_changes_nothing() {
    let from_json: EngineParams = serde_json::from_str("{}").unwrap();
    assert_eq!(from_json.heading_gain, 0.0);
    assert_eq!(from_json, EngineParams::default());
    let p = EngineParams::default();
    let (a, sa) = random_walk(42, 200, &p);
    assert_eq!(sa.heading_offset_rad.to_bits(), 0.0f64.to_bits());
    let (b, sb) = random_walk_from(42, 200, &p, MapState { heading_offset_rad: 0.3, ..MapState::new() });
    assert_eq!(serde_json::to_string(&a).unwrap(), serde_json::to_string(&b).unwrap());
    assert_eq!(sb.heading_offset_rad, 0.3);
    assert_eq!(snapshot(&sa), snapshot(&MapState { heading_offset_rad: 0.0, ..sb }));
    assert!(a.iter().filter(|o| o.loop_closed).count() > 10, "the walk must close loops");
}

/// A 100 m square, corners 1..4 seen as four different classes. Lap 1 is
/// walked without error, so the map is the true square; from then on every
/// leg's heading reads 10° too far counter-clockwise (a bias the map did
/// not see). The offset ψ̂ (rotation from odometry to map) must go to −10°.
fn biased_square(params: &EngineParams, laps: usize, displacements: bool) -> (Vec<StepOutcome>, Vec<f64>, MapState) {
    use std::f64::consts::{FRAC_PI_2, PI};
    let classes = [ClassId(2), ClassId(3), BAKERY, SUPERMARKET];
    // Heading of the leg into corner k from corner k − 1 (corner 0 follows 3).
    let headings = [-FRAC_PI_2, 0.0, FRAC_PI_2, PI];
    let bias = 10f64.to_radians();
    let mut s = MapState::new();
    let mut outs = Vec::new();
    let mut offsets = Vec::new();
    for k in 0..4 * laps + 1 {
        let corner = k % 4;
        let heading = if k == 0 { 0.0 } else { headings[corner] + if k > 4 { bias } else { 0.0 } };
        let distance_m = if k == 0 { 0.0 } else { 100.0 };
        let odometry = if displacements {
            Odometry::Displacement { dx_m: distance_m * heading.cos(), dy_m: distance_m * heading.sin() }
        } else {
            Odometry::Legs(vec![Leg::new(heading, distance_m)])
        };
        let input = StepInput { odometry, labels: vec![ObservedLabel { class: classes[corner], word: "w".into() }] };
        outs.push(localize(params, &toy(), &mut s, &input).unwrap());
        offsets.push(s.heading_offset_rad);
    }
    (outs, offsets, s)
}

#[test]
fn heading_gain_learns_a_constant_heading_bias_from_loop_closures() {
    let g = 0.3;
    let p = EngineParams { heading_gain: g, ..Default::default() };
    let (outs, offsets, s) = biased_square(&p, 5, false);
    assert_eq!(s.map.len(), 4, "every revisit is recognised: {outs:?}");
    assert!(outs[4..].iter().all(|o| o.loop_closed));
    // Hand-checked: no residual in lap 1; after n biased closures the
    // residual is (−10° − ψ̂) exactly, so ψ̂ₙ = −10°·(1 − (1 − g)ⁿ).
    for (k, &psi) in offsets.iter().enumerate() {
        let n = k.saturating_sub(4) as i32;
        let expected = -10f64.to_radians() * (1.0 - (1.0 - g).powi(n));
        assert!(
            (psi - expected).abs() < 1e-9,
            "step {k}: ψ̂ = {}°, expected {}°",
            psi.to_degrees(),
            expected.to_degrees()
        );
    }
    let last = offsets.last().unwrap().to_degrees();
    assert!((last + 10.0).abs() < 0.05, "after 4 biased laps ψ̂ = {last}°");

    // Without the gain the same walk keeps its 10° error (and ψ̂ stays 0):
    // the last revisit is predicted 17 m off the corner instead of on it.
    let (plain_outs, plain, _) = biased_square(&EngineParams::default(), 5, false);
    assert!(plain.iter().all(|&x| x == 0.0));
    let motion = |o: &[StepOutcome]| o.last().unwrap().top[0].motion_factor;
    assert!(motion(&outs) > 0.98 && motion(&plain_outs) < 0.98, "{} vs {}", motion(&outs), motion(&plain_outs));

    // Deterministic, and a displacement is rotated like its legs.
    let (outs2, offsets2, s2) = biased_square(&p, 5, false);
    assert_eq!(serde_json::to_string(&outs).unwrap(), serde_json::to_string(&outs2).unwrap());
    assert_eq!(
        offsets.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
        offsets2.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
    );
    assert_eq!(snapshot(&s), snapshot(&s2));
    let (_, offsets_d, _) = biased_square(&p, 5, true);
    for (a, b) in offsets.iter().zip(&offsets_d) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }
}

/// A refused step leaves the offset as it was; an accepted one records the
/// value it replaced.
#[test]
fn heading_offset_is_recorded_and_a_refused_step_keeps_it() {
    let p = EngineParams { heading_gain: 0.3, ..Default::default() };
    let (_, offsets, mut s) = biased_square(&p, 3, false);
    let psi = *offsets.last().unwrap();
    assert!(psi < -0.1, "{psi}");
    let bad = step(f64::NAN, 0.0, BAKERY);
    assert!(localize(&p, &toy(), &mut s, &bad).is_err());
    assert_eq!(s.heading_offset_rad.to_bits(), psi.to_bits());
    let bad_params = EngineParams { heading_gain: 2.0, ..Default::default() };
    let e = localize(&bad_params, &toy(), &mut s, &step(0.0, -100.0, ClassId(2))).unwrap_err();
    assert!(e.to_string().contains("heading_gain"), "{e}");
    assert_eq!(s.heading_offset_rad.to_bits(), psi.to_bits());
    // Corner 0 → corner 1 with the 10° bias: recognised, ψ̂ moves on.
    let input = StepInput {
        odometry: Odometry::Legs(vec![Leg::new(10f64.to_radians(), 100.0)]),
        labels: vec![ObservedLabel { class: ClassId(3), word: "w".into() }],
    };
    let (out, changes) = localize_recorded(&p, &toy(), &mut s, &input).unwrap();
    assert!(out.loop_closed, "{out:?}");
    assert_eq!(changes.heading_offset_before.to_bits(), psi.to_bits());
    assert_ne!(s.heading_offset_rad, psi);
}

/// The "not yet mapped" hypothesis as its own parameter: with it at the
/// gate (the default), a lone candidate inside the gate wins on motion
/// whatever is seen there; with it at 2σ and the gate at 4σ, a lone
/// candidate at 3σ is taken only when its labels fit.
#[test]
fn the_new_place_hypothesis_lets_labels_decide_a_lone_candidate() {
    // p1, a bakery at the origin; p2, a church 60 m east; then back west
    // to a prediction e metres east of p1, with |A| = 60 − e and
    // σ = 3 + 0.1·(60 − e), so e = kσ for e = 9k / (1 + 0.1k).
    let back_to = |params: &EngineParams, k: f64, seen: ClassId| {
        let mut s = MapState::new();
        run(params, &mut s, &step(0.0, 0.0, BAKERY));
        assert!(run(params, &mut s, &step(60.0, 0.0, CHURCH)).created);
        let e = 9.0 * k / (1.0 + 0.1 * k);
        run(params, &mut s, &step(e - 60.0, 0.0, seen))
    };
    let default = EngineParams::default();
    assert_eq!(default.new_place_sigmas, None);
    assert_eq!(default.new_place_weight(), (-4.5f64).exp(), "by default w₀ is the weight at the 3σ gate");
    for seen in [BAKERY, CHURCH] {
        let out = back_to(&default, 2.5, seen);
        assert!(out.loop_closed && out.place == PlaceId(1), "default, {seen:?} seen: motion alone decides");
    }
    let gate = EngineParams { new_place_sigmas: Some(2.0), gate_sigmas: 4.0, ..EngineParams::default() };
    assert!((gate.new_place_weight() - (-2.0f64).exp()).abs() < 1e-15);
    // w = exp(−3²/2), w₀ = exp(−2): the bakery seen again gives
    // P = w·1 / (w·1 + w₀·0.05) ≈ 0.62 > τ.
    let (w, w0) = ((-4.5f64).exp(), (-2.0f64).exp());
    let same = back_to(&gate, 3.0, BAKERY);
    assert!(same.loop_closed && same.place == PlaceId(1));
    assert!((same.top[0].posterior - w / (w + w0 * 0.05)).abs() < 1e-9, "{:?}", same.top[0]);
    // A church seen there instead: P = w·0.05 / (w·0.05 + w₀·0.05) ≈ 0.08.
    let other = back_to(&gate, 3.0, CHURCH);
    assert!(other.created && other.place == PlaceId(3));
    assert!((other.new_place_probability - w0 / (w + w0)).abs() < 1e-9);
    // Without semantics nothing can speak for the candidate.
    let blind = EngineParams { semantic: false, ..gate.clone() };
    assert!(back_to(&blind, 3.0, BAKERY).created);
    // And a τ that would make every step a new place is still refused.
    let bad = EngineParams { threshold: 0.999, new_place_sigmas: Some(0.5), ..EngineParams::default() };
    assert!(bad.validate().unwrap_err().to_string().contains("threshold"));
}

/// A square of 100 m sides walked three laps whose dead-reckoned heading
/// drifts 4° further counter-clockwise on every leg, each corner its own
/// class. Returns the outcomes, the inputs and the final state.
fn drifting_square(params: &EngineParams) -> (Vec<StepOutcome>, Vec<StepInput>, MapState) {
    use std::f64::consts::FRAC_PI_2;
    let classes = [ClassId(2), ClassId(3), BAKERY, SUPERMARKET];
    let mut s = MapState::new();
    let (mut outs, mut inputs) = (Vec::new(), Vec::new());
    for k in 0..13usize {
        let corner = k % 4;
        // Leg k goes from corner k − 1 to corner k: east, north, west, south.
        let heading = (k as f64 - 1.0) * FRAC_PI_2 + 4f64.to_radians() * k as f64;
        let legs = if k == 0 { vec![] } else { vec![Leg::new(heading, 100.0)] };
        let input = StepInput {
            odometry: Odometry::Legs(legs),
            labels: vec![ObservedLabel { class: classes[corner], word: "w".into() }],
        };
        outs.push(localize(params, &toy(), &mut s, &input).unwrap());
        inputs.push(input);
    }
    (outs, inputs, s)
}

#[test]
fn map_optimisation_moves_the_places_when_a_loop_closes() {
    let p = EngineParams { map_optimisation: true, gate_sigmas: 4.0, ..Default::default() };
    let (outs, inputs, s) = drifting_square(&p);
    assert_eq!(s.map.len(), 4, "every revisit is recognised: {outs:?}");
    // The first closure (back at the start after one lap) is tested,
    // accepted, and moves the places the lap created.
    let first = &outs[4];
    assert!(first.loop_closed && first.place == PlaceId(1));
    let check = first.closure.as_ref().expect("the first closure optimises");
    assert!(check.accepted && check.delta_chi2 > 0.0, "{check:?}");
    assert!(!first.moved.is_empty() && first.moved.iter().all(|(id, _)| id.0 > 1), "{:?}", first.moved);
    // The optimum turned the walker's frame back: ψ̂ is clockwise.
    assert!(s.heading_offset_rad < 0.0, "ψ̂ = {}", s.heading_offset_rad);
    // What each answer says moved is where the place is, until it moves again.
    let mut last_said = std::collections::BTreeMap::new();
    for o in &outs {
        for (id, at) in &o.moved {
            last_said.insert(*id, *at);
        }
    }
    for (id, at) in &last_said {
        assert_eq!(s.map.place(*id).unwrap().position_in_map, *at);
    }
    // The optimised square has the true one's shape more nearly than the
    // laid-down one. Shape, not place: which leg the drift happened on is
    // not observable, so the whole square may stay turned about the start.
    let truth: [(f64, f64); 4] = [(0.0, 0.0), (100.0, 0.0), (100.0, 100.0), (0.0, 100.0)];
    let error = |s: &MapState| -> f64 {
        let mut e = 0.0;
        for i in 0..4usize {
            for j in i + 1..4 {
                let at = |k: usize| s.map.place(PlaceId(k as u64 + 1)).unwrap().position_in_map;
                let want = (truth[i].0 - truth[j].0).hypot(truth[i].1 - truth[j].1);
                e += ((at(i) - at(j)).norm() - want).abs();
            }
        }
        e
    };
    let plain = EngineParams { heading_gain: 0.0, ..p.clone() };
    let mut laid = MapState::new();
    for input in &inputs[..4] {
        localize(&plain, &toy(), &mut laid, input).unwrap();
    }
    assert!(error(&s) < 0.5 * error(&laid), "distances {} m off in all, {} m as laid down", error(&s), error(&laid));

    // Every step, optimising ones included, is undone bit for bit, and a
    // snapshot (through JSON) goes on exactly as the live state.
    let mut live = MapState::new();
    for input in &inputs {
        let before = snapshot(&live);
        let (o, changes) = localize_recorded(&p, &toy(), &mut live, input).unwrap();
        let after = snapshot(&live);
        semmap_core::mapping::undo_step(&mut live, &o, changes);
        assert_eq!(snapshot(&live), before, "undo of step {}", live.steps + 1);
        localize(&p, &toy(), &mut live, input).unwrap();
        assert_eq!(snapshot(&live), after);
        let json = serde_json::to_string(&semmap_core::mapping::StateSnapshot::from(&live)).unwrap();
        let back: semmap_core::mapping::StateSnapshot = serde_json::from_str(&json).unwrap();
        assert_eq!(snapshot(&MapState::try_from(back).unwrap()), after);
    }
    assert_eq!(snapshot(&live), snapshot(&s));
    // Off, the engine neither keeps a trajectory nor moves anything.
    let (outs_off, _, s_off) = drifting_square(&EngineParams { gate_sigmas: 4.0, ..Default::default() });
    assert!(s_off.trajectory.is_empty() && outs_off.iter().all(|o| o.moved.is_empty() && o.closure.is_none()));
}

#[test]
fn a_closure_the_geometry_cannot_absorb_is_refused_and_moves_nothing() {
    // East 100 m twice, then back 160 m to a bakery seen at the start: the
    // motion gate (σ = 19 m) admits the start 40 m away and the labels pick
    // it, but with almost no heading drift allowed the map cannot bend 40 m.
    let p = EngineParams { map_optimisation: true, heading_drift_sd_rad: 0.001, ..Default::default() };
    let mut s = MapState::new();
    run(&p, &mut s, &step(0.0, 0.0, BAKERY));
    run(&p, &mut s, &step(100.0, 0.0, SUPERMARKET));
    run(&p, &mut s, &step(100.0, 0.0, CHURCH));
    let before: Vec<_> = s.map.places().map(|pl| pl.position_in_map).collect();
    let o = run(&p, &mut s, &step(-160.0, 0.0, BAKERY));
    assert_eq!(o.place, PlaceId(1), "the labels recognise the start: {o:?}");
    let check = o.closure.expect("the closure is tested");
    assert!(!check.accepted && check.delta_chi2 > 9.21, "{check:?}");
    assert!(o.moved.is_empty());
    assert_eq!(s.map.places().map(|pl| pl.position_in_map).collect::<Vec<_>>(), before);
    assert!(s.trajectory.last().unwrap().rejected, "the refusal is recorded");
    // A refused closure stays out of later optimisations: walking the same
    // way again is tested against the map without it.
    let again = run(&p, &mut s, &step(100.0, 0.0, SUPERMARKET));
    assert!(again.closure.as_ref().is_none_or(|c| c.delta_chi2 < 9.21), "{again:?}");
}

/// A walk back to a bakery that dead reckoning puts 20 m short: with the
/// fixed slope (σ = 3 + 0.1·80 = 11 m) the bakery is 1.8σ away and is
/// recognised; a walker that reports a tight odometry (σθ = 1 mrad, σ_d =
/// 0.5 m: σ = √((3 + 2·80·0.001)² + 0.5²) = 3.2 m) puts it 6.3σ away,
/// outside the 3σ gate, and a new place is laid down; one that reports
/// the prior's own drift gets the fixed slope back.
#[test]
fn a_reported_accuracy_sets_the_motion_spread() {
    let p = EngineParams::default();
    let leg = |h: f64, d: f64, sd: Option<(f64, f64)>| {
        let l = Leg::new(h, d);
        sd.map_or(l, |(a, b)| l.with_sd(a, b))
    };
    let walk = |sd: Option<(f64, f64)>| {
        let mut s = MapState::new();
        let mut out = Vec::new();
        for (legs, class) in
            [(vec![], BAKERY), (vec![leg(0.0, 100.0, sd)], CHURCH), (vec![leg(std::f64::consts::PI, 80.0, sd)], BAKERY)]
        {
            let input =
                StepInput { odometry: Odometry::Legs(legs), labels: vec![ObservedLabel { class, word: "w".into() }] };
            out.push(localize(&p, &toy(), &mut s, &input).unwrap());
        }
        out
    };
    let fixed = walk(None);
    assert!(!fixed[2].created && fixed[2].place == PlaceId(1), "{:?}", fixed[2]);
    let tight = walk(Some((0.001, 0.5)));
    assert!(tight[2].created && tight[2].place == PlaceId(3), "{:?}", tight[2]);
    assert!(tight[2].top.is_empty(), "the bakery is outside the gate");
    // σθ = q and σ_d = 0 on a one-leg step: σ = σ0 + (s/q)·L·q, the slope.
    let prior = walk(Some((p.heading_drift_sd_rad, 0.0)));
    assert_eq!(prior[2].place, fixed[2].place);
    let (a, b) = (&prior[2].top[0], &fixed[2].top[0]);
    assert!((a.motion_factor - b.motion_factor).abs() < 1e-12, "{} vs {}", a.motion_factor, b.motion_factor);
    assert!((a.posterior - b.posterior).abs() < 1e-12);
}

/// A bias that moves once per step is reported on the first leg only
/// (σθ, 0): the spread counts the random walk's variance per leg, so it is
/// the spread of both legs at σθ/√2, however the step's length is split.
#[test]
fn a_drift_reported_once_per_step_counts_as_its_rate_per_leg() {
    let p = EngineParams::default();
    let factor = |legs: Vec<Leg>| {
        let mut s = MapState::new();
        let first = StepInput {
            odometry: Odometry::Legs(vec![]),
            labels: vec![ObservedLabel { class: BAKERY, word: "w".into() }],
        };
        localize(&p, &toy(), &mut s, &first).unwrap();
        // A church 40 m east and 30 m north of the start, reached off by 12 m.
        s.map.add_place(Point2::new(40.0, 30.0));
        let input = StepInput {
            odometry: Odometry::Legs(legs),
            labels: vec![ObservedLabel { class: CHURCH, word: "w".into() }],
        };
        localize(&p, &toy(), &mut s, &input).unwrap().top.first().map(|h| h.motion_factor)
    };
    let q = 0.05;
    let once = factor(vec![Leg::new(0.0, 50.0).with_sd(q, 1.0), Leg::new(1.5, 20.0).with_sd(0.0, 1.0)]);
    let half = q / 2f64.sqrt();
    let spread = factor(vec![Leg::new(0.0, 50.0).with_sd(half, 1.0), Leg::new(1.5, 20.0).with_sd(half, 1.0)]);
    let (once, spread) = (once.expect("in the gate"), spread.expect("in the gate"));
    assert!((once - spread).abs() < 1e-12, "{once} vs {spread}");
}

/// Reported accuracies are checked like every other number: a negative,
/// NaN or beyond-π one is refused naming the leg and the field, and the
/// session is unchanged.
#[test]
fn a_bad_reported_accuracy_is_refused_and_changes_nothing() {
    let p = EngineParams::default();
    let mut s = MapState::new();
    run(&p, &mut s, &step(0.0, 0.0, BAKERY));
    let before = snapshot(&s);
    for (leg, field) in [
        (Leg::new(0.0, 10.0).with_sd(-0.1, 1.0), "legs[1].heading_sd_rad = -0.1"),
        (Leg::new(0.0, 10.0).with_sd(4.0, 1.0), "legs[1].heading_sd_rad = 4"),
        (Leg::new(0.0, 10.0).with_sd(0.1, f64::NAN), "legs[1].distance_sd_m = NaN"),
        (Leg { distance_sd_m: Some(-2.0), ..Leg::new(0.0, 10.0) }, "legs[1].distance_sd_m = -2"),
    ] {
        let input = StepInput {
            odometry: Odometry::Legs(vec![Leg::new(1.0, 5.0), leg]),
            labels: vec![ObservedLabel { class: CHURCH, word: "w".into() }],
        };
        let e = localize(&p, &toy(), &mut s, &input).unwrap_err();
        assert!(matches!(e, StepError::Odometry(_)), "{e}");
        assert!(e.to_string().contains(field), "{e} names {field}");
        assert_eq!(snapshot(&s), before);
    }
}
