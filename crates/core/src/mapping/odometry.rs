//! Dead-reckoned motion between two observations.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// One straight leg of a walk, in the map frame, with the accuracy the
/// walker's odometry claims for it when it knows (as a ROS odometry message
/// carries a covariance).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Leg {
    /// Heading in radians, counter-clockwise from the map's +x axis (east).
    pub heading_rad: f64,
    /// Length walked, metres (≥ 0).
    pub distance_m: f64,
    /// σθ, radians: the standard deviation of the heading error this leg
    /// adds to the walker's heading (dead-reckoned heading drifts: the
    /// error is a random walk whose increment at this leg has this spread).
    /// None: not reported (the engine's prior for it, see
    /// [`super::EngineParams::heading_drift_sd_rad`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading_sd_rad: Option<f64>,
    /// σ_d, metres: the standard deviation of this leg's length. None: not
    /// reported (the prior [`super::EngineParams::length_sd`] × length).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance_sd_m: Option<f64>,
}

impl Leg {
    /// A leg without a reported accuracy.
    pub const fn new(heading_rad: f64, distance_m: f64) -> Leg {
        Leg { heading_rad, distance_m, heading_sd_rad: None, distance_sd_m: None }
    }

    /// The same leg with its reported accuracy: σθ radians, σ_d metres.
    pub const fn with_sd(self, heading_sd_rad: f64, distance_sd_m: f64) -> Leg {
        Leg { heading_sd_rad: Some(heading_sd_rad), distance_sd_m: Some(distance_sd_m), ..self }
    }
}

/// The largest heading standard deviation a leg may report, radians: π.
/// Beyond it a heading is simply unknown.
pub const MAX_HEADING_SD_RAD: f64 = std::f64::consts::PI;

/// What the walker's dead reckoning says happened since the last place.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Odometry {
    /// A displacement already integrated, metres, map frame.
    Displacement {
        /// Δx, metres.
        dx_m: f64,
        /// Δy, metres.
        dy_m: f64,
    },
    /// The legs walked, integrated here.
    Legs(Vec<Leg>),
}

/// The longest leg, and the largest |Δx| or |Δy| of a displacement, one step
/// may report, metres: 10,000 km. Larger finite numbers are refused, because
/// their sums overflow (two legs of 1e308 m integrate to ∞) and no walk
/// between two observations is that long.
pub const MAX_STEP_M: f64 = 1e7;

/// The largest |heading| accepted, radians. Headings need not be wrapped
/// into (−π, π] (a dead-reckoning heading may be accumulated), but beyond
/// ~1e6 rad cos/sin lose their meaning to rounding: the ulp of 1e6 is 1e-10
/// rad, of 1e15 it is 0.1 rad.
pub const MAX_HEADING_RAD: f64 = 1e6;

/// Odometry that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OdometryError {
    /// A number is NaN or infinite.
    #[error("odometry {field} = {} is not a finite number", super::show_number(*.value))]
    NotFinite {
        /// Which number (`dx_m`, `legs[2].heading_rad`, ...).
        field: String,
        /// Its value.
        value: f64,
    },
    /// A finite number outside the range this step may report.
    #[error("odometry {field} = {} is out of range: at most {} in absolute value", super::show_number(*.value), super::show_number(*.limit))]
    OutOfRange {
        /// Which number.
        field: String,
        /// Its value.
        value: f64,
        /// The largest absolute value allowed.
        limit: f64,
    },
    /// A leg has a negative length.
    #[error("odometry {field} = {} must not be negative", super::show_number(*.value))]
    Negative {
        /// Which leg.
        field: String,
        /// Its value.
        value: f64,
    },
}

impl Odometry {
    /// Check every number is finite and every leg non-negative.
    pub fn validate(&self) -> Result<(), OdometryError> {
        let bounded = |field: String, value: f64, limit: f64| {
            if !value.is_finite() {
                Err(OdometryError::NotFinite { field, value })
            } else if value.abs() > limit {
                Err(OdometryError::OutOfRange { field, value, limit })
            } else {
                Ok(())
            }
        };
        match self {
            Odometry::Displacement { dx_m, dy_m } => {
                bounded("dx_m".into(), *dx_m, MAX_STEP_M)?;
                bounded("dy_m".into(), *dy_m, MAX_STEP_M)
            }
            Odometry::Legs(legs) => {
                for (i, leg) in legs.iter().enumerate() {
                    bounded(format!("legs[{i}].heading_rad"), leg.heading_rad, MAX_HEADING_RAD)?;
                    bounded(format!("legs[{i}].distance_m"), leg.distance_m, MAX_STEP_M)?;
                    if leg.distance_m < 0.0 {
                        return Err(OdometryError::Negative {
                            field: format!("legs[{i}].distance_m"),
                            value: leg.distance_m,
                        });
                    }
                    let sds = [
                        ("heading_sd_rad", leg.heading_sd_rad, MAX_HEADING_SD_RAD),
                        ("distance_sd_m", leg.distance_sd_m, MAX_STEP_M),
                    ];
                    for (name, sd, limit) in sds {
                        let Some(v) = sd else { continue };
                        bounded(format!("legs[{i}].{name}"), v, limit)?;
                        if v < 0.0 {
                            return Err(OdometryError::Negative { field: format!("legs[{i}].{name}"), value: v });
                        }
                    }
                }
                Ok(())
            }
        }
    }

