//! The nesting limit every RDF parse runs under (`semmap_ontology::parse`,
//! `Ontology::prepare` and their `_with_limit` forms): for each format that
//! nests, content at the limit parses, one level more is refused before
//! parsing with `TooDeep`, 100,000 levels are refused at once, and brackets
//! inside strings, IRIs and comments do not count. Also the evidence for
//! which oxigraph parsers recurse: oxttl and oxrdfxml parse deep content on
//! a small stack; oxjsonld does not, so semmap parses JSON-LD on a thread of
//! its own.

use std::time::{Duration, Instant};

use oxigraph::io::{JsonLdProfileSet, RdfFormat, RdfParser};
use oxigraph::model::NamedNode;
use semmap_ontology::{
    DEFAULT_RDF_MAX_DEPTH, Ontology, OntologyError, check_depth, nesting_depth, parse, parse_with_limit,
};

const LIMIT: usize = DEFAULT_RDF_MAX_DEPTH;
/// Far more than a refusal may take (the scan of 100,000 levels takes
/// milliseconds); only catches a parse that ran anyway.
const QUICK: Duration = Duration::from_secs(10);

fn graph() -> NamedNode {
    NamedNode::new_unchecked("urn:semmap:test:depth")
}

fn jsonld() -> RdfFormat {
    RdfFormat::JsonLd { profile: JsonLdProfileSet::empty() }
}

/// `n` nested JSON objects, each a property value of the one around it.
fn json_objects(n: usize) -> String {
    format!("{}{{\"http://x/p\": 1}}{}", "{\"http://x/p\": ".repeat(n - 1), "}".repeat(n - 1))
}

/// One node object whose property value is `n - 1` nested arrays.
fn json_arrays(n: usize) -> String {
    format!("{{\"@id\": \"http://x/s\", \"http://x/p\": {}1{}}}", "[".repeat(n - 1), "]".repeat(n - 1))
}

/// `n` nested blank-node property lists.
fn turtle_lists(n: usize) -> String {
    format!("<http://x/s> <http://x/p> {}1{} .", "[ <http://x/p> ".repeat(n), " ]".repeat(n))
}

/// `n` nested collections.
fn turtle_collections(n: usize) -> String {
    format!("<http://x/s> <http://x/p> {}1{} .", "( ".repeat(n), " )".repeat(n))
}

/// RDF/XML whose elements nest `n` deep (n ≥ 3): rdf:RDF, then node and
/// property elements in turn; the innermost is a property with a literal
/// (odd `n`) or an empty node element (even `n`).
fn rdf_xml(n: usize) -> String {
    let mut open =
        String::from("<rdf:RDF xmlns:rdf=\"http://www.w3.org/1999/02/22-rdf-syntax-ns#\" xmlns:x=\"http://x/\">");
    let mut close = String::from("</rdf:RDF>");
    for level in 2..n {
        let name = if level % 2 == 0 { "rdf:Description" } else { "x:p" };
        open.push_str(&format!("<{name}>"));
        close.insert_str(0, &format!("</{name}>"));
    }
    let innermost = if n.is_multiple_of(2) { "<rdf:Description/>" } else { "<x:p>1</x:p>" };
    format!("{open}{innermost}{close}")
}

/// Content nested `n` levels deep.
type Generator = fn(usize) -> String;

/// Every nesting kind: a name, its format, and its generator.
fn kinds() -> Vec<(&'static str, RdfFormat, Generator)> {
    vec![
        ("JSON-LD objects", jsonld(), json_objects),
        ("JSON-LD arrays", jsonld(), json_arrays),
        ("Turtle [ ]", RdfFormat::Turtle, turtle_lists),
        ("Turtle ( )", RdfFormat::Turtle, turtle_collections),
        ("RDF/XML elements", RdfFormat::RdfXml, rdf_xml),
    ]
}

#[test]
fn generators_nest_as_many_levels_as_asked() {
    for (name, format, doc) in kinds() {
        for n in [3, 4, LIMIT, LIMIT + 1] {
            assert_eq!(nesting_depth(doc(n).as_bytes(), format).unwrap(), n, "{name} at {n}");
        }
    }
}

#[test]
fn content_at_the_limit_parses() {
    for (name, format, doc) in kinds() {
        let quads = parse(doc(LIMIT).as_bytes(), format, &graph()).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(!quads.is_empty(), "{name}");
    }
}

