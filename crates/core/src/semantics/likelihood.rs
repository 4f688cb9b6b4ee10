//! Observation likelihoods P(O | place) from class relations (paper, §2).

use serde::{Deserialize, Serialize};

use super::Relation;

/// A model of how likely it is to observe class `o` at a place where class
/// `c` was seen, given only their relation.
pub trait LikelihoodModel {
    /// P(observe `o` | `c` is here) for `relate(o, c)`; in (0, 1].
    fn likelihood(&self, relation: Relation) -> f64;
    /// The floor: the likelihood of an unrelated observation.
    fn unrelated(&self) -> f64;
}

/// An invalid likelihood setting.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LikelihoodError {
    /// A value outside (0, 1] or not finite.
    #[error("likelihood {field} = {value} must be a finite number in (0, 1]")]
    OutOfRange {
        /// The field's name.
        field: &'static str,
        /// The value given.
        value: f64,
    },
}

fn check(field: &'static str, value: f64) -> Result<(), LikelihoodError> {
    if value.is_finite() && value > 0.0 && value <= 1.0 {
        Ok(())
    } else {
        Err(LikelihoodError::OutOfRange { field, value })
    }
}

/// The paper's table: same 1.0, parent/child 0.5, sibling 0.25, anything
/// else (grandparents included) 0.05.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PaperTable {
    /// Same or equivalent class.
    pub same: f64,
    /// Direct parent or child.
    pub parent_child: f64,
    /// Siblings (a shared non-root parent).
    pub sibling: f64,
    /// Everything else.
    pub unrelated: f64,
}

impl Default for PaperTable {
    fn default() -> Self {
        PaperTable { same: 1.0, parent_child: 0.5, sibling: 0.25, unrelated: 0.05 }
    }
}

impl LikelihoodModel for PaperTable {
    fn likelihood(&self, relation: Relation) -> f64 {
        match relation {
            Relation::Same => self.same,
            Relation::Parent | Relation::Child => self.parent_child,
            Relation::Sibling => self.sibling,
            Relation::Ancestor { .. } | Relation::Descendant { .. } | Relation::Unrelated => self.unrelated,
        }
    }
    fn unrelated(&self) -> f64 {
        self.unrelated
    }
}

/// A graded model: an ancestor or descendant `h` hops away scores
/// `max(decay^h, unrelated)`, so a grandparent (`decay²`) still beats an
/// unrelated class; parent/child is `decay`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HopDecay {
    /// Same or equivalent class.
    pub same: f64,
    /// Factor per subclass hop.
    pub decay: f64,
    /// Siblings.
    pub sibling: f64,
    /// Everything else.
    pub unrelated: f64,
}

impl Default for HopDecay {
    fn default() -> Self {
        HopDecay { same: 1.0, decay: 0.5, sibling: 0.25, unrelated: 0.05 }
    }
}

impl LikelihoodModel for HopDecay {
    fn likelihood(&self, relation: Relation) -> f64 {
        let hop = |h: u32| self.decay.powi(h as i32).max(self.unrelated);
        match relation {
            Relation::Same => self.same,
            Relation::Parent | Relation::Child => hop(1),
            Relation::Sibling => self.sibling,
            Relation::Ancestor { hops } | Relation::Descendant { hops } => hop(hops),
            Relation::Unrelated => self.unrelated,
        }
    }
    fn unrelated(&self) -> f64 {
        self.unrelated
    }
}

/// The configurable choice of model, as stored with a session.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case")]
pub enum Likelihoods {
    /// [`PaperTable`].
    Paper(PaperTable),
    /// [`HopDecay`].
    HopDecay(HopDecay),
}

impl Default for Likelihoods {
    fn default() -> Self {
        Likelihoods::Paper(PaperTable::default())
    }
}

impl Likelihoods {
    /// Check every value is finite and in (0, 1].
    pub fn validate(&self) -> Result<(), LikelihoodError> {
        match self {
            Likelihoods::Paper(t) => {
                check("same", t.same)?;
                check("parent_child", t.parent_child)?;
                check("sibling", t.sibling)?;
                check("unrelated", t.unrelated)
            }
            Likelihoods::HopDecay(t) => {
                check("same", t.same)?;
                check("decay", t.decay)?;
                check("sibling", t.sibling)?;
                check("unrelated", t.unrelated)
            }
        }
    }
}

impl LikelihoodModel for Likelihoods {
    fn likelihood(&self, relation: Relation) -> f64 {
        match self {
            Likelihoods::Paper(t) => t.likelihood(relation),
            Likelihoods::HopDecay(t) => t.likelihood(relation),
        }
    }
    fn unrelated(&self) -> f64 {
        match self {
            Likelihoods::Paper(t) => t.unrelated,
            Likelihoods::HopDecay(t) => t.unrelated,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_values() {
        let t = PaperTable::default();
        assert_eq!(t.likelihood(Relation::Same), 1.0);
        assert_eq!(t.likelihood(Relation::Child), 0.5);
        assert_eq!(t.likelihood(Relation::Sibling), 0.25);
        assert_eq!(t.likelihood(Relation::Ancestor { hops: 2 }), 0.05);
        assert_eq!(t.likelihood(Relation::Unrelated), 0.05);
    }

    #[test]
    fn hop_decay_grades_by_distance() {
        let t = HopDecay::default();
        assert_eq!(t.likelihood(Relation::Parent), 0.5);
        assert_eq!(t.likelihood(Relation::Ancestor { hops: 2 }), 0.25);
        assert_eq!(t.likelihood(Relation::Descendant { hops: 9 }), 0.05);
    }

    #[test]
    fn validation_names_the_field() {
        let bad = Likelihoods::Paper(PaperTable { sibling: f64::NAN, ..Default::default() });
        let err = bad.validate().unwrap_err().to_string();
        assert!(err.contains("sibling") && err.contains("NaN"), "{err}");
        assert!(Likelihoods::Paper(PaperTable { unrelated: 0.0, ..Default::default() }).validate().is_err());
    }
}
