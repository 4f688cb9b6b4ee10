//! A probability distribution over the places of a map.

use serde::{Deserialize, Serialize};

use super::PlaceId;

/// P(walker is at place i), stored sparsely: only places with non-zero
/// probability, sorted by id. Sums to 1 unless empty (empty map).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Belief {
    entries: Vec<(PlaceId, f64)>,
}

impl Belief {
    /// All mass on one place.
    pub fn certain(place: PlaceId) -> Self {
        Belief { entries: vec![(place, 1.0)] }
    }

    /// From unnormalised weights: drops entries whose share is below
    /// `prune_below`, then normalises. Entries are sorted by id.
    pub fn from_weights(mut weights: Vec<(PlaceId, f64)>, prune_below: f64) -> Self {
        weights.sort_by_key(|&(id, _)| id);
        let total: f64 = weights.iter().map(|w| w.1).sum();
        if total <= 0.0 {
            return Belief::default();
        }
        weights.retain(|&(_, w)| w / total >= prune_below && w > 0.0);
        let kept: f64 = weights.iter().map(|w| w.1).sum();
        for w in &mut weights {
            w.1 /= kept;
        }
        Belief { entries: weights }
    }

    /// Entries exactly as given (sorted by id, zeros dropped), without
    /// normalising: for restoring a stored belief bit for bit.
    pub fn from_stored(mut entries: Vec<(PlaceId, f64)>) -> Self {
        entries.sort_by_key(|&(id, _)| id);
        entries.retain(|&(_, p)| p > 0.0);
        Belief { entries }
    }

    /// The non-zero entries, sorted by place id.
    pub fn entries(&self) -> &[(PlaceId, f64)] {
        &self.entries
    }

    /// P(place).
    pub fn probability(&self, place: PlaceId) -> f64 {
        self.entries.binary_search_by_key(&place, |&(id, _)| id).map(|i| self.entries[i].1).unwrap_or(0.0)
    }

    /// The most probable place (the lowest id on ties).
    pub fn argmax(&self) -> Option<PlaceId> {
        let mut best: Option<(PlaceId, f64)> = None;
        for &(id, p) in &self.entries {
            if best.is_none_or(|(_, bp)| p > bp) {
                best = Some((id, p));
            }
        }
        best.map(|b| b.0)
    }

    /// Σ P; 1 up to rounding, or 0 when empty.
    pub fn total(&self) -> f64 {
        self.entries.iter().map(|e| e.1).sum()
    }

    /// Whether no place has mass.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}
