//! Simulated worlds: true places with their features and the streets between
//! them, the deterministic generator of the 18 built-in worlds, and the JSON
//! file format.
//!
//! # File format (`semmap-world/1`)
//!
//! ```json
//! {
//!   "format": "semmap-world/1",
//!   "name": "simple-1",
//!   "difficulty": "simple",
//!   "seed": 12345,
//!   "places": [
//!     { "id": 0, "x_m": 12.5, "y_m": -40.0,
//!       "features": ["https://w3id.org/semmap/ontology/urban#Bakery"] }
//!   ],
//!   "streets": [[0, 1], [1, 2]]
//! }
//! ```
//!
//! * `places[i].id` must be `i` (ids are indices); positions are metres in
//!   a world frame (x east, y north); `features` are 1 to 3 class IRIs of the
//!   ontology the simulation runs with.
//! * `streets` are undirected pairs of place ids; the street graph must be
//!   connected (the walker must be able to reach every place). A street is
//!   walked Manhattan-like: first the horizontal leg, then the vertical one;
//!   with `"street_shape": "straight"` (optional) as one leg along its
//!   bearing, at whatever angle.
//! * `difficulty` (`simple`, `medium`, `hard`, or `custom`) and `seed` are
//!   informative; `seed` is absent for hand-made worlds.

use std::collections::BTreeSet;
use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The format tag of world files.
pub const WORLD_FORMAT: &str = "semmap-world/1";

/// How hard a world is: its topology (paper, §3: "maps containing many
/// places situated close to each other" are complex).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Difficulty {
    /// Few places, far apart.
    Simple,
    /// More places, closer, some clustering.
    Medium,
    /// Many places close to each other, strongly clustered.
    Hard,
    /// A world from a file that is none of the built-in kinds.
    Custom,
}

impl Difficulty {
    /// The three built-in difficulties, in table order.
    pub const BUILT_IN: [Difficulty; 3] = [Difficulty::Simple, Difficulty::Medium, Difficulty::Hard];

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Difficulty::Simple => "simple",
            Difficulty::Medium => "medium",
            Difficulty::Hard => "hard",
            Difficulty::Custom => "custom",
        }
    }
}

impl std::fmt::Display for Difficulty {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// How the walker walks a street.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StreetShape {
    /// East/west first, then north/south: a city grid (the built-in worlds).
    #[default]
    Manhattan,
    /// One straight leg along the street's bearing: streets at any angle,
    /// so snapping headings to the axes cannot help.
    Straight,
}

impl StreetShape {
    fn is_manhattan(&self) -> bool {
        *self == StreetShape::Manhattan
    }
}

/// One true place.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruePlace {
    /// Its index in [`World::places`].
    pub id: usize,
    /// East, metres.
    pub x_m: f64,
    /// North, metres.
    pub y_m: f64,
    /// Class IRIs of what can be seen here (1 to 3).
    pub features: Vec<String>,
}

/// A world: the ground truth a simulation walks in.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct World {
    /// Always [`WORLD_FORMAT`].
    pub format: String,
    /// A name for tables and plots.
    pub name: String,
    /// Its difficulty class.
    pub difficulty: Difficulty,
    /// The generator seed, for generated worlds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// The places; `places[i].id == i`.
    pub places: Vec<TruePlace>,
    /// Undirected streets between place ids, each once, smaller id first.
    pub streets: Vec<[usize; 2]>,
    /// How streets are walked [manhattan].
    #[serde(default, skip_serializing_if = "StreetShape::is_manhattan")]
    pub street_shape: StreetShape,
}

/// A world that cannot be used, or a world file that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    /// Reading or writing the file failed.
    #[error("world file {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not valid JSON for the schema.
    #[error("world file {path} is not a valid {WORLD_FORMAT} document: {source}")]
    Json {
        /// The file.
        path: String,
        /// The cause.
        source: serde_json::Error,
    },
    /// The content breaks a rule of the schema.
    #[error("invalid world {name:?}: {message}")]
    Invalid {
        /// The world's name.
        name: String,
        /// Which rule and where.
        message: String,
    },
}

