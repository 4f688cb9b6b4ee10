//! The topological map: places and the transitions walked between them.

use std::collections::BTreeMap;

use nalgebra::{Point2, Vector2};
use petgraph::stable_graph::{NodeIndex, StableDiGraph};
use petgraph::visit::{EdgeRef, IntoEdgeReferences};
use rstar::RTree;
use rstar::primitives::GeomWithData;
use serde::{Deserialize, Serialize};

use crate::semantics::ClassId;

/// Stable identifier of a place, handed out 1, 2, 3, ... in creation order.
/// Never a petgraph index: those are reused after removals.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct PlaceId(pub u64);

impl std::fmt::Display for PlaceId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "p{}", self.0)
    }
}

/// A place of the map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Place {
    /// Its id.
    pub id: PlaceId,
    /// Where it is, metres, map frame (the session's start is the origin):
    /// where it was put at creation, unless map optimisation moved it.
    pub position_in_map: Point2<f64>,
    /// Classes observed here, with how often each was observed.
    pub classes: BTreeMap<ClassId, u32>,
    /// The words the walker used here, with counts.
    pub words: BTreeMap<String, u32>,
    /// How many steps ended here.
    pub visits: u32,
}

/// A walked transition between two places.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Transition {
    /// Mean dead-reckoned displacement from the source place, map frame.
    pub displacement_in_map: Vector2<f64>,
    /// How many times it was walked.
    pub count: u32,
}

/// The largest place id: 2⁵³ − 1, the largest integer a JSON number (and so
/// a JavaScript client) holds exactly. Ids are handed out 1, 2, 3, ..., so a
/// real map never comes near it; an imported map may not go past it, and a
/// map whose next id would pass it adds no place.
pub const MAX_PLACE_ID: u64 = (1 << 53) - 1;

/// The largest |x| or |y| of a place, metres (10⁹ m: 25 times round the
/// Earth). Positions beyond it, or not finite, are refused: the R-tree
/// cannot order NaN, and sums of such numbers overflow.
pub const MAX_COORDINATE_M: f64 = 1e9;

/// A place that cannot be put on the map.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapError {
    /// The id is 0 or above [`MAX_PLACE_ID`].
    #[error("place id {0} is out of range: ids are 1..={MAX_PLACE_ID}")]
    IdOutOfRange(u64),
    /// Two places with one id.
    #[error("place id {0} is used twice")]
    DuplicateId(u64),
    /// A coordinate is not finite or beyond [`MAX_COORDINATE_M`].
    #[error(
        "place {id} has {axis} = {}: a position must be finite and at most {MAX_COORDINATE_M} m from the origin on each axis",
        super::show_number(*.value)
    )]
    Position {
        /// The place.
        id: u64,
        /// "x" or "y".
        axis: &'static str,
        /// The value.
        value: f64,
    },
    /// A transition's displacement is not finite or out of range.
    #[error(
        "transition {from} -> {to} has {axis} = {}: a displacement must be finite and at most {} m on each axis",
        super::show_number(*.value),
        2.0 * MAX_COORDINATE_M
    )]
    Displacement {
        /// Its source.
        from: u64,
        /// Its target.
        to: u64,
        /// "dx" or "dy".
        axis: &'static str,
        /// The value.
        value: f64,
    },
    /// A transition names a place the map does not have.
    #[error("transition {from} -> {to} names a place that is not on the map")]
    DanglingTransition {
        /// Its source.
        from: u64,
        /// Its target.
        to: u64,
    },
}

/// Whether a position may be on the map: both coordinates finite and within
/// [`MAX_COORDINATE_M`]. Returns the offending axis and value.
pub fn check_position(p: Point2<f64>) -> Result<(), (&'static str, f64)> {
    for (axis, v) in [("x", p.x), ("y", p.y)] {
        if !(v.is_finite() && v.abs() <= MAX_COORDINATE_M) {
            return Err((axis, v));
        }
    }
    Ok(())
}

type Indexed = GeomWithData<[f64; 2], PlaceId>;

