//! An ontology's identity by content, not by bytes: the SHA-256 of its
//! RDFC-1.0 canonical N-Quads (W3C RDF Dataset Canonicalization, computed by
//! sophia's `sophia_c14n`). The same graph in Turtle or N-Triples, with its
//! prefixes, statements or blank-node labels in another order, has one
//! identity; any change of a triple gives another. Also graph isomorphism
//! (`sophia_isomorphism`), which the map export/import tests check.
//!
//! oxigraph's terms are viewed as sophia's [`SimpleTerm`]s borrowing their
//! strings, so nothing is copied; every triple is put in the default graph
//! (an ontology is one graph, whatever named graph holds it here).

use std::collections::BTreeSet;

use oxigraph::model::{NamedOrBlankNode, Quad, Term};
use sha2::{Digest, Sha256};
use sophia_api::MownStr;
use sophia_api::term::{BnodeId, IriRef, LanguageTag, SimpleTerm};

use crate::OntologyError;

/// sophia's view of one oxigraph IRI.
fn iri_term(iri: &str) -> SimpleTerm<'_> {
    SimpleTerm::Iri(IriRef::new_unchecked(MownStr::from(iri)))
}

fn subject_term(s: &NamedOrBlankNode) -> SimpleTerm<'_> {
    match s {
        NamedOrBlankNode::NamedNode(n) => iri_term(n.as_str()),
        NamedOrBlankNode::BlankNode(b) => SimpleTerm::BlankNode(BnodeId::new_unchecked(MownStr::from(b.as_str()))),
    }
}

/// sophia's view of one oxigraph term. Literals keep their language tag or
/// datatype.
fn term(t: &Term) -> SimpleTerm<'_> {
    match t {
        Term::NamedNode(n) => iri_term(n.as_str()),
        Term::BlankNode(b) => SimpleTerm::BlankNode(BnodeId::new_unchecked(MownStr::from(b.as_str()))),
        Term::Literal(l) => match l.language() {
            Some(lang) => SimpleTerm::LiteralLanguage(
                MownStr::from(l.value()),
                LanguageTag::new_unchecked(MownStr::from(lang)),
                None,
            ),
            None => SimpleTerm::LiteralDatatype(
                MownStr::from(l.value()),
                IriRef::new_unchecked(MownStr::from(l.datatype().as_str())),
            ),
        },
    }
}

/// sophia's view of one oxigraph quad's triple (its graph name dropped).
fn quad_triple(q: &Quad) -> [SimpleTerm<'_>; 3] {
    [subject_term(&q.subject), iri_term(q.predicate.as_str()), term(&q.object)]
}