impl World {
    /// Check the schema's rules (see the module docs).
    pub fn validate(&self) -> Result<(), WorldError> {
        let bad = |message: String| Err(WorldError::Invalid { name: self.name.clone(), message });
        if self.format != WORLD_FORMAT {
            return bad(format!("format is {:?}, expected {WORLD_FORMAT:?}", self.format));
        }
        if self.places.is_empty() {
            return bad("places is empty".into());
        }
        for (i, p) in self.places.iter().enumerate() {
            if p.id != i {
                return bad(format!("places[{i}].id is {}, expected {i}", p.id));
            }
            if !p.x_m.is_finite() || !p.y_m.is_finite() {
                return bad(format!("places[{i}] has a non-finite position"));
            }
            if p.features.is_empty() || p.features.len() > 3 {
                return bad(format!("places[{i}] has {} features, expected 1 to 3", p.features.len()));
            }
        }
        let n = self.places.len();
        for (k, &[a, b]) in self.streets.iter().enumerate() {
            if a >= n || b >= n || a == b {
                return bad(format!("streets[{k}] = [{a}, {b}] is not a pair of distinct place ids < {n}"));
            }
        }
        if n > 1 && self.streets.is_empty() {
            return bad("streets is empty".into());
        }
        // Connectivity by a flood fill from place 0.
        let adj = self.adjacency();
        let mut seen = vec![false; n];
        let mut stack = vec![0usize];
        seen[0] = true;
        while let Some(i) = stack.pop() {
            for &j in &adj[i] {
                if !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        if let Some(i) = seen.iter().position(|s| !s) {
            return bad(format!("the street graph is not connected: place {i} cannot be reached from place 0"));
        }
        Ok(())
    }

    /// Street neighbours of every place, sorted.
    pub fn adjacency(&self) -> Vec<Vec<usize>> {
        let mut adj = vec![BTreeSet::new(); self.places.len()];
        for &[a, b] in &self.streets {
            if a < adj.len() && b < adj.len() {
                adj[a].insert(b);
                adj[b].insert(a);
            }
        }
        adj.into_iter().map(|s| s.into_iter().collect()).collect()
    }

    /// Euclidean distance between two places, metres.
    pub fn distance(&self, a: usize, b: usize) -> f64 {
        let (p, q) = (&self.places[a], &self.places[b]);
        (p.x_m - q.x_m).hypot(p.y_m - q.y_m)
    }

    /// Parse a world from JSON text and validate it.
    pub fn from_json(text: &str, path: &str) -> Result<World, WorldError> {
        let w: World = serde_json::from_str(text).map_err(|source| WorldError::Json { path: path.into(), source })?;
        w.validate()?;
        Ok(w)
    }

    /// Read and validate a world file.
    pub fn load(path: &Path) -> Result<World, WorldError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| WorldError::Io { path: p.clone(), source })?;
        World::from_json(&text, &p)
    }

    /// Pretty JSON of the world.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a world always serialises")
    }

    /// Write the world as pretty JSON.
    pub fn save(&self, path: &Path) -> Result<(), WorldError> {
        std::fs::write(path, self.to_json() + "\n")
            .map_err(|source| WorldError::Io { path: path.display().to_string(), source })
    }
}

/// The generator's parameters for one difficulty: the one place where what
/// makes a world simple, medium or hard is defined.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeneratorParams {
    /// Side of the square area places are drawn in, metres.
    pub area_m: f64,
    /// Number of true places N.
    pub places: usize,
    /// No two places closer than this, metres.
    pub min_spacing_m: f64,
    /// Probability that a new place is drawn near an existing one (a
    /// cluster) rather than uniformly in the area, in [0, 1].
    pub clustering: f64,
    /// Spread of a clustered place around the place it clusters on,
    /// metres (Gaussian σ per axis).
    pub cluster_radius_m: f64,
    /// Each place gets streets to this many nearest places, on top of the
    /// Euclidean minimum spanning tree that keeps the graph connected.
    pub nearest_streets: usize,
}

