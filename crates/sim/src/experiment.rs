//! The experiment runner: worlds × runs × error levels × engine variants ×
//! {semantic, non-semantic}, in parallel, deterministic.
//!
//! # Common random numbers and determinism
//!
//! For each (world, run) three ChaCha8 streams are derived from the master
//! seed, the world's name and the run index: stream 1 draws the walk,
//! stream 2 the unit odometry noise, stream 3 the user's words. Every error
//! level scales the same unit noise, and every variant and both modes map
//! the same walk, legs and words, so differences between cells are the
//! method's alone. A (world, run) is one rayon task whose result depends on
//! nothing else, and results are collected in task order, so the output is
//! bit-identical whatever the thread count.

use std::collections::{BTreeMap, HashMap};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::mapper::{InProcess, Mapper, MapperError, MapperFactory};
use super::metrics::{MeanStd, PairedDiff, RunMetrics, score};
use super::user::{UserModel, utter};
use super::walk::{NoiseDraws, OdometryNoise, noisy_legs, random_walk, reported_accuracy};
use super::world::{Difficulty, World, WorldError};
use semmap_core::mapping::{DecisionRule, EngineParams, ParamError};
use semmap_core::semantics::ClassId;
use semmap_ontology::Ontology;

/// How the mapper's motion model σ is set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "snake_case")]
pub enum SigmaMode {
    /// As given in the variant's engine parameters (the engine's defaults,
    /// σ = 3 m + 0.1 · distance walked, unless changed), whatever the
    /// simulated noise.
    Engine,
    /// Matched to the error level: `sigma_per_m` = √(s² + H·σθ²), with s
    /// the relative length error, σθ the per-leg heading error's standard
    /// deviation in radians (e/√3 for uniform ±e, e for Gaussian σ = e) and
    /// H = `horizon_legs`: the heading bias is a random walk, so after H
    /// legs its spread is σθ·√H, and a displacement of d metres is off by
    /// about d·σθ·√H. `sigma0_m` is kept.
    Matched {
        /// H, legs of drift the model allows for.
        horizon_legs: f64,
    },
    /// The walker reports its odometry's accuracy with every leg, as the
    /// simulated noise really is ([`reported_accuracy`]: σθ of the heading
    /// increment, `length_sd` × length), and the engine predicts from it
    /// (the dead-reckoning covariance since the last fix) instead of the
    /// fixed slope. The engine's parameters are kept.
    Reported,
}

/// One engine configuration under test.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    /// Its name in tables and files.
    pub name: String,
    /// The engine's parameters (`semantic` is overridden per mode).
    #[serde(default)]
    pub engine: EngineParams,
    /// How σ is set.
    #[serde(default = "engine_sigma")]
    pub sigma: SigmaMode,
}

fn engine_sigma() -> SigmaMode {
    SigmaMode::Engine
}

impl Variant {
    /// The engine parameters for one mode and error level.
    pub fn params_for(&self, semantic: bool, e_deg: f64, noise: &OdometryNoise) -> EngineParams {
        let mut p = self.engine.clone();
        p.semantic = semantic;
        if let SigmaMode::Matched { horizon_legs } = self.sigma {
            let s = noise.heading.std_rad(e_deg);
            p.sigma_per_m = (noise.length_sd.powi(2) + horizon_legs * s * s).sqrt();
        }
        p
    }

    /// The legs this variant's walker sends at error level `e_deg`: as
    /// measured, with their accuracy under [`SigmaMode::Reported`].
    pub fn legs_for(
        &self,
        legs: &[Vec<semmap_core::mapping::Leg>],
        e_deg: f64,
        noise: &OdometryNoise,
    ) -> Vec<Vec<semmap_core::mapping::Leg>> {
        match self.sigma {
            SigmaMode::Reported => reported_accuracy(legs, e_deg, noise),
            SigmaMode::Engine | SigmaMode::Matched { .. } => legs.to_vec(),
        }
    }

