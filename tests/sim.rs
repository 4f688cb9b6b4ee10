//! The simulation framework: deterministic worlds and their file format, the
//! odometry noise's distribution, a perfect map without noise, the paper's
//! semantic < non-semantic ordering, and thread-count independence.

use std::path::Path;

use oxigraph::model::NamedNode;
use oxigraph::store::Store;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use semmap_core::mapping::Leg;
use semmap_ontology::Ontology;
use semmap_sim::experiment::{SigmaMode, SimParams, Variant, run_experiment, run_experiment_with, stream_rng};
use semmap_sim::walk::{NoiseDraws, WalkStep, noisy_legs, random_walk};
use semmap_sim::world::{Difficulty, GeneratorParams, StreetShape, TruePlace, WORLD_FORMAT, generate};
use semmap_sim::{
    Baseline, Drift, Family, HeadingNoise, OdometryNoise, PairedDiff, World, builtin_worlds, feature_classes, score,
};

fn urban() -> Ontology {
    let store = Store::new().unwrap();
    Ontology::load_file(&store, NamedNode::new("urn:test:urban").unwrap(), Path::new("ontologies/urban.ttl"), None)
        .unwrap()
}

fn default_variant() -> Variant {
    Variant::preset("default").unwrap()
}

#[test]
fn worlds_are_deterministic_per_seed_and_differ_across_seeds() {
    let f = feature_classes(&urban());
    let p = GeneratorParams::for_difficulty(Difficulty::Hard);
    let a = generate("w", Difficulty::Hard, &p, &f, 7).unwrap();
    let b = generate("w", Difficulty::Hard, &p, &f, 7).unwrap();
    let c = generate("w", Difficulty::Hard, &p, &f, 8).unwrap();
    assert_eq!(a, b);
    assert_ne!(a.places, c.places);
    assert_eq!(a.places.len(), 40);
    // Spacing and feature rules of the generator hold.
    for (i, p) in a.places.iter().enumerate() {
        assert!((1..=3).contains(&p.features.len()));
        for j in 0..i {
            assert!(a.distance(i, j) >= 18.0 * 0.9f64.powi(3), "places {i} and {j} too close");
        }
    }
    let all = builtin_worlds(&f).unwrap();
    assert_eq!(all.len(), 18);
    assert_eq!(all.iter().filter(|w| w.difficulty == Difficulty::Simple).count(), 6);
    assert_eq!(all, builtin_worlds(&f).unwrap());
}