/// Places on a petgraph `StableGraph`, with an id index and an R-tree over
/// positions for the motion model's gate.
#[derive(Clone, Debug, Default)]
pub struct TopoMap {
    graph: StableDiGraph<Place, Transition>,
    node_of: BTreeMap<PlaceId, NodeIndex>,
    spatial: RTree<Indexed>,
    next_id: u64,
}

impl TopoMap {
    /// An empty map.
    pub fn new() -> Self {
        TopoMap { next_id: 1, ..Default::default() }
    }

    /// Number of places.
    pub fn len(&self) -> usize {
        self.node_of.len()
    }

    /// Whether it has no places.
    pub fn is_empty(&self) -> bool {
        self.node_of.is_empty()
    }

    /// The id the next created place will get.
    pub fn next_id(&self) -> PlaceId {
        PlaceId(self.next_id.max(1))
    }

    /// Add a place at `position_in_map`; returns its new id. The caller
    /// checks the position ([`check_position`]) and that the next id is at
    /// most [`MAX_PLACE_ID`] first (the engine does).
    pub fn add_place(&mut self, position_in_map: Point2<f64>) -> PlaceId {
        let id = self.next_id();
        self.next_id = id.0 + 1;
        self.insert_place(Place { id, position_in_map, classes: BTreeMap::new(), words: BTreeMap::new(), visits: 0 });
        id
    }

    /// Insert a whole place from outside (an import, a stored map): refused,
    /// with the map unchanged, when its id is out of range or taken or its
    /// position is unusable, so that nothing read can make the R-tree or the
    /// id counter fail later.
    pub fn try_insert_place(&mut self, place: Place) -> Result<(), MapError> {
        let id = place.id.0;
        if id == 0 || id > MAX_PLACE_ID {
            return Err(MapError::IdOutOfRange(id));
        }
        if self.node_of.contains_key(&place.id) {
            return Err(MapError::DuplicateId(id));
        }
        check_position(place.position_in_map).map_err(|(axis, value)| MapError::Position { id, axis, value })?;
        self.insert_place(place);
        Ok(())
    }

    /// Insert a saved transition as it is, refused (map unchanged) when an
    /// end is missing or the displacement is unusable.
    pub fn try_insert_transition(
        &mut self,
        from: PlaceId,
        to: PlaceId,
        transition: Transition,
    ) -> Result<(), MapError> {
        if !self.node_of.contains_key(&from) || !self.node_of.contains_key(&to) {
            return Err(MapError::DanglingTransition { from: from.0, to: to.0 });
        }
        let d = transition.displacement_in_map;
        for (axis, value) in [("dx", d.x), ("dy", d.y)] {
            if !(value.is_finite() && value.abs() <= 2.0 * MAX_COORDINATE_M) {
                return Err(MapError::Displacement { from: from.0, to: to.0, axis, value });
            }
        }
        self.insert_transition(from, to, transition);
        Ok(())
    }

    /// Insert a whole place (restoring a saved map). Ids after it are
    /// handed out above the largest id seen. The caller guarantees what
    /// [`TopoMap::try_insert_place`] checks (a NaN position panics in the
    /// R-tree).
    pub fn insert_place(&mut self, place: Place) {
        let id = place.id;
        self.spatial.insert(GeomWithData::new([place.position_in_map.x, place.position_in_map.y], id));
        let node = self.graph.add_node(place);
        self.node_of.insert(id, node);
        self.next_id = self.next_id.max(id.0.saturating_add(1));
    }

    /// Set the id the next created place gets (restoring a snapshot); the
    /// caller checks it is above every id on the map and at most
    /// [`MAX_PLACE_ID`] + 1.
    pub(crate) fn set_next_id(&mut self, next: u64) {
        self.next_id = next;
    }

    /// A place by id.
    pub fn place(&self, id: PlaceId) -> Option<&Place> {
        self.node_of.get(&id).map(|&n| &self.graph[n])
    }

    /// A place by id, mutably (its position is not to be changed: the
    /// spatial index would go stale, so it is not public).
    pub(crate) fn place_mut(&mut self, id: PlaceId) -> Option<&mut Place> {
        self.node_of.get(&id).map(|&n| &mut self.graph[n])
    }

