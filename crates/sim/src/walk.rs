//! The walk: which place comes next, the Manhattan legs between places, and
//! the odometry noise the mapper sees.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::World;
use super::world::StreetShape;
use semmap_core::mapping::Leg;

/// The shape of the per-leg heading error.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeadingNoise {
    /// Uniform on [−e, +e] degrees (the paper's "from −3.0 to 3.0 degrees");
    /// standard deviation e/√3.
    #[default]
    Uniform,
    /// Gaussian with standard deviation e degrees (the paper's "standard
    /// deviation ranging from 1 to 7"); e.g. ±7 here is σ = 7°, √3 times the
    /// spread of uniform ±7.
    Gaussian,
}

impl HeadingNoise {
    /// Standard deviation, radians, of one leg's heading error at level `e`
    /// degrees.
    pub fn std_rad(self, e_deg: f64) -> f64 {
        let s = match self {
            HeadingNoise::Uniform => e_deg / 3f64.sqrt(),
            HeadingNoise::Gaussian => e_deg,
        };
        s.to_radians()
    }

    /// How a level is written in tables: `±e°` (uniform) or `σ=e°`.
    pub fn level_label(self, e_deg: f64) -> String {
        match self {
            HeadingNoise::Uniform => format!("±{e_deg}°"),
            HeadingNoise::Gaussian => format!("σ={e_deg}°"),
        }
    }

    /// A unit draw: uniform on [−1, 1] or standard normal. Levels share the
    /// draw and scale it by e (common random numbers across levels too).
    pub fn unit<R: Rng + ?Sized>(self, rng: &mut R) -> f64 {
        match self {
            HeadingNoise::Uniform => rng.random_range(-1.0..=1.0),
            HeadingNoise::Gaussian => StandardNormal.sample(rng),
        }
    }
}

/// When the heading bias takes a new increment.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Drift {
    /// Every leg (the paper's reading: each straight segment's heading is
    /// measured with its own error).
    #[default]
    PerLeg,
    /// Once per node-to-node step, shared by its legs (a compass error
    /// that changes between places, not at every turn).
    PerStep,
}

/// The walker's odometry errors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OdometryNoise {
    /// Shape of the heading error [uniform].
    pub heading: HeadingNoise,
    /// Relative path-length error: each leg's length is multiplied by
    /// 1 + N(0, this²) [0.01, i.e. 1 %].
    pub length_sd: f64,
    /// When the heading bias moves [per_leg].
    pub drift: Drift,
}

impl Default for OdometryNoise {
    fn default() -> Self {
        OdometryNoise { heading: HeadingNoise::Uniform, length_sd: 0.01, drift: Drift::PerLeg }
    }
}

/// One node-to-node step of a walk, before noise.
#[derive(Clone, Debug, PartialEq)]
pub struct WalkStep {
    /// The true place reached.
    pub place: usize,
    /// The true legs walked to get there (empty for the start).
    pub legs: Vec<Leg>,
}

/// Manhattan legs from place `a` to place `b`: east/west by Δx, then
/// north/south by Δy; zero-length legs are left out.
pub fn manhattan_legs(world: &World, a: usize, b: usize) -> Vec<Leg> {
    let (p, q) = (&world.places[a], &world.places[b]);
    let (dx, dy) = (q.x_m - p.x_m, q.y_m - p.y_m);
    let mut legs = Vec::with_capacity(2);
    if dx != 0.0 {
        legs.push(Leg::new(if dx > 0.0 { 0.0 } else { std::f64::consts::PI }, dx.abs()));
    }
    if dy != 0.0 {
        legs.push(Leg::new(
            if dy > 0.0 { std::f64::consts::FRAC_PI_2 } else { -std::f64::consts::FRAC_PI_2 },
            dy.abs(),
        ));
    }
    legs
}

/// The legs of the street from `a` to `b` as the world walks it
/// ([`crate::world::StreetShape`]): Manhattan legs, or one straight leg.
pub fn street_legs(world: &World, a: usize, b: usize) -> Vec<Leg> {
    match world.street_shape {
        StreetShape::Manhattan => manhattan_legs(world, a, b),
        StreetShape::Straight => {
            let (p, q) = (&world.places[a], &world.places[b]);
            let (dx, dy) = (q.x_m - p.x_m, q.y_m - p.y_m);
            vec![Leg::new(dy.atan2(dx), dx.hypot(dy))]
        }
    }
}

