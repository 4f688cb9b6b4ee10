//! Dead-reckoned motion between two observations.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// One straight leg of a walk, in the map frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Leg {
    /// Heading in radians, counter-clockwise from the map's +x axis (east).
    pub heading_rad: f64,
    /// Length walked, metres (≥ 0).
    pub distance_m: f64,
}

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
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn legs_integrate_to_a_displacement() {
        let o = Odometry::Legs(vec![
            Leg { heading_rad: 0.0, distance_m: 30.0 },
            Leg { heading_rad: FRAC_PI_2, distance_m: 40.0 },
        ]);
        let a = o.displacement_in_map();
        assert!((a.x - 30.0).abs() < 1e-9 && (a.y - 40.0).abs() < 1e-9);
        assert_eq!(o.path_length_m(), 70.0);
    }

    #[test]
    fn bad_numbers_are_named() {
        let o = Odometry::Legs(vec![
            Leg { heading_rad: 0.0, distance_m: 1.0 },
            Leg { heading_rad: f64::NAN, distance_m: 1.0 },
        ]);
        assert!(o.validate().unwrap_err().to_string().contains("legs[1].heading_rad"));
        let o = Odometry::Displacement { dx_m: f64::INFINITY, dy_m: 0.0 };
        assert!(o.validate().unwrap_err().to_string().contains("dx_m"));
        let o = Odometry::Legs(vec![Leg { heading_rad: 0.0, distance_m: -1.0 }]);
        assert!(matches!(o.validate(), Err(OdometryError::Negative { .. })));
    }

    /// Finite numbers whose sums overflow are refused before integrating.
    #[test]
    fn finite_numbers_that_overflow_are_refused() {
        let o = Odometry::Legs(vec![
            Leg { heading_rad: 0.0, distance_m: 1e308 },
            Leg { heading_rad: 0.0, distance_m: 1e308 },
        ]);
        let e = o.validate().unwrap_err();
        assert!(matches!(e, OdometryError::OutOfRange { .. }), "{e}");
        assert!(e.to_string().contains("legs[0].distance_m"), "{e}");
        assert!(Odometry::Displacement { dx_m: 0.0, dy_m: -1e8 }.validate().is_err());
        assert!(Odometry::Legs(vec![Leg { heading_rad: 1e7, distance_m: 1.0 }]).validate().is_err());
        // At the bounds, 10,000 legs integrate to finite numbers.
        let o = Odometry::Legs(vec![Leg { heading_rad: MAX_HEADING_RAD, distance_m: MAX_STEP_M }; 10_000]);
        o.validate().unwrap();
        assert!(o.displacement_in_map().iter().all(|v| v.is_finite()) && o.path_length_m().is_finite());
    }
}