    /// A built-in variant by name:
    /// * `default`: the engine's defaults (the paper's best-place rule,
    ///   τ = 0.5, σ = 3 m + 0.1/m).
    /// * `matched`: defaults with σ matched to the error level (H = 16).
    /// * `existing-mass`: defaults with the "not yet mapped" rule, τ = 0.5.
    /// * `tuned`: the best setting found (see docs/simulation.md).
    /// * `heading` (alias `heading-prototype`, its name when it was a
    ///   mapper-side prototype): defaults, engine σ, with the engine's heading
    ///   re-estimation at g = 0.3 ([`EngineParams::heading_gain`]).
    /// * `heading-0.5`, `heading-1`: the same with g = 0.5 and g = 1.
    /// * `semantic-gate`: `heading` with the "not yet mapped" hypothesis at
    ///   2σ ([`EngineParams::new_place_sigmas`]) and the gate at 4σ, so a
    ///   lone candidate beyond 2σ needs its labels to be taken (see
    ///   docs/simulation.md).
    /// * `optimised`: `semantic-gate` with map optimisation on loop closure
    ///   ([`EngineParams::map_optimisation`], its default heading drift
    ///   0.05 rad per leg and length error 0.02) in place of the heading
    ///   gain: places move when a loop closes (see docs/simulation.md).
    /// * `reported`: `optimised`, and the walker reports its odometry's
    ///   accuracy with every leg ([`SigmaMode::Reported`]): the motion
    ///   spread and the optimiser's factors come from it.
    pub fn preset(name: &str) -> Option<Variant> {
        let v = |engine: EngineParams, sigma: SigmaMode| Some(Variant { name: name.to_string(), engine, sigma });
        let d = EngineParams::default();
        match name {
            "default" => v(d, SigmaMode::Engine),
            "matched" => v(d, SigmaMode::Matched { horizon_legs: 16.0 }),
            "existing-mass" => v(EngineParams { rule: DecisionRule::ExistingMass, ..d }, SigmaMode::Engine),
            "tuned" => v(Variant::tuned_engine(), SigmaMode::Engine),
            "heading" | "heading-prototype" => v(EngineParams { heading_gain: 0.3, ..d }, SigmaMode::Engine),
            "heading-0.5" => v(EngineParams { heading_gain: 0.5, ..d }, SigmaMode::Engine),
            "heading-1" => v(EngineParams { heading_gain: 1.0, ..d }, SigmaMode::Engine),
            "semantic-gate" => v(
                EngineParams { heading_gain: 0.3, new_place_sigmas: Some(2.0), gate_sigmas: 4.0, ..d },
                SigmaMode::Engine,
            ),
            "optimised" => v(
                EngineParams { map_optimisation: true, new_place_sigmas: Some(2.0), gate_sigmas: 4.0, ..d },
                SigmaMode::Engine,
            ),
            "reported" => v(
                EngineParams { map_optimisation: true, new_place_sigmas: Some(2.0), gate_sigmas: 4.0, ..d },
                SigmaMode::Reported,
            ),
            _ => None,
        }
    }

    /// Names of the presets (`heading-prototype` is also accepted, an
    /// alias of `heading`).
    pub const PRESETS: [&'static str; 10] = [
        "default",
        "matched",
        "existing-mass",
        "tuned",
        "heading",
        "heading-0.5",
        "heading-1",
        "semantic-gate",
        "optimised",
        "reported",
    ];

    /// The engine parameters of the `tuned` preset: the "not yet mapped"
    /// rule (τ = 0.5 on the existing places' total mass) and a new-place
    /// likelihood of 0.01 (below the unrelated 0.05), engine σ. The best
    /// of the grid in docs/simulation.md at keeping purity.
    pub fn tuned_engine() -> EngineParams {
        EngineParams { rule: DecisionRule::ExistingMass, new_place_likelihood: Some(0.01), ..EngineParams::default() }
    }
}