#[test]
fn worlds_round_trip_through_their_file_format() {
    let f = feature_classes(&urban());
    let dir = tempfile::tempdir().unwrap();
    for w in builtin_worlds(&f).unwrap() {
        let path = dir.path().join(format!("{}.json", w.name));
        w.save(&path).unwrap();
        assert_eq!(World::load(&path).unwrap(), w);
    }
    // A broken file is refused with the rule it breaks.
    let mut w = builtin_worlds(&f).unwrap().remove(0);
    w.streets.retain(|s| s[0] != 0 && s[1] != 0);
    let e = World::from_json(&w.to_json(), "x.json").unwrap_err().to_string();
    assert!(e.contains("not connected"), "{e}");
    let e = World::from_json(r#"{"format": "semmap-world/1", "name": "x"}"#, "x.json").unwrap_err().to_string();
    assert!(e.contains("x.json"), "{e}");
}

fn straight_walk(legs: usize) -> Vec<WalkStep> {
    let leg = semmap_core::mapping::Leg::new(0.0, 10.0);
    vec![WalkStep { place: 0, legs: vec![leg; legs] }]
}

#[test]
fn odometry_noise_has_the_configured_distribution() {
    let n = 40_000;
    let walk = straight_walk(n);
    for (shape, e) in [(HeadingNoise::Uniform, 3.0), (HeadingNoise::Gaussian, 3.0)] {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let draws = NoiseDraws::draw(shape, n, &mut rng);
        let noise = OdometryNoise { heading: shape, length_sd: 0.02, ..OdometryNoise::default() };
        let legs = &noisy_legs(&walk, &draws, e, &noise)[0];
        // The bias is the running sum: its increments are the per-leg errors.
        let mut prev = 0.0;
        let eps: Vec<f64> = legs
            .iter()
            .map(|l| {
                let d = l.heading_rad.to_degrees() - prev;
                prev = l.heading_rad.to_degrees();
                d
            })
            .collect();
        let mean = eps.iter().sum::<f64>() / n as f64;
        let sd = (eps.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0)).sqrt();
        let want = shape.std_rad(e).to_degrees();
        assert!(mean.abs() < 4.0 * want / (n as f64).sqrt(), "{shape:?} mean {mean}");
        assert!((sd / want - 1.0).abs() < 0.02, "{shape:?} sd {sd} vs {want}");
        let within_1sd = eps.iter().filter(|x| x.abs() <= want).count() as f64 / n as f64;
        match shape {
            HeadingNoise::Uniform => {
                assert!(eps.iter().all(|x| x.abs() <= e + 1e-9));
                assert!((within_1sd - 1.0 / 3f64.sqrt()).abs() < 0.01, "{within_1sd}");
            }
            HeadingNoise::Gaussian => assert!((within_1sd - 0.6827).abs() < 0.01, "{within_1sd}"),
        }
        // Length: 10 m × (1 + N(0, 0.02²)).
        let lm = legs.iter().map(|l| l.distance_m).sum::<f64>() / n as f64;
        let ls = (legs.iter().map(|l| (l.distance_m - lm).powi(2)).sum::<f64>() / (n as f64 - 1.0)).sqrt();
        assert!((lm - 10.0).abs() < 0.01 && (ls / 0.2 - 1.0).abs() < 0.03, "{lm} {ls}");
    }
}

/// A 4 × 4 grid, 80 m apart, streets between grid neighbours.
fn grid_world(ontology: &Ontology) -> World {
    let f = feature_classes(ontology);
    let mut places = Vec::new();
    for i in 0..16 {
        places.push(TruePlace {
            id: i,
            x_m: 80.0 * (i % 4) as f64,
            y_m: 80.0 * (i / 4) as f64,
            features: vec![f[(i * 7) % f.len()].clone()],
        });
    }
    let mut streets = Vec::new();
    for i in 0..16 {
        if i % 4 < 3 {
            streets.push([i, i + 1]);
        }
        if i < 12 {
            streets.push([i, i + 4]);
        }
    }
    let w = World {
        format: WORLD_FORMAT.into(),
        name: "grid".into(),
        difficulty: Difficulty::Custom,
        seed: None,
        places,
        streets,
        street_shape: StreetShape::Manhattan,
    };
    w.validate().unwrap();
    w
}

#[test]
fn without_noise_both_modes_build_a_perfect_map() {
    let o = urban();
    let world = grid_world(&o);
    let sim = SimParams {
        runs_per_world: 3,
        error_levels_deg: vec![0.0],
        noise: OdometryNoise { heading: HeadingNoise::Uniform, length_sd: 0.0, ..OdometryNoise::default() },
        ..SimParams::default()
    };
    let out = run_experiment(&o, std::slice::from_ref(&world), &[default_variant()], &sim, &|| {}).unwrap();
    assert_eq!(out.runs.len(), 6);
    for r in &out.runs {
        assert_eq!(r.steps, 80);
        assert_eq!(r.metrics.ratio, 1.0, "{r:?}");
        assert_eq!(r.metrics.purity, 1.0, "{r:?}");
        assert_eq!((r.metrics.precision, r.metrics.recall), (1.0, 1.0), "{r:?}");
        assert!(r.metrics.final_error_m < 1e-6, "{r:?}");
    }
}