/// The triples of `quads` as one set in the default graph: what RDFC-1.0
/// canonicalises (a set, so a triple stated twice counts once).
fn as_dataset(quads: &[Quad]) -> BTreeSet<([SimpleTerm<'_>; 3], Option<SimpleTerm<'_>>)> {
    quads.iter().map(|q| (quad_triple(q), None)).collect()
}

/// The SHA-256 (hex) of the RDFC-1.0 canonical N-Quads of the triples of
/// `quads`, graph names ignored. Blank nodes are relabelled canonically
/// (SHA-256, sophia's default limits: a graph whose blank nodes are too
/// symmetric to label within them is refused as
/// [`OntologyError::Canonical`]; published ontologies are far from it).
pub fn canonical_hash(quads: &[Quad]) -> Result<String, OntologyError> {
    let dataset = as_dataset(quads);
    let mut digest = HashWriter(Sha256::new());
    sophia_c14n::rdfc10::normalize(&dataset, &mut digest)
        .map_err(|e| OntologyError::Canonical { reason: e.to_string() })?;
    Ok(digest.0.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// A document's canonical hash, as [`canonical_hash`] of what
/// [`crate::parse`] reads from it: what a client compares with a loaded
/// version's `content_hash` (e.g. `semmap simulate --server`).
pub fn canonical_hash_of_document(data: &[u8], format: oxigraph::io::RdfFormat) -> Result<String, OntologyError> {
    let quads = crate::parse(data, format, &oxigraph::model::NamedNode::new_unchecked("urn:semmap:ontology:file"))?;
    canonical_hash(&quads)
}

/// Whether the triples of `a` and of `b` (graph names ignored) are the
/// same graph up to blank-node labels (RDF graph isomorphism, by
/// `sophia_isomorphism`).
pub fn isomorphic(a: &[Quad], b: &[Quad]) -> Result<bool, OntologyError> {
    let (ga, gb): (Vec<[SimpleTerm<'_>; 3]>, Vec<[SimpleTerm<'_>; 3]>) =
        (a.iter().map(quad_triple).collect(), b.iter().map(quad_triple).collect());
    sophia_isomorphism::isomorphic_graphs(&ga, &gb).map_err(|e| OntologyError::Canonical { reason: e.to_string() })
}

/// `io::Write` into a running SHA-256, so the canonical form is hashed as it
/// is written instead of being held in memory (8 MB for Brick).
struct HashWriter(Sha256);

impl std::io::Write for HashWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.update(buf);
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use oxigraph::io::RdfFormat;

    fn hash(doc: &str, format: RdfFormat) -> String {
        canonical_hash_of_document(doc.as_bytes(), format).unwrap()
    }

    #[test]
    fn one_graph_in_any_syntax_order_or_blank_node_labels_has_one_hash() {
        let turtle = "@prefix ex: <https://example.org/> .\n@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n\
                      ex:B rdfs:subClassOf ex:A ; rdfs:label \"b\"@en .\n\
                      ex:A rdfs:subClassOf [ a <http://www.w3.org/2002/07/owl#Restriction> ] .\n";
        let ntriples = "<https://example.org/A> <http://www.w3.org/2000/01/rdf-schema#subClassOf> _:r9 .\n\
                        _:r9 <http://www.w3.org/1999/02/22-rdf-syntax-ns#type> <http://www.w3.org/2002/07/owl#Restriction> .\n\
                        <https://example.org/B> <http://www.w3.org/2000/01/rdf-schema#label> \"b\"@en .\n\
                        <https://example.org/B> <http://www.w3.org/2000/01/rdf-schema#subClassOf> <https://example.org/A> .\n\
                        <https://example.org/B> <http://www.w3.org/2000/01/rdf-schema#subClassOf> <https://example.org/A> .\n";
        let h = hash(turtle, RdfFormat::Turtle);
        assert_eq!(h.len(), 64);
        assert_eq!(h, hash(ntriples, RdfFormat::NTriples));
        // One literal changed, or a language tag: another identity.
        assert_ne!(h, hash(&turtle.replace("\"b\"@en", "\"b\"@it"), RdfFormat::Turtle));
        assert_ne!(h, hash(&turtle.replace("\"b\"@en", "\"c\"@en"), RdfFormat::Turtle));
    }

    #[test]
    fn the_hash_is_of_the_rdfc10_canonical_nquads() {
        // RDFC-1.0 on a graph without blank nodes is its N-Quads lines, sorted
        // by code point, each ending in a newline: checked against that form
        // written out here, so the hash is the standard's and not only stable.
        let doc = "<https://example.org/b> <https://example.org/p> \"x\" .\n<https://example.org/a> <https://example.org/p> <https://example.org/b> .\n";
        let canonical = "<https://example.org/a> <https://example.org/p> <https://example.org/b> .\n<https://example.org/b> <https://example.org/p> \"x\" .\n";
        let expected: String = Sha256::digest(canonical.as_bytes()).iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(hash(doc, RdfFormat::NTriples), expected);
    }

    #[test]
    fn isomorphism_ignores_blank_node_labels_only() {
        let g = |d: &str| {
            crate::parse(d.as_bytes(), RdfFormat::NTriples, &oxigraph::model::NamedNode::new_unchecked("urn:g"))
                .unwrap()
        };
        let a = g("_:x <urn:p> _:y .\n_:y <urn:q> \"1\" .\n");
        let b = g("_:k <urn:p> _:m .\n_:m <urn:q> \"1\" .\n");
        let c = g("_:k <urn:p> _:m .\n_:k <urn:q> \"1\" .\n");
        assert!(isomorphic(&a, &b).unwrap());
        assert!(!isomorphic(&a, &c).unwrap());
    }
}
