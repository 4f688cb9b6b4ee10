//! Optional reasoning at load: the class structure an ontology entails, not
//! only the one it asserts, by a well-kept reasoner: `reasonable` (the W3C
//! OWL 2 RL rules, in Datalog).
//!
//! RDFS is the same reasoner over the document without its OWL statements
//! (no triple whose predicate or object is in the OWL namespace). Of the
//! OWL 2 RL rules, those that fire then are the RDFS vocabulary's:
//! scm-sco, scm-spo, prp-spo1, prp-dom, prp-rng, cax-sco are the RDFS rules
//! rdfs11, 5, 7, 2, 3, 9. The rest of RDFS (axiomatic triples, rdfs4, 6, 8,
//! 10, 12, 13) gives only RDF and RDFS terms, which are never kept (below).
//! sophia's `sophia_reasoner` cannot be used for it: its SPARQL engine
//! (sophia_sparql 0.10) does not compile beside oxigraph 0.5, which turns on
//! spargebra's sep-0002 and sep-0006 variants. Run side by side outside this
//! workspace on schema.org, Brick 1.5 and DBpedia, sophia_reasoner's RDFS and
//! this gave the same named `rdfs:subClassOf` pairs (2,929, 9,656 and 1,822).
//!
//! What is kept of the closure is the class structure only: `rdfs:subClassOf`
//! and `owl:equivalentClass` between two named classes, neither of them a
//! term of RDF, RDFS, OWL or XSD themselves (RDFS entails `rdf:Bag ⊑
//! rdfs:Container` and `C ⊑ rdfs:Resource` for every class; OWL 2 RL
//! `C ⊑ owl:Thing`: true, and useless to a walker), and not reflexive. These
//! triples are added to the ontology's graph (so SPARQL over it sees the
//! entailed hierarchy), and the relation index takes as direct parents the
//! transitive reduction of the result ([`crate::Ontology`] knows it was
//! reasoned): an entailed `Room ⊑ Location` next to `Room ⊑ Space ⊑
//! Location` adds no parent, an entailed `Basement ⊑ Storey` that no
//! asserted path gives does.

use std::collections::HashSet;

use oxigraph::model::{GraphName, NamedNode, NamedOrBlankNode, Quad, Term, Triple};

use crate::OntologyError;

/// `rdfs:subClassOf`.
const SUB_CLASS_OF: &str = "http://www.w3.org/2000/01/rdf-schema#subClassOf";
/// `owl:equivalentClass`.
const EQUIVALENT_CLASS: &str = "http://www.w3.org/2002/07/owl#equivalentClass";
/// OWL's namespace.
const OWL: &str = "http://www.w3.org/2002/07/owl#";
/// Vocabularies whose own classes are not classes of a domain.
const VOCABULARIES: [&str; 4] = [
    "http://www.w3.org/1999/02/22-rdf-syntax-ns#",
    "http://www.w3.org/2000/01/rdf-schema#",
    "http://www.w3.org/2002/07/owl#",
    "http://www.w3.org/2001/XMLSchema#",
];

/// Most triples a document may have for reasoning at load. OWL 2 RL's
/// closure can be quadratic in the classes (n equivalent classes entail n²
/// triples) and the reasoners hold it in memory; loading is for
/// administrators only, and this bounds what one request can make them do.
pub const MAX_REASONING_TRIPLES: usize = 1_000_000;

/// How much of the ontology's semantics loading materialises.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Reasoning {
    /// The asserted structure only (and `owl:equivalentClass`, subclass
    /// cycles as equivalences, as always).
    #[default]
    None,
    /// RDFS entailment: subclass transitivity, and subclass edges stated
    /// through sub-properties of `rdfs:subClassOf`.
    Rdfs,
    /// OWL 2 RL (`reasonable`): also what class expressions entail — e.g. a
    /// class equivalent to an intersection is a subclass of its members, two
    /// classes defined by restrictions on one property and related fillers
    /// are related.
    OwlRl,
}

impl Reasoning {
    /// Its name: `none`, `rdfs` or `owl-rl`.
    pub fn name(self) -> &'static str {
        match self {
            Reasoning::None => "none",
            Reasoning::Rdfs => "rdfs",
            Reasoning::OwlRl => "owl-rl",
        }
    }

    /// The level named `name` (as [`Reasoning::name`] writes it).
    pub fn from_name(name: &str) -> Option<Reasoning> {
        [Reasoning::None, Reasoning::Rdfs, Reasoning::OwlRl].into_iter().find(|r| r.name() == name)
    }
}