#[test]
fn content_at_the_limit_fails_prepare_only_as_an_ordinary_ontology() {
    for (name, format, doc) in kinds() {
        // No classes in these documents: a validation error, not TooDeep.
        match Ontology::prepare(doc(LIMIT).as_bytes(), format, graph()) {
            Err(OntologyError::NoClasses) => {}
            other => panic!("{name}: {:?}", other.map(|(o, _)| o.classes().len())),
        }
    }
}

#[test]
fn one_level_above_the_limit_is_refused() {
    for (name, format, doc) in kinds() {
        let e = parse(doc(LIMIT + 1).as_bytes(), format, &graph()).unwrap_err();
        assert!(matches!(e, OntologyError::TooDeep { depth, limit: LIMIT, .. } if depth == LIMIT + 1), "{name}: {e}");
        assert!(e.to_string().contains(&format!("the limit is {LIMIT} (rdf_max_depth)")), "{name}: {e}");
        let e = Ontology::prepare(doc(LIMIT + 1).as_bytes(), format, graph()).unwrap_err();
        assert!(matches!(e, OntologyError::TooDeep { .. }), "{name}: {e}");
    }
}

#[test]
fn a_hundred_thousand_levels_are_refused_quickly() {
    for (name, format, doc) in kinds() {
        let doc = doc(100_000);
        let start = Instant::now();
        let e = parse(doc.as_bytes(), format, &graph()).unwrap_err();
        assert!(matches!(e, OntologyError::TooDeep { depth: 100_000, .. }), "{name}: {e}");
        assert!(start.elapsed() < QUICK, "{name}: {:?}", start.elapsed());
    }
    // Only opening brackets, never closed: refused just the same.
    for format in [jsonld(), RdfFormat::Turtle] {
        let e = parse("[".repeat(100_000).as_bytes(), format, &graph()).unwrap_err();
        assert!(matches!(e, OntologyError::TooDeep { depth: 100_000, .. }), "{e}");
    }
    let e = parse("<a>".repeat(100_000).as_bytes(), RdfFormat::RdfXml, &graph()).unwrap_err();
    assert!(matches!(e, OntologyError::TooDeep { depth: 100_000, .. }), "{e}");
}

#[test]
fn brackets_in_strings_iris_and_comments_do_not_count() {
    let brackets = "[[[[(((({{{{".repeat(1_000);
    let json = format!("{{\"@id\": \"http://x/s\", \"http://x/p\": \"{brackets} \\\" {brackets}\"}}");
    let turtle = format!(
        "<http://x/s> <http://x/p> \"{brackets}\" , '{brackets}' , \"\"\"{brackets}\n\" \"\" \"\"\" , '''{brackets}''' ;\n\
         # {brackets}\n<http://x/q> <http://x/{}> , [ <http://x/p> \"\\\"{brackets}\" ] .",
        // `(` may be in an IRI's path, `[` may not.
        "((".repeat(1_000)
    );
    let xml = format!(
        "<?xml version=\"1.0\"?><!-- {brackets} <a><a><a> --><rdf:RDF \
         xmlns:rdf=\"http://www.w3.org/1999/02/22-rdf-syntax-ns#\" xmlns:x=\"http://x/\">\
         <?pi <a><a><a> ?><rdf:Description rdf:about=\"http://x/s\" x:q=\"a/>b>c\">\
         <x:p><![CDATA[{}]]></x:p></rdf:Description></rdf:RDF>",
        "<a>".repeat(1_000)
    );
    for (name, format, doc, depth) in [
        ("JSON-LD", jsonld(), json, 1),
        ("Turtle", RdfFormat::Turtle, turtle, 1),
        ("RDF/XML", RdfFormat::RdfXml, xml, 3),
    ] {
        assert_eq!(nesting_depth(doc.as_bytes(), format).unwrap(), depth, "{name}");
        let quads = parse_with_limit(doc.as_bytes(), format, &graph(), depth).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(!quads.is_empty(), "{name}");
    }
}

