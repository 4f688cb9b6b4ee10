//! Session graphs made on demand from the engine's state, and the dataset
//! a query runs on: the store's graphs (vocabulary, ontology versions)
//! beside the session graphs a caller named.
//!
//! Why on demand: a session lives in memory as the engine's `MapState`
//! and in the step log; its RDF graph is a view of that state. Writing the
//! view into the store on every step cost ≈ 1 ms of CPU per changed place
//! on RocksDB (and oxigraph's in-memory store never frees a removed quad,
//! so a rewritten belief would grow it without end). Made when a query or
//! an export asks for it, from the state under the session's lock, the
//! graph always has every step acknowledged before the read, and steps pay
//! nothing for it.

use std::collections::HashMap;
use std::hash::{Hash, Hasher};
use std::sync::Arc;

use oxigraph::io::RdfFormat;
use oxigraph::model::{GraphNameRef, NamedNode, NamedNodeRef, NamedOrBlankNodeRef, Term, TermRef, TripleRef};
use oxigraph::store::Store;
use rustc_hash::{FxHashMap, FxHashSet};
use semmap_core::mapping::MapState;
use semmap_ontology::Ontology;
use spareval::{InternalQuad, QueryableDataset};

use crate::StorageError;
use crate::rdf::{self, SessionMeta};

/// One session's graph (`urn:semmap:session:ID`), made from its state:
/// its distinct terms in a table, its triples as three term numbers,
/// indexed by subject, predicate and object.
///
/// Why not `oxrdf::Dataset`: it keeps six ordered indexes of interned
/// terms, which measured 518 µs and 34 KB of RSS per place; a vector of
/// owned triples with three hash indexes, 75 µs and 18 KB (the allocator's
/// work, most of it). A graph made for queries needs neither order nor a
/// copy of a term per triple.
#[derive(Clone, Debug)]
pub struct SessionGraph {
    iri: NamedNode,
    terms: Vec<Term>,
    /// A term's hash → its number (one copy of each term, in `terms`).
    ids: FxHashMap<u64, u32>,
    /// Terms whose hash another term has already (a collision: rare).
    collided: FxHashMap<Term, u32>,
    triples: Vec<[u32; 3]>,
    /// Term number → positions in `triples` of the triples with that
    /// subject (predicate, object).
    by: [FxHashMap<u32, Vec<u32>>; 3],
}

fn term_hash(t: TermRef<'_>) -> u64 {
    let mut h = rustc_hash::FxHasher::default();
    t.hash(&mut h);
    h.finish()
}

impl SessionGraph {
    /// The graph of a session: its node (metadata, step count, heading
    /// offset, current place, belief), its places and its transitions, in
    /// the vocabulary of `ontologies/semmap.ttl`.
    pub fn new(meta: &SessionMeta, state: &MapState, ontology: &Ontology) -> SessionGraph {
        let quads = crate::session_graph_quads(meta, state, ontology);
        let mut g = SessionGraph {
            iri: rdf::session_iri(&meta.id),
            terms: Vec::new(),
            ids: FxHashMap::default(),
            collided: FxHashMap::default(),
            triples: Vec::with_capacity(quads.len()),
            by: Default::default(),
        };
        // A graph is a set: a triple made twice is one.
        let mut seen = FxHashSet::default();
        for q in quads {
            let t = [g.intern(q.subject.into()), g.intern(q.predicate.into()), g.intern(q.object)];
            if seen.insert(t) {
                let at = g.triples.len() as u32;
                for (k, id) in t.iter().enumerate() {
                    g.by[k].entry(*id).or_default().push(at);
                }
                g.triples.push(t);
            }
        }
        g
    }

    fn intern(&mut self, term: Term) -> u32 {
        if let Some(id) = self.id_of(term.as_ref()) {
            return id;
        }
        let id = self.terms.len() as u32;
        match self.ids.entry(term_hash(term.as_ref())) {
            std::collections::hash_map::Entry::Vacant(e) => {
                e.insert(id);
            }
            std::collections::hash_map::Entry::Occupied(_) => {
                self.collided.insert(term.clone(), id);
            }
        }
        self.terms.push(term);
        id
    }

    /// A term's number, if the graph has it.
    fn id_of(&self, term: TermRef<'_>) -> Option<u32> {
        match self.ids.get(&term_hash(term)) {
            Some(&id) if self.terms[id as usize].as_ref() == term => Some(id),
            Some(_) => self.collided.get(&term.into_owned()).copied(),
            None => None,
        }
    }