#[test]
fn semantic_beats_non_semantic_on_a_fixed_seed() {
    let o = urban();
    let f = feature_classes(&o);
    let worlds: Vec<World> = builtin_worlds(&f).unwrap().into_iter().filter(|w| w.name.ends_with("-1")).collect();
    let sim = SimParams { runs_per_world: 4, error_levels_deg: vec![3.0, 7.0], seed: 99, ..SimParams::default() };
    let out = run_experiment(&o, &worlds, &[default_variant()], &sim, &|| {}).unwrap();
    let mean = |semantic: bool, e: f64| {
        let v: Vec<f64> =
            out.runs.iter().filter(|r| r.semantic == semantic && r.error_deg == e).map(|r| r.metrics.ratio).collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    for e in [3.0, 7.0] {
        assert!(mean(true, e) < mean(false, e), "{e}°: {} vs {}", mean(true, e), mean(false, e));
    }
    assert!(mean(true, 7.0) > mean(true, 3.0), "the ratio grows with the error");
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let o = urban();
    let f = feature_classes(&o);
    let worlds: Vec<World> = builtin_worlds(&f).unwrap().into_iter().step_by(5).collect();
    let sim = SimParams { runs_per_world: 3, error_levels_deg: vec![5.0], ..SimParams::default() };
    let variants =
        [default_variant(), Variant { sigma: SigmaMode::Matched { horizon_legs: 4.0 }, ..default_variant() }];
    let with = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| run_experiment(&o, &worlds, &variants, &sim, &|| {}).unwrap())
    };
    let one = with(1);
    assert_eq!(one, with(2));
    assert_eq!(one, with(3));
}

#[test]
fn walks_cover_the_world_and_streams_are_independent() {
    let o = urban();
    let w = builtin_worlds(&feature_classes(&o)).unwrap().remove(0);
    let walk = random_walk(&w, 5 * w.places.len(), &mut stream_rng(1, &w.name, 0, 1));
    assert_eq!(walk.len(), 5 * w.places.len() + 1);
    let mut seen: Vec<usize> = walk.iter().map(|s| s.place).collect();
    seen.sort();
    seen.dedup();
    assert!(seen.len() as f64 >= 0.8 * w.places.len() as f64, "{} of {}", seen.len(), w.places.len());
    // Each step follows a street, as Manhattan legs (horizontal first).
    let adj = w.adjacency();
    for pair in walk.windows(2) {
        assert!(adj[pair[0].place].contains(&pair[1].place));
        assert!(pair[1].legs.len() <= 2);
    }
    assert_ne!(walk, random_walk(&w, 5 * w.places.len(), &mut stream_rng(1, &w.name, 1, 1)));
}

#[test]
fn metrics_by_hand() {
    // Places 0,0,1,1 on nodes 1,1,1,2: node 1 holds {0,0,1}, node 2 {1}.
    let m = score(&[(0, 1), (0, 1), (1, 1), (1, 2)], 0.0);
    assert_eq!((m.nodes, m.true_places), (2, 2));
    assert_eq!(m.ratio, 1.0);
    assert_eq!(m.purity, 0.75);
    // Pairs on one node: 3, of which same place: 1; pairs at one place: 2.
    assert!((m.precision - 1.0 / 3.0).abs() < 1e-12);
    assert_eq!(m.recall, 0.5);
    // F1 = 2·(1/3)(1/2) / (1/3 + 1/2) = 0.4. ARI: TP 1, A = 3, B = 2,
    // E = 3·2/C(4,2) = 1, so (1 − 1) / (2.5 − 1) = 0: no better than chance.
    assert!((m.f1 - 0.4).abs() < 1e-12);
    assert!(m.ari.abs() < 1e-12);
    // (node, place) pairs that occur: (1,0), (1,1), (2,1).
    assert_eq!((m.split_rate, m.merge_rate), (1.5, 1.5));
    // scikit-learn's documented example: adjusted_rand_score([0, 0, 1, 2],
    // [0, 0, 1, 1]) = 4/7.
    let m = score(&[(0, 0), (0, 0), (1, 1), (2, 1)], 0.0);
    assert!((m.ari - 4.0 / 7.0).abs() < 1e-12, "{m:?}");
    // The truth itself, with node ids of its own.
    let m = score(&[(0, 7), (1, 8), (0, 7), (2, 9), (1, 8)], 0.0);
    assert_eq!((m.f1, m.ari, m.split_rate, m.merge_rate, m.purity), (1.0, 1.0, 1.0, 1.0, 1.0));
}

