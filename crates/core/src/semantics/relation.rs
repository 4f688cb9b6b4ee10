//! The relation between two ontology classes and the index that answers it.
//!
//! # What each relation means
//!
//! `relate(a, b)` says what `a` is *to* `b`. Classes are first merged by
//! `owl:equivalentClass` (an equivalence group is one class); "direct parent"
//! means an asserted `rdfs:subClassOf` between two groups, ignoring
//! `owl:Thing` and anonymous (blank-node) superclasses. A *root* is a class
//! with no direct parent.
//!
//! | relation | holds when | precedence |
//! |---|---|---|
//! | `Same` | `a` and `b` are the same class or equivalent | 1 |
//! | `Parent` | `a` is a direct parent of `b` | 2 |
//! | `Child` | `b` is a direct parent of `a` | 3 |
//! | `Sibling` | `a ≠ b` share a direct parent that is **not a root** | 4 |
//! | `Ancestor { hops }` | `a` is reached from `b` by `hops ≥ 2` subclass steps (the fewest) | 5 |
//! | `Descendant { hops }` | the converse | 6 |
//! | `Unrelated` | none of the above | 7 |
//!
//! When several hold (possible with multiple inheritance: a class may be both
//! a sibling and a grand-child of another), the one with the lowest
//! precedence number wins. Consequences worth knowing:
//!
//! * With the paper's table a grandparent is `Ancestor { hops: 2 }`, which the
//!   paper's likelihood scores as unrelated (0.05) — *below* a sibling (0.25).
//!   The graded [`crate::semantics::HopDecay`] model scores it by distance.
//! * Two top-level categories (children of the ontology's root, or roots
//!   themselves) are never siblings: the root and `owl:Thing` do not make
//!   siblings, otherwise every pair of categories would score 0.25.
//! * Multiple parents widen every relation: a class with parents `P` and `Q`
//!   is a sibling of the children of both.

use std::collections::BTreeSet;

use petgraph::graph::DiGraph;
use serde::{Deserialize, Serialize};

/// Dense index of a class (an equivalence group of IRIs) within one loaded
/// ontology. Valid only for the ontology version that issued it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct ClassId(pub u32);

impl ClassId {
    /// The index as a `usize`, for vector lookups.
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// What one class is to another; see the module docs for the exact rules.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Relation {
    /// The same class, or equivalent classes.
    Same,
    /// `a` is a direct parent (superclass) of `b`.
    Parent,
    /// `a` is a direct child (subclass) of `b`.
    Child,
    /// `a` and `b` share a direct parent that is not a root.
    Sibling,
    /// `a` is an ancestor of `b`, `hops ≥ 2` subclass steps above it.
    Ancestor {
        /// Length of the shortest subclass chain from `b` up to `a`.
        hops: u32,
    },
    /// `a` is a descendant of `b`, `hops ≥ 2` subclass steps below it.
    Descendant {
        /// Length of the shortest subclass chain from `a` up to `b`.
        hops: u32,
    },
    /// None of the above.
    Unrelated,
}

impl Relation {
    /// A short lower-case name (`same`, `parent`, ..., `ancestor`).
    pub fn name(self) -> &'static str {
        match self {
            Relation::Same => "same",
            Relation::Parent => "parent",
            Relation::Child => "child",
            Relation::Sibling => "sibling",
            Relation::Ancestor { .. } => "ancestor",
            Relation::Descendant { .. } => "descendant",
            Relation::Unrelated => "unrelated",
        }
    }

    /// The relation seen from the other side: `relate(b, a)`.
    pub fn inverse(self) -> Relation {
        match self {
            Relation::Parent => Relation::Child,
            Relation::Child => Relation::Parent,
            Relation::Ancestor { hops } => Relation::Descendant { hops },
            Relation::Descendant { hops } => Relation::Ancestor { hops },
            other => other,
        }
    }
}

impl std::fmt::Display for Relation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Relation::Ancestor { hops } | Relation::Descendant { hops } => {
                write!(f, "{} ({hops} hops)", self.name())
            }
            _ => f.write_str(self.name()),
        }
    }
}

