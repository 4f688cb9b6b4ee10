//! The nesting limit every RDF parse runs under, checked by a linear
//! pre-scan of the bytes before any parser sees them.
//!
//! Why: oxjsonld (JSON-LD, non-streaming profile) buffers each object until
//! its end (its `@context` may come last) and then replays the buffer by
//! calling itself, once per level of objects: stack use grows with the
//! depth (about 2.2 KiB a level; 5,000 nested objects, 55 KB, overflow a
//! 2 MiB stack and abort the process), and every enclosing object holds its
//! own copy of what it encloses while the inner ones replay, about 26 bytes
//! of memory per byte copied. Nested thin, that is the square of the depth
//! (2,000 levels: 800 MB); nested around bulk, depth times size (64 objects
//! around 3.6 MB: 6.2 GB, 18 s). So JSON-LD gets two checks: the depth, and
//! [`jsonld_buffered_bytes`] against [`jsonld_buffer_budget`]. oxttl and
//! oxrdfxml keep their state on heap stacks (no recursion), but oxrdfxml
//! walks that stack for every IRI it resolves (quadratic time), and no real
//! ontology or exported map nests more than a few levels, so all formats
//! get the same depth limit.
//!
//! Each scanner mirrors the tokenizer of the parser that follows it, byte
//! for byte, in what can hide a bracket: strings, IRIs, comments, escapes.
//! Wherever the parser would stop with a syntax error, the scanner may
//! stop too (what follows is never parsed) or may over-count (a refusal of
//! content that would be refused anyway); it never under-counts a prefix
//! the parser accepts.

use oxigraph::io::RdfFormat;

use super::OntologyError;

/// The default nesting limit ([`super::parse`], [`super::Ontology::prepare`]).
///
/// Real content nests a few levels: the ontologies in `ontologies/` none
/// (`tests/data/small.ttl` 1, a restriction); oxigraph's JSON-LD export of a
/// map (ExportMap, read back by ImportMap) 4 (array, node object, value
/// array, value object), 6 with a named graph; its RDF/XML export 3;
/// hand-written OWL RDF/XML with restrictions and class expressions about
/// 10 elements. 64 leaves ample room for hand-written nesting while keeping
/// oxjsonld's recursion to about 140 KiB of stack and oxrdfxml's
/// stack walks short (see the module docs).
pub const DEFAULT_RDF_MAX_DEPTH: usize = 64;

/// The largest limit honoured: a larger one is lowered to this. The JSON-LD
/// parser thread's stack is sized for the limit ([`jsonld_stack_bytes`]:
/// 17 MiB at this one); nothing real comes near it.
pub const MAX_RDF_MAX_DEPTH: usize = 1_000;

/// The name of the setting the limit comes from, as error messages show it.
pub const RDF_MAX_DEPTH_SETTING: &str = "rdf_max_depth";

/// Stack the JSON-LD parser needs beyond its recursion: the parser itself,
/// its callers and what the standard library needs, with room to spare.
const JSONLD_STACK_BASE: usize = 1 << 20;

/// Stack per nesting level of oxjsonld's replay recursion: about 7 times the
/// 2.2 KiB measured per level of nested objects (optimised build; arrays
/// alone do not recurse), leaving room for sanitizer and debug builds.
const JSONLD_STACK_PER_LEVEL: usize = 16 << 10;

/// What any JSON-LD document may make oxjsonld copy, besides
/// [`JSONLD_BUFFER_PER_BYTE`] times its length ([`jsonld_buffer_budget`]).
const JSONLD_BUFFER_BASE: usize = 4 << 20;

/// Copies of its length a JSON-LD document may make oxjsonld hold at once:
/// the usual forms need one (a root object, e.g. `@context` + `@graph`,
/// holds everything) or two (a named graph inside it).
const JSONLD_BUFFER_PER_BYTE: usize = 2;