    /// The displacement A in the map frame: Σ dᵢ (cos θᵢ, sin θᵢ).
    pub fn displacement_in_map(&self) -> Vector2<f64> {
        match self {
            Odometry::Displacement { dx_m, dy_m } => Vector2::new(*dx_m, *dy_m),
            Odometry::Legs(legs) => legs
                .iter()
                .map(|l| Vector2::new(l.heading_rad.cos(), l.heading_rad.sin()) * l.distance_m)
                .fold(Vector2::zeros(), |a, b| a + b),
        }
    }

    /// The distance walked: Σ dᵢ for legs, |A| for a displacement. The
    /// motion model's spread grows with this.
    pub fn path_length_m(&self) -> f64 {
        match self {
            Odometry::Displacement { .. } => self.displacement_in_map().norm(),
            Odometry::Legs(legs) => legs.iter().map(|l| l.distance_m).sum(),
        }
    }

    /// Whether any leg reports its accuracy (then the engine's motion spread
    /// comes from it, see [`super::EngineParams::sigma_per_m`]).
    pub fn reports_accuracy(&self) -> bool {
        match self {
            Odometry::Displacement { .. } => false,
            Odometry::Legs(legs) => legs.iter().any(|l| l.heading_sd_rad.is_some() || l.distance_sd_m.is_some()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn legs_integrate_to_a_displacement() {
        let o = Odometry::Legs(vec![Leg::new(0.0, 30.0), Leg::new(FRAC_PI_2, 40.0)]);
        let a = o.displacement_in_map();
        assert!((a.x - 30.0).abs() < 1e-9 && (a.y - 40.0).abs() < 1e-9);
        assert_eq!(o.path_length_m(), 70.0);
    }

    #[test]
    fn bad_numbers_are_named() {
        let o = Odometry::Legs(vec![Leg::new(0.0, 1.0), Leg::new(f64::NAN, 1.0)]);
        assert!(o.validate().unwrap_err().to_string().contains("legs[1].heading_rad"));
        let o = Odometry::Displacement { dx_m: f64::INFINITY, dy_m: 0.0 };
        assert!(o.validate().unwrap_err().to_string().contains("dx_m"));
        let o = Odometry::Legs(vec![Leg::new(0.0, -1.0)]);
        assert!(matches!(o.validate(), Err(OdometryError::Negative { .. })));
    }

    /// A leg without a reported accuracy is stored exactly as before the
    /// fields existed (old journals and snapshots read the same), and one
    /// with it round-trips bit for bit.
    #[test]
    fn legs_serialise_their_accuracy_only_when_reported() {
        assert_eq!(serde_json::to_string(&Leg::new(0.5, 10.0)).unwrap(), r#"{"heading_rad":0.5,"distance_m":10.0}"#);
        let old: Leg = serde_json::from_str(r#"{"heading_rad":0.5,"distance_m":10.0}"#).unwrap();
        assert_eq!(old, Leg::new(0.5, 10.0));
        let l = Leg::new(0.5, 10.0).with_sd(0.1f64.sqrt(), 1.0 / 3.0);
        let back: Leg = serde_json::from_str(&serde_json::to_string(&l).unwrap()).unwrap();
        assert_eq!(back.heading_sd_rad.map(f64::to_bits), l.heading_sd_rad.map(f64::to_bits));
        assert_eq!(back, l);
        assert!(Odometry::Legs(vec![l]).reports_accuracy());
        assert!(!Odometry::Legs(vec![Leg::new(0.5, 10.0)]).reports_accuracy());
        assert!(Odometry::Legs(vec![l]).validate().is_ok());
    }

    /// Finite numbers whose sums overflow are refused before integrating.
    #[test]
    fn finite_numbers_that_overflow_are_refused() {
        let o = Odometry::Legs(vec![Leg::new(0.0, 1e308), Leg::new(0.0, 1e308)]);
        let e = o.validate().unwrap_err();
        assert!(matches!(e, OdometryError::OutOfRange { .. }), "{e}");
        assert!(e.to_string().contains("legs[0].distance_m"), "{e}");
        assert!(Odometry::Displacement { dx_m: 0.0, dy_m: -1e8 }.validate().is_err());
        assert!(Odometry::Legs(vec![Leg::new(1e7, 1.0)]).validate().is_err());
        // At the bounds, 10,000 legs integrate to finite numbers.
        let o = Odometry::Legs(vec![Leg::new(MAX_HEADING_RAD, MAX_STEP_M); 10_000]);
        o.validate().unwrap();
        assert!(o.displacement_in_map().iter().all(|v| v.is_finite()) && o.path_length_m().is_finite());
    }
}