    /// The triples matching a pattern (`None`: any), looked up by the most
    /// selective bound term, filtered by the others; a bound term the graph
    /// does not have matches nothing.
    fn matching(&self, s: Option<TermRef<'_>>, p: Option<TermRef<'_>>, o: Option<TermRef<'_>>) -> Vec<[u32; 3]> {
        let mut want = [None; 3];
        for (k, term) in [s, p, o].into_iter().enumerate() {
            if let Some(term) = term {
                match self.id_of(term) {
                    Some(id) => want[k] = Some(id),
                    None => return Vec::new(),
                }
            }
        }
        let keeps = |t: &[u32; 3]| (0..3).all(|k| want[k].is_none_or(|id| t[k] == id));
        // Subject first (the most selective in a map), then object, then
        // predicate.
        match [0, 2, 1].into_iter().find_map(|k| want[k].map(|id| (k, id))) {
            None => self.triples.clone(),
            Some((k, id)) => self.by[k]
                .get(&id)
                .map(|at| at.iter().map(|&i| self.triples[i as usize]).filter(keeps).collect())
                .unwrap_or_default(),
        }
    }

    fn triple(&self, t: [u32; 3]) -> TripleRef<'_> {
        let term = |i: u32| self.terms[i as usize].as_ref();
        let subject = match term(t[0]) {
            TermRef::NamedNode(n) => NamedOrBlankNodeRef::NamedNode(n),
            TermRef::BlankNode(b) => NamedOrBlankNodeRef::BlankNode(b),
            _ => unreachable!("a subject is interned from a subject"),
        };
        let predicate = match term(t[1]) {
            TermRef::NamedNode(n) => n,
            _ => unreachable!("a predicate is interned from a predicate"),
        };
        TripleRef::new(subject, predicate, term(t[2]))
    }

    /// The graph's name.
    pub fn iri(&self) -> &NamedNode {
        &self.iri
    }

    /// How many triples it has.
    pub fn len(&self) -> usize {
        self.triples.len()
    }

    /// Whether it has none (never: a session has its node).
    pub fn is_empty(&self) -> bool {
        self.triples.is_empty()
    }

    /// Its triples serialised (Turtle, JSON-LD, ...).
    pub fn serialize(&self, format: RdfFormat) -> Result<Vec<u8>, StorageError> {
        let mut out = oxigraph::io::RdfSerializer::from_format(format).for_writer(Vec::new());
        for t in &self.triples {
            out.serialize_triple(self.triple(*t))
                .map_err(|e| StorageError::Corrupt(format!("serialising a map: {e}")))?;
        }
        out.finish().map_err(|e| StorageError::Corrupt(format!("serialising a map: {e}")))
    }

    /// Every quad (in this graph), as N-Quads lines, sorted (tests).
    pub fn dump(&self) -> Vec<String> {
        let mut out: Vec<String> =
            self.triples.iter().map(|t| self.triple(*t).in_graph(self.iri.as_ref()).to_string()).collect();
        out.sort();
        out
    }
}

/// A term of a query over [`QueryDataset`]: borrowed from a session graph,
/// or owned (read from the store, or made by the query).
#[derive(Clone, Debug)]
pub enum QueryTerm<'a> {
    /// Made by the query or read from the store.
    Owned(Term),
    /// In a session graph.
    Borrowed(TermRef<'a>),
}

impl<'a> QueryTerm<'a> {
    fn as_ref(&self) -> TermRef<'_> {
        match self {
            QueryTerm::Owned(t) => t.as_ref(),
            QueryTerm::Borrowed(t) => *t,
        }
    }
}

impl PartialEq for QueryTerm<'_> {
    fn eq(&self, other: &Self) -> bool {
        self.as_ref() == other.as_ref()
    }
}

impl Eq for QueryTerm<'_> {}

impl Hash for QueryTerm<'_> {
    fn hash<H: Hasher>(&self, state: &mut H) {
        self.as_ref().hash(state)
    }
}

/// The dataset of one query: named graphs of the store (read through
/// oxigraph) and session graphs (in memory), each graph in one of them.
pub struct QueryDataset<'a> {
    store: &'a Store,
    stored: Vec<NamedNode>,
    sessions: HashMap<NamedNode, &'a SessionGraph>,
}

