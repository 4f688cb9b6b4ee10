//! Engine parameters: one serde struct with documented defaults.

use serde::{Deserialize, Serialize};

use crate::semantics::{LikelihoodError, LikelihoodModel, Likelihoods};

/// When to add a new place instead of recognising a known one.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DecisionRule {
    /// The paper's rule: a new place when the most probable existing place's
    /// posterior is below τ.
    #[default]
    BestPlace,
    /// A new place when the total posterior of all existing places is below
    /// τ (i.e. the "not yet mapped" hypothesis has more than 1 − τ).
    ExistingMass,
}

/// Everything that tunes localization. Defaults in brackets.
///
/// Motion model: the walker, last at place j, reports displacement A; the
/// probability of now being at place i is a Gaussian in
/// d = |Xᵢ − (Xⱼ + A)| with σ = `sigma0_m` + `sigma_per_m` · (distance
/// walked), truncated at `gate_sigmas` · σ; a step whose legs report their
/// odometry's accuracy gets σ from it instead, the slope scaled by the
/// reported heading drift against `heading_drift_sd_rad` (see
/// [`Leg::heading_sd_rad`](super::Leg::heading_sd_rad)). The "not yet mapped" hypothesis
/// gets the weight of a place k σ from the prediction, exp(−k²/2), with
/// k = `new_place_sigmas` (by default the gate: exp(−gate²/2)).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EngineParams {
    /// Use the ontology likelihoods [true]; false gives every hypothesis the
    /// same likelihood (the paper's non-semantic baseline).
    pub semantic: bool,
    /// Base spread of the motion model, metres [3.0].
    pub sigma0_m: f64,
    /// Growth of the spread per metre walked [0.1], for a walker whose
    /// heading drifts by `heading_drift_sd_rad` per leg: a step that reports
    /// a drift σθ per leg grows by this × σθ / `heading_drift_sd_rad`.
    pub sigma_per_m: f64,
    /// Gate of the truncated Gaussian, in σ [3.0].
    pub gate_sigmas: f64,
    /// k, where the "not yet mapped" hypothesis stands, in σ from the
    /// prediction: its motion weight is w₀ = exp(−k²/2) in the same
    /// unnormalised kernel as the places' [None: `gate_sigmas`].
    ///
    /// Why it is its own parameter: with k equal to the gate, a single
    /// candidate i inside the gate always has motion weight wᵢ ≥ w₀, so its
    /// prior share wᵢ/(wᵢ + w₀) is at least ½ whatever the labels say
    /// (they multiply it by at most 1/0.05 and at least 0.05/1 against the
    /// new place's likelihood). With k below the gate, a candidate between
    /// k σ and the gate is less likely than "not yet mapped" on motion
    /// alone and needs its labels to win; one closer wins on motion but can
    /// still be refused by labels that do not fit. Must lie in (0, 10].
    pub new_place_sigmas: Option<f64>,
    /// τ, the decision threshold in (0, 1) [0.5].
    pub threshold: f64,
    /// Which posterior τ is compared with [best_place].
    pub rule: DecisionRule,
    /// Observation likelihoods by relation [the paper's table].
    pub likelihoods: Likelihoods,
    /// Observation likelihood of the "not yet mapped" hypothesis, at most
    /// the unrelated likelihood [None: equal to it]. Semantic mode only.
    pub new_place_likelihood: Option<f64>,
    /// How many hypotheses a step reports [5].
    pub top_k: usize,
    /// Belief entries whose share is below this are dropped [1e-9].
    pub prune_below: f64,
    /// σ_h, the motion model's relative-heading uncertainty, radians [0:
    /// off, the isotropic model above]. The walker's dead-reckoned heading
    /// drifts as a random walk, so the frame her displacement A is measured
    /// in is rotated against the frame the map around her was laid down in
    /// by an unknown angle ψ; a rotation moves the prediction along an arc
    /// around the origin, not in every direction. With σ_h > 0 the weight
    /// of place i from origin j is a Gaussian in polar coordinates about Xⱼ:
    /// m² = (ρ − |A|)²/σⱼ² + (|A|·φ)²/(σⱼ² + σ_h²|A|²), with ρ = |Xᵢ − Xⱼ|,
    /// φ the angle from A to Xᵢ − Xⱼ (in (−π, π]) and σⱼ the spread below;
    /// wᵢⱼ = exp(−m²/2), kept when m ≤ `gate_sigmas`.
    pub heading_sd_rad: f64,
    /// k, growth of the spread with the places created since the last
    /// recognised one [0: off]. A place created without a fix inherits the
    /// error of the one it was put after, so a run of n created places
    /// j₁ → … → jₙ puts jₙ off the mapped world by a random walk of
    /// variance Σₗ σ(|Dₗ|)² over its links Dₗ (σ(x) = `sigma0_m` +
    /// `sigma_per_m`·x). From origin jₙ the spread becomes
    /// σⱼ² = σ(L)² + k²·Σₗ σ(|Dₗ|)². The run is read from the map alone:
    /// places with consecutive ids, each visited once, joined by walked
    /// transitions (so nothing extra is stored).
    pub run_sigma_scale: f64,
    /// Keep the belief multimodal after a new place [false: certain of it].
    /// When true, the belief after creating a place is the posterior with
    /// the "not yet mapped" mass given to the new place, so the existing
    /// hypotheses it outvoted survive to the next step.
    pub keep_belief_on_create: bool,
    /// g, the gain of the heading re-estimation [0: off, bit for bit the
    /// engine without it]. The walker's dead-reckoned heading drifts as a
    /// random walk that a recognition does not reset, so her displacements
    /// are measured in a frame rotated against the map's by an unknown ψ.
    /// With g > 0 the session keeps an estimate ψ̂
    /// ([`MapState::heading_offset_rad`](super::MapState::heading_offset_rad),
    /// 0 at the start) and every leg's heading is turned by it before the
    /// step (a displacement is rotated by it), so the step uses
    /// A′ = R(ψ̂)·A for the prediction, a new place's position and the
    /// walked transition; the path length is unchanged. After a step that
    /// recognises a known place i other than the previous place j, with
    /// |A′| ≥ 10 m (below that the angle is mostly position noise), the
    /// residual rotation is φ = atan2(A′ × D, A′ · D) ∈ (−π, π], the angle
    /// from A′ to the mapped D = Xᵢ − Xⱼ, and ψ̂ ← wrap(ψ̂ + g·φ) into
    /// (−π, π]. g = 1 trusts each closure fully; small g averages over many.
    pub heading_gain: f64,
    /// Optimise the map when a loop closes [false: places stay where they
    /// were laid down, bit for bit the engine without it]. The session
    /// keeps its walked steps ([`MapState::trajectory`](super::MapState::trajectory)),
    /// every step's legs are turned by the heading estimate ψ̂ (as with
    /// `heading_gain`), and a step that recognises a known place other than
    /// the previous one solves the pose graph of the whole session
    /// (positions of the places it created, one heading offset per step;
    /// model and test in [`optimise`](super::optimise)): if the closure
    /// passes the χ² test, every created place moves to the optimum and ψ̂
    /// becomes the last step's smoothed offset; if not, nothing moves and
    /// the closure is marked refused. `heading_gain` is not applied while
    /// this is on (the optimum replaces its estimate).
    pub map_optimisation: bool,
    /// σ_ψ, standard deviation of the heading random walk's increment per
    /// leg walked, radians [0.05], in (0, π]: the prior on how fast the
    /// walker's heading error drifts, for the map optimiser and for legs
    /// that do not report their own; the drift `sigma_per_m` stands for.
    pub heading_drift_sd_rad: f64,
    /// The odometry's length error per metre walked [0.02], in [0, 1]: a
    /// step of path length L is trusted to sqrt(`sigma0_m`² + (this·L)²)
    /// metres in the map optimiser; the prior for legs that do not report
    /// their length's standard deviation.
    pub length_sd: f64,
}