/// The raw facts about a pair, as the SPARQL definitions establish them;
/// [`RelationFacts::relation`] applies the precedence. Both the index and the
/// per-pair SPARQL oracle go through this one function, so they cannot
/// disagree on precedence.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RelationFacts {
    /// Same class or equivalent.
    pub same: bool,
    /// `a` is a direct parent of `b`.
    pub a_parent_of_b: bool,
    /// `b` is a direct parent of `a`.
    pub b_parent_of_a: bool,
    /// They share a direct, non-root parent.
    pub sibling: bool,
    /// Shortest chain from `b` up to `a`, if `a` is an ancestor of `b`.
    pub a_above_b_hops: Option<u32>,
    /// Shortest chain from `a` up to `b`, if `b` is an ancestor of `a`.
    pub b_above_a_hops: Option<u32>,
}

impl RelationFacts {
    /// The relation these facts imply, by the precedence in the module docs.
    pub fn relation(&self) -> Relation {
        if self.same {
            Relation::Same
        } else if self.a_parent_of_b {
            Relation::Parent
        } else if self.b_parent_of_a {
            Relation::Child
        } else if self.sibling {
            Relation::Sibling
        } else if let Some(hops) = self.a_above_b_hops {
            Relation::Ancestor { hops }
        } else if let Some(hops) = self.b_above_a_hops {
            Relation::Descendant { hops }
        } else {
            Relation::Unrelated
        }
    }
}

/// Anything that can say how two classes relate. The localization engine
/// is generic over this, so it never sees how relations are computed.
pub trait ClassRelations {
    /// Number of classes; valid ids are `0..class_count()`.
    fn class_count(&self) -> usize;
    /// What `a` is to `b`.
    fn relate(&self, a: ClassId, b: ClassId) -> Relation;
}

/// Index over the subclass DAG answering [`ClassRelations::relate`] for every
/// pair in O(log p + log d) (p parents, d ancestors per class), without
/// materialising the N² pairs (a 100,000-class ontology would need 10¹⁰).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RelationTable {
    /// Direct parents of each class, sorted.
    parents: Vec<Vec<ClassId>>,
    /// Whether each class is a root (no direct parent).
    is_root: Vec<bool>,
    /// Every ancestor of each class with its shortest hop count, sorted by id.
    ancestors: Vec<Vec<(ClassId, u32)>>,
    /// Longest chain of direct parents from each class up to a root.
    depths: Vec<u32>,
}

/// An ontology whose subclass closure is larger than allowed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("the subclass closure of the {class_count} classes has more than {limit} (class, ancestor) pairs")]
pub struct TooManyAncestors {
    /// The limit that was passed.
    pub limit: usize,
    /// Classes in the ontology.
    pub class_count: usize,
}

/// Depth of every class of an acyclic parent graph, iteratively (a chain of
/// 10⁵ classes would overflow the stack by recursion): Kahn's order from the
/// roots down, depth(c) = 1 + max depth of c's parents, roots 0.
fn depths(parents: &[Vec<ClassId>]) -> Vec<u32> {
    let n = parents.len();
    let mut children: Vec<Vec<u32>> = vec![Vec::new(); n];
    let mut waiting: Vec<usize> = parents.iter().map(Vec::len).collect();
    for (c, ps) in parents.iter().enumerate() {
        for p in ps {
            children[p.index()].push(c as u32);
        }
    }
    let mut depth = vec![0u32; n];
    let mut ready: Vec<u32> = (0..n as u32).filter(|&c| waiting[c as usize] == 0).collect();
    while let Some(c) = ready.pop() {
        for &k in &children[c as usize] {
            depth[k as usize] = depth[k as usize].max(depth[c as usize] + 1);
            waiting[k as usize] -= 1;
            if waiting[k as usize] == 0 {
                ready.push(k);
            }
        }
    }
    depth
}

impl RelationTable {
    /// [`RelationTable::from_parent_edges`] without a pair limit (small,
    /// trusted hierarchies: tests, benches).
    pub fn new(class_count: usize, parent_edges: &[(ClassId, ClassId)]) -> Self {
        Self::from_parent_edges(class_count, parent_edges, usize::MAX).expect("no pair limit")
    }