/// Stack for a thread that parses JSON-LD nested at most `limit` levels
/// (the limit lowered to [`MAX_RDF_MAX_DEPTH`]).
pub fn jsonld_stack_bytes(limit: usize) -> usize {
    JSONLD_STACK_BASE + limit.min(MAX_RDF_MAX_DEPTH) * JSONLD_STACK_PER_LEVEL
}

/// What nests in a format, as the error message names it; `None` for the
/// formats without nesting (N-Triples, N-Quads: one triple a line; RDF 1.2
/// triple terms would nest, but oxigraph is built without `rdf-12`).
pub fn nesting_kind(format: RdfFormat) -> Option<&'static str> {
    match format {
        RdfFormat::JsonLd { .. } => Some("JSON objects/arrays"),
        RdfFormat::Turtle | RdfFormat::TriG | RdfFormat::N3 => {
            Some("blank-node property lists [ ], collections ( ) and graphs { }")
        }
        RdfFormat::RdfXml => Some("XML elements"),
        _ => None,
    }
}

/// The deepest nesting of `data` read as `format` (0 for formats without
/// nesting), as the scanners described in the module docs count it; an
/// error ([`OntologyError::Unsafe`]) only for N3 whose `<=` or `<-` cannot
/// be told from an IRI without resolving it against the document's base.
pub fn nesting_depth(data: &[u8], format: RdfFormat) -> Result<usize, OntologyError> {
    Ok(match format {
        RdfFormat::JsonLd { .. } => json_depth(data),
        RdfFormat::Turtle | RdfFormat::TriG => turtle_depth(data, false)?,
        RdfFormat::N3 => turtle_depth(data, true)?,
        RdfFormat::RdfXml => xml_depth(data),
        _ => 0,
    })
}

/// Refuse `data` with [`OntologyError::TooDeep`] if it nests deeper than
/// `limit` (lowered to [`MAX_RDF_MAX_DEPTH`]), and JSON-LD with
/// [`OntologyError::Unsafe`] if [`jsonld_buffered_bytes`] exceeds
/// [`jsonld_buffer_budget`]. Linear in the length; the JSON-LD check
/// allocates a stack of at most `limit` entries: cheap enough to run before
/// every parse.
pub fn check_depth(data: &[u8], format: RdfFormat, limit: usize) -> Result<(), OntologyError> {
    let limit = limit.min(MAX_RDF_MAX_DEPTH);
    let depth = nesting_depth(data, format)?;
    let Some(nesting) = nesting_kind(format) else { return Ok(()) };
    if depth > limit {
        return Err(OntologyError::TooDeep { format: format.name().to_string(), nesting, depth, limit });
    }
    if matches!(format, RdfFormat::JsonLd { .. }) {
        let (buffered, budget) = (jsonld_buffered_bytes(data), jsonld_buffer_budget(data.len()));
        if buffered > budget {
            return Err(OntologyError::Unsafe {
                reason: format!(
                    "JSON-LD objects nested around the bulk of the document: the parser would copy {buffered} \
                     bytes of it at once (each object holds a copy of what it encloses), at most {budget} \
                     allowed for {} bytes; put the nodes in a top-level array or @graph",
                    data.len()
                ),
            });
        }
    }
    Ok(())
}

/// The most bytes of a JSON document that oxjsonld holds in its buffers at
/// once, estimated: over every chain of nested objects, the sum of their
/// lengths (each buffers all of itself until it ends, and keeps that while
/// the objects inside it replay). Arrays are not buffered of their own but
/// pass on the largest chain inside them. Linear; the stack it allocates is
/// as deep as the nesting, so run it after the depth check.
pub fn jsonld_buffered_bytes(data: &[u8]) -> usize {
    // Per open container: where it starts, whether it is an object, and the
    // costliest chain among the containers closed inside it.
    let mut open: Vec<(usize, bool, usize)> = Vec::new();
    let mut most = 0;
    let mut i = 0;
    while i < data.len() {
        match data[i] {
            b'"' => i = json_string_end(data, i),
            c @ (b'{' | b'[') => open.push((i, c == b'{', 0)),
            b'}' | b']' => {
                if let Some((start, object, inner)) = open.pop() {
                    let chain = inner + if object { i + 1 - start } else { 0 };
                    match open.last_mut() {
                        Some(parent) => parent.2 = parent.2.max(chain),
                        None => most = most.max(chain),
                    }
                }
            }
            _ => {}
        }
        i += 1;
    }
    // Containers left open at the end (a syntax error, but the parser has
    // buffered them by then) count as closed there.
    while let Some((start, object, inner)) = open.pop() {
        let chain = inner + if object { data.len() - start } else { 0 };
        match open.last_mut() {
            Some(parent) => parent.2 = parent.2.max(chain),
            None => most = most.max(chain),
        }
    }
    most
}