/// Everything about a simulation except the engine.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimParams {
    /// Master seed [2024].
    pub seed: u64,
    /// Runs (walks) per world [8].
    pub runs_per_world: usize,
    /// S = this × N node-to-node steps [5, the paper's].
    pub steps_per_place: usize,
    /// Heading error levels e, degrees [1, 3, 5, 7].
    pub error_levels_deg: Vec<f64>,
    /// Odometry noise shape and length error.
    pub noise: OdometryNoise,
    /// The user's wording.
    pub user: UserModel,
}

impl Default for SimParams {
    fn default() -> Self {
        SimParams {
            seed: 2024,
            runs_per_world: 8,
            steps_per_place: 5,
            error_levels_deg: vec![1.0, 3.0, 5.0, 7.0],
            noise: OdometryNoise::default(),
            user: UserModel::default(),
        }
    }
}

/// The file form of a whole configuration (`--config FILE`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Simulation parameters.
    pub sim: SimParams,
    /// Engine variants; empty means `default` and `matched`.
    pub variants: Vec<Variant>,
}

/// A simulation that cannot run.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A world is invalid.
    #[error(transparent)]
    World(#[from] WorldError),
    /// A world's feature is not a class of the ontology.
    #[error("world {world:?}: feature {iri} is not a class of the ontology")]
    UnknownFeature {
        /// The world.
        world: String,
        /// The IRI.
        iri: String,
    },
    /// Engine parameters are invalid.
    #[error("variant {variant:?}: {source}")]
    Params {
        /// The variant.
        variant: String,
        /// Why.
        source: ParamError,
    },
    /// The mapper failed.
    #[error(transparent)]
    Mapper(#[from] MapperError),
    /// A simulation parameter is out of range.
    #[error("simulation parameter {0}")]
    Invalid(String),
}

/// One mapped run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Variant name.
    pub variant: String,
    /// World name.
    pub world: String,
    /// World difficulty.
    pub difficulty: Difficulty,
    /// Error level e, degrees.
    pub error_deg: f64,
    /// Run index within the world.
    pub run: usize,
    /// Semantic or non-semantic.
    pub semantic: bool,
    /// Node-to-node steps walked.
    pub steps: usize,
    /// The scores.
    pub metrics: RunMetrics,
}

/// The map of run 0 of a (variant, world, error, mode), for plots.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapSnapshot {
    /// Variant name.
    pub variant: String,
    /// World name.
    pub world: String,
    /// Error level, degrees.
    pub error_deg: f64,
    /// Mode.
    pub semantic: bool,
    /// Node positions, map frame (the start is the origin).
    pub nodes: Vec<[f64; 2]>,
}

/// A table cell: one variant, difficulty, error level and mode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// Variant name.
    pub variant: String,
    /// Difficulty.
    pub difficulty: Difficulty,
    /// Error level, degrees.
    pub error_deg: f64,
    /// Mode.
    pub semantic: bool,
    /// Runs aggregated.
    pub runs: usize,
    /// nodes / true places.
    pub ratio: MeanStd,
    /// Purity.
    pub purity: MeanStd,
    /// Pairwise precision.
    pub precision: MeanStd,
    /// Pairwise recall.
    pub recall: MeanStd,
    /// Pairwise F1.
    pub f1: MeanStd,
    /// Adjusted Rand index.
    pub ari: MeanStd,
    /// Nodes per true place.
    pub split_rate: MeanStd,
    /// True places per node.
    pub merge_rate: MeanStd,
    /// Final position error, metres.
    pub final_error_m: MeanStd,
    /// Paired against the reference variant's runs of the same cell (the
    /// same walks, words and noise); `None` for the reference itself.
    pub vs_reference: Option<VsReference>,
}

