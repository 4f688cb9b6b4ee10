//! What an ontology's index is built from: the answers of its SPARQL
//! queries (`classes.rq`, `same.rq`, `parent.rq`, `labels.rq`,
//! `expressions.rq`, `header.rq`), got in one of two ways that must agree.
//!
//! - [`Facts::by_sparql`] runs the queries on a store. It is the definition,
//!   and what a restart reads a stored ontology with.
//! - [`Facts::from_quads`] computes the same answers in one pass over the
//!   parsed quads, without a store. Loading a document uses it: staging
//!   100,000 classes in a scratch store and querying it cost 2.7 s of the
//!   4.9 s a load took, the pass costs a small part of the parse.
//!
//! Both give the answers in a canonical order, and the index built from
//! either is the same value: `tests/ontology.rs` checks it on every shipped
//! ontology, and the ontology fuzz target on every input it tries.
//!
//! How the pass computes each query (≡ is `owl:equivalentClass` read both
//! ways, ⊑ is `rdfs:subClassOf`, C(x) the connected component of node x in
//! the graph of ≡ edges over every node — blank ones and owl:Thing
//! included, as the property paths walk through them):
//! - classes: IRIs typed `owl:Class` or `rdfs:Class`, or at either end of a
//!   ⊑ or ≡ triple, minus [`NOT_CLASSES`](super::NOT_CLASSES);
//! - same: two distinct classes with C(a) = C(b), given as each class
//!   paired with the first class of its component (the union-find that
//!   reads them merges exactly the same groups);
//! - parent: `?b ≡* x ⊑ y ≡* ?a` with C(a) ≠ C(b), i.e. for every triple
//!   x ⊑ y with C(x) ≠ C(y), every class of C(x) under every class of
//!   C(y); one pair per triple stands for them all, because the index maps
//!   each IRI to its component's group before it uses an edge;
//! - labels, expressions and the header as their queries read.

use std::collections::{BTreeMap, BTreeSet};

use foldhash::{HashMap, HashMapExt, HashSet, HashSetExt};

use oxigraph::model::{NamedNode, Quad, Term, TermRef};
use oxigraph::store::Store;

use super::{LabelKind, NOT_CLASSES, OntologyError, iri_of, sparql};

const RDF_TYPE: &str = "http://www.w3.org/1999/02/22-rdf-syntax-ns#type";
const RDFS_SUBCLASS_OF: &str = "http://www.w3.org/2000/01/rdf-schema#subClassOf";
const RDFS_LABEL: &str = "http://www.w3.org/2000/01/rdf-schema#label";
const RDFS_CLASS: &str = "http://www.w3.org/2000/01/rdf-schema#Class";
const OWL: &str = "http://www.w3.org/2002/07/owl#";
const SKOS_PREF_LABEL: &str = "http://www.w3.org/2004/02/skos/core#prefLabel";
const SKOS_ALT_LABEL: &str = "http://www.w3.org/2004/02/skos/core#altLabel";

/// One label row of `labels.rq`: the class IRI, which property, the text
/// and its language tag as written.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) struct LabelRow<S> {
    pub class: S,
    pub kind: LabelKind,
    pub text: S,
    pub lang: S,
}

/// The queries' answers (from SPARQL sorted and without duplicates; from
/// quads, only `names` is: see [`Facts::from_quads`]); `S` is
/// `String` from a store, `&str` borrowed from parsed quads.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub(crate) struct Facts<S> {
    /// `classes.rq` and the ends of `same.rq`.
    pub names: Vec<S>,
    /// Pairs of equivalent classes whose union gives `same.rq`'s groups.
    pub same: Vec<(S, S)>,
    /// `(parent, child)` pairs whose groups give `parent.rq`'s edges.
    pub parents: Vec<(S, S)>,
    /// `labels.rq`.
    pub labels: Vec<LabelRow<S>>,
    /// `expressions.rq`: `(kind, count)`, by kind.
    pub expressions: Vec<(String, usize)>,
    /// `header.rq`: the smallest `owl:Ontology` IRI and its smallest
    /// `owl:versionInfo`.
    pub header: (Option<String>, Option<String>),
    /// Distinct triples of the graph.
    pub triples: usize,
}

fn kind_of_property(property: &str) -> Option<LabelKind> {
    match property {
        RDFS_LABEL => Some(LabelKind::Label),
        SKOS_PREF_LABEL => Some(LabelKind::PrefLabel),
        SKOS_ALT_LABEL => Some(LabelKind::AltLabel),
        _ => None,
    }
}

fn is_class_iri(term: TermRef<'_>) -> Option<&str> {
    match term {
        TermRef::NamedNode(n) if !NOT_CLASSES.contains(&n.as_str()) => Some(n.as_str()),
        _ => None,
    }
}

/// Union-find over dense node ids, the smaller id staying the root.
fn root(uf: &mut [usize], mut x: usize) -> usize {
    while uf[x] != x {
        uf[x] = uf[uf[x]];
        x = uf[x];
    }
    x
}