/// The most [`jsonld_buffered_bytes`] a JSON-LD document of `len` bytes may
/// have: twice its length plus 4 MiB. With about 26 bytes of memory per
/// byte buffered, a 16 MiB document stays under 1 GiB however it nests.
pub fn jsonld_buffer_budget(len: usize) -> usize {
    JSONLD_BUFFER_BASE.saturating_add(len.saturating_mul(JSONLD_BUFFER_PER_BYTE))
}

/// Depth bookkeeping shared by the scanners. Closing below zero saturates:
/// an unmatched close is a syntax error where the parser stops, and it must
/// not lower the count of opens that follow it.
#[derive(Default)]
struct Depth {
    current: usize,
    max: usize,
}

impl Depth {
    fn open(&mut self) {
        self.current += 1;
        self.max = self.max.max(self.current);
    }
    fn close(&mut self) {
        self.current = self.current.saturating_sub(1);
    }
}

/// JSON (json-event-parser): `{` and `[` outside strings; a string is `"`
/// to the next unescaped `"` (a backslash escapes the next byte; an invalid
/// escape is the parser's syntax error).
fn json_depth(data: &[u8]) -> usize {
    let mut d = Depth::default();
    let mut i = 0;
    while i < data.len() {
        match data[i] {
            b'"' => i = json_string_end(data, i),
            b'{' | b'[' => d.open(),
            b'}' | b']' => d.close(),
            _ => {}
        }
        i += 1;
    }
    d.max
}

/// The index of the `"` closing the JSON string opened at `start` (or the
/// length when it is not closed).
fn json_string_end(data: &[u8], start: usize) -> usize {
    let mut i = start + 1;
    while i < data.len() && data[i] != b'"' {
        i += if data[i] == b'\\' { 2 } else { 1 };
    }
    i.min(data.len())
}