impl VsReference {
    /// The metrics compared, in the order of [`VsReference::diffs`].
    pub const METRICS: [&'static str; 6] = ["ratio", "purity", "f1", "ari", "split_rate", "merge_rate"];

    /// The differences, in the order of [`VsReference::METRICS`].
    pub fn diffs(&self) -> [PairedDiff; 6] {
        [self.ratio, self.purity, self.f1, self.ari, self.split_rate, self.merge_rate]
    }
}

/// One cell against the reference variant's same cell, run by run: each
/// metric's mean paired difference (this − reference) with its 95 %
/// interval ([`PairedDiff`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VsReference {
    /// The reference variant's name.
    pub against: String,
    /// Δ ratio (negative is fewer duplicate nodes).
    pub ratio: PairedDiff,
    /// Δ purity (positive is fewer merges).
    pub purity: PairedDiff,
    /// Δ pairwise F1.
    pub f1: PairedDiff,
    /// Δ adjusted Rand index.
    pub ari: PairedDiff,
    /// Δ nodes per true place.
    pub split_rate: PairedDiff,
    /// Δ true places per node.
    pub merge_rate: PairedDiff,
}

/// Everything a simulation produced.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// The simulation parameters.
    pub sim: SimParams,
    /// The variants, with their engine parameters.
    pub variants: Vec<Variant>,
    /// Every run, in deterministic order.
    pub runs: Vec<RunRecord>,
    /// Aggregates by (variant, difficulty, error, mode), sorted.
    pub cells: Vec<Cell>,
    /// The variant every other is paired against ([`reference_variant`]).
    pub reference: Option<String>,
    /// Maps of run 0, for plots.
    pub snapshots: Vec<MapSnapshot>,
}

impl Outcome {
    /// The cell for a key, if any.
    pub fn cell(&self, variant: &str, difficulty: Difficulty, error_deg: f64, semantic: bool) -> Option<&Cell> {
        self.cells.iter().find(|c| {
            c.variant == variant && c.difficulty == difficulty && c.error_deg == error_deg && c.semantic == semantic
        })
    }
}

/// SplitMix64: decorrelates nearby seeds.
fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The RNG of one stream of one (world, run): ChaCha8 seeded from the
/// master seed, an FNV-1a hash of the world's name and the run, on its own
/// ChaCha stream (1 walk, 2 noise, 3 words).
pub fn stream_rng(seed: u64, world: &str, run: usize, stream: u64) -> ChaCha8Rng {
    let name = world.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3));
    let mut rng = ChaCha8Rng::seed_from_u64(splitmix(splitmix(seed) ^ name) ^ splitmix(run as u64));
    rng.set_stream(stream);
    rng
}

/// One simulated episode of a (world, run): the truth and what the mapper
/// is told, before the error level is applied.
struct Episode {
    walk: Vec<super::walk::WalkStep>,
    draws: NoiseDraws,
    words: Vec<String>,
}

fn episode(world: &World, features: &[Vec<ClassId>], ontology: &Ontology, sim: &SimParams, run: usize) -> Episode {
    let steps = sim.steps_per_place * world.places.len();
    let walk = random_walk(world, steps, &mut stream_rng(sim.seed, &world.name, run, 1));
    let legs: usize = walk.iter().map(|s| s.legs.len()).sum();
    let draws = NoiseDraws::draw(sim.noise.heading, legs, &mut stream_rng(sim.seed, &world.name, run, 2));
    let mut rng = stream_rng(sim.seed, &world.name, run, 3);
    let words = walk.iter().map(|s| utter(ontology, &features[s.place], &sim.user, &mut rng)).collect();
    Episode { walk, draws, words }
}

/// Map one episode at one error level with one mapper; the visits' scores
/// and the final node positions.
pub fn map_episode<M: Mapper + ?Sized>(
    mapper: &mut M,
    world: &World,
    walk_places: &[usize],
    legs: &[Vec<semmap_core::mapping::Leg>],
    words: &[String],
) -> Result<(RunMetrics, Vec<[f64; 2]>), MapperError> {
    mapper.reset()?;
    let mut visits = Vec::with_capacity(walk_places.len());
    let mut last = None;
    for ((&place, legs), word) in walk_places.iter().zip(legs).zip(words) {
        let out = mapper.step(legs, std::slice::from_ref(word))?;
        visits.push((place, out.node));
        last = Some(out.position_m);
    }
    let final_error_m = match (last, walk_places.first(), walk_places.last()) {
        (Some(p), Some(&start), Some(&end)) => {
            let (s, e) = (&world.places[start], &world.places[end]);
            (p[0] - (e.x_m - s.x_m)).hypot(p[1] - (e.y_m - s.y_m))
        }
        _ => 0.0,
    };
    let nodes = mapper.nodes()?.into_iter().map(|n| n.1).collect();
    Ok((score(&visits, final_error_m), nodes))
}

