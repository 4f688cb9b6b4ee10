//! One localization step against map size, and the sparse (gated, R-tree)
//! vs dense (every place) prediction of eq. 1.
//!
//! `cargo bench --profile dev --bench localization`. Reported per size N:
//! time per step; divide by N for ns per place (docs/simulation.md).
//!
//! Map optimisation (`EngineParams::map_optimisation`): a session of 5,000
//! steps over 1,024 places is walked once with it on, and the amortised
//! cost per step, the closures optimised and the slowest one are printed;
//! then criterion times one closing step on that session beside the same
//! step with optimisation off (the plain step). Under `cargo test` (no
//! `--bench`) the session is 500 steps over 100 places.

use std::collections::BTreeMap;
use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::{Point2, Vector2};
use semmap_core::mapping::{
    Belief, EngineParams, MapState, ObservedLabel, Odometry, Place, PlaceId, StepInput, TopoMap, localize,
    predict_dense, predict_sparse,
};
use semmap_core::semantics::{ClassId, RelationTable};

/// A two-level taxonomy: root 0, 8 categories, 64 leaves.
fn relations() -> RelationTable {
    let mut edges = Vec::new();
    for c in 1..=8u32 {
        edges.push((ClassId(c), ClassId(0)));
        for k in 0..8u32 {
            let leaf = ClassId(9 + (c - 1) * 8 + k);
            edges.push((leaf, ClassId(c)));
        }
    }
    edges.sort();
    RelationTable::new(73, &edges)
}

/// N places on a square grid 25 m apart, each with one leaf class.
fn map_of(n: usize) -> TopoMap {
    let side = (n as f64).sqrt().ceil() as usize;
    let mut map = TopoMap::new();
    for i in 0..n {
        let id = map.next_id();
        let mut classes = BTreeMap::new();
        classes.insert(ClassId(9 + (i % 64) as u32), 1);
        map.insert_place(Place {
            id,
            position_in_map: Point2::new(25.0 * (i % side) as f64, 25.0 * (i / side) as f64),
            classes,
            words: BTreeMap::new(),
            visits: 1,
        });
    }
    map
}

fn step_vs_map_size(c: &mut Criterion) {
    let rel = relations();
    let params = EngineParams::default();
    let mut g = c.benchmark_group("localize_step_sparse");
    g.sample_size(20).measurement_time(Duration::from_secs(2)).warm_up_time(Duration::from_millis(300));
    for n in [100usize, 1_000, 10_000, 100_000] {
        let mut state = MapState::new();
        state.map = map_of(n);
        let here = PlaceId((n / 2) as u64 + 1);
        state.belief = Belief::certain(here);
        state.current = Some(here);
        let class = *state.map.place(here).unwrap().classes.keys().next().unwrap();
        // 25 m east and back in turn: a recognised place every step, so the
        // map keeps its size and the belief stays a realistic handful.
        let east = StepInput {
            odometry: Odometry::Displacement { dx_m: 25.0, dy_m: 0.0 },
            labels: vec![ObservedLabel { class: ClassId(9 + ((n / 2 + 1) % 64) as u32), word: "x".into() }],
        };
        let west = StepInput {
            odometry: Odometry::Displacement { dx_m: -25.0, dy_m: 0.0 },
            labels: vec![ObservedLabel { class, word: "y".into() }],
        };
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                // From `here` go east, from its neighbour come back.
                let input = if state.current == Some(here) { &east } else { &west };
                black_box(localize(&params, &rel, &mut state, input).unwrap());
            })
        });
        assert_eq!(state.map.len(), n, "steps must recognise, not create");
    }
    g.finish();
}

fn sparse_vs_dense(c: &mut Criterion) {
    let params = EngineParams::default();
    let a = Vector2::new(25.0, 0.0);
    for (name, dense) in [("predict_sparse", false), ("predict_dense", true)] {
        let mut g = c.benchmark_group(name);
        g.sample_size(20).measurement_time(Duration::from_secs(1)).warm_up_time(Duration::from_millis(200));
        for n in [100usize, 500, 1_000, 2_000] {
            let map = map_of(n);
            // A belief over 10 places, as after an ambiguous step.
            let belief =
                Belief::from_weights((0..10).map(|k| (PlaceId((n / 2 + k) as u64), 0.1)).collect(), params.prune_below);
            g.throughput(Throughput::Elements(n as u64));
            g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
                b.iter(|| {
                    if dense {
                        black_box(predict_dense(&map, &belief, a, 25.0, &params))
                    } else {
                        black_box(predict_sparse(&map, &belief, a, 25.0, &params))
                    }
                })
            });
        }
        g.finish();
    }
}