/// Turtle, TriG and N3, as oxttl's lexer reads them: `[`, `(`, `{` (also
/// `{|`) and RDF 1.2's `<<`, `<<(` open; `]`, `)`, `}`, `|}`, `>>`, `)>>`
/// close. Skipped: `#` comments to the end of the line, IRIs `<` to the first
/// `>`, strings in all four quote forms (long ones end at the first unescaped
/// triple quote, as the grammar says), and a backslash with the byte after it
/// (escapes in IRIs, strings and local names: `ex:a\)` is a name). A line
/// break in a short string, or an unterminated string or IRI, is where oxttl
/// stops with a syntax error, so the scan stops there.
///
/// N3 alone reads `<=` and `<-` as operators unless what follows up to `>`
/// is a valid IRI, which it can be only relative to a base (`=` and `-`
/// start no scheme). When that text holds a byte that matters here and the
/// document declares a base, which reading oxttl takes cannot be told
/// without resolving the IRI: such a document is refused
/// ([`OntologyError::Unsafe`]) rather than scanned one way and parsed the
/// other.
fn turtle_depth(data: &[u8], n3: bool) -> Result<usize, OntologyError> {
    let mut d = Depth::default();
    // Whether a base may be declared (N3 only): any "base" outside strings,
    // IRIs and comments, in any case; over-detecting only refuses more of
    // the ambiguous `<=` documents.
    let mut base_seen = false;
    let at = |i: usize| data.get(i).copied();
    let mut i = 0;
    while i < data.len() {
        match data[i] {
            b'#' => {
                while i < data.len() && !matches!(data[i], b'\n' | b'\r') {
                    i += 1;
                }
            }
            b'"' | b'\'' => match string_end(data, i) {
                Some(end) => i = end,
                None => return Ok(d.max),
            },
            b'<' => match at(i + 1) {
                Some(b'<') => {
                    d.open();
                    i += if at(i + 2) == Some(b'(') { 2 } else { 1 };
                }
                Some(b'=' | b'-') if n3 => {
                    let end = iri_end(data, i);
                    let inert = end.is_some_and(|end| {
                        data[i + 1..end].iter().all(|&b| !b"[](){}'\"#<\\|".contains(&b) && b > b' ')
                    });
                    let not_an_iri =
                        end.is_none_or(|end| data[i + 1..end].iter().any(|&b| b <= b' ' || b"\"{}<|^`".contains(&b)));
                    match end {
                        // Both readings skip the same nothing: read it as an IRI.
                        Some(end) if inert => i = end,
                        // oxttl reads the operator, as the scan does.
                        _ if not_an_iri || !base_seen => i += 1,
                        _ => {
                            return Err(OntologyError::Unsafe {
                                reason: "N3 with a base and `<=` or `<-` followed by brackets, quotes or `#` \
                                         before `>` cannot be checked for nesting"
                                    .into(),
                            });
                        }
                    }
                }
                _ => match iri_end(data, i) {
                    Some(end) => i = end,
                    None => return Ok(d.max),
                },
            },
            b'[' | b'(' | b'{' => d.open(),
            b']' | b'}' => d.close(),
            b')' => {
                d.close();
                if at(i + 1) == Some(b'>') && at(i + 2) == Some(b'>') {
                    i += 2;
                }
            }
            b'>' if at(i + 1) == Some(b'>') => {
                d.close();
                i += 1;
            }
            b'|' if at(i + 1) == Some(b'}') => {
                d.close();
                i += 1;
            }
            b'\\' => i += 1,
            b'b' | b'B' if n3 && data[i..].get(..4).is_some_and(|w| w.eq_ignore_ascii_case(b"base")) => {
                base_seen = true;
            }
            _ => {}
        }
        i += 1;
    }
    Ok(d.max)
}

/// The index of the last byte of the Turtle string opened by the quote at
/// `start` (`"`, `'`, or three of either), as oxttl finds it: a backslash
/// escapes the byte after it, and a short string ends at a line break.
/// `None` when it does not close.
pub(crate) fn string_end(data: &[u8], start: usize) -> Option<usize> {
    let q = data[start];
    let at = |i: usize| data.get(i).copied();
    let mut i = start;
    if at(i + 1) == Some(q) && at(i + 2) == Some(q) {
        i += 3;
        loop {
            match at(i)? {
                b'\\' => i += 2,
                c if c == q && at(i + 1) == Some(q) && at(i + 2) == Some(q) => return Some(i + 2),
                _ => i += 1,
            }
        }
    } else {
        i += 1;
        loop {
            match at(i)? {
                b'\n' | b'\r' => return None,
                b'\\' => i += 2,
                c if c == q => return Some(i),
                _ => i += 1,
            }
        }
    }
}

/// The index of the `>` that ends the IRI opened by the `<` at `start`, as
/// oxttl finds it: the first `>`, a backslash escaping the byte after it.
pub(crate) fn iri_end(data: &[u8], start: usize) -> Option<usize> {
    let mut i = start + 1;
    while i < data.len() {
        match data[i] {
            b'>' => return Some(i),
            b'\\' => i += 2,
            _ => i += 1,
        }
    }
    None
}

