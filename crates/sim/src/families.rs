//! Held-out world families: worlds no engine setting was tuned on.
//!
//! Every engine figure in docs/simulation.md before these families was
//! measured on the 18 built-in worlds with master seed 2024, and presets
//! were chosen there. A claim that a setting is better holds only if it
//! holds on worlds of other shapes too, generated from seeds never used in
//! tuning. Each family gives 6 worlds per difficulty (the tables keep their
//! layout), named `<family>-<difficulty>-<i>`, from a world seed the caller
//! chooses:
//!
//! * `clustered-lattice`: clusters of places on a 3×3 lattice (pitch
//!   16–25 m) around cluster centres ≥ 120 m apart; streets join lattice
//!   neighbours, plus the spanning tree and nearest neighbours between
//!   clusters. Simple / medium / hard: 2 / 3 / 4 clusters, pitch 25 / 20 /
//!   16 m. Many look-alike places close together, in a regular pattern.
//! * `oblique`: the built-in generator's places and streets, walked as
//!   one straight leg along each street's bearing, so the legs are at every
//!   angle and snapping headings to 90° cannot help.
//! * `long-steps`: the built-in generator's places; a street joins every
//!   pair within 300 m, walked straight: steps of up to 300 m between any
//!   two places, not only street neighbours (where σ = 3 m + 0.1·d is
//!   widest).
//! * `doubled`: the built-in generator with twice the places on twice the
//!   area (the same density, longer walks: S = 5·2N).
//!
//! Noise is the other axis, set on the simulation, not the world:
//! Gaussian heading error (`--noise gaussian`) and a bias that moves once
//! per step instead of per leg (`--drift per-step`); run them on any
//! family.

use std::collections::BTreeSet;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::world::{
    Difficulty, GeneratorParams, StreetShape, TruePlace, WORLD_FORMAT, World, WorldError, builtin_worlds, connect,
    draw_features, generate,
};

/// A family of worlds ([module docs](self)).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Family {
    /// The 18 built-in worlds (their fixed seeds; the world seed is unused).
    BuiltIn,
    /// Clusters of 3×3 lattices.
    ClusteredLattice,
    /// Streets walked straight, at any angle.
    Oblique,
    /// Straight steps of up to 300 m between any two places.
    LongSteps,
    /// Twice the places on twice the area.
    Doubled,
}

impl Family {
    /// Every family, built-in first.
    pub const ALL: [Family; 5] =
        [Family::BuiltIn, Family::ClusteredLattice, Family::Oblique, Family::LongSteps, Family::Doubled];

    /// Its name on the command line and in world names.
    pub fn name(self) -> &'static str {
        match self {
            Family::BuiltIn => "built-in",
            Family::ClusteredLattice => "clustered-lattice",
            Family::Oblique => "oblique",
            Family::LongSteps => "long-steps",
            Family::Doubled => "doubled",
        }
    }

    /// The family of a name.
    pub fn from_name(name: &str) -> Option<Family> {
        Family::ALL.into_iter().find(|f| f.name() == name)
    }

    /// Its 18 worlds, 6 per difficulty in the order simple, medium, hard.
    /// The same `feature_iris` and `world_seed` give the same worlds.
    pub fn worlds(self, feature_iris: &[String], world_seed: u64) -> Result<Vec<World>, WorldError> {
        if self == Family::BuiltIn {
            return builtin_worlds(feature_iris);
        }
        let mut worlds = Vec::with_capacity(18);
        for (k, d) in Difficulty::BUILT_IN.into_iter().enumerate() {
            for i in 0..6 {
                let seed = family_seed(world_seed, self, k, i);
                let name = format!("{}-{}-{}", self.name(), d.name(), i + 1);
                let base = GeneratorParams::for_difficulty(d);
                let w = match self {
                    Family::BuiltIn => unreachable!("returned above"),
                    Family::ClusteredLattice => clustered_lattice(&name, d, feature_iris, seed)?,
                    Family::Oblique => {
                        World { street_shape: StreetShape::Straight, ..generate(&name, d, &base, feature_iris, seed)? }
                    }
                    Family::LongSteps => {
                        let mut w = generate(&name, d, &base, feature_iris, seed)?;
                        let mut streets: BTreeSet<[usize; 2]> = w.streets.iter().copied().collect();
                        for a in 0..w.places.len() {
                            for b in a + 1..w.places.len() {
                                if w.distance(a, b) <= 300.0 {
                                    streets.insert([a, b]);
                                }
                            }
                        }
                        w.streets = streets.into_iter().collect();
                        w.street_shape = StreetShape::Straight;
                        w
                    }
                    Family::Doubled => {
                        let p = GeneratorParams { places: 2 * base.places, area_m: base.area_m * 2f64.sqrt(), ..base };
                        generate(&name, d, &p, feature_iris, seed)?
                    }
                };
                w.validate()?;
                worlds.push(w);
            }
        }
        Ok(worlds)
    }
}

/// Seed of world `index` of difficulty number `k` of a family: SplitMix64
/// of the caller's seed and the family, so families and difficulties never
/// share a world.
fn family_seed(world_seed: u64, family: Family, k: usize, index: usize) -> u64 {
    let code = Family::ALL.iter().position(|&f| f == family).expect("a family") as u64;
    let mut z = world_seed ^ (code << 48) ^ ((k as u64) << 40) ^ index as u64;
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A clustered-lattice world: cluster centres uniform in a square (area
/// grows with the cluster count), each ≥ 120 m from the others; 9 places
/// per cluster at centre + pitch·(i, j), i, j ∈ {−1, 0, 1}; streets between
/// 4-neighbours of a lattice, then the Euclidean spanning tree over all
/// places and each place's 2 nearest (as the built-in generator), which
/// joins the clusters.
fn clustered_lattice(name: &str, d: Difficulty, feature_iris: &[String], seed: u64) -> Result<World, WorldError> {
    let (clusters, pitch) = match d {
        Difficulty::Simple | Difficulty::Custom => (2, 25.0),
        Difficulty::Medium => (3, 20.0),
        Difficulty::Hard => (4, 16.0),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let half = 100.0 * clusters as f64;
    let mut centres: Vec<(f64, f64)> = Vec::new();
    while centres.len() < clusters {
        let c = (rng.random_range(-half..half), rng.random_range(-half..half));
        if centres.iter().all(|p| (p.0 - c.0).hypot(p.1 - c.1) >= 120.0) {
            centres.push(c);
        }
    }
    let mut places = Vec::with_capacity(9 * clusters);
    let mut streets: BTreeSet<[usize; 2]> = BTreeSet::new();
    for &(cx, cy) in &centres {
        let first = places.len();
        for j in -1i32..=1 {
            for i in -1i32..=1 {
                let features = draw_features(&mut rng, feature_iris);
                let round = |v: f64| (v * 100.0).round() / 100.0;
                let id = places.len();
                places.push(TruePlace {
                    id,
                    x_m: round(cx + pitch * i as f64),
                    y_m: round(cy + pitch * j as f64),
                    features,
                });
            }
        }
        for r in 0..3 {
            for c in 0..3 {
                let here = first + 3 * r + c;
                if c < 2 {
                    streets.insert([here, here + 1]);
                }
                if r < 2 {
                    streets.insert([here, here + 3]);
                }
            }
        }
    }
    connect(&places, 2, &mut streets);
    Ok(World {
        format: WORLD_FORMAT.to_string(),
        name: name.to_string(),
        difficulty: d,
        seed: Some(seed),
        places,
        streets: streets.into_iter().collect(),
        street_shape: StreetShape::Manhattan,
    })
}
