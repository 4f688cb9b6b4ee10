//! Ontologies on an oxigraph store: loading, validation, label resolution and
//! the relation index.
//!
//! This is the only part of the semantic core that touches oxigraph. Each
//! ontology lives in its own named graph; every question about classes is a
//! SPARQL query from [`sparql`] run on that graph. Loading runs those queries
//! once and keeps their answers as a [`RelationTable`] and a [`LabelIndex`],
//! so localization never queries the store. The one exception is the
//! closure (`ancestor.rq`): loading computes it by breadth-first search over
//! the direct-parent answers, because the property-path query costs about
//! the cube of the depth; the tests check the two agree for every pair.

mod error;
/// Fuzz harness (see `fuzz/`).
pub mod fuzz;
mod labels;
pub mod sparql;

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::Path;

use oxigraph::io::{JsonLdProfileSet, RdfFormat, RdfParser};
use oxigraph::model::{GraphNameRef, NamedNode, Quad, Term};
use oxigraph::store::Store;

pub use error::{OntologyError, OntologyWarning};
pub use labels::{LabelEntry, LabelIndex, LabelKind, normalize};

use crate::semantics::{ClassId, ClassRelations, Relation, RelationFacts, RelationTable, find_cycles};

/// Most (class, ancestor) pairs an ontology's index may hold: 8 bytes each,
/// so at most 80 MB. A tree of 10⁵ classes of depth 10 needs 10⁶; a single
/// chain of 4,473 classes exceeds the limit.
pub const MAX_ANCESTOR_PAIRS: usize = 10_000_000;

/// One class: an equivalence group of IRIs (the canonical, smallest, first).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ClassInfo {
    /// IRIs of the group, canonical first, the rest sorted.
    pub iris: Vec<String>,
    /// `(text, language)` of its `rdfs:label`s, sorted.
    pub labels: Vec<(String, String)>,
    /// `(text, language)` of its `skos:prefLabel`s and `skos:altLabel`s
    /// (synonyms), sorted.
    pub synonyms: Vec<(String, String)>,
}

/// A loaded, validated ontology: its classes, labels and relation index.
#[derive(Clone, Debug)]
pub struct Ontology {
    graph: NamedNode,
    iri: Option<String>,
    version: Option<String>,
    classes: Vec<ClassInfo>,
    by_iri: HashMap<String, ClassId>,
    labels: LabelIndex,
    relations: RelationTable,
    warnings: Vec<OntologyWarning>,
    triples: usize,
}

/// The RDF format for a format name (`turtle`, `rdfxml`, `ntriples`,
/// `jsonld`, or a media type) or a file name (by its extension; `.owl` is
/// RDF/XML).
pub fn format_from_name(name: &str) -> Result<RdfFormat, OntologyError> {
    let lower = name.to_ascii_lowercase();
    let ext = Path::new(&lower).extension().and_then(|e| e.to_str()).unwrap_or(&lower).to_string();
    let format = match ext.as_str() {
        "turtle" | "ttl" => Some(RdfFormat::Turtle),
        "rdfxml" | "rdf/xml" | "rdf" | "owl" | "xml" => Some(RdfFormat::RdfXml),
        "ntriples" | "n-triples" | "nt" => Some(RdfFormat::NTriples),
        "jsonld" | "json-ld" | "json" => Some(RdfFormat::JsonLd { profile: JsonLdProfileSet::empty() }),
        _ => RdfFormat::from_media_type(&lower),
    };
    format.ok_or(OntologyError::UnknownFormat { name: name.to_string() })
}

/// Parse `data` into quads of `graph`. Nothing is stored; a syntax error
/// names the line and column (1-based).
pub fn parse(data: &[u8], format: RdfFormat, graph: &NamedNode) -> Result<Vec<Quad>, OntologyError> {
    // XML entity declarations are how "billion laughs" expansion and external
    // entities get in; RDF/XML has no need of them, so refuse them outright.
    if matches!(format, RdfFormat::RdfXml) && data.windows(8).any(|w| w == b"<!ENTITY") {
        return Err(OntologyError::Unsafe {
            reason: "RDF/XML with <!ENTITY> declarations (entity expansion, external entities) is not accepted".into(),
        });
    }
    let parser = RdfParser::from_format(format).without_named_graphs().with_default_graph(graph.clone());
    let mut quads = Vec::new();
    for quad in parser.for_slice(data) {
        match quad {
            Ok(q) => quads.push(q),
            Err(e) => {
                let (line, column) = e.location().map(|r| (r.start.line + 1, r.start.column + 1)).unwrap_or((0, 0));
                return Err(OntologyError::Syntax {
                    format: format.name().to_string(),
                    line,
                    column,
                    message: e.to_string(),
                });
            }
        }
    }
    Ok(quads)
}