impl GeneratorParams {
    /// The built-in parameters of a difficulty. The paper gives only the
    /// qualitative rule (hard = many places close together); the numbers
    /// are our choice, picked so a typical street is 40–100 m, a city block.
    ///
    /// | difficulty | area | N | min spacing | clustering | cluster σ |
    /// |---|---|---|---|---|---|
    /// | simple | 400 m | 20 | 50 m | 0.0 | — |
    /// | medium | 340 m | 30 | 30 m | 0.3 | 45 m |
    /// | hard   | 280 m | 40 | 18 m | 0.6 | 30 m |
    pub fn for_difficulty(d: Difficulty) -> GeneratorParams {
        let (area_m, places, min_spacing_m, clustering, cluster_radius_m) = match d {
            Difficulty::Simple | Difficulty::Custom => (400.0, 20, 50.0, 0.0, 45.0),
            Difficulty::Medium => (340.0, 30, 30.0, 0.3, 45.0),
            Difficulty::Hard => (280.0, 40, 18.0, 0.6, 30.0),
        };
        GeneratorParams { area_m, places, min_spacing_m, clustering, cluster_radius_m, nearest_streets: 2 }
    }
}

/// Seed of built-in world `index` (0..6) of a difficulty: fixed, so the 18
/// worlds are the same on every machine and in every release.
pub fn builtin_seed(d: Difficulty, index: usize) -> u64 {
    let k = match d {
        Difficulty::Simple => 1,
        Difficulty::Medium => 2,
        Difficulty::Hard => 3,
        Difficulty::Custom => 4,
    };
    0x5E33_A900 + 100 * k + index as u64
}