/// The class-structure triples that `quads` entail under `level` and do
/// not assert, in `graph`, for the named `classes` (what `classes.rq` finds):
/// see the module's documentation. Empty for [`Reasoning::None`].
/// Deterministic: sorted.
pub fn entailed_class_structure(
    quads: &[Quad],
    classes: &[String],
    level: Reasoning,
    graph: &NamedNode,
) -> Result<Vec<Quad>, OntologyError> {
    if level == Reasoning::None {
        return Ok(Vec::new());
    }
    if quads.len() + classes.len() > MAX_REASONING_TRIPLES {
        return Err(OntologyError::Reasoning {
            level: level.name(),
            reason: format!(
                "the document has {} triples and {} classes; reasoning at load takes at most {MAX_REASONING_TRIPLES} of both",
                quads.len(),
                classes.len()
            ),
        });
    }
    let pairs = match level {
        Reasoning::None => Vec::new(),
        Reasoning::Rdfs => closure(quads.iter().filter(|q| !is_owl_statement(q)), classes),
        Reasoning::OwlRl => closure(quads.iter(), classes),
    };
    let asserted: HashSet<(&str, &str, &str)> = quads
        .iter()
        .filter_map(|q| match (&q.subject, &q.object) {
            (NamedOrBlankNode::NamedNode(s), Term::NamedNode(o)) => {
                Some((s.as_str(), q.predicate.as_str(), o.as_str()))
            }
            _ => None,
        })
        .collect();
    let mut out: Vec<(String, &'static str, String)> = pairs
        .into_iter()
        .filter(|(s, p, o)| s != o && is_domain_class(s) && is_domain_class(o) && !asserted.contains(&(s, p, o)))
        .collect();
    out.sort();
    out.dedup();
    let into = GraphName::NamedNode(graph.clone());
    Ok(out
        .into_iter()
        .map(|(s, p, o)| {
            Quad::new(
                NamedNode::new_unchecked(s),
                NamedNode::new_unchecked(p),
                NamedNode::new_unchecked(o),
                into.clone(),
            )
        })
        .collect())
}

fn is_domain_class(iri: &str) -> bool {
    !VOCABULARIES.iter().any(|v| iri.starts_with(v))
}

/// A statement in OWL's vocabulary: its predicate or object is OWL's.
fn is_owl_statement(q: &Quad) -> bool {
    q.predicate.as_str().starts_with(OWL) || matches!(&q.object, Term::NamedNode(n) if n.as_str().starts_with(OWL))
}

/// The prefix of the prototype individuals' IRIs (never stored).
const PROTOTYPE: &str = "urn:semmap:prototype:";

/// The entailed class structure by `reasonable`: the subclass and
/// equivalence triples its rules derive between named classes, and the
/// subsumptions its instance rules give. `reasonable` has the instance
/// rules of class expressions (cls-int1/2, cls-uni, cls-svf, cls-hv, cax-eqc,
/// cax-sco) but not all the schema ones (scm-int, scm-uni), so subsumption is
/// asked of it the standard way: C ⊑ D iff a fresh individual of C is
/// entailed to be a D. Each named class gets a prototype individual
/// (`urn:semmap:prototype:n rdf:type C`); every named class a prototype is
/// then typed with is a superclass of its class. Its diagnostics
/// (inconsistencies, such as an individual of two disjoint classes) do not
/// stop a load: the class structure is still what the rules entail.
fn closure<'q>(quads: impl Iterator<Item = &'q Quad>, classes: &[String]) -> Vec<(String, &'static str, String)> {
    let rdf_type = oxigraph::model::vocab::rdf::TYPE.into_owned();
    let mut input: Vec<Triple> = quads.map(|q| Triple::from(q.clone())).collect();
    input.extend(classes.iter().enumerate().map(|(i, c)| {
        Triple::new(
            NamedNode::new_unchecked(format!("{PROTOTYPE}{i}")),
            rdf_type.clone(),
            NamedNode::new_unchecked(c.clone()),
        )
    }));
    let mut reasoner = reasonable::reasoner::Reasoner::new();
    reasoner.load_triples(input);
    reasoner.reason();
    reasoner
        .get_triples()
        .into_iter()
        .filter_map(|t| {
            let (NamedOrBlankNode::NamedNode(s), Term::NamedNode(o)) = (t.subject, t.object) else { return None };
            match t.predicate.as_str() {
                SUB_CLASS_OF => Some((s.into_string(), SUB_CLASS_OF, o.into_string())),
                EQUIVALENT_CLASS => Some((s.into_string(), EQUIVALENT_CLASS, o.into_string())),
                p if p == rdf_type.as_str() => {
                    let i: usize = s.as_str().strip_prefix(PROTOTYPE)?.parse().ok()?;
                    Some((classes.get(i)?.clone(), SUB_CLASS_OF, o.into_string()))
                }
                _ => None,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use oxigraph::io::RdfFormat;

    const DOC: &str = "@prefix ex: <https://example.org/> .\n@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n\
        @prefix owl: <http://www.w3.org/2002/07/owl#> .\n\
        ex:Room rdfs:subClassOf ex:Space . ex:Space rdfs:subClassOf ex:Location .\n\
        ex:narrower rdfs:subPropertyOf rdfs:subClassOf . ex:Kitchen ex:narrower ex:Room .\n\
        ex:Storey a owl:Class . ex:Basement owl:equivalentClass [ owl:intersectionOf ( ex:Storey ex:Underground ) ] .\n\
        ex:Level owl:unionOf ( ex:Storey ex:Attic ) .\n\
        ex:Cellar rdfs:subClassOf ex:Storey , ex:Underground .\n";

    fn entailed(level: Reasoning) -> Vec<(String, String, String)> {
        let g = NamedNode::new_unchecked("urn:g");
        let quads = crate::parse(DOC.as_bytes(), RdfFormat::Turtle, &g).unwrap();
        let local = |n: &str| crate::local_name(n).to_string();
        let classes: Vec<String> =
            ["Room", "Space", "Location", "Kitchen", "Storey", "Basement", "Underground", "Level", "Cellar"]
                .iter()
                .map(|c| format!("https://example.org/{c}"))
                .collect();
        entailed_class_structure(&quads, &classes, level, &g)
            .unwrap()
            .into_iter()
            .map(|q| {
                (
                    local(q.subject.to_string().trim_matches(['<', '>'])),
                    local(q.predicate.as_str()),
                    local(q.object.to_string().trim_matches(['<', '>'])),
                )
            })
            .collect()
    }

    fn has(v: &[(String, String, String)], s: &str, p: &str, o: &str) -> bool {
        v.iter().any(|t| (t.0.as_str(), t.1.as_str(), t.2.as_str()) == (s, p, o))
    }

    #[test]
    fn none_entails_nothing() {
        assert!(entailed(Reasoning::None).is_empty());
    }

    #[test]
    fn rdfs_gives_transitivity_and_sub_properties_of_subclass_but_no_vocabulary() {
        let e = entailed(Reasoning::Rdfs);
        assert!(has(&e, "Room", "subClassOf", "Location"), "{e:?}");
        assert!(has(&e, "Kitchen", "subClassOf", "Room"), "{e:?}");
        assert!(has(&e, "Kitchen", "subClassOf", "Location"), "{e:?}");
        // Asserted triples are not repeated; RDFS knows nothing of intersections.
        assert!(!has(&e, "Room", "subClassOf", "Space"));
        assert!(!has(&e, "Basement", "subClassOf", "Storey"));
        assert!(!has(&e, "Storey", "subClassOf", "Level"));
        assert!(e.iter().all(|t| t.0 != t.2 && t.2 != "Resource" && t.2 != "Container"), "{e:?}");
    }

    #[test]
    fn owl_rl_also_gives_what_class_expressions_entail() {
        let e = entailed(Reasoning::OwlRl);
        assert!(has(&e, "Basement", "subClassOf", "Storey"), "{e:?}");
        assert!(has(&e, "Basement", "subClassOf", "Underground"), "{e:?}");
        // A union is a superclass of its members (cls-uni); a class under
        // both members of an intersection is under the class defined by it.
        assert!(has(&e, "Storey", "subClassOf", "Level"), "{e:?}");
        assert!(has(&e, "Cellar", "subClassOf", "Basement"), "{e:?}");
        assert!(has(&e, "Room", "subClassOf", "Location"), "{e:?}");
        assert!(e.iter().all(|t| t.2 != "Thing" && t.0 != t.2), "{e:?}");
    }

    #[test]
    fn names_round_trip() {
        for r in [Reasoning::None, Reasoning::Rdfs, Reasoning::OwlRl] {
            assert_eq!(Reasoning::from_name(r.name()), Some(r));
        }
        assert_eq!(Reasoning::from_name("owl"), None);
    }
}