#[test]
fn paired_differences_have_students_interval() {
    // Differences 1, 2, 3: mean 2, s = 1, t(0.975; 2) = 4.302652729911275.
    let d = PairedDiff::of([(1.0, 0.0), (2.5, 0.5), (3.0, 0.0)]);
    assert_eq!((d.n, d.mean), (3, 2.0));
    let h = d.half_width_95.unwrap();
    assert!((h - 4.302652729911275 / 3f64.sqrt()).abs() < 1e-9, "{h}");
    assert_eq!(d.sign(), 0, "the interval [-0.48, 4.48] covers 0");
    // Ten identical gains of 0.1 ± a little: clearly positive.
    let d = PairedDiff::of((0..10).map(|i| (0.5 + 0.1 + 0.001 * (i % 3) as f64, 0.5)));
    assert_eq!(d.sign(), 1);
    assert!(PairedDiff::of([(1.0, 0.0)]).half_width_95.is_none());
}

/// The degenerate mappers on the 18 built-in worlds: merging everything
/// and never recognising a place must score badly on F1, ARI and recall
/// (the ratio alone rates merging everything better than a perfect map),
/// and the engine must beat both.
#[test]
fn degenerate_mappers_cannot_score_well() {
    let o = urban();
    let worlds = builtin_worlds(&feature_classes(&o)).unwrap();
    let sim = SimParams { runs_per_world: 2, error_levels_deg: vec![1.0, 7.0], ..SimParams::default() };
    let variants = [default_variant()];
    let merge = run_experiment_with(&Baseline::MergeAll, &o, &worlds, &variants, &sim, &|| {}).unwrap();
    let never = run_experiment_with(&Baseline::NeverRecognise, &o, &worlds, &variants, &sim, &|| {}).unwrap();
    let engine = run_experiment(&o, &worlds, &variants, &sim, &|| {}).unwrap();
    for r in &merge.runs {
        let m = &r.metrics;
        assert_eq!(m.nodes, 1, "{r:?}");
        assert!(m.ratio < 1.0, "the ratio is fooled: {r:?}");
        assert!(m.f1 < 0.2, "merge everything: F1 {} on {} {}°", m.f1, r.world, r.error_deg);
        assert!(m.ari.abs() < 1e-9, "one block is chance agreement: {r:?}");
        assert_eq!(m.recall, 1.0);
        assert_eq!(m.merge_rate, m.true_places as f64);
    }
    for r in &never.runs {
        let m = &r.metrics;
        assert_eq!(m.nodes, r.steps + 1, "{r:?}");
        assert!(m.recall < 0.3, "never recognise: recall {} on {} {}°", m.recall, r.world, r.error_deg);
        assert!(m.f1 < 0.3 && m.ari.abs() < 0.05, "{r:?}");
        assert_eq!((m.purity, m.precision, m.merge_rate), (1.0, 1.0, 1.0));
    }
    for c in &engine.cells {
        let [m, n] = [&merge, &never].map(|b| b.cell(&c.variant, c.difficulty, c.error_deg, c.semantic).unwrap());
        assert!(c.f1.mean > m.f1.mean.max(n.f1.mean) + 0.3, "{c:?}");
        assert!(c.ari.mean > m.ari.mean.max(n.ari.mean) + 0.3, "{c:?}");
    }
}