/// Generate a world. `feature_iris` are the classes features are drawn
/// from (sorted for determinism by the caller: the same list and seed give
/// the same world).
///
/// Places: rejection sampling. A candidate is, with probability
/// `clustering`, an existing place plus N(0, cluster σ²) per axis, else
/// uniform in the square; it is kept if it lies in the square and is at
/// least `min_spacing_m` from every place. After 10,000 rejections in a row
/// the spacing rule is relaxed by 10 % (so generation always ends).
/// Features: 1 to 3 distinct classes, uniformly. Streets: the Euclidean
/// minimum spanning tree (Prim) plus each place's `nearest_streets` nearest
/// neighbours.
pub fn generate(
    name: &str,
    difficulty: Difficulty,
    params: &GeneratorParams,
    feature_iris: &[String],
    seed: u64,
) -> Result<World, WorldError> {
    let invalid = |message: String| WorldError::Invalid { name: name.to_string(), message };
    if feature_iris.len() < 3 {
        return Err(invalid(format!("need at least 3 feature classes, got {}", feature_iris.len())));
    }
    if params.places == 0
        || !params.area_m.is_finite()
        || params.area_m <= 0.0
        || !(0.0..=1.0).contains(&params.clustering)
    {
        return Err(invalid("generator parameters out of range".into()));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let half = params.area_m / 2.0;
    let mut pos: Vec<(f64, f64)> = Vec::with_capacity(params.places);
    let mut spacing = params.min_spacing_m;
    let mut rejected = 0;
    while pos.len() < params.places {
        let cand = if !pos.is_empty() && rng.random::<f64>() < params.clustering {
            let (cx, cy) = pos[rng.random_range(0..pos.len())];
            let n: rand_distr::Normal<f64> = rand_distr::Normal::new(0.0, params.cluster_radius_m).expect("σ > 0");
            (cx + rng.sample(n), cy + rng.sample(n))
        } else {
            (rng.random_range(-half..half), rng.random_range(-half..half))
        };
        let inside = cand.0.abs() <= half && cand.1.abs() <= half;
        let spaced = pos.iter().all(|p| (p.0 - cand.0).hypot(p.1 - cand.1) >= spacing);
        if inside && spaced {
            pos.push(cand);
            rejected = 0;
        } else {
            rejected += 1;
            if rejected >= 10_000 {
                spacing *= 0.9;
                rejected = 0;
            }
        }
    }
    // Round to centimetres so a world prints and round-trips cleanly.
    let round = |v: f64| (v * 100.0).round() / 100.0;
    let places: Vec<TruePlace> = pos
        .iter()
        .enumerate()
        .map(|(id, &(x, y))| TruePlace {
            id,
            x_m: round(x),
            y_m: round(y),
            features: draw_features(&mut rng, feature_iris),
        })
        .collect();

    let mut streets = BTreeSet::new();
    connect(&places, params.nearest_streets, &mut streets);
    let world = World {
        format: WORLD_FORMAT.to_string(),
        name: name.to_string(),
        difficulty,
        seed: Some(seed),
        places,
        streets: streets.into_iter().collect(),
        street_shape: StreetShape::Manhattan,
    };
    world.validate()?;
    Ok(world)
}

/// A place's features: 1 to 3 distinct classes, uniformly.
pub(crate) fn draw_features(rng: &mut ChaCha8Rng, feature_iris: &[String]) -> Vec<String> {
    let k = rng.random_range(1..=3usize);
    let mut features: Vec<String> = Vec::with_capacity(k);
    while features.len() < k {
        let f = &feature_iris[rng.random_range(0..feature_iris.len())];
        if !features.contains(f) {
            features.push(f.clone());
        }
    }
    features
}

/// Add to `streets` the Euclidean minimum spanning tree of `places` (Prim,
/// O(N²), fine for worlds of hundreds of places; ties to the lower id) and
/// each place's `nearest` nearest neighbours, as [smaller id, larger id].
pub(crate) fn connect(places: &[TruePlace], nearest: usize, streets: &mut BTreeSet<[usize; 2]>) {
    let n = places.len();
    let d = |a: usize, b: usize| (places[a].x_m - places[b].x_m).hypot(places[a].y_m - places[b].y_m);
    let edge = |a: usize, b: usize| [a.min(b), a.max(b)];
    let mut in_tree = vec![false; n];
    let mut best = vec![(f64::INFINITY, 0usize); n];
    in_tree[0] = true;
    for (j, b) in best.iter_mut().enumerate().skip(1) {
        *b = (d(0, j), 0);
    }
    for _ in 1..n {
        let (next, _) = (0..n)
            .filter(|&j| !in_tree[j])
            .map(|j| (j, best[j].0))
            .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
            .expect("a vertex is left");
        in_tree[next] = true;
        streets.insert(edge(next, best[next].1));
        for j in 0..n {
            if !in_tree[j] && d(next, j) < best[j].0 {
                best[j] = (d(next, j), next);
            }
        }
    }
    for a in 0..n {
        let mut others: Vec<usize> = (0..n).filter(|&b| b != a).collect();
        others.sort_by(|&x, &y| d(a, x).total_cmp(&d(a, y)).then(x.cmp(&y)));
        for &b in others.iter().take(nearest) {
            streets.insert(edge(a, b));
        }
    }
}

/// The 18 built-in worlds, 6 per difficulty in the order simple, medium,
/// hard, named `simple-1` … `hard-6`.
pub fn builtin_worlds(feature_iris: &[String]) -> Result<Vec<World>, WorldError> {
    let mut worlds = Vec::with_capacity(18);
    for d in Difficulty::BUILT_IN {
        let params = GeneratorParams::for_difficulty(d);
        for i in 0..6 {
            worlds.push(generate(&format!("{}-{}", d.name(), i + 1), d, &params, feature_iris, builtin_seed(d, i))?);
        }
    }
    Ok(worlds)
}