impl Default for EngineParams {
    fn default() -> Self {
        EngineParams {
            semantic: true,
            sigma0_m: 3.0,
            sigma_per_m: 0.1,
            gate_sigmas: 3.0,
            new_place_sigmas: None,
            threshold: 0.5,
            rule: DecisionRule::BestPlace,
            likelihoods: Likelihoods::default(),
            new_place_likelihood: None,
            top_k: 5,
            prune_below: 1e-9,
            heading_sd_rad: 0.0,
            run_sigma_scale: 0.0,
            keep_belief_on_create: false,
            heading_gain: 0.0,
            map_optimisation: false,
            heading_drift_sd_rad: 0.05,
            length_sd: 0.02,
        }
    }
}

/// An invalid parameter; the message names it and its value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// A number outside its range.
    #[error("parameter {field} = {} is out of range: {expected}", super::show_number(*.value))]
    OutOfRange {
        /// The parameter.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        expected: String,
    },
    /// A likelihood is invalid.
    #[error(transparent)]
    Likelihood(#[from] LikelihoodError),
}

impl EngineParams {
    /// w₀ = exp(−k²/2), the motion weight of the "not yet mapped"
    /// hypothesis: that of a place k = `new_place_sigmas` σ from the
    /// prediction (by default at the gate).
    pub fn new_place_weight(&self) -> f64 {
        let k = self.new_place_sigmas.unwrap_or(self.gate_sigmas);
        (-0.5 * k * k).exp()
    }