/// `t`'s dense id, given on first sight.
fn node_id<'a>(node_of: &mut HashMap<TermRef<'a>, usize>, uf: &mut Vec<usize>, t: TermRef<'a>) -> usize {
    *node_of.entry(t).or_insert_with(|| {
        uf.push(uf.len());
        uf.len() - 1
    })
}

impl Facts<String> {
    /// The answers of the queries run on `graph` of `store`.
    pub(crate) fn by_sparql(store: &Store, graph: &NamedNode) -> Result<Facts<String>, OntologyError> {
        let pairs = |text: &str| -> Result<Vec<(String, String)>, OntologyError> {
            let mut rows: Vec<(String, String)> = sparql::select(store, graph, text, &[], &["a", "b"])?
                .iter()
                .filter_map(|r| Some((iri_of(&r[0])?.to_string(), iri_of(&r[1])?.to_string())))
                .collect();
            rows.sort_unstable();
            rows.dedup();
            Ok(rows)
        };
        let mut names: BTreeSet<String> = sparql::select(store, graph, sparql::CLASSES, &[], &["class"])?
            .iter()
            .filter_map(|r| iri_of(&r[0]).map(str::to_string))
            .collect();
        // same.rq already leaves out owl:Thing and the like; filtering here
        // too keeps them out of the class list whatever the query returns.
        let same: Vec<(String, String)> = pairs(sparql::SAME)?
            .into_iter()
            .filter(|(a, b)| !NOT_CLASSES.contains(&a.as_str()) && !NOT_CLASSES.contains(&b.as_str()))
            .collect();
        for (a, b) in &same {
            names.insert(a.clone());
            names.insert(b.clone());
        }
        let mut labels = Vec::new();
        for row in sparql::select(store, graph, sparql::LABELS, &[], &["class", "property", "label"])? {
            let (Some(class), Some(prop), Some(Term::Literal(lit))) = (iri_of(&row[0]), iri_of(&row[1]), &row[2])
            else {
                continue;
            };
            // labels.rq's VALUES names only these three properties.
            let Some(kind) = kind_of_property(prop) else { continue };
            labels.push(LabelRow {
                class: class.to_string(),
                kind,
                text: lit.value().to_string(),
                lang: lit.language().unwrap_or("").to_string(),
            });
        }
        labels.sort_unstable();
        labels.dedup();
        let mut expressions = Vec::new();
        for row in sparql::select(store, graph, sparql::EXPRESSIONS, &[], &["kind", "n"])? {
            if let (Some(Term::Literal(k)), Some(Term::Literal(n))) = (&row[0], &row[1]) {
                expressions.push((k.value().to_string(), n.value().parse::<usize>().unwrap_or(0)));
            }
        }
        expressions.sort_unstable();
        let header = match sparql::select(store, graph, sparql::HEADER, &[], &["ontology", "version"])?.first() {
            Some(row) => (
                iri_of(&row[0]).map(str::to_string),
                match &row[1] {
                    Some(Term::Literal(l)) => Some(l.value().to_string()),
                    _ => None,
                },
            ),
            None => (None, None),
        };
        let triples = store
            .quads_for_pattern(None, None, None, Some(oxigraph::model::GraphNameRef::NamedNode(graph.as_ref())))
            .count();
        Ok(Facts {
            names: names.into_iter().collect(),
            same,
            parents: pairs(sparql::PARENT)?,
            labels,
            expressions,
            header,
            triples,
        })
    }
}

