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

use foldhash::{HashSet, HashSetExt};
use std::fmt::Write as _;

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

/// Write `term` in canonical N-Quads (RDFC-1.0 § 4.3 / N-Quads § 7): IRIs
/// as written, literals with only `"`, `\`, the control characters and
/// DEL escaped (the named ones by name, the others as `\uXXXX`), language
/// tags in lower case, `xsd:string` left implicit. `tests` compare the
/// result with `sophia_c14n::rdfc10::normalize`'s own serialisation.
fn write_nq<T: sophia_api::term::Term>(term: T, out: &mut String) {
    use sophia_api::term::TermKind;
    match term.kind() {
        TermKind::Iri => {
            out.push('<');
            out.push_str(term.iri().expect("an IRI").as_str());
            out.push('>');
        }
        TermKind::BlankNode => {
            out.push_str("_:");
            out.push_str(term.bnode_id().expect("a blank node").as_str());
        }
        TermKind::Literal => {
            out.push('"');
            for c in term.lexical_form().expect("a literal").chars() {
                match c {
                    '"' => out.push_str("\\\""),
                    '\\' => out.push_str("\\\\"),
                    '\n' => out.push_str("\\n"),
                    '\r' => out.push_str("\\r"),
                    '\t' => out.push_str("\\t"),
                    '\x08' => out.push_str("\\b"),
                    '\x0c' => out.push_str("\\f"),
                    '\x7f' => out.push_str("\\u007F"),
                    c if c <= '\x1f' => {
                        let _ = write!(out, "\\u{:04X}", c as u32);
                    }
                    c => out.push(c),
                }
            }
            out.push('"');
            if let Some(tag) = term.language_tag() {
                out.push('@');
                out.push_str(&tag.as_str().to_ascii_lowercase());
            } else if let Some(datatype) = term.datatype()
                && datatype.as_str() != XSD_STRING
            {
                out.push_str("^^<");
                out.push_str(datatype.as_str());
                out.push('>');
            }
        }
        // Neither comes out of parsing an ontology (RDF 1.1 has no triple
        // terms; documents have no variables), and relabelling refuses them.
        TermKind::Triple | TermKind::Variable => unreachable!("refused by sophia_c14n's relabelling"),
    }
}

/// One triple's canonical N-Quads line (default graph) appended to
/// `text`, its range to `lines`.
fn write_line<T: sophia_api::term::Term>(triple: &[T; 3], text: &mut String, lines: &mut Vec<(usize, usize)>) {
    let start = text.len();
    for term in triple {
        write_nq(term.borrow_term(), text);
        text.push(' ');
    }
    text.push_str(".\n");
    lines.push((start, text.len()));
}

const XSD_STRING: &str = "http://www.w3.org/2001/XMLSchema#string";

/// The SHA-256 (hex) of the RDFC-1.0 canonical N-Quads of the triples of
/// `quads`, graph names ignored. Blank nodes are relabelled canonically by
/// `sophia_c14n` (SHA-256, its default limits: a graph whose blank nodes
/// are too symmetric to label within them is refused as
/// [`OntologyError::Canonical`]; published ontologies are far from it).
/// The relabelled quads are then written as canonical N-Quads lines, sorted
/// in code point order (UTF-8 byte order is code point order) and hashed:
/// what `sophia_c14n::rdfc10::normalize` writes, but each line serialised
/// once, where its sort serialises both terms of every comparison (3.4 s
/// instead of 0.4 s for 400,000 triples).
pub fn canonical_hash(quads: &[Quad]) -> Result<String, OntologyError> {
    let mut text = String::with_capacity(quads.len() * 100);
    let mut lines: Vec<(usize, usize)> = Vec::with_capacity(quads.len());
    // Relabelling reads only the quads that mention a blank node (its hashes
    // are of those quads), so the others are written as they are, and only
    // these go through sophia, as a set: a repeated quad would change them.
    let mut with_blank_nodes: HashSet<([SimpleTerm<'_>; 3], Option<SimpleTerm<'_>>)> = HashSet::new();
    for q in quads {
        let triple = quad_triple(q);
        if q.subject.is_blank_node() || q.object.is_blank_node() {
            with_blank_nodes.insert((triple, None));
        } else {
            write_line(&triple, &mut text, &mut lines);
        }
    }
    let (relabelled, _) = sophia_c14n::rdfc10::relabel(&with_blank_nodes)
        .map_err(|e| OntologyError::Canonical { reason: e.to_string() })?;
    for (spo, _graph) in &relabelled {
        write_line(spo, &mut text, &mut lines);
    }
    let bytes = text.as_bytes();
    lines.sort_unstable_by(|a, b| bytes[a.0..a.1].cmp(&bytes[b.0..b.1]));
    // A dataset is a set: a triple stated twice is one line.
    lines.dedup_by(|a, b| bytes[a.0..a.1] == bytes[b.0..b.1]);
    let mut digest = Sha256::new();
    for &(start, end) in &lines {
        digest.update(&bytes[start..end]);
    }
    Ok(digest.finalize().iter().map(|b| format!("{b:02x}")).collect())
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

#[cfg(test)]
mod tests {
    use super::*;
    use oxigraph::io::RdfFormat;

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

    /// The hash as sophia's `normalize` writes the canonical form: the
    /// reference [`canonical_hash`] must equal.
    fn reference_hash(quads: &[Quad]) -> String {
        let dataset: std::collections::BTreeSet<_> = quads.iter().map(|q| (quad_triple(q), None)).collect();
        let mut digest = HashWriter(Sha256::new());
        sophia_c14n::rdfc10::normalize(&dataset, &mut digest).unwrap();
        digest.0.finalize().iter().map(|b| format!("{b:02x}")).collect()
    }

    fn quads_of(doc: &str, format: RdfFormat) -> Vec<Quad> {
        crate::parse(doc.as_bytes(), format, &oxigraph::model::NamedNode::new_unchecked("urn:g")).unwrap()
    }

    #[test]
    fn the_hash_is_what_sophias_normalize_writes() {
        // Literals with every escaped character, language tags in upper
        // case, datatypes, xsd:string written out, IRIs sorting as prefixes
        // of others, repeated triples, and blank nodes in chains and in
        // symmetric pairs, which relabelling must tell apart.
        let torture = r#"
            @prefix ex: <https://example.org/> .
            @prefix xsd: <http://www.w3.org/2001/XMLSchema#> .
            ex:a ex:p "quote \" backslash \\ nl \n cr \r tab \t bs \b ff \f del \u007F nul \u0000 us \u001F é ☃ 𝄞" .
            ex:a ex:p "x"@EN-GB , "x"@en , "x" , "x"^^xsd:string , "1"^^xsd:integer , "x y" , "x"^^ex:dt .
            ex:ab ex:p ex:a . ex:a ex:pp ex:ab . ex:a ex:p ex:a . ex:a ex:p ex:a .
            ex:c ex:q [ ex:r [ ex:s "deep" ] ] .
            _:u ex:t _:v . _:v ex:t _:u . _:w ex:t _:x . _:x ex:t _:w .
            ex:d ex:list ( ex:e "f" [ ex:g ex:h ] ) .
        "#;
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../ontologies");
        let mut documents = vec![(torture.to_string(), RdfFormat::Turtle)];
        for name in ["urban.ttl", "indoor.ttl", "semmap.ttl"] {
            documents.push((std::fs::read_to_string(root.join(name)).unwrap(), RdfFormat::Turtle));
        }
        for (doc, format) in &documents {
            let quads = quads_of(doc, *format);
            assert_eq!(canonical_hash(&quads).unwrap(), reference_hash(&quads));
        }
    }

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