    /// Build the index from the direct-parent edges `(child, parent)` alone:
    /// the ancestors of a class are every class reached by breadth-first
    /// search up the edges, which is the closure `ancestor.rq` defines (the
    /// ontology tests check the two agree pair by pair). Cost O(N + A) for
    /// A ancestor pairs, against the closure query's ~cubic cost in depth.
    /// Refuses with [`TooManyAncestors`] once A would exceed `max_pairs`
    /// (a chain of n classes has n(n−1)/2 pairs; memory is 8 bytes a pair).
    /// The graph must be acyclic (check with [`find_cycles`] first).
    pub fn from_parent_edges(
        class_count: usize,
        parent_edges: &[(ClassId, ClassId)],
        max_pairs: usize,
    ) -> Result<Self, TooManyAncestors> {
        let mut parents: Vec<BTreeSet<ClassId>> = vec![BTreeSet::new(); class_count];
        for &(child, parent) in parent_edges {
            if child != parent {
                parents[child.index()].insert(parent);
            }
        }
        let parents: Vec<Vec<ClassId>> = parents.into_iter().map(|s| s.into_iter().collect()).collect();
        let is_root: Vec<bool> = parents.iter().map(Vec::is_empty).collect();

        // Breadth-first search upwards from each class gives the fewest hops.
        let mut ancestors = Vec::with_capacity(class_count);
        let mut seen = vec![u32::MAX; class_count];
        let mut touched = Vec::new();
        let mut pairs = 0usize;
        for start in 0..class_count {
            let mut frontier = vec![ClassId(start as u32)];
            let mut hops = 0;
            let mut found = Vec::new();
            while !frontier.is_empty() {
                hops += 1;
                let mut next = Vec::new();
                for c in frontier {
                    for &p in &parents[c.index()] {
                        if seen[p.index()] == u32::MAX && p.index() != start {
                            seen[p.index()] = hops;
                            touched.push(p);
                            found.push((p, hops));
                            pairs += 1;
                            if pairs > max_pairs {
                                return Err(TooManyAncestors { limit: max_pairs, class_count });
                            }
                            next.push(p);
                        }
                    }
                }
                frontier = next;
            }
            for p in touched.drain(..) {
                seen[p.index()] = u32::MAX;
            }
            found.sort_unstable();
            ancestors.push(found);
        }
        let depths = depths(&parents);
        Ok(RelationTable { parents, is_root, ancestors, depths })
    }

    /// Direct parents of `class`, sorted.
    pub fn parents(&self, class: ClassId) -> &[ClassId] {
        &self.parents[class.index()]
    }

    /// Direct children of `class`, sorted (computed; O(N)).
    pub fn children(&self, class: ClassId) -> Vec<ClassId> {
        (0..self.parents.len())
            .map(|i| ClassId(i as u32))
            .filter(|c| self.parents[c.index()].binary_search(&class).is_ok())
            .collect()
    }

    /// Whether `class` has no direct parent.
    pub fn is_root(&self, class: ClassId) -> bool {
        self.is_root[class.index()]
    }

    /// Shortest number of subclass steps from `class` up to `ancestor`.
    pub fn hops_up(&self, class: ClassId, ancestor: ClassId) -> Option<u32> {
        let list = &self.ancestors[class.index()];
        list.binary_search_by_key(&ancestor, |&(c, _)| c).ok().map(|i| list[i].1)
    }

    /// Depth of `class`: the longest chain of direct parents up to a root
    /// (roots have depth 0).
    pub fn depth(&self, class: ClassId) -> u32 {
        self.depths[class.index()]
    }

    /// The largest depth of any class (0 for an empty table).
    pub fn max_depth(&self) -> u32 {
        self.depths.iter().copied().max().unwrap_or(0)
    }

    /// The facts for a pair, from the index.
    pub fn facts(&self, a: ClassId, b: ClassId) -> RelationFacts {
        let pa = &self.parents[a.index()];
        let pb = &self.parents[b.index()];
        RelationFacts {
            same: a == b,
            a_parent_of_b: pb.binary_search(&a).is_ok(),
            b_parent_of_a: pa.binary_search(&b).is_ok(),
            sibling: a != b && pa.iter().any(|p| !self.is_root[p.index()] && pb.binary_search(p).is_ok()),
            a_above_b_hops: self.hops_up(b, a),
            b_above_a_hops: self.hops_up(a, b),
        }
    }
}