fn storage_err(e: impl std::fmt::Display) -> OntologyError {
    OntologyError::Storage(e.to_string())
}

fn iri_of(term: &Option<Term>) -> Option<&str> {
    match term {
        Some(Term::NamedNode(n)) => Some(n.as_str()),
        _ => None,
    }
}

/// The part of an IRI after `#`, else after the last `/`.
pub fn local_name(iri: &str) -> &str {
    iri.rsplit(['#', '/']).next().unwrap_or(iri)
}

impl Ontology {
    /// Parse, validate and store an ontology in `graph` of `store`, replacing
    /// what the graph held. Validation runs on a scratch in-memory store
    /// first, so a rejected ontology leaves `store` unchanged.
    pub fn load(store: &Store, graph: NamedNode, data: &[u8], format: RdfFormat) -> Result<Ontology, OntologyError> {
        let (ontology, quads) = Ontology::prepare(data, format, graph.clone())?;
        let mut tx = store.start_transaction().map_err(storage_err)?;
        tx.clear_graph(GraphNameRef::NamedNode(graph.as_ref())).map_err(storage_err)?;
        tx.extend(quads.iter());
        tx.commit().map_err(storage_err)?;
        Ok(ontology)
    }

    /// Parse and validate an ontology on a scratch in-memory store, without
    /// storing it anywhere: the index and the quads (in `graph`) to store.
    pub fn prepare(data: &[u8], format: RdfFormat, graph: NamedNode) -> Result<(Ontology, Vec<Quad>), OntologyError> {
        let quads = parse(data, format, &graph)?;
        let staging = Store::new().map_err(storage_err)?;
        let mut loader = staging.bulk_loader();
        loader.load_quads(quads.iter().cloned()).map_err(storage_err)?;
        loader.commit().map_err(storage_err)?;
        let ontology = Ontology::from_store(&staging, graph)?;
        Ok((ontology, quads))
    }

    /// [`Ontology::load`] from a file; the format comes from its name unless
    /// given.
    pub fn load_file(
        store: &Store,
        graph: NamedNode,
        path: &Path,
        format: Option<RdfFormat>,
    ) -> Result<Ontology, OntologyError> {
        let format = match format {
            Some(f) => f,
            None => format_from_name(&path.to_string_lossy())?,
        };
        let data =
            std::fs::read(path).map_err(|source| OntologyError::Io { path: path.display().to_string(), source })?;
        Ontology::load(store, graph, &data, format)
    }