/// A session walked with map optimisation on: a snake over a side × side
/// grid of 25 m pitch (every place created, each with its own leaf class
/// as far as the 64 leaves go), then random steps to grid neighbours until
/// `steps` (recognitions, most of them loop closures). Dead reckoning
/// drifts as a random walk of up to ±1° per leg and lengths are 1 % off,
/// so closures disagree with the map and many are optimised (some
/// recognitions are wrong, as on a real walk, and their closures refused).
/// Returns the session, the inputs' wall time per step, how many steps
/// optimised and the slowest step.
fn optimised_session(side: usize, steps: usize, params: &EngineParams) -> (MapState, Duration, usize, Duration) {
    use rand::{Rng, SeedableRng};
    let rel = relations();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let class_of = |cell: usize| ClassId(9 + ((cell * 7 + cell / side) % 64) as u32);
    let mut path = Vec::with_capacity(steps + 1);
    for row in 0..side {
        for k in 0..side {
            path.push(row * side + if row % 2 == 0 { k } else { side - 1 - k });
        }
    }
    while path.len() < steps + 1 {
        let at = *path.last().unwrap();
        let (r, c) = (at / side, at % side);
        let next = match rng.random_range(0..4) {
            0 if c + 1 < side => at + 1,
            1 if c > 0 => at - 1,
            2 if r + 1 < side => at + side,
            3 if r > 0 => at - side,
            _ => continue,
        };
        path.push(next);
    }
    let mut state = MapState::new();
    let (mut bias, mut optimised, mut slowest) = (0.0f64, 0, Duration::ZERO);
    let started = std::time::Instant::now();
    for k in 0..path.len().min(steps + 1) {
        let legs = if k == 0 {
            vec![]
        } else {
            let (a, b) = (path[k - 1], path[k]);
            let dx = 25.0 * ((b % side) as f64 - (a % side) as f64);
            let dy = 25.0 * ((b / side) as f64 - (a / side) as f64);
            bias += rng.random_range(-1.0..1.0) * 1f64.to_radians();
            vec![semmap_core::mapping::Leg::new(dy.atan2(dx) + bias, 25.0 * (1.0 + 0.01 * rng.random_range(-1.0..1.0)))]
        };
        let input = StepInput {
            odometry: Odometry::Legs(legs),
            labels: vec![ObservedLabel { class: class_of(path[k]), word: "x".into() }],
        };
        let t = std::time::Instant::now();
        let o = localize(params, &rel, &mut state, &input).unwrap();
        slowest = slowest.max(t.elapsed());
        optimised += usize::from(o.closure.is_some());
    }
    let per_step = started.elapsed() / (steps as u32 + 1);
    (state, per_step, optimised, slowest)
}

fn map_optimisation(c: &mut Criterion) {
    let full = std::env::args().any(|a| a == "--bench");
    let (side, steps) = if full { (32, 5_000) } else { (10, 500) };
    let on = EngineParams { map_optimisation: true, gate_sigmas: 4.0, ..Default::default() };
    let (state, per_step, optimised, slowest) = optimised_session(side, steps, &on);
    println!(
        "map optimisation: {steps} steps, {} places: {:.3} ms per step amortised, {optimised} closures optimised, slowest step {:.1} ms",
        state.map.len(),
        per_step.as_secs_f64() * 1e3,
        slowest.as_secs_f64() * 1e3
    );
    // One closing step: from the current place to a neighbour it was
    // mapped beside, 3 m off (a whitened residual of about 1, so it
    // optimises), and the same step with optimisation off.
    let rel = relations();
    let here = state.current.unwrap();
    let at = state.map.place(here).unwrap().position_in_map;
    let (target, d) = state
        .map
        .places()
        .filter(|p| p.id != here)
        .map(|p| (p, p.position_in_map - at))
        .filter(|(_, d)| (d.norm() - 25.0).abs() < 5.0)
        .min_by(|x, y| x.1.norm().total_cmp(&y.1.norm()).then(x.0.id.cmp(&y.0.id)))
        .map(|(p, d)| (p.clone(), d))
        .expect("a neighbour");
    // With optimisation on, the engine turns the odometry by the session's
    // heading estimate ψ̂, so that step is given the displacement turned
    // back by it: both steps predict the same point.
    let input = |psi: f64| {
        let (sin, cos) = (-psi).sin_cos();
        let (x, y) = (d.x + 3.0, d.y - 3.0);
        StepInput {
            odometry: Odometry::Displacement { dx_m: cos * x - sin * y, dy_m: sin * x + cos * y },
            labels: vec![ObservedLabel { class: *target.classes.keys().next().unwrap(), word: "x".into() }],
        }
    };
    let off = EngineParams { map_optimisation: false, ..on.clone() };
    let mut g = c.benchmark_group("closing_step");
    g.sample_size(10).measurement_time(Duration::from_secs(3)).warm_up_time(Duration::from_millis(300));
    for (name, params, input) in [("plain", &off, input(0.0)), ("optimised", &on, input(state.heading_offset_rad))] {
        g.bench_function(name, |b| {
            b.iter_batched(
                || state.clone(),
                |mut s| {
                    let o = localize(params, &rel, &mut s, &input).unwrap();
                    assert_eq!(o.closure.is_some(), params.map_optimisation, "only the optimised step optimises");
                    assert_eq!(o.place, target.id, "the step recognises the neighbour");
                    // The state is returned, so criterion drops it outside
                    // the measurement.
                    black_box((o, s))
                },
                criterion::BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

criterion_group!(benches, step_vs_map_size, sparse_vs_dense, map_optimisation);
criterion_main!(benches);