/// Run the whole experiment with the in-process engine. `progress` is
/// called once per (world, run) finished, from any thread.
pub fn run_experiment(
    ontology: &Ontology,
    worlds: &[World],
    variants: &[Variant],
    sim: &SimParams,
    progress: &(dyn Fn() + Sync),
) -> Result<Outcome, SimError> {
    run_experiment_with(&InProcess, ontology, worlds, variants, sim, progress)
}

/// [`run_experiment`] with the mappers `factory` makes (the service, say):
/// the episodes, and so the numbers for the same mapper, are the same.
pub fn run_experiment_with(
    factory: &dyn MapperFactory,
    ontology: &Ontology,
    worlds: &[World],
    variants: &[Variant],
    sim: &SimParams,
    progress: &(dyn Fn() + Sync),
) -> Result<Outcome, SimError> {
    if sim.runs_per_world == 0 || sim.steps_per_place == 0 || sim.error_levels_deg.is_empty() {
        return Err(SimError::Invalid("runs_per_world, steps_per_place and error_levels_deg must be non-empty".into()));
    }
    if sim.error_levels_deg.iter().any(|e| !e.is_finite() || *e < 0.0)
        || !sim.noise.length_sd.is_finite()
        || sim.noise.length_sd < 0.0
    {
        return Err(SimError::Invalid("error levels and length_sd must be finite and >= 0".into()));
    }
    for v in variants {
        for &e in &sim.error_levels_deg {
            for semantic in [true, false] {
                v.params_for(semantic, e, &sim.noise)
                    .validate()
                    .map_err(|source| SimError::Params { variant: v.name.clone(), source })?;
            }
        }
    }
    // Features as class ids, checked once.
    let mut features: Vec<Vec<Vec<ClassId>>> = Vec::with_capacity(worlds.len());
    for w in worlds {
        w.validate()?;
        let mut per_place = Vec::with_capacity(w.places.len());
        for p in &w.places {
            let mut ids = Vec::with_capacity(p.features.len());
            for iri in &p.features {
                let id = ontology
                    .class_of_iri(iri)
                    .ok_or_else(|| SimError::UnknownFeature { world: w.name.clone(), iri: iri.clone() })?;
                ids.push(id);
            }
            per_place.push(ids);
        }
        features.push(per_place);
    }

    let tasks: Vec<(usize, usize)> =
        (0..worlds.len()).flat_map(|w| (0..sim.runs_per_world).map(move |r| (w, r))).collect();
    type TaskOut = (Vec<RunRecord>, Vec<MapSnapshot>);
    let results: Vec<Result<TaskOut, SimError>> = tasks
        .par_iter()
        .map(|&(wi, run)| {
            let world = &worlds[wi];
            let ep = episode(world, &features[wi], ontology, sim, run);
            let places: Vec<usize> = ep.walk.iter().map(|s| s.place).collect();
            let mut records = Vec::new();
            let mut snaps = Vec::new();
            for &e in &sim.error_levels_deg {
                let legs = noisy_legs(&ep.walk, &ep.draws, e, &sim.noise);
                for v in variants {
                    for semantic in [true, false] {
                        let params = v.params_for(semantic, e, &sim.noise);
                        let mut mapper = factory.make(ontology, params, &sim.user.lang)?;
                        let sent = v.legs_for(&legs, e, &sim.noise);
                        let (metrics, nodes) = map_episode(mapper.as_mut(), world, &places, &sent, &ep.words)?;
                        records.push(RunRecord {
                            variant: v.name.clone(),
                            world: world.name.clone(),
                            difficulty: world.difficulty,
                            error_deg: e,
                            run,
                            semantic,
                            steps: places.len() - 1,
                            metrics,
                        });
                        if run == 0 {
                            snaps.push(MapSnapshot {
                                variant: v.name.clone(),
                                world: world.name.clone(),
                                error_deg: e,
                                semantic,
                                nodes,
                            });
                        }
                    }
                }
            }
            progress();
            Ok((records, snaps))
        })
        .collect();
    let mut runs = Vec::new();
    let mut snapshots = Vec::new();
    for r in results {
        let (rec, snap) = r?;
        runs.extend(rec);
        snapshots.extend(snap);
    }
    let cells = aggregate(&runs, variants);
    let reference = reference_variant(variants).map(|v| v.name.clone());
    Ok(Outcome { sim: sim.clone(), variants: variants.to_vec(), runs, cells, reference, snapshots })
}