    /// Build the index of an ontology already stored in `graph`.
    pub fn from_store(store: &Store, graph: NamedNode) -> Result<Ontology, OntologyError> {
        let iris = |text: &str| -> Result<Vec<(String, String)>, OntologyError> {
            Ok(sparql::select(store, &graph, text, &[], &["a", "b"])?
                .iter()
                .filter_map(|r| Some((iri_of(&r[0])?.to_string(), iri_of(&r[1])?.to_string())))
                .collect())
        };

        // Classes, merged into equivalence groups.
        let mut all: BTreeSet<String> = sparql::select(store, &graph, sparql::CLASSES, &[], &["class"])?
            .iter()
            .filter_map(|r| iri_of(&r[0]).map(str::to_string))
            .collect();
        if all.is_empty() {
            return Err(OntologyError::NoClasses);
        }
        let same = iris(sparql::SAME)?;
        for (a, b) in &same {
            all.insert(a.clone());
            all.insert(b.clone());
        }
        let names: Vec<String> = all.into_iter().collect();
        let pos: HashMap<&str, usize> = names.iter().enumerate().map(|(i, n)| (n.as_str(), i)).collect();
        let mut uf: Vec<usize> = (0..names.len()).collect();
        fn find(uf: &mut [usize], mut x: usize) -> usize {
            while uf[x] != x {
                uf[x] = uf[uf[x]];
                x = uf[x];
            }
            x
        }
        for (a, b) in &same {
            let (ra, rb) = (find(&mut uf, pos[a.as_str()]), find(&mut uf, pos[b.as_str()]));
            // The smaller index (the smaller IRI) stays the representative.
            uf[ra.max(rb)] = ra.min(rb);
        }
        let mut groups: BTreeMap<usize, Vec<String>> = BTreeMap::new();
        for (i, n) in names.iter().enumerate() {
            groups.entry(find(&mut uf, i)).or_default().push(n.clone());
        }
        let mut classes = Vec::with_capacity(groups.len());
        let mut by_iri = HashMap::with_capacity(names.len());
        for (id, (_, group)) in groups.into_iter().enumerate() {
            for iri in &group {
                by_iri.insert(iri.clone(), ClassId(id as u32));
            }
            classes.push(ClassInfo { iris: group, labels: Vec::new(), synonyms: Vec::new() });
        }
        let id_of = |iri: &str| by_iri.get(iri).copied();

        // Direct parents and the closure, on class ids.
        let to_ids = |pairs: Vec<(String, String)>| -> Vec<(ClassId, ClassId)> {
            // Queries give (a, b) = (parent/ancestor, child/descendant).
            let mut v: Vec<(ClassId, ClassId)> =
                pairs.iter().filter_map(|(a, b)| Some((id_of(b)?, id_of(a)?))).filter(|(c, p)| c != p).collect();
            v.sort_unstable();
            v.dedup();
            v
        };
        let parent_edges = to_ids(iris(sparql::PARENT)?);
        let cycles = find_cycles(classes.len(), &parent_edges);
        if let Some(cycle) = cycles.first() {
            return Err(OntologyError::Cycle {
                classes: cycle.iter().map(|c| classes[c.index()].iris[0].clone()).collect(),
            });
        }
        // The closure by breadth-first search over the parent edges, which is
        // what ancestor.rq defines; the property-path query itself costs about
        // the cube of the depth (2,000 levels: 28 s), the search O(pairs).
        let relations = RelationTable::from_parent_edges(classes.len(), &parent_edges, MAX_ANCESTOR_PAIRS)?;

        // Labels, plus each IRI's local name.
        let mut entries = Vec::new();
        for row in sparql::select(store, &graph, sparql::LABELS, &[], &["class", "property", "label"])? {
            let (Some(class), Some(prop), Some(Term::Literal(lit))) = (iri_of(&row[0]), iri_of(&row[1]), &row[2])
            else {
                continue;
            };
            let Some(class) = id_of(class) else { continue };
            let kind = match local_name(prop) {
                "label" => LabelKind::Label,
                "prefLabel" => LabelKind::PrefLabel,
                _ => LabelKind::AltLabel,
            };
            let lang = lit.language().unwrap_or("").to_ascii_lowercase();
            let pair = (lit.value().to_string(), lang.clone());
            if kind == LabelKind::Label {
                classes[class.index()].labels.push(pair);
            } else {
                classes[class.index()].synonyms.push(pair);
            }
            entries.push(LabelEntry { class, text: lit.value().to_string(), lang, kind });
        }
        for (id, c) in classes.iter_mut().enumerate() {
            c.labels.sort();
            c.synonyms.sort();
            c.synonyms.dedup();
            for iri in &c.iris {
                entries.push(LabelEntry {
                    class: ClassId(id as u32),
                    text: local_name(iri).to_string(),
                    lang: String::new(),
                    kind: LabelKind::LocalName,
                });
            }
        }
        let labels = LabelIndex::new(entries);
        let warnings = labels
            .ambiguous()
            .into_iter()
            .map(|(label, ids)| OntologyWarning::AmbiguousLabel {
                label,
                classes: ids.iter().map(|c| classes[c.index()].iris[0].clone()).collect(),
            })
            .collect();

        let header = sparql::select(store, &graph, sparql::HEADER, &[], &["ontology", "version"])?;
        let (iri, version) = match header.first() {
            Some(row) => (
                iri_of(&row[0]).map(str::to_string),
                match &row[1] {
                    Some(Term::Literal(l)) => Some(l.value().to_string()),
                    _ => None,
                },
            ),
            None => (None, None),
        };
        let triples = store.quads_for_pattern(None, None, None, Some(GraphNameRef::NamedNode(graph.as_ref()))).count();
        Ok(Ontology { graph, iri, version, classes, by_iri, labels, relations, warnings, triples })
    }