/// RDF/XML, as quick-xml (0.37) splits markup: every `<` outside markup
/// starts some. `<!--` comments end at the first `-->` after the opening
/// `--`; `<![` (CDATA) at the first `]]>`; `<!D`/`<!d` (DOCTYPE) at the `>`
/// that balances the `<`s inside it; `<?` at the first `>` after a `?`
/// (even the opening one); end tags and start tags at the first `>` outside
/// a quoted attribute value, `/>` making an empty element (one level for
/// itself only). Where quick-xml stops with a syntax error (another `<!`,
/// unterminated markup) the scan stops.
fn xml_depth(data: &[u8]) -> usize {
    let mut d = Depth::default();
    let find = |from: usize, needle: &[u8]| -> Option<usize> {
        data.get(from..)?.windows(needle.len()).position(|w| w == needle).map(|p| from + p)
    };
    // The `>` ending a tag whose name starts at `from`, skipping quoted values.
    let tag_end = |from: usize| -> Option<usize> {
        let mut quote = None;
        for (k, &b) in data.get(from..)?.iter().enumerate() {
            match (quote, b) {
                (None, b'>') => return Some(from + k),
                (None, b'"' | b'\'') => quote = Some(b),
                (Some(q), _) if q == b => quote = None,
                _ => {}
            }
        }
        None
    };
    let mut i = 0;
    while let Some(lt) = data.get(i..).and_then(|rest| rest.iter().position(|&b| b == b'<')).map(|p| i + p) {
        let j = lt + 1; // the byte after `<`
        let end = match data.get(j) {
            None => None,
            Some(b'!') => match data.get(j + 1) {
                Some(b'[') => find(j, b"]]>").map(|e| e + 2),
                Some(b'-') => find(j + 3, b"-->").map(|e| e + 2),
                Some(b'D' | b'd') => {
                    let mut balance = 0usize;
                    let mut found = None;
                    for (k, &b) in data[j..].iter().enumerate() {
                        match b {
                            b'<' => balance += 1,
                            b'>' if balance == 0 => {
                                found = Some(j + k);
                                break;
                            }
                            b'>' => balance -= 1,
                            _ => {}
                        }
                    }
                    found
                }
                _ => None,
            },
            Some(b'?') => find(j, b"?>").map(|e| e + 1),
            Some(b'/') => tag_end(j).inspect(|_| d.close()),
            Some(_) => tag_end(j).inspect(|&e| {
                d.open();
                if data[e - 1] == b'/' && e - 1 > j {
                    d.close();
                }
            }),
        };
        match end {
            Some(e) => i = e + 1,
            None => break,
        }
    }
    d.max
}

#[cfg(test)]
mod tests {
    use oxigraph::io::JsonLdProfileSet;
    use oxigraph::model::NamedNode;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    fn ttl(s: &str) -> usize {
        turtle_depth(s.as_bytes(), false).unwrap()
    }