/// A variant is paired with the reference run by run: the same walks, so
/// the reference against itself differs by exactly nothing, and the
/// reference's own cells carry no comparison.
#[test]
fn cells_pair_each_variant_with_the_reference() {
    let o = urban();
    let worlds = builtin_worlds(&feature_classes(&o)).unwrap();
    let sim = SimParams { runs_per_world: 2, error_levels_deg: vec![5.0], ..SimParams::default() };
    let twin = Variant { name: "twin".into(), ..default_variant() };
    let heading = Variant::preset("heading").unwrap();
    let out = run_experiment(&o, &worlds, &[twin, default_variant(), heading], &sim, &|| {}).unwrap();
    assert_eq!(out.reference.as_deref(), Some("default"), "default is the reference wherever it is listed");
    for c in &out.cells {
        match c.variant.as_str() {
            "default" => assert!(c.vs_reference.is_none()),
            "twin" => {
                let p = c.vs_reference.as_ref().unwrap();
                assert_eq!(p.against, "default");
                assert_eq!(p.f1.n, c.runs);
                for d in p.diffs() {
                    assert_eq!((d.mean, d.half_width_95), (0.0, Some(0.0)), "{c:?}");
                }
            }
            _ => {
                let p = c.vs_reference.as_ref().unwrap();
                let base = out.cell("default", c.difficulty, c.error_deg, c.semantic).unwrap();
                assert!((p.f1.mean - (c.f1.mean - base.f1.mean)).abs() < 1e-12, "{c:?}");
            }
        }
    }
    let csv = semmap_sim::report::cells_csv(&out);
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    for line in csv.lines().skip(1) {
        assert_eq!(line.split(',').count(), header.len(), "{line}");
    }
    let table = semmap_sim::report::comparison(&out);
    assert!(table.contains("Against \"default\", paired by walk"), "{table}");
}

/// Not a check: the `--compare` table on the 18 built-in worlds, for engine
/// settings given as preset names or variant JSON files in
/// `SEMMAP_COMPARE` (comma-separated), while the binary is not at hand.
/// `SEMMAP_COMPARE=default,tuned cargo test --test sim -- --ignored --nocapture compare_from_env`
#[test]
#[ignore]
fn compare_from_env() {
    let o = urban();
    let f = feature_classes(&o);
    let worlds = builtin_worlds(&f).unwrap();
    let spec = std::env::var("SEMMAP_COMPARE").unwrap_or_else(|_| "default".into());
    let variants: Vec<Variant> = spec
        .split(',')
        .map(|s| {
            Variant::preset(s)
                .unwrap_or_else(|| serde_json::from_str(&std::fs::read_to_string(s).expect(s)).expect("a variant"))
        })
        .collect();
    let out = run_experiment(&o, &worlds, &variants, &SimParams::default(), &|| {}).unwrap();
    println!("{}", semmap_sim::report::comparison(&out));
    for v in &variants {
        println!("{}: {:?}", v.name, semmap_sim::report::shape_checks(&out, &v.name));
    }
}