impl ClassRelations for RelationTable {
    fn class_count(&self) -> usize {
        self.parents.len()
    }

    fn relate(&self, a: ClassId, b: ClassId) -> Relation {
        self.facts(a, b).relation()
    }
}

/// Strongly connected components of the direct-parent graph that are cycles
/// (more than one class, or a class that is its own parent is *not* one: self
/// edges are tautologies in OWL). Each cycle is returned sorted.
pub fn find_cycles(class_count: usize, parent_edges: &[(ClassId, ClassId)]) -> Vec<Vec<ClassId>> {
    let mut graph = DiGraph::<(), ()>::with_capacity(class_count, parent_edges.len());
    for _ in 0..class_count {
        graph.add_node(());
    }
    for &(c, p) in parent_edges {
        if c != p {
            graph.add_edge(c.0.into(), p.0.into(), ());
        }
    }
    let mut cycles: Vec<Vec<ClassId>> = petgraph::algo::tarjan_scc(&graph)
        .into_iter()
        .filter(|scc| scc.len() > 1)
        .map(|scc| {
            let mut v: Vec<ClassId> = scc.into_iter().map(|n| ClassId(n.index() as u32)).collect();
            v.sort_unstable();
            v
        })
        .collect();
    cycles.sort();
    cycles
}

#[cfg(test)]
mod tests {
    use super::*;

    // 0 root; 1,2 under 0; 3,4 under 1; 5 under 3; 6 under 3 and 2.
    fn table() -> RelationTable {
        let e = |c: u32, p: u32| (ClassId(c), ClassId(p));
        let edges = [e(1, 0), e(2, 0), e(3, 1), e(4, 1), e(5, 3), e(6, 3), e(6, 2)];
        RelationTable::new(7, &edges)
    }

    #[test]
    fn relations_follow_the_documented_precedence() {
        let t = table();
        let r = |a, b| t.relate(ClassId(a), ClassId(b));
        assert_eq!(r(3, 3), Relation::Same);
        assert_eq!(r(1, 3), Relation::Parent);
        assert_eq!(r(3, 1), Relation::Child);
        assert_eq!(r(3, 4), Relation::Sibling);
        // 1 and 2 share only the root: not siblings.
        assert_eq!(r(1, 2), Relation::Unrelated);
        assert_eq!(r(1, 5), Relation::Ancestor { hops: 2 });
        assert_eq!(r(5, 0), Relation::Descendant { hops: 3 });
        // 6 has two parents: sibling of 5 through 3; 2 is its parent.
        assert_eq!(r(6, 5), Relation::Sibling);
        assert_eq!(r(2, 6), Relation::Parent);
        // Shortest path to the root is 2 hops (via 2), not 3 (via 3, 1).
        assert_eq!(r(0, 6), Relation::Ancestor { hops: 2 });
        assert_eq!(r(4, 2), Relation::Unrelated);
        for a in 0..7 {
            for b in 0..7 {
                assert_eq!(r(a, b).inverse(), r(b, a), "{a} {b}");
            }
        }
    }

    #[test]
    fn cycles_are_found_and_named() {
        let e = |c: u32, p: u32| (ClassId(c), ClassId(p));
        assert!(find_cycles(3, &[e(1, 0), e(2, 1), e(2, 2)]).is_empty());
        let cycles = find_cycles(4, &[e(1, 0), e(2, 1), e(0, 2), e(3, 0)]);
        assert_eq!(cycles, vec![vec![ClassId(0), ClassId(1), ClassId(2)]]);
    }

    #[test]
    fn depth_is_the_longest_chain() {
        let t = table();
        assert_eq!(t.depth(ClassId(0)), 0);
        assert_eq!(t.depth(ClassId(6)), 3);
        assert!(t.is_root(ClassId(0)) && !t.is_root(ClassId(1)));
    }
}