    #[test]
    fn json_counts_objects_and_arrays_outside_strings() {
        assert_eq!(json_depth(b"{}"), 1);
        assert_eq!(json_depth(br#"{"a": [1, {"b": 2}], "c": {}}"#), 3);
        assert_eq!(json_depth(br#"{"a": "[[[[{{{{", "b": "\"[[[["}"#), 1);
        assert_eq!(json_depth(br#"{"a\\": "[", "b": "\\"}"#), 1);
        assert_eq!(json_depth(br#"]]]]{"#), 1);
    }

    #[test]
    fn jsonld_buffering_is_the_costliest_chain_of_objects() {
        // The root object holds all 15 bytes; the inner one its 8 as well.
        assert_eq!(jsonld_buffered_bytes(br#"{"a": {"b": 1}}"#), 15 + 8);
        // Arrays hold nothing of their own; siblings do not add up.
        assert_eq!(jsonld_buffered_bytes(br#"[{"a": 1}, {"b": 22}]"#), 9);
        assert_eq!(jsonld_buffered_bytes(br#"{"a": "{{{{{{{{"}"#), 17);
        // Unclosed: counted to the end.
        assert_eq!(jsonld_buffered_bytes(b"{{"), 2 + 1);
    }

    #[test]
    fn turtle_skips_strings_iris_comments_and_escapes() {
        assert_eq!(ttl(":a :p [ :q ( 1 2 [ :r 3 ] ) ] ."), 3);
        assert_eq!(ttl(r#":a :p "[[[(((" , '[[[' , """[[["""" , '''[[['''' ."#), 0);
        assert_eq!(ttl(r#":a :p """ " "" [[[ \""" """ ."#), 0);
        assert_eq!(ttl(":a :p <http://x/[[[(((> . # [[[[\n:b :p [ ] ."), 1);
        // An escaped `)` is part of the name; it must not close the `[`.
        assert_eq!(ttl(":a :p [ :q ex:a\\) ; :r [ :q ex:b\\) ; :r [ ] ] ] ."), 3);
        // An unmatched close does not lower the count that follows.
        assert_eq!(ttl(") ) ) [ [ ]"), 2);
        // Short strings end at a line break (oxttl's syntax error): stop.
        assert_eq!(ttl("[ \"abc\n[[[[["), 1);
        assert_eq!(ttl("{ :a :p << :s :p :o >> }"), 2);
    }

    #[test]
    fn n3_operators_and_iris() {
        let n3 = |s: &str| turtle_depth(s.as_bytes(), true);
        assert_eq!(n3(":a <= :b . [ :p [ ] ] .").unwrap(), 2);
        assert_eq!(n3(":a <=:b> :c .").unwrap(), 0);
        // No base: `<=([>` cannot be an IRI, so `(` and `[` are read.
        assert_eq!(n3("[ :p <=([> ] ] ] .").unwrap(), 3);
        assert!(matches!(n3("@base <http://x/> . [ :p <=)> ] ."), Err(OntologyError::Unsafe { .. })));
    }

    #[test]
    fn xml_counts_elements_skipping_markup_that_holds_none() {
        assert_eq!(xml_depth(b"<a><b/><c><d>text</d></c></a>"), 3);
        assert_eq!(xml_depth(b"<?xml version='1.0'?><a><!-- <b><b><b> --><![CDATA[<b><b>]]></a>"), 1);
        assert_eq!(xml_depth(br#"<a x="<b><b>" y='>'><c/></a>"#), 2);
        assert_eq!(xml_depth(b"<!DOCTYPE a [ <!ELEMENT a ANY> ]><a><b></b></a>"), 2);
        assert_eq!(xml_depth(b"<a><?pi <b><b> ?><b/></a>"), 2);
        // Unterminated markup is quick-xml's syntax error: the scan stops.
        assert_eq!(xml_depth(b"<a><b x=\"<c><c><c>"), 1);
    }

    /// Text of up to `n` pieces drawn from `pieces`.
    fn pick(rng: &mut ChaCha8Rng, pieces: &[&str], n: usize) -> String {
        (0..rng.random_range(0..=n)).map(|_| pieces[rng.random_range(0..pieces.len())]).collect()
    }

    /// Bytes the scanners care about, as they may appear in a string.
    const NOISE: &[&str] = &["[", "]", "(", ")", "{", "}", "<", ">", "#", "|", "=", "a", " ", "/", "<<", ">>", "{|"];

    /// Random valid Turtle: an object nested at most `budget` levels, with
    /// brackets in every kind of string, IRI, name and comment; returns the
    /// text and its true depth.
    fn turtle_object(rng: &mut ChaCha8Rng, budget: usize) -> (String, usize) {
        let gap = |rng: &mut ChaCha8Rng| match rng.random_range(0..4) {
            0 => format!(" # {}\n", pick(rng, &[NOISE, &["\"", "'", "\\"]].concat(), 6)),
            _ => " ".into(),
        };
        let (text, depth) = match rng.random_range(0..if budget > 0 { 9 } else { 7 }) {
            0 => {
                let path = pick(rng, &["(", ")", "a", "%5B", "'"], 6);
                let fragment = if rng.random_bool(0.5) { "#(a)" } else { "" };
                (format!("<http://x/{path}{fragment}>"), 0)
            }
            1 => (format!("\"{}\"", pick(rng, &[NOISE, &["'", "\\\"", "\\\\"]].concat(), 8)), 0),
            2 => (format!("'{}'", pick(rng, &[NOISE, &["\"", "\\'", "\\\\"]].concat(), 8)), 0),
            3 => (format!("\"\"\"{}a\"\"\"", pick(rng, &[NOISE, &["'", "\"a", "\"\"a", "\\\"", "\n"]].concat(), 8)), 0),
            4 => (format!("'''{}a'''", pick(rng, &[NOISE, &["\"", "'a", "''a", "\\'", "\n"]].concat(), 8)), 0),
            5 => {
                let name = pick(rng, &["\\(", "\\)", "\\'", "b", "\\,"], 4);
                let fragment = if rng.random_bool(0.5) { "\\#\\)" } else { "" };
                (format!("x:a{name}{fragment}"), 0)
            }
            6 => ("1".into(), 0),
            7 => {
                let (a, da) = turtle_object(rng, budget - 1);
                let (b, db) = turtle_object(rng, budget - 1);
                (format!("[{}x:p {a} ;{}x:q {b}{}]", gap(rng), gap(rng), gap(rng)), 1 + da.max(db))
            }
            _ => {
                let mut items = String::new();
                let mut deepest = 0;
                for _ in 0..rng.random_range(0..3) {
                    let (o, d) = turtle_object(rng, budget - 1);
                    items.push_str(&format!("{o}{}", gap(rng)));
                    deepest = deepest.max(d);
                }
                (format!("( {items})"), 1 + deepest)
            }
        };
        (format!("{text}{}", gap(rng)), depth)
    }

    /// Random JSON-LD values: literals full of brackets, quotes and escapes,
    /// nested node objects and arrays; the text and its true depth.
    fn json_value(rng: &mut ChaCha8Rng, budget: usize) -> (String, usize) {
        match rng.random_range(0..if budget > 0 { 4 } else { 2 }) {
            0 => (serde_json::to_string(&pick(rng, &[NOISE, &["\"", "\\", "\n", "\u{e9}"]].concat(), 8)).unwrap(), 0),
            1 => ("1".into(), 0),
            2 => {
                let mut fields = Vec::new();
                let mut deepest = 0;
                for k in 0..rng.random_range(0..3) {
                    let (v, d) = json_value(rng, budget - 1);
                    fields.push(format!("\"http://x/p{k}\": {v}"));
                    deepest = deepest.max(d);
                }
                (format!("{{{}}}", fields.join(", ")), 1 + deepest)
            }
            _ => {
                let mut items = Vec::new();
                let mut deepest = 0;
                for _ in 0..rng.random_range(0..3) {
                    let (v, d) = json_value(rng, budget - 1);
                    items.push(v);
                    deepest = deepest.max(d);
                }
                (format!("[{}]", items.join(", ")), 1 + deepest)
            }
        }
    }

    /// Random RDF/XML inside a node element: property elements holding a
    /// literal (text, CDATA), a resource reference or a nested node;
    /// attribute values, comments and processing instructions full of
    /// markup characters. The text and its depth below the node element.
    fn xml_properties(rng: &mut ChaCha8Rng, budget: usize) -> (String, usize) {
        let attr = |rng: &mut ChaCha8Rng| pick(rng, &["[", "/>", ">", "\"", "a", " ", "&lt;", "&apos;"], 6);
        let mut out = String::new();
        let mut deepest = 0;
        for _ in 0..rng.random_range(0..3) {
            let (text, depth) = match rng.random_range(0..if budget > 1 { 5 } else { 4 }) {
                0 => (format!("<x:p>{}</x:p>", pick(rng, &["[", ">", "'", "\"", "a", "&lt;", "&amp;"], 6)), 1),
                1 => (format!("<x:p><![CDATA[{}]]></x:p>", pick(rng, &["<a>", "<!--", "]a", ">", "<?", "-->"], 6)), 1),
                2 => ("<x:p rdf:resource=\"http://x/r\" />".to_string(), 1),
                3 => (
                    format!(
                        "<!--{}--><?pi {} ?>",
                        pick(rng, &["<a>", "<!", ">", "'"], 6),
                        pick(rng, &["<a>", "?a", ">"], 6)
                    ),
                    0,
                ),
                _ => {
                    let (inner, d) = xml_properties(rng, budget - 2);
                    (format!("<x:p><rdf:Description x:q='{}'>{inner}</rdf:Description></x:p>", attr(rng)), 2 + d)
                }
            };
            out.push_str(&text);
            deepest = deepest.max(depth);
        }
        (out, deepest)
    }

    /// The scanners agree with documents whose depth is known by
    /// construction, and the parser accepts those documents (so the agreement
    /// is about content oxigraph really reads): the limit at that depth lets
    /// them through, one less refuses them.
    #[test]
    fn scans_agree_with_random_documents_of_known_depth() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let graph = NamedNode::new_unchecked("urn:semmap:test:depth");
        let jsonld = RdfFormat::JsonLd { profile: JsonLdProfileSet::empty() };
        for round in 0..900 {
            let budget = rng.random_range(0..8);
            let (doc, depth, format) = match round % 3 {
                0 => {
                    let (o, d) = turtle_object(&mut rng, budget);
                    (format!("@prefix x: <http://x/> .\n<http://x/s> x:p {o}.\n"), d, RdfFormat::Turtle)
                }
                1 => {
                    let (v, d) = json_value(&mut rng, budget);
                    (format!("{{\"@id\": \"http://x/s\", \"http://x/p\": {v}}}"), d + 1, jsonld)
                }
                _ => {
                    let (p, d) = xml_properties(&mut rng, budget);
                    let doc = format!(
                        "<?xml version=\"1.0\"?><!-- <a> --><rdf:RDF \
                         xmlns:rdf=\"http://www.w3.org/1999/02/22-rdf-syntax-ns#\" xmlns:x=\"http://x/\">\
                         <rdf:Description rdf:about=\"http://x/s\">{p}</rdf:Description></rdf:RDF>"
                    );
                    (doc, d + 2, RdfFormat::RdfXml)
                }
            };
            assert_eq!(nesting_depth(doc.as_bytes(), format).unwrap(), depth, "{doc}");
            if let Err(e) = super::super::parse_with_limit(doc.as_bytes(), format, &graph, depth) {
                panic!("{e}\n{doc}");
            }
            if depth > 0 {
                assert!(matches!(check_depth(doc.as_bytes(), format, depth - 1), Err(OntologyError::TooDeep { .. })));
            }
        }
    }

    /// Arbitrary bytes never make a scanner panic, and none counts more
    /// levels than there are opening bytes.
    #[test]
    fn scans_of_arbitrary_bytes_do_not_panic() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let alphabet = b"[](){}<>\"'#\\|=!-?/DCATAbase \n\r\x00a";
        let jsonld = RdfFormat::JsonLd { profile: JsonLdProfileSet::empty() };
        for _ in 0..20_000 {
            let len = rng.random_range(0..40);
            let data: Vec<u8> = (0..len).map(|_| alphabet[rng.random_range(0..alphabet.len())]).collect();
            let opens = data.iter().filter(|b| b"[({<".contains(b)).count();
            for format in [RdfFormat::Turtle, RdfFormat::N3, RdfFormat::RdfXml, jsonld] {
                if let Ok(depth) = nesting_depth(&data, format) {
                    assert!(depth <= opens, "{format:?} {:?}", String::from_utf8_lossy(&data));
                }
            }
            assert!(jsonld_buffered_bytes(&data) <= data.len() * data.len());
        }
    }
}