/// The `heading` preset (alias `heading-prototype`) is the engine's
/// `heading_gain` = 0.3 on defaults; in a variant file the gain is an
/// engine field.
#[test]
fn the_heading_preset_is_an_engine_setting() {
    use semmap_core::mapping::EngineParams;
    let h = Variant::preset("heading").unwrap();
    assert_eq!(h.engine, EngineParams { heading_gain: 0.3, ..EngineParams::default() });
    assert_eq!(h.sigma, SigmaMode::Engine);
    assert_eq!(Variant::preset("heading-prototype").unwrap().engine, h.engine);
    assert!(Variant::PRESETS.iter().all(|p| Variant::preset(p).is_some()));
    let v: Variant = serde_json::from_str(r#"{"name": "h", "engine": {"heading_gain": 0.5}}"#).unwrap();
    assert_eq!(v.engine.heading_gain, 0.5);
    assert!(serde_json::from_str::<Variant>(r#"{"name": "h", "heading_gain": 0.5}"#).is_err());
}

/// On a fixed seed, heading re-estimation keeps the map purer than the
/// default engine at ±5° (the full table: docs/simulation.md).
#[test]
fn heading_re_estimation_improves_purity_on_a_fixed_seed() {
    let o = urban();
    let f = feature_classes(&o);
    let worlds: Vec<World> = builtin_worlds(&f).unwrap().into_iter().filter(|w| w.name.ends_with("-1")).collect();
    let sim = SimParams { runs_per_world: 4, error_levels_deg: vec![5.0], seed: 99, ..SimParams::default() };
    let variants = [default_variant(), Variant::preset("heading").unwrap()];
    let out = run_experiment(&o, &worlds, &variants, &sim, &|| {}).unwrap();
    let purity = |name: &str| {
        let v: Vec<f64> =
            out.runs.iter().filter(|r| r.variant == name && r.semantic).map(|r| r.metrics.purity).collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    assert!(purity("heading") > purity("default"), "{} vs {}", purity("heading"), purity("default"));
}

/// On a seed no setting was tuned on, moving the places when a loop
/// closes gives better maps than `semantic-gate` at ±7°: higher pairwise
/// F1 and purity, semantic and not (the full table: docs/simulation.md).
#[test]
fn map_optimisation_improves_f1_and_purity_on_a_fixed_seed() {
    let o = urban();
    let f = feature_classes(&o);
    let worlds: Vec<World> = builtin_worlds(&f).unwrap().into_iter().filter(|w| w.name.ends_with("-1")).collect();
    let sim = SimParams { runs_per_world: 4, error_levels_deg: vec![7.0], seed: 99, ..SimParams::default() };
    let variants = [Variant::preset("semantic-gate").unwrap(), Variant::preset("optimised").unwrap()];
    let out = run_experiment(&o, &worlds, &variants, &sim, &|| {}).unwrap();
    for semantic in [true, false] {
        let mean = |name: &str, m: fn(&semmap_sim::RunMetrics) -> f64| {
            let v: Vec<f64> = out
                .runs
                .iter()
                .filter(|r| r.variant == name && r.semantic == semantic)
                .map(|r| m(&r.metrics))
                .collect();
            v.iter().sum::<f64>() / v.len() as f64
        };
        let (f1, purity) = (|m: &semmap_sim::RunMetrics| m.f1, |m: &semmap_sim::RunMetrics| m.purity);
        assert!(mean("optimised", f1) > mean("semantic-gate", f1), "semantic {semantic}: F1");
        assert!(mean("optimised", purity) > mean("semantic-gate", purity), "semantic {semantic}: purity");
    }
}

/// On the held-out family of long steps (up to 300 m between any two
/// places), a fixed slope of 0.1 m per metre is a spread of tens of metres
/// that takes distinct places for one: a walker that reports its
/// odometry's accuracy with every leg (`reported`) keeps them apart at ±1°,
/// where `optimised` merges (docs/simulation.md: purity 0.98 / 0.91 / 0.85
/// against ≥ 0.996 on 48 runs a cell). World seed and master seed are
/// ones no setting was tuned on.
#[test]
fn reported_accuracy_keeps_long_steps_apart() {
    let o = urban();
    let f = feature_classes(&o);
    let worlds: Vec<World> =
        Family::LongSteps.worlds(&f, 5).unwrap().into_iter().filter(|w| w.name.ends_with("-1")).collect();
    assert_eq!(worlds.len(), 3);
    let sim = SimParams { runs_per_world: 2, error_levels_deg: vec![1.0], seed: 99, ..SimParams::default() };
    let variants = [Variant::preset("optimised").unwrap(), Variant::preset("reported").unwrap()];
    assert_eq!(variants[1].sigma, SigmaMode::Reported);
    let out = run_experiment(&o, &worlds, &variants, &sim, &|| {}).unwrap();
    let mean = |name: &str, m: fn(&semmap_sim::RunMetrics) -> f64| {
        let v: Vec<f64> = out.runs.iter().filter(|r| r.variant == name && r.semantic).map(|r| m(&r.metrics)).collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let (f1, purity) = (|m: &semmap_sim::RunMetrics| m.f1, |m: &semmap_sim::RunMetrics| m.purity);
    assert!(mean("reported", purity) >= 0.97, "reported purity {}", mean("reported", purity));
    assert!(mean("reported", purity) > mean("optimised", purity), "purity");
    assert!(mean("reported", f1) > mean("optimised", f1), "F1");
}

/// The walker's report is the noise model's truth: σθ of the increment on
/// the legs where the bias moves (all of them per leg, the first of each
/// step per step), σ_d = `length_sd` × the measured length.
#[test]
fn reported_accuracy_is_the_noise_models() {
    let legs = vec![vec![Leg::new(0.0, 100.0), Leg::new(1.0, 50.0)]];
    let per_leg = OdometryNoise { heading: HeadingNoise::Uniform, length_sd: 0.01, drift: Drift::PerLeg };
    let r = semmap_sim::walk::reported_accuracy(&legs, 3.0, &per_leg);
    let sd = HeadingNoise::Uniform.std_rad(3.0);
    assert!((sd - 3f64.to_radians() / 3f64.sqrt()).abs() < 1e-15);
    assert_eq!(r[0][0], Leg::new(0.0, 100.0).with_sd(sd, 1.0));
    assert_eq!(r[0][1], Leg::new(1.0, 50.0).with_sd(sd, 0.5));
    let per_step = OdometryNoise { heading: HeadingNoise::Gaussian, drift: Drift::PerStep, ..per_leg };
    let r = semmap_sim::walk::reported_accuracy(&legs, 3.0, &per_step);
    assert_eq!(r[0][0].heading_sd_rad, Some(HeadingNoise::Gaussian.std_rad(3.0)));
    assert_eq!(r[0][1].heading_sd_rad, Some(0.0));
}

/// `semmap simulate` needs no repository: from an empty directory it runs
/// on the bundled `urban`, with exactly the numbers the file gives; an
/// unknown name is refused naming the bundled ones.
#[test]
fn simulate_runs_anywhere_on_the_bundled_ontology() {
    let bin = env!("CARGO_BIN_EXE_semmap");
    let empty = tempfile::tempdir().unwrap();
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("ontologies/urban.ttl");
    let run = |ontology: Option<&Path>| {
        let mut cmd = std::process::Command::new(bin);
        cmd.current_dir(empty.path())
            .args(["simulate", "--runs", "1", "--errors", "3", "--sigma", "engine", "--quiet"]);
        if let Some(o) = ontology {
            cmd.arg("--ontology").arg(o);
        }
        let out = cmd.output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8(out.stdout).unwrap()
    };
    let bundled = run(None);
    assert!(bundled.contains("simple") && bundled.contains("hard"), "{bundled}");
    // Every figure, without the last line (its timings differ run to run).
    let table = |s: &str| s.lines().filter(|l| !l.contains(" runs mapped in ")).collect::<Vec<_>>().join("\n");
    assert!(table(&bundled).contains("Purity") && table(&bundled).contains("±3°"), "{bundled}");
    assert_eq!(table(&bundled), table(&run(Some(&file))));
    let out = std::process::Command::new(bin)
        .current_dir(empty.path())
        .args(["simulate", "--ontology", "nowhere", "--runs", "1"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("\"nowhere\"") && err.contains("urban, indoor"), "{err}");
}

/// The held-out families: 18 valid worlds each, 6 per difficulty, the same
/// for the same seed, others for another, and of the shape they promise.
#[test]
fn held_out_families_have_their_shapes() {
    let f = feature_classes(&urban());
    let builtin = builtin_worlds(&f).unwrap();
    for family in Family::ALL {
        let a = family.worlds(&f, 7).unwrap();
        assert_eq!(a.len(), 18, "{family:?}");
        assert_eq!(a, family.worlds(&f, 7).unwrap(), "{family:?} is deterministic");
        for d in Difficulty::BUILT_IN {
            assert_eq!(a.iter().filter(|w| w.difficulty == d).count(), 6);
        }
        for w in &a {
            w.validate().unwrap();
        }
        if family == Family::BuiltIn {
            assert_eq!(a, builtin);
            continue;
        }
        assert_ne!(a, family.worlds(&f, 8).unwrap(), "{family:?}: another seed, other worlds");
        for w in &a {
            assert!(w.name.starts_with(family.name()), "{}", w.name);
            assert!(builtin.iter().all(|b| b.places != w.places), "{} repeats a built-in world", w.name);
        }
    }
    // Clustered lattices: 9 places per cluster, lattice neighbours at the pitch.
    for w in Family::ClusteredLattice.worlds(&f, 7).unwrap() {
        let (clusters, pitch) = match w.difficulty {
            Difficulty::Simple => (2, 25.0),
            Difficulty::Medium => (3, 20.0),
            _ => (4, 16.0),
        };
        assert_eq!(w.places.len(), 9 * clusters, "{}", w.name);
        assert!((w.distance(0, 1) - pitch).abs() < 0.02 && (w.distance(0, 3) - pitch).abs() < 0.02, "{}", w.name);
        assert!(w.streets.contains(&[0, 1]) && w.streets.contains(&[0, 3]));
    }
    // Oblique and long steps are walked straight, at angles off the axes;
    // long steps reach beyond 150 m.
    for family in [Family::Oblique, Family::LongSteps] {
        let w = &family.worlds(&f, 7).unwrap()[6];
        assert_eq!(w.street_shape, StreetShape::Straight);
        let walk = random_walk(w, 200, &mut stream_rng(1, &w.name, 0, 1));
        let legs: Vec<_> = walk.iter().flat_map(|s| &s.legs).collect();
        assert!(walk.iter().skip(1).all(|s| s.legs.len() == 1));
        let off_axis =
            legs.iter().filter(|l| (l.heading_rad / std::f64::consts::FRAC_PI_2).fract().abs() > 0.05).count();
        assert!(off_axis * 2 > legs.len(), "{family:?}: {off_axis} of {} legs off the axes", legs.len());
        if family == Family::LongSteps {
            assert!(legs.iter().any(|l| l.distance_m > 150.0));
            assert!(legs.iter().all(|l| l.distance_m <= 300.0 + 1e-9));
        }
    }
    // Doubled: twice the places of the built-in generator.
    let doubled = Family::Doubled.worlds(&f, 7).unwrap();
    for (w, b) in doubled.iter().zip(&builtin) {
        assert_eq!(w.places.len(), 2 * b.places.len());
    }
}

/// Per-step drift: a step's legs share one bias; per leg, each leg moves it.
#[test]
fn per_step_drift_moves_the_bias_once_per_step() {
    let walk: Vec<WalkStep> = (0..6)
        .map(|i| WalkStep {
            place: i,
            legs: if i == 0 { vec![] } else { vec![Leg::new(0.0, 10.0), Leg::new(1.0, 10.0)] },
        })
        .collect();
    let draws = NoiseDraws::draw(HeadingNoise::Uniform, 10, &mut ChaCha8Rng::seed_from_u64(3));
    let per_step = OdometryNoise { drift: Drift::PerStep, length_sd: 0.0, ..OdometryNoise::default() };
    let per_leg = OdometryNoise { drift: Drift::PerLeg, ..per_step.clone() };
    for (noise, shared) in [(per_step, true), (per_leg, false)] {
        for step in noisy_legs(&walk, &draws, 5.0, &noise).iter().skip(1) {
            let (b0, b1) = (step[0].heading_rad, step[1].heading_rad - 1.0);
            assert_eq!((b0 - b1).abs() < 1e-12, shared, "{noise:?}: {b0} vs {b1}");
        }
    }
}
