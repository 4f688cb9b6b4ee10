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
    /// Where it was put, metres, map frame (the session's start is the
    /// origin). Fixed at creation.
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

    /// Add a place at `position_in_map`; returns its new id.
    pub fn add_place(&mut self, position_in_map: Point2<f64>) -> PlaceId {
        let id = self.next_id();
        self.next_id = id.0 + 1;
        self.insert_place(Place { id, position_in_map, classes: BTreeMap::new(), words: BTreeMap::new(), visits: 0 });
        id
    }

    /// Insert a whole place (restoring a saved map). Ids after it are
    /// handed out above the largest id seen.
    pub fn insert_place(&mut self, place: Place) {
        let id = place.id;
        self.spatial.insert(GeomWithData::new([place.position_in_map.x, place.position_in_map.y], id));
        let node = self.graph.add_node(place);
        self.node_of.insert(id, node);
        self.next_id = self.next_id.max(id.0 + 1);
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