    /// The named graph holding it.
    pub fn graph(&self) -> &NamedNode {
        &self.graph
    }
    /// The `owl:Ontology` IRI, if declared.
    pub fn iri(&self) -> Option<&str> {
        self.iri.as_deref()
    }
    /// `owl:versionInfo`, if declared.
    pub fn version(&self) -> Option<&str> {
        self.version.as_deref()
    }
    /// Number of triples in its graph.
    pub fn triple_count(&self) -> usize {
        self.triples
    }
    /// All classes, indexed by [`ClassId`].
    pub fn classes(&self) -> &[ClassInfo] {
        &self.classes
    }
    /// Warnings found on load.
    pub fn warnings(&self) -> &[OntologyWarning] {
        &self.warnings
    }
    /// The relation index.
    pub fn relations(&self) -> &RelationTable {
        &self.relations
    }
    /// The label index.
    pub fn labels(&self) -> &LabelIndex {
        &self.labels
    }
    /// Canonical IRI of a class.
    pub fn class_iri(&self, class: ClassId) -> &str {
        &self.classes[class.index()].iris[0]
    }
    /// The class an IRI belongs to.
    pub fn class_of_iri(&self, iri: &str) -> Option<ClassId> {
        self.by_iri.get(iri).copied()
    }
    /// The longest chain from any class to a root.
    pub fn max_depth(&self) -> u32 {
        self.relations.max_depth()
    }

    /// A class's `rdfs:label` in `lang` (else English, else any, else its
    /// local name).
    pub fn display_label(&self, class: ClassId, lang: Option<&str>) -> &str {
        let c = &self.classes[class.index()];
        let pick = |l: &str| c.labels.iter().find(|(_, x)| x == l).map(|(t, _)| t.as_str());
        lang.and_then(pick)
            .or_else(|| pick("en"))
            .or_else(|| pick(""))
            .or_else(|| c.labels.first().map(|(t, _)| t.as_str()))
            .unwrap_or_else(|| local_name(&c.iris[0]))
    }

    /// Classes that a label (or a full IRI) names, best first; an unknown
    /// label is an error with the closest known labels.
    pub fn resolve(&self, label: &str, preferred_lang: Option<&str>) -> Result<Vec<ClassId>, OntologyError> {
        if normalize(label).is_empty() {
            return Err(OntologyError::EmptyLabel { label: label.to_string() });
        }
        if let Some(id) = self.class_of_iri(label.trim()) {
            return Ok(vec![id]);
        }
        let found = self.labels.lookup(label, preferred_lang);
        if found.is_empty() {
            return Err(OntologyError::UnknownLabel {
                label: label.to_string(),
                suggestions: self.labels.suggest(label, 3),
            });
        }
        Ok(found)
    }

    /// The best class for a label: the first of [`Ontology::resolve`].
    pub fn resolve_one(&self, label: &str, preferred_lang: Option<&str>) -> Result<ClassId, OntologyError> {
        Ok(self.resolve(label, preferred_lang)?[0])
    }
}

impl ClassRelations for Ontology {
    fn class_count(&self) -> usize {
        self.classes.len()
    }
    fn relate(&self, a: ClassId, b: ClassId) -> Relation {
        self.relations.relate(a, b)
    }
}

/// What `a` is to `b`, asked of the store pair by pair with the SPARQL
/// definitions (no index). Slow; the reference the index is tested against.
pub fn relation_by_sparql(store: &Store, graph: &NamedNode, a: &str, b: &str) -> Result<Relation, OntologyError> {
    let node = |iri: &str| NamedNode::new(iri).map(Term::NamedNode).map_err(|e| OntologyError::Query(e.to_string()));
    let (ta, tb) = (node(a)?, node(b)?);
    let ab = [("a", ta.clone()), ("b", tb.clone())];
    let ba = [("a", tb), ("b", ta)];
    let hops = |bind: &[(&str, Term)]| -> Result<Option<u32>, OntologyError> {
        if !sparql::ask(store, graph, sparql::ANCESTOR, bind)? {
            return Ok(None);
        }
        // The shortest chain is at most the number of classes long.
        for k in 1..=100_000u32 {
            if sparql::ask(store, graph, &sparql::ancestor_at_hops(k), bind)? {
                return Ok(Some(k));
            }
        }
        Ok(None)
    };
    let facts = RelationFacts {
        same: a == b || sparql::ask(store, graph, sparql::SAME, &ab)?,
        a_parent_of_b: sparql::ask(store, graph, sparql::PARENT, &ab)?,
        b_parent_of_a: sparql::ask(store, graph, sparql::PARENT, &ba)?,
        sibling: sparql::ask(store, graph, sparql::SIBLING, &ab)?,
        a_above_b_hops: hops(&ab)?,
        b_above_a_hops: hops(&ba)?,
    };
    Ok(facts.relation())
}