impl<'q> Facts<&'q str> {
    /// The same answers computed from `quads` (all of one graph; repeated
    /// quads count once, as in a store), in one pass and a union-find.
    /// `names` is sorted, as the class ids depend on it; the pairs and label
    /// rows are left in document order, possibly repeated, which the index
    /// does not depend on.
    pub(crate) fn from_quads(quads: &'q [Quad]) -> Facts<&'q str> {
        let mut names: HashSet<&str> = HashSet::new();
        let mut equivalences: Vec<(TermRef<'_>, TermRef<'_>)> = Vec::new();
        let mut subclass: Vec<(TermRef<'_>, TermRef<'_>)> = Vec::new();
        let mut labels: Vec<LabelRow<&'q str>> = Vec::new();
        // Blank superclasses of named classes, and what each blank node is.
        let mut expression_nodes: HashSet<TermRef<'_>> = HashSet::new();
        let mut shape: HashMap<TermRef<'_>, u8> = HashMap::new();
        let mut ontologies: BTreeSet<&str> = BTreeSet::new();
        let mut versions: HashMap<&str, BTreeSet<&str>> = HashMap::new();
        let mut distinct: HashSet<&Quad> = HashSet::with_capacity(quads.len());
        for q in quads {
            if !distinct.insert(q) {
                continue;
            }
            let subject: TermRef<'_> = q.subject.as_ref().into();
            let object = q.object.as_ref();
            let p = q.predicate.as_str();
            if p == RDF_TYPE {
                if let TermRef::NamedNode(o) = object {
                    match o.as_str() {
                        RDFS_CLASS => names.extend(is_class_iri(subject)),
                        o if o.starts_with(OWL) => match &o[OWL.len()..] {
                            "Class" => names.extend(is_class_iri(subject)),
                            "Ontology" => {
                                if let TermRef::NamedNode(s) = subject {
                                    ontologies.insert(s.as_str());
                                }
                            }
                            // The priority of expressions.rq's COALESCE:
                            // a restriction first.
                            "Restriction" => *shape.entry(subject).or_insert(0) |= 1,
                            _ => {}
                        },
                        _ => {}
                    }
                }
            } else if p == RDFS_SUBCLASS_OF {
                names.extend(is_class_iri(subject));
                names.extend(is_class_iri(object));
                if matches!(subject, TermRef::NamedNode(_)) && matches!(object, TermRef::BlankNode(_)) {
                    expression_nodes.insert(object);
                }
                subclass.push((subject, object));
            } else if let Some(kind) = kind_of_property(p) {
                if let (TermRef::NamedNode(s), TermRef::Literal(l)) = (subject, object) {
                    labels.push(LabelRow {
                        class: s.as_str(),
                        kind,
                        text: l.value(),
                        lang: l.language().unwrap_or(""),
                    });
                }
            } else if let Some(local) = p.strip_prefix(OWL) {
                let bit = match local {
                    "equivalentClass" => {
                        names.extend(is_class_iri(subject));
                        names.extend(is_class_iri(object));
                        equivalences.push((subject, object));
                        continue;
                    }
                    "versionInfo" => {
                        if let (TermRef::NamedNode(s), TermRef::Literal(l)) = (subject, object) {
                            versions.entry(s.as_str()).or_default().insert(l.value());
                        }
                        continue;
                    }
                    "unionOf" => 2,
                    "intersectionOf" => 4,
                    "complementOf" => 8,
                    "oneOf" => 16,
                    _ => continue,
                };
                *shape.entry(subject).or_insert(0) |= bit;
            }
        }
        let triples = distinct.len();
        drop(distinct);

        // Dense ids for the nodes of ≡ triples, and the union-find on them.
        let mut node_of: HashMap<TermRef<'_>, usize> = HashMap::new();
        let mut uf: Vec<usize> = Vec::new();
        for &(a, b) in &equivalences {
            let (ia, ib) = (node_id(&mut node_of, &mut uf, a), node_id(&mut node_of, &mut uf, b));
            let (ra, rb) = (root(&mut uf, ia), root(&mut uf, ib));
            uf[ra.max(rb)] = ra.min(rb);
        }
        // Each component's classes; the first IRI (in sort order) stands for
        // the component.
        let mut members: BTreeMap<usize, Vec<&str>> = BTreeMap::new();
        for (&node, &i) in &node_of {
            if let Some(iri) = is_class_iri(node) {
                members.entry(root(&mut uf, i)).or_default().push(iri);
            }
        }
        let mut first_of: HashMap<usize, &str> = HashMap::with_capacity(members.len());
        let mut same = Vec::new();
        for (r, list) in &mut members {
            list.sort_unstable();
            first_of.insert(*r, list[0]);
            same.extend(list[1..].iter().map(|m| (list[0], *m)));
        }
        same.sort_unstable();
        // A node outside every ≡ triple is its own component.
        let component = |t: TermRef<'_>, uf: &mut [usize]| node_of.get(&t).map(|&i| root(uf, i));
        let stand_for = |t: TermRef<'q>, c: Option<usize>| -> Option<&'q str> {
            match c {
                Some(c) => first_of.get(&c).copied(),
                None => is_class_iri(t),
            }
        };
        let mut parents = Vec::new();
        for &(x, y) in &subclass {
            let (cx, cy) = (component(x, &mut uf), component(y, &mut uf));
            let same_component = match (cx, cy) {
                (Some(a), Some(b)) => a == b,
                (None, None) => x == y,
                _ => false,
            };
            if same_component {
                continue;
            }
            if let (Some(child), Some(parent)) = (stand_for(x, cx), stand_for(y, cy)) {
                parents.push((parent, child));
            }
        }
        // Not sorted: the index neither depends on the order of these nor
        // on repeats (it sorts and deduplicates what it makes of them).

        let mut kinds: BTreeMap<&str, usize> = BTreeMap::new();
        for x in &expression_nodes {
            let bits = shape.get(x).copied().unwrap_or(0);
            let kind = match bits.trailing_zeros() {
                0 => "owl:Restriction",
                1 => "owl:unionOf",
                2 => "owl:intersectionOf",
                3 => "owl:complementOf",
                4 => "owl:oneOf",
                _ => "other",
            };
            *kinds.entry(kind).or_default() += 1;
        }
        let header = match ontologies.first() {
            Some(o) => (Some(o.to_string()), versions.get(o).and_then(|v| v.first()).map(|v| v.to_string())),
            None => (None, None),
        };
        Facts {
            names: {
                let mut names: Vec<&str> = names.into_iter().collect();
                names.sort_unstable();
                names
            },
            same,
            parents,
            labels,
            expressions: kinds.into_iter().map(|(k, n)| (k.to_string(), n)).collect(),
            header,
            triples,
        }
    }
}