    /// Remove a place and its transitions (undoing the step that created
    /// it); the id counter is the caller's business.
    pub(crate) fn remove_place(&mut self, id: PlaceId) {
        if let Some(n) = self.node_of.remove(&id) {
            let at = self.graph[n].position_in_map;
            self.spatial.remove(&GeomWithData::new([at.x, at.y], id));
            self.graph.remove_node(n);
        }
    }

    /// Move a place (the map optimiser; undoing it), keeping the spatial
    /// index right. The caller checks the position ([`check_position`]).
    pub(crate) fn move_place(&mut self, id: PlaceId, to: Point2<f64>) {
        let Some(p) = self.place_mut(id) else { return };
        let from = p.position_in_map;
        p.position_in_map = to;
        self.spatial.remove(&GeomWithData::new([from.x, from.y], id));
        self.spatial.insert(GeomWithData::new([to.x, to.y], id));
    }

    /// Put a place back as it was (undoing a step that changed its counts;
    /// its position is put back first, by [`TopoMap::move_place`]).
    pub(crate) fn restore_place(&mut self, place: Place) {
        if let Some(p) = self.place_mut(place.id) {
            debug_assert_eq!(p.position_in_map, place.position_in_map, "positions are restored first");
            *p = place;
        }
    }

    /// Put a transition back as it was: `None` removes it (it did not
    /// exist before the step).
    pub(crate) fn restore_transition(&mut self, from: PlaceId, to: PlaceId, before: Option<Transition>) {
        let (Some(&f), Some(&t)) = (self.node_of.get(&from), self.node_of.get(&to)) else {
            return;
        };
        match (self.graph.find_edge(f, t), before) {
            (Some(e), Some(tr)) => self.graph[e] = tr,
            (Some(e), None) => {
                self.graph.remove_edge(e);
            }
            (None, Some(tr)) => {
                self.graph.add_edge(f, t, tr);
            }
            (None, None) => {}
        }
    }

    /// All places, by id.
    pub fn places(&self) -> impl Iterator<Item = &Place> {
        self.node_of.values().map(|&n| &self.graph[n])
    }

    /// Places within `radius_m` of `point_in_map`, sorted by id.
    pub fn places_within(&self, point_in_map: Point2<f64>, radius_m: f64) -> Vec<PlaceId> {
        let mut ids: Vec<PlaceId> = self
            .spatial
            .locate_within_distance([point_in_map.x, point_in_map.y], radius_m * radius_m)
            .map(|g| g.data)
            .collect();
        ids.sort_unstable();
        ids
    }

    /// Record a walk from `from` to `to` with displacement `a`: the edge's
    /// count goes up and its displacement is the running mean.
    pub fn record_transition(&mut self, from: PlaceId, to: PlaceId, a: Vector2<f64>) {
        let (Some(&f), Some(&t)) = (self.node_of.get(&from), self.node_of.get(&to)) else {
            return;
        };
        if let Some(e) = self.graph.find_edge(f, t) {
            let tr = &mut self.graph[e];
            tr.count += 1;
            tr.displacement_in_map += (a - tr.displacement_in_map) / f64::from(tr.count);
        } else {
            self.graph.add_edge(f, t, Transition { displacement_in_map: a, count: 1 });
        }
    }

    /// Insert a saved transition as it is.
    pub fn insert_transition(&mut self, from: PlaceId, to: PlaceId, transition: Transition) {
        if let (Some(&f), Some(&t)) = (self.node_of.get(&from), self.node_of.get(&to)) {
            self.graph.add_edge(f, t, transition);
        }
    }

    /// All transitions as `(from, to, transition)`, sorted by `(from, to)`.
    pub fn transitions(&self) -> Vec<(PlaceId, PlaceId, &Transition)> {
        let mut v: Vec<_> = (&self.graph)
            .edge_references()
            .map(|e| (self.graph[e.source()].id, self.graph[e.target()].id, e.weight()))
            .collect();
        v.sort_by_key(|&(a, b, _)| (a, b));
        v
    }

    /// The transition from `from` to `to`, if walked.
    pub fn transition(&self, from: PlaceId, to: PlaceId) -> Option<&Transition> {
        let (f, t) = (self.node_of.get(&from)?, self.node_of.get(&to)?);
        self.graph.find_edge(*f, *t).map(|e| &self.graph[e])
    }
}