#[test]
fn the_limit_is_configurable() {
    let ontology = "@prefix owl: <http://www.w3.org/2002/07/owl#> .\n\
        @prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n\
        <http://x/A> a owl:Class ; rdfs:subClassOf [ a owl:Restriction ; owl:onProperty <http://x/p> ;\n\
          owl:someValuesFrom [ a owl:Class ; owl:unionOf ( <http://x/B> <http://x/C> ) ] ] .\n";
    let (o, _) = Ontology::prepare_with_limit(ontology.as_bytes(), RdfFormat::Turtle, graph(), 3).unwrap();
    assert!(o.class_of_iri("http://x/A").is_some());
    let e = Ontology::prepare_with_limit(ontology.as_bytes(), RdfFormat::Turtle, graph(), 2).unwrap_err();
    assert!(matches!(e, OntologyError::TooDeep { depth: 3, limit: 2, .. }), "{e}");
    assert!(e.to_string().ends_with("; the limit is 2 (rdf_max_depth)"), "{e}");
    // Higher than the default: deeper content parses.
    assert!(parse(json_objects(200).as_bytes(), jsonld(), &graph()).is_err());
    assert_eq!(parse_with_limit(json_objects(200).as_bytes(), jsonld(), &graph(), 200).unwrap().len(), 200);
}

/// Nested objects around the bulk of a document make oxjsonld copy it once
/// per level (64 levels around 3.6 MB: 6.2 GB): refused before parsing,
/// within the depth limit.
#[test]
fn json_ld_nested_around_bulk_is_refused() {
    let bulk = vec!["{\"http://x/q\": 1}"; 60_000].join(",");
    let doc = format!("{}[{bulk}]{}", "{\"http://x/p\": ".repeat(LIMIT - 2), "}".repeat(LIMIT - 2));
    assert!(nesting_depth(doc.as_bytes(), jsonld()).unwrap() <= LIMIT);
    let start = Instant::now();
    let e = parse(doc.as_bytes(), jsonld(), &graph()).unwrap_err();
    assert!(matches!(e, OntologyError::Unsafe { .. }), "{e}");
    assert!(e.to_string().contains("top-level array or @graph"), "{e}");
    assert!(start.elapsed() < QUICK);
    // The usual forms of the same bulk pass: a top-level array, one root
    // object with @context and @graph, a named graph inside that.
    for doc in [
        format!("[{bulk}]"),
        format!("{{\"@context\": {{\"q\": \"http://x/q\"}}, \"@graph\": [{bulk}]}}"),
        format!("{{\"@context\": {{}}, \"@graph\": [{{\"@id\": \"http://x/g\", \"@graph\": [{bulk}]}}]}}"),
    ] {
        check_depth(doc.as_bytes(), jsonld(), LIMIT).unwrap();
    }
}

/// oxjsonld recurses about 2.2 KiB a level of nested objects: 600 levels
/// need over 1.3 MiB of stack. Called from a thread with 256 KiB, the parse
/// still succeeds because it runs on a thread of its own sized for the
/// limit. (Much deeper, thin nesting is refused for what it buffers: 1,000
/// levels would copy 7.5 MB.)
#[test]
fn json_ld_parses_on_a_stack_of_its_own() {
    let doc = json_objects(600);
    let quads = std::thread::Builder::new()
        .stack_size(256 << 10)
        .spawn(move || parse_with_limit(doc.as_bytes(), jsonld(), &graph(), 600).map(|q| q.len()))
        .unwrap()
        .join()
        .unwrap();
    assert_eq!(quads.unwrap(), 600);
    let e = parse_with_limit(json_objects(1_000).as_bytes(), jsonld(), &graph(), 1_000).unwrap_err();
    assert!(matches!(e, OntologyError::Unsafe { .. }), "{e}");
}

/// The evidence that oxttl and oxrdfxml do not recurse: straight through
/// oxigraph's parser, with no limit, deep content parses on a 256 KiB
/// stack (a recursion of even 100 bytes a level would need 10 MB for the
/// Turtle). RDF/XML is kept to 5,000 levels because oxrdfxml walks its
/// state stack for every IRI it resolves: quadratic time (100,000 levels:
/// 80 s), which the limit also bounds.
#[test]
fn oxttl_and_oxrdfxml_do_not_recurse() {
    let cases = [
        ("Turtle [ ]", RdfFormat::Turtle, turtle_lists(100_000), 100_001),
        ("Turtle ( )", RdfFormat::Turtle, turtle_collections(100_000), 200_001),
        ("RDF/XML", RdfFormat::RdfXml, rdf_xml(10_001), 5_000),
    ];
    for (name, format, doc, expected) in cases {
        let count = std::thread::Builder::new()
            .stack_size(256 << 10)
            .spawn(move || RdfParser::from_format(format).for_slice(doc.as_bytes()).collect::<Result<Vec<_>, _>>())
            .unwrap()
            .join()
            .unwrap_or_else(|_| panic!("{name}: the parser panicked"))
            .unwrap_or_else(|e| panic!("{name}: {e}"))
            .len();
        assert_eq!(count, expected, "{name}");
    }
}