impl<'a> QueryDataset<'a> {
    /// The store's graphs `stored` and the session graphs `sessions`.
    pub fn new(store: &'a Store, stored: &[NamedNode], sessions: &'a [Arc<SessionGraph>]) -> QueryDataset<'a> {
        QueryDataset {
            store,
            stored: stored.to_vec(),
            sessions: sessions.iter().map(|s| (s.iri.clone(), &**s)).collect(),
        }
    }

    /// Every graph's name: the dataset a query may read.
    pub fn graph_names(&self) -> Vec<NamedNode> {
        let mut names = self.stored.clone();
        names.extend(self.sessions.keys().cloned());
        names
    }

    fn stored_quads(
        &self,
        s: Option<&QueryTerm<'a>>,
        p: Option<&QueryTerm<'a>>,
        o: Option<&QueryTerm<'a>>,
        g: &NamedNode,
    ) -> Box<dyn Iterator<Item = Result<InternalQuad<QueryTerm<'a>>, StorageError>> + 'a> {
        let Some(s) = subject(s) else { return Box::new(std::iter::empty()) };
        let Some(p) = predicate(p) else { return Box::new(std::iter::empty()) };
        let quads =
            self.store.quads_for_pattern(s, p, o.map(|o| o.as_ref()), Some(GraphNameRef::NamedNode(g.as_ref())));
        Box::new(quads.map(|q| {
            let q = q?;
            Ok(InternalQuad {
                subject: QueryTerm::Owned(q.subject.into()),
                predicate: QueryTerm::Owned(q.predicate.into()),
                object: QueryTerm::Owned(q.object),
                graph_name: Some(match q.graph_name {
                    oxigraph::model::GraphName::NamedNode(n) => QueryTerm::Owned(n.into()),
                    oxigraph::model::GraphName::BlankNode(b) => QueryTerm::Owned(b.into()),
                    oxigraph::model::GraphName::DefaultGraph => {
                        return Err(StorageError::Corrupt(
                            "a quad of a named graph came back in the default graph".into(),
                        ));
                    }
                }),
            })
        }))
    }

    fn session_quads(
        graph: &'a SessionGraph,
        s: Option<&QueryTerm<'a>>,
        p: Option<&QueryTerm<'a>>,
        o: Option<&QueryTerm<'a>>,
    ) -> Box<dyn Iterator<Item = Result<InternalQuad<QueryTerm<'a>>, StorageError>> + 'a> {
        let found = graph.matching(s.map(QueryTerm::as_ref), p.map(QueryTerm::as_ref), o.map(QueryTerm::as_ref));
        let name = QueryTerm::Borrowed(graph.iri.as_ref().into());
        Box::new(found.into_iter().map(move |t| {
            let t = graph.triple(t);
            Ok(InternalQuad {
                subject: QueryTerm::Borrowed(t.subject.into()),
                predicate: QueryTerm::Borrowed(t.predicate.into()),
                object: QueryTerm::Borrowed(t.object),
                graph_name: Some(name.clone()),
            })
        }))
    }
}

/// The subject a pattern term can match: `None` inside when unbound, and
/// `None` outside when no quad can match (a literal).
fn subject<'t>(t: Option<&'t QueryTerm<'_>>) -> Option<Option<NamedOrBlankNodeRef<'t>>> {
    match t.map(|t| t.as_ref()) {
        None => Some(None),
        Some(TermRef::NamedNode(n)) => Some(Some(n.into())),
        Some(TermRef::BlankNode(b)) => Some(Some(b.into())),
        Some(_) => None,
    }
}

/// The predicate a pattern term can match (as [`subject`]).
fn predicate<'t>(t: Option<&'t QueryTerm<'_>>) -> Option<Option<NamedNodeRef<'t>>> {
    match t.map(|t| t.as_ref()) {
        None => Some(None),
        Some(TermRef::NamedNode(n)) => Some(Some(n)),
        Some(_) => None,
    }
}

impl<'a> QueryableDataset<'a> for QueryDataset<'a> {
    type InternalTerm = QueryTerm<'a>;
    type Error = StorageError;

    fn internal_quads_for_pattern(
        &self,
        subject: Option<&QueryTerm<'a>>,
        predicate: Option<&QueryTerm<'a>>,
        object: Option<&QueryTerm<'a>>,
        graph_name: Option<Option<&QueryTerm<'a>>>,
    ) -> impl Iterator<Item = Result<InternalQuad<QueryTerm<'a>>, StorageError>> + use<'a> {
        let graphs: Vec<NamedNode> = match graph_name {
            // The query's dataset (set by `query::prepare`) names every
            // graph, so the evaluator asks graph by graph; the default
            // graph of the store itself is never part of it.
            Some(None) => Vec::new(),
            Some(Some(g)) => match g.as_ref() {
                TermRef::NamedNode(n) => vec![n.into_owned()],
                _ => Vec::new(),
            },
            None => self.graph_names(),
        };
        let mut iters: Vec<Box<dyn Iterator<Item = Result<InternalQuad<QueryTerm<'a>>, StorageError>> + 'a>> =
            Vec::new();
        for g in &graphs {
            if let Some(graph) = self.sessions.get(g) {
                iters.push(Self::session_quads(graph, subject, predicate, object));
            } else if self.stored.contains(g) {
                iters.push(self.stored_quads(subject, predicate, object, g));
            }
        }
        iters.into_iter().flatten()
    }

    fn internal_named_graphs(&self) -> impl Iterator<Item = Result<QueryTerm<'a>, StorageError>> + use<'a> {
        self.graph_names().into_iter().map(|g| Ok(QueryTerm::Owned(g.into())))
    }

    fn contains_internal_graph_name(&self, graph_name: &QueryTerm<'a>) -> Result<bool, StorageError> {
        Ok(match graph_name.as_ref() {
            TermRef::NamedNode(n) => {
                let n = n.into_owned();
                self.sessions.contains_key(&n) || self.stored.contains(&n)
            }
            _ => false,
        })
    }

    fn internalize_term(&self, term: Term) -> Result<QueryTerm<'a>, StorageError> {
        Ok(QueryTerm::Owned(term))
    }

    fn externalize_term(&self, term: QueryTerm<'a>) -> Result<Term, StorageError> {
        Ok(match term {
            QueryTerm::Owned(t) => t,
            QueryTerm::Borrowed(t) => t.into_owned(),
        })
    }
}
