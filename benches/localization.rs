//! One localization step against map size, and the sparse (gated, R-tree)
//! vs dense (every place) prediction of eq. 1.
//!
//! `cargo bench --profile dev --bench localization`. Reported per size N:
//! time per step; divide by N for ns per place (docs/simulation.md).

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

criterion_group!(benches, step_vs_map_size, sparse_vs_dense);
criterion_main!(benches);