    /// Observation likelihood of the "not yet mapped" hypothesis for one label.
    pub fn new_place_likelihood(&self) -> f64 {
        if self.semantic { self.new_place_likelihood.unwrap_or(self.likelihoods.unrelated()) } else { 1.0 }
    }

    /// The largest usable τ: with one existing place exactly where predicted
    /// and observed as the same class, its posterior is 1 / (1 + w) with w
    /// the new-place weight (gate weight × new-place likelihood). A τ at or
    /// above that creates a place at every step.
    pub fn threshold_bound(&self) -> f64 {
        1.0 / (1.0 + self.new_place_weight() * self.new_place_likelihood())
    }

    /// Check every value; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ParamError> {
        let range = |field: &'static str, value: f64, ok: bool, expected: &str| {
            if value.is_finite() && ok {
                Ok(())
            } else {
                Err(ParamError::OutOfRange { field, value, expected: expected.to_string() })
            }
        };
        // σ enters as 1/(2σ²): below a millimetre that overflows to ∞ for
        // ordinary distances and the prediction becomes 0·∞ = NaN.
        range("sigma0_m", self.sigma0_m, (1e-3..=1e6).contains(&self.sigma0_m), "a number in [0.001, 1e6] metres")?;
        range("sigma_per_m", self.sigma_per_m, (0.0..=10.0).contains(&self.sigma_per_m), "a number in [0, 10]")?;
        range(
            "gate_sigmas",
            self.gate_sigmas,
            self.gate_sigmas > 0.0 && self.gate_sigmas <= 10.0,
            "a number in (0, 10]",
        )?;
        if let Some(k) = self.new_place_sigmas {
            range("new_place_sigmas", k, k > 0.0 && k <= 10.0, "a number in (0, 10]")?;
        }
        self.likelihoods.validate()?;
        if let Some(l) = self.new_place_likelihood {
            let max = self.likelihoods.unrelated();
            range(
                "new_place_likelihood",
                l,
                l > 0.0 && l <= max,
                &format!("a number in (0, {max}] (at most the unrelated likelihood)"),
            )?;
        }
        range("threshold", self.threshold, self.threshold > 0.0 && self.threshold < 1.0, "a number in (0, 1)")?;
        let bound = self.threshold_bound();
        range(
            "threshold",
            self.threshold,
            self.threshold < bound,
            &format!("below 1/(1 + new-place weight) = {bound:.6}, or every step creates a place"),
        )?;
        range(
            "heading_sd_rad",
            self.heading_sd_rad,
            (0.0..=std::f64::consts::PI).contains(&self.heading_sd_rad),
            "a number in [0, π]",
        )?;
        range(
            "run_sigma_scale",
            self.run_sigma_scale,
            (0.0..=10.0).contains(&self.run_sigma_scale),
            "a number in [0, 10]",
        )?;
        range("heading_gain", self.heading_gain, (0.0..=1.0).contains(&self.heading_gain), "a number in [0, 1]")?;
        range(
            "heading_drift_sd_rad",
            self.heading_drift_sd_rad,
            self.heading_drift_sd_rad > 1e-4 && self.heading_drift_sd_rad <= std::f64::consts::PI,
            "a number in (0.0001, π]",
        )?;
        range("length_sd", self.length_sd, (0.0..=1.0).contains(&self.length_sd), "a number in [0, 1]")?;
        range("top_k", self.top_k as f64, (1..=100).contains(&self.top_k), "an integer in [1, 100]")?;
        range("prune_below", self.prune_below, (0.0..=0.01).contains(&self.prune_below), "a number in [0, 0.01]")?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        EngineParams::default().validate().unwrap();
        EngineParams { semantic: false, ..Default::default() }.validate().unwrap();
    }

    #[test]
    fn bad_values_are_named() {
        let cases = [
            EngineParams { sigma0_m: f64::NAN, ..Default::default() },
            EngineParams { sigma0_m: -1.0, ..Default::default() },
            EngineParams { sigma0_m: 1e-300, ..Default::default() },
            EngineParams { sigma_per_m: 1e300, ..Default::default() },
            EngineParams { threshold: 1.0, ..Default::default() },
            EngineParams { threshold: 0.0, ..Default::default() },
            EngineParams { threshold: 0.9999, gate_sigmas: 1.0, ..Default::default() },
            EngineParams { new_place_likelihood: Some(0.5), ..Default::default() },
            EngineParams { top_k: 0, ..Default::default() },
            EngineParams { heading_sd_rad: f64::NAN, ..Default::default() },
            EngineParams { heading_sd_rad: -0.1, ..Default::default() },
            EngineParams { run_sigma_scale: f64::INFINITY, ..Default::default() },
            EngineParams { run_sigma_scale: -1.0, ..Default::default() },
            EngineParams { heading_gain: f64::NAN, ..Default::default() },
            EngineParams { heading_gain: -0.1, ..Default::default() },
            EngineParams { heading_gain: 1.5, ..Default::default() },
            EngineParams { new_place_sigmas: Some(0.0), ..Default::default() },
            EngineParams { new_place_sigmas: Some(f64::NAN), ..Default::default() },
            EngineParams { new_place_sigmas: Some(10.5), ..Default::default() },
            EngineParams { heading_drift_sd_rad: 0.0, ..Default::default() },
            EngineParams { length_sd: f64::NAN, ..Default::default() },
        ];
        let names = [
            "sigma0_m",
            "sigma0_m",
            "sigma0_m = 1e-300",
            "sigma_per_m = 1e300",
            "threshold",
            "threshold",
            "threshold",
            "new_place_likelihood",
            "top_k",
            "heading_sd_rad",
            "heading_sd_rad",
            "run_sigma_scale",
            "run_sigma_scale",
            "heading_gain",
            "heading_gain",
            "heading_gain",
            "new_place_sigmas",
            "new_place_sigmas",
            "new_place_sigmas",
            "heading_drift_sd_rad",
            "length_sd",
        ];
        for (p, name) in cases.iter().zip(names) {
            let e = p.validate().unwrap_err().to_string();
            assert!(e.contains(name), "{e}");
        }
    }

    #[test]
    fn parameters_round_trip_through_json() {
        let p = EngineParams { threshold: 0.3, rule: DecisionRule::ExistingMass, ..Default::default() };
        let back: EngineParams = serde_json::from_str(&serde_json::to_string(&p).unwrap()).unwrap();
        assert_eq!(p, back);
        let partial: EngineParams = serde_json::from_str(r#"{"threshold": 0.4}"#).unwrap();
        assert_eq!(partial.sigma0_m, 3.0);
        assert!(serde_json::from_str::<EngineParams>(r#"{"thresold": 0.4}"#).is_err());
    }
}
