//! Fuzz harness for ontology loading (`fuzz/fuzz_targets/ontology_load.rs`,
//! and the corpus replay in `tests/fuzz_corpus.rs`).
//!
//! Input: one selector byte (the RDF format, `byte % 4`: Turtle, RDF/XML,
//! N-Triples, JSON-LD), then the document. The oracle, beyond "no panic, no
//! hang": a refused document yields a displayable error; an accepted one
//! yields an index whose relations are consistent — every class is `Same`
//! to itself, `relate(b, a)` is the inverse of `relate(a, b)`, hop counts
//! are at least 1 and at most the depth — and every label of a class
//! resolves to a set that contains it. And the index computed from the
//! quads (what loading runs) is the index the SPARQL queries give on a store
//! holding them (what a restart runs), or both refuse alike. And a
//! document parsed in pieces (`split`, forced here whatever its size, on 2
//! and 3 threads) gives the quads of its whole parse, canonically equal
//! (its anonymous blank nodes are fresh in each parse), whenever it is
//! parsed in pieces at all.

use oxigraph::io::{JsonLdProfileSet, RdfFormat};
use oxigraph::model::NamedNode;

use super::{Ontology, normalize};
use semmap_core::semantics::{ClassId, ClassRelations, Relation};

/// Classes checked pairwise (the rest only against themselves), so one
/// input stays fast.
const PAIRWISE: usize = 48;

/// The index by the SPARQL queries on a scratch store holding `quads`
/// (an error as its message: `OntologyError` has no equality).
fn by_sparql(quads: &[oxigraph::model::Quad], graph: &NamedNode) -> Result<Ontology, String> {
    let store = oxigraph::store::Store::new().map_err(|e| e.to_string())?;
    store.extend(quads.iter().cloned()).map_err(|e| e.to_string())?;
    Ontology::from_store(&store, graph.clone()).map_err(|e| e.to_string())
}

/// Load `data` as described in the module docs and check the oracle;
/// panics on a violation.
pub fn ontology_load(data: &[u8]) {
    let Some((&selector, document)) = data.split_first() else { return };
    let format = match selector % 4 {
        0 => RdfFormat::Turtle,
        1 => RdfFormat::RdfXml,
        2 => RdfFormat::NTriples,
        _ => RdfFormat::JsonLd { profile: JsonLdProfileSet::empty() },
    };
    let graph = NamedNode::new_unchecked("urn:semmap:fuzz:ontology");
    in_pieces_as_whole(document, format, &graph);
    let ontology = match Ontology::prepare(document, format, graph.clone()) {
        Ok((ontology, quads)) => {
            assert_eq!(Ok(&ontology), by_sparql(&quads, &graph).as_ref(), "the index from quads is not SPARQL's");
            ontology
        }
        Err(e) => {
            assert!(!e.to_string().is_empty(), "an empty error message");
            // A document that parses but is refused is refused by the
            // SPARQL path too, for the same reason.
            if let Ok(quads) = super::parse(document, format, &graph) {
                let e2 = by_sparql(&quads, &graph).expect_err("refused from quads, accepted by SPARQL");
                assert_eq!(e.to_string(), e2, "refused for different reasons");
            }
            return;
        }
    };
    let n = ontology.classes().len();
    assert!(n > 0, "an accepted ontology has classes");
    let relations = ontology.relations();
    assert_eq!(relations.class_count(), n);
    let max_depth = ontology.max_depth();
    for a in 0..n {
        let a = ClassId(a as u32);
        assert_eq!(relations.relate(a, a), Relation::Same, "class {a:?} is not Same to itself");
        assert!(relations.depth(a) <= max_depth);
    }
    for a in 0..n.min(PAIRWISE) {
        for b in 0..n.min(PAIRWISE) {
            let (a, b) = (ClassId(a as u32), ClassId(b as u32));
            let r = relations.relate(a, b);
            assert_eq!(relations.relate(b, a), r.inverse(), "relate({a:?}, {b:?}) = {r:?} has no matching inverse");
            if let Relation::Ancestor { hops } | Relation::Descendant { hops } = r {
                assert!((1..=max_depth.max(1)).contains(&hops), "{r:?} with depth {max_depth}");
            }
        }
    }
    for (i, class) in ontology.classes().iter().enumerate().take(PAIRWISE) {
        for (text, lang) in class.labels.iter().chain(&class.synonyms) {
            // A label that is some class's IRI names that class (documented).
            if normalize(text).is_empty() || ontology.class_of_iri(text.trim()).is_some() {
                continue;
            }
            let lang = (!lang.is_empty()).then_some(lang.as_str());
            let found = ontology.resolve(text, lang).unwrap_or_else(|e| panic!("label {text:?} of class {i}: {e}"));
            assert!(found.contains(&ClassId(i as u32)), "label {text:?} resolves to {found:?}, not class {i}");
        }
    }
}

/// The oracle of `split`: parsed in pieces, `document` gives what its whole
/// parse gives (the same canonical form), or is not parsed in pieces.
fn in_pieces_as_whole(document: &[u8], format: RdfFormat, graph: &NamedNode) {
    for threads in [2, 3] {
        let Some(pieces) = super::split::parse_in_pieces(document, format, graph, threads, 0) else { continue };
        let whole = super::parse_whole(document, format, graph).expect("parsed in pieces, refused whole");
        assert_eq!(
            super::canonical_hash(&pieces).ok(),
            super::canonical_hash(&whole).ok(),
            "parsed in {threads} pieces, not the whole parse's quads"
        );
        assert_eq!(pieces.len(), whole.len(), "parsed in {threads} pieces, not as many quads");
    }
}