/// A walk of `steps` node-to-node steps from place 0; the first element is
/// the start (no legs), so the result has `steps + 1` elements.
///
/// Next-place rule: from place i, each street neighbour j has weight
/// wⱼ = (1 / dᵢⱼ) · (1 + 2·[j never visited]) · (¼ if j is the place just
/// left and i has another neighbour): nearer places are more likely,
/// unvisited ones three times as likely (so 5·N steps explore the world),
/// and turning straight back is discouraged.
pub fn random_walk<R: Rng + ?Sized>(world: &World, steps: usize, rng: &mut R) -> Vec<WalkStep> {
    let adj = world.adjacency();
    let mut visited = vec![false; world.places.len()];
    let mut out = Vec::with_capacity(steps + 1);
    let mut here = 0usize;
    let mut previous: Option<usize> = None;
    visited[0] = true;
    out.push(WalkStep { place: 0, legs: Vec::new() });
    for _ in 0..steps {
        let nbrs = &adj[here];
        if nbrs.is_empty() {
            break;
        }
        let weights: Vec<f64> = nbrs
            .iter()
            .map(|&j| {
                let mut w = 1.0 / world.distance(here, j).max(1e-6);
                if !visited[j] {
                    w *= 3.0;
                }
                if Some(j) == previous && nbrs.len() > 1 {
                    w *= 0.25;
                }
                w
            })
            .collect();
        let total: f64 = weights.iter().sum();
        let mut u = rng.random::<f64>() * total;
        let mut next = *nbrs.last().expect("non-empty");
        for (&j, &w) in nbrs.iter().zip(&weights) {
            if u < w {
                next = j;
                break;
            }
            u -= w;
        }
        out.push(WalkStep { place: next, legs: street_legs(world, here, next) });
        visited[next] = true;
        previous = Some(here);
        here = next;
    }
    out
}

/// Pre-drawn unit noise for a walk, so that every error level (and both
/// modes) sees the same random numbers, only scaled.
#[derive(Clone, Debug, PartialEq)]
pub struct NoiseDraws {
    /// Per leg, in walk order: the unit heading draw.
    pub heading: Vec<f64>,
    /// Per leg: the standard-normal length draw.
    pub length: Vec<f64>,
}

impl NoiseDraws {
    /// Draw for `legs` legs.
    pub fn draw<R: Rng + ?Sized>(shape: HeadingNoise, legs: usize, rng: &mut R) -> NoiseDraws {
        let heading = (0..legs).map(|_| shape.unit(rng)).collect();
        let length = (0..legs).map(|_| StandardNormal.sample(rng)).collect();
        NoiseDraws { heading, length }
    }
}

/// The legs the mapper sees, per step, at error level `e_deg`.
///
/// Leg k (counted over the whole walk): εₖ = e·uₖ degrees (uₖ the unit
/// draw), the heading bias bₖ = Σ_{i ≤ k} εᵢ (accumulated over the whole
/// walk, paper §3), reported heading θₖ + bₖ, reported length
/// dₖ · max(0, 1 + `length_sd`·zₖ). With [`Drift::PerStep`] only the first
/// leg of each step adds its εₖ, so a step's legs share one bias.
pub fn noisy_legs(walk: &[WalkStep], draws: &NoiseDraws, e_deg: f64, noise: &OdometryNoise) -> Vec<Vec<Leg>> {
    let mut k = 0usize;
    let mut bias = 0.0f64;
    walk.iter()
        .map(|s| {
            s.legs
                .iter()
                .enumerate()
                .map(|(i, l)| {
                    if i == 0 || noise.drift == Drift::PerLeg {
                        bias += (e_deg * draws.heading[k]).to_radians();
                    }
                    let scale = (1.0 + noise.length_sd * draws.length[k]).max(0.0);
                    k += 1;
                    Leg::new(l.heading_rad + bias, l.distance_m * scale)
                })
                .collect()
        })
        .collect()
}

/// The legs as a walker that knows its odometry's accuracy sends them: each
/// leg with σθ, the standard deviation of the heading increment the noise
/// model adds at it ([`HeadingNoise::std_rad`] at level `e_deg` on the
/// legs where the bias moves, 0 on the others under [`Drift::PerStep`]),
/// and σ_d = `length_sd` × its reported length (the model's relative
/// error, taken on what was measured, since the truth is unknown to the
/// walker).
pub fn reported_accuracy(legs: &[Vec<Leg>], e_deg: f64, noise: &OdometryNoise) -> Vec<Vec<Leg>> {
    let sd = noise.heading.std_rad(e_deg);
    legs.iter()
        .map(|step| {
            step.iter()
                .enumerate()
                .map(|(i, l)| {
                    let heading_sd = if i == 0 || noise.drift == Drift::PerLeg { sd } else { 0.0 };
                    l.with_sd(heading_sd, noise.length_sd * l.distance_m)
                })
                .collect()
        })
        .collect()
}