/// The variant the others are compared with: `default` when it is run,
/// else the first one given.
pub fn reference_variant(variants: &[Variant]) -> Option<&Variant> {
    variants.iter().find(|v| v.name == "default").or(variants.first())
}

/// Cells from runs, ordered by variant (as given), difficulty, error, mode
/// (semantic first); every cell but the reference variant's is paired with
/// the reference's same cell by (world, run).
pub fn aggregate(runs: &[RunRecord], variants: &[Variant]) -> Vec<Cell> {
    let order: BTreeMap<&str, usize> = variants.iter().enumerate().map(|(i, v)| (v.name.as_str(), i)).collect();
    // Keys use the error's bits so f64 can be ordered; levels are positive.
    let mut groups: BTreeMap<(usize, Difficulty, u64, bool), Vec<&RunRecord>> = BTreeMap::new();
    for r in runs {
        let vi = order.get(r.variant.as_str()).copied().unwrap_or(usize::MAX);
        groups.entry((vi, r.difficulty, r.error_deg.to_bits(), !r.semantic)).or_default().push(r);
    }
    let reference = reference_variant(variants).map(|v| v.name.as_str());
    // The reference's runs by (difficulty, error, mode, world, run).
    let base: HashMap<(Difficulty, u64, bool, &str, usize), &RunMetrics> = runs
        .iter()
        .filter(|r| Some(r.variant.as_str()) == reference)
        .map(|r| ((r.difficulty, r.error_deg.to_bits(), r.semantic, r.world.as_str(), r.run), &r.metrics))
        .collect();
    groups
        .into_values()
        .map(|g| {
            let m = |f: fn(&RunMetrics) -> f64| MeanStd::of(g.iter().map(|r| f(&r.metrics)));
            let vs_reference = reference.filter(|&name| g[0].variant != name).map(|name| {
                let paired: Vec<(&RunMetrics, &RunMetrics)> = g
                    .iter()
                    .filter_map(|r| {
                        let key = (r.difficulty, r.error_deg.to_bits(), r.semantic, r.world.as_str(), r.run);
                        base.get(&key).map(|b| (&r.metrics, *b))
                    })
                    .collect();
                let d = |f: fn(&RunMetrics) -> f64| PairedDiff::of(paired.iter().map(|(x, y)| (f(x), f(y))));
                VsReference {
                    against: name.to_string(),
                    ratio: d(|x| x.ratio),
                    purity: d(|x| x.purity),
                    f1: d(|x| x.f1),
                    ari: d(|x| x.ari),
                    split_rate: d(|x| x.split_rate),
                    merge_rate: d(|x| x.merge_rate),
                }
            });
            Cell {
                variant: g[0].variant.clone(),
                difficulty: g[0].difficulty,
                error_deg: g[0].error_deg,
                semantic: g[0].semantic,
                runs: g.len(),
                ratio: m(|x| x.ratio),
                purity: m(|x| x.purity),
                precision: m(|x| x.precision),
                recall: m(|x| x.recall),
                f1: m(|x| x.f1),
                ari: m(|x| x.ari),
                split_rate: m(|x| x.split_rate),
                merge_rate: m(|x| x.merge_rate),
                final_error_m: m(|x| x.final_error_m),
                vs_reference,
            }
        })
        .collect()
}
