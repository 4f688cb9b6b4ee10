//! Parsing a large document on several threads, giving exactly the quads
//! one parse gives (anonymous blank nodes aside, which are fresh in both).
//!
//! N-Triples and N-Quads are cut at newlines (oxrdfio's own
//! `split_slice_for_parallel_parsing`: one statement per line, and a
//! literal cannot hold a raw newline). Turtle has no such boundary, and
//! oxttl's own cutter guesses one (a `.` after which three triples parse),
//! which a `.` inside a comment can fool: `# ex:a a ex:B . ex:c a ex:D .`
//! cut after its first `.` would make the commented-out triple real. So
//! Turtle is cut here, by a scan that mirrors oxttl's tokenizer in what can
//! hide a `.` (strings, IRIs, comments, escapes): a cut is a `.` outside all
//! of them, at nesting depth 0, followed by white space: a statement's end,
//! because no term of Turtle ends in `.` (a local name or decimal cannot).
//!
//! A piece after a cut must read the prefixes and base of what precedes it.
//! They are taken from the parser of the document's head, which is parsed
//! first on its own: the head ends at the first cut after the last place
//! where a directive might be (the words `prefix` or `base` in any case,
//! outside strings, IRIs and comments: over-detection only makes the head
//! longer). Every later piece is parsed with those directives written
//! before it, so it reads its terms exactly as the whole parse would there.
//!
//! Whatever fails (a piece's syntax error, a head too long to gain from, a
//! scan that finds what it does not expect), the caller parses the whole
//! document in one go instead, which also gives a syntax error its exact
//! line and column.

use oxigraph::io::{RdfFormat, RdfParser};
use oxigraph::model::{NamedNode, Quad};

use super::depth::{iri_end, string_end};

/// Documents smaller than this are parsed on the calling thread alone:
/// below it a thread costs more than it saves.
pub const MIN_PARALLEL_BYTES: usize = 1 << 20;

/// Bytes per block of the scan's record of cuts: a piece's end lands on the
/// first cut after its target, at most one block off.
const BLOCK: usize = 1 << 14;

/// How a document is parsed in pieces, or why not (the caller then parses
/// it whole).
#[derive(Debug, PartialEq, Eq)]
pub(crate) struct TurtleCuts {
    /// Where the head (which holds every directive) ends.
    pub head_end: usize,
    /// Where the head's remainder is cut, increasing, each > `head_end`.
    pub cuts: Vec<usize>,
}

/// What the scan of a Turtle document meets.
enum Event {
    /// A statement ends just before this offset (after its `.`).
    End(usize),
    /// A directive may start here.
    Directive,
}

/// Scan a Turtle document as oxttl tokenizes it, reporting statement ends
/// and possible directives; `None` for a string, IRI or bracket that does
/// not close (the parse fails there anyway).
fn scan_turtle(data: &[u8], mut event: impl FnMut(Event)) -> Option<()> {
    let mut depth: usize = 0;
    let at = |i: usize| data.get(i).copied();
    let mut i = 0;
    while i < data.len() {
        match data[i] {
            b'#' => {
                while i < data.len() && !matches!(data[i], b'\n' | b'\r') {
                    i += 1;
                }
                continue;
            }
            b'"' | b'\'' => i = string_end(data, i)?,
            // An IRI (`<<`, RDF 1.2's quoted triples, is not enabled in
            // oxigraph's build: such a document fails to parse anyway).
            b'<' => i = iri_end(data, i)?,
            b'[' | b'(' | b'{' => depth += 1,
            b']' | b')' | b'}' => depth = depth.checked_sub(1)?,
            // An escape in a local name (`ex:a\.b`): the next byte is the
            // name's.
            b'\\' => i += 1,
            b'.' if depth == 0 && at(i + 1).is_none_or(|b| matches!(b, b' ' | b'\t' | b'\n' | b'\r')) => {
                event(Event::End(i + 1))
            }
            c @ (b'p' | b'P' | b'b' | b'B') => {
                let word: &[u8] = if c.eq_ignore_ascii_case(&b'p') { b"prefix" } else { b"base" };
                if data.len() - i >= word.len() && data[i..i + word.len()].eq_ignore_ascii_case(word) {
                    event(Event::Directive);
                    i += word.len();
                    continue;
                }
            }
            _ => {}
        }
        i += 1;
    }
    (depth == 0).then_some(())
}

/// Cut a Turtle document into its head and `pieces` parts after it (fewer
/// when there are not enough statement ends), or `None` when it cannot be
/// cut (no statement end after its last directive, or a string, IRI or
/// bracket that does not close).
pub(crate) fn turtle_cuts(data: &[u8], pieces: usize) -> Option<TurtleCuts> {
    // The first statement end in each block of BLOCK bytes, and the first
    // one after the last possible directive (0 while none was seen).
    let mut block_cuts: Vec<usize> = Vec::with_capacity(data.len() / BLOCK + 1);
    let mut last_block = usize::MAX;
    let mut head_end: Option<usize> = Some(0);
    scan_turtle(data, |e| match e {
        Event::End(end) => {
            head_end.get_or_insert(end);
            if end / BLOCK != last_block {
                last_block = end / BLOCK;
                block_cuts.push(end);
            }
        }
        // The head must reach past it.
        Event::Directive => head_end = None,
    })?;
    let head_end = head_end?;
    let rest = data.len() - head_end;
    let mut cuts = Vec::new();
    for k in 1..pieces {
        let target = head_end + rest * k / pieces;
        let Some(&cut) = block_cuts.iter().find(|&&c| c >= target) else { break };
        if cut > head_end && cut < data.len() && cuts.last().is_none_or(|&l| cut > l) {
            cuts.push(cut);
        }
    }
    Some(TurtleCuts { head_end, cuts })
}

/// The quads of `data` in `format` (triples put in `graph`, a dataset's
/// quads in their own graphs), parsed on up to `threads` threads: `None`
/// when the document is not parsed in pieces (too small, a format that
/// cannot be cut, a head too long, or any piece failing to parse), for the
/// caller to parse it whole.
pub(crate) fn parse_in_pieces(
    data: &[u8],
    format: RdfFormat,
    graph: &NamedNode,
    threads: usize,
    min_bytes: usize,
) -> Option<Vec<Quad>> {
    if threads < 2 || data.len() < min_bytes {
        return None;
    }
    let parser = |format| {
        let p = RdfParser::from_format(format);
        if format.supports_datasets() { p } else { p.without_named_graphs().with_default_graph(graph.clone()) }
    };
    match format {
        RdfFormat::NTriples | RdfFormat::NQuads => {
            let pieces = parser(format).split_slice_for_parallel_parsing(data, threads);
            if pieces.len() < 2 {
                return None;
            }
            let parts = std::thread::scope(|scope| {
                let handles: Vec<_> =
                    pieces.into_iter().map(|p| scope.spawn(move || p.collect::<Result<Vec<Quad>, _>>().ok())).collect();
                handles.into_iter().map(|h| h.join().ok().flatten()).collect::<Option<Vec<_>>>()
            })?;
            Some(parts.concat())
        }
        RdfFormat::Turtle => {
            let TurtleCuts { head_end, cuts } = turtle_cuts(data, threads)?;
            // A head of more than a quarter leaves too little to share.
            if cuts.is_empty() || head_end > data.len() / 4 {
                return None;
            }
            let mut head_parser = parser(format).for_slice(&data[..head_end]);
            let mut quads = head_parser.by_ref().collect::<Result<Vec<Quad>, _>>().ok()?;
            // The directives in force at the head's end, written in front
            // of every later piece.
            let mut directives = String::new();
            if let Some(base) = head_parser.base_iri() {
                directives.push_str(&format!("@base <{base}> .\n"));
            }
            for (name, iri) in head_parser.prefixes() {
                directives.push_str(&format!("@prefix {name}: <{iri}> .\n"));
            }
            let mut bounds = vec![head_end];
            bounds.extend(&cuts);
            bounds.push(data.len());
            let parts = std::thread::scope(|scope| {
                let handles: Vec<_> = bounds
                    .windows(2)
                    .map(|w| {
                        let (piece, directives, parser) = (&data[w[0]..w[1]], &directives, &parser);
                        scope.spawn(move || {
                            let mut text = Vec::with_capacity(directives.len() + piece.len());
                            text.extend_from_slice(directives.as_bytes());
                            text.extend_from_slice(piece);
                            parser(RdfFormat::Turtle).for_slice(&text).collect::<Result<Vec<Quad>, _>>().ok()
                        })
                    })
                    .collect();
                handles.into_iter().map(|h| h.join().ok().flatten()).collect::<Option<Vec<_>>>()
            })?;
            for part in parts {
                quads.extend(part);
            }
            Some(quads)
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canonical_hash;

    fn whole(data: &[u8], format: RdfFormat, graph: &NamedNode) -> Vec<Quad> {
        let p = RdfParser::from_format(format);
        let p = if format.supports_datasets() { p } else { p.without_named_graphs().with_default_graph(graph.clone()) };
        p.for_slice(data).collect::<Result<_, _>>().unwrap()
    }

    /// In pieces and whole, the same quads: the same canonical form (blank
    /// nodes of `[]` are fresh in each parse) and, without them, the same
    /// quads in the same order.
    fn same_as_whole(data: &str, format: RdfFormat, threads: usize) -> bool {
        let g = NamedNode::new("urn:x:g").unwrap();
        let Some(pieces) = parse_in_pieces(data.as_bytes(), format, &g, threads, 0) else { return false };
        let one = whole(data.as_bytes(), format, &g);
        assert_eq!(canonical_hash(&pieces).unwrap(), canonical_hash(&one).unwrap(), "{data}");
        if !data.contains('[') && !data.contains('(') {
            assert_eq!(pieces, one, "{data}");
        }
        true
    }

    #[test]
    fn cuts_fall_at_statement_ends_only() {
        let doc = "@prefix ex: <http://e/#> .\n\
                   # ex:c1 a ex:K . ex:commented a ex:Out .\n\
                   ex:a ex:p \"x. y\" . ex:b ex:p ex:n.m .\n\
                   ex:c ex:p 1.5 . ex:d ex:p [ ex:q ex:r . ] .\n\
                   ex:e ex:p \"\"\"long . \n ex:f ex:p ex:g . \"\"\" .\n\
                   ex:h ex:p ex:i\\.j . ex:k ex:p <http://e/a.b> .\n";
        let mut ends = Vec::new();
        scan_turtle(doc.as_bytes(), |e| {
            if let Event::End(n) = e {
                ends.push(n)
            }
        })
        .unwrap();
        let real = [
            "@prefix ex: <http://e/#> .",
            "\"x. y\" .",
            "ex:n.m .",
            "1.5 .",
            "ex:r . ] .",
            "\"\"\" .",
            "ex:i\\.j .",
            "<http://e/a.b> .",
        ];
        let expected: Vec<usize> = real.iter().map(|r| doc.find(r).unwrap() + r.len()).collect();
        assert_eq!(ends, expected);
        // The head ends at the first statement end after the prefix.
        assert_eq!(&doc[..turtle_cuts(doc.as_bytes(), 2).unwrap().head_end], real[0]);
    }

    #[test]
    fn pieces_equal_the_whole_parse() {
        let mut doc = String::from("@prefix ex: <http://e/#> .\n@base <http://b/> .\n");
        for i in 0..3000 {
            doc.push_str(&format!(
                "ex:c{i} a <Class> ; ex:label \"c {i}. x\"@en , 'q{i}' ; ex:n {i}.5 ; ex:r ex:n{i}.m .\n"
            ));
            if i % 7 == 0 {
                doc.push_str(&format!("# ex:gone{i} a ex:K . ex:gone{i} a ex:L .\n"));
            }
            if i % 11 == 0 {
                doc.push_str(&format!("ex:b{i} ex:p [ ex:q ( 1 2 ) ] ; ex:t \"\"\"a . b\n . c\"\"\" .\n"));
            }
        }
        for threads in [2, 3, 4, 8] {
            assert!(same_as_whole(&doc, RdfFormat::Turtle, threads), "{threads} threads");
        }
        let nt: String =
            (0..5000).map(|i| format!("<urn:s{i}> <urn:p> \"v{i}\" .\n<urn:s{i}> <urn:q> _:b{i} .\n")).collect();
        assert!(same_as_whole(&nt, RdfFormat::NTriples, 2));
        let nq: String = (0..5000).map(|i| format!("<urn:s{i}> <urn:p> \"v{i}\" <urn:g{}> .\n", i % 3)).collect();
        assert!(same_as_whole(&nq, RdfFormat::NQuads, 3));
    }

    #[test]
    fn a_directive_late_in_the_document_keeps_it_whole_or_in_the_head() {
        // A prefix redefined half-way: a piece after it must read the new
        // one. The head reaches past it, so there is nothing left to share.
        let mut doc = String::from("@prefix ex: <http://one/#> .\n");
        for i in 0..2000 {
            doc.push_str(&format!("ex:a{i} ex:p ex:b{i} .\n"));
        }
        doc.push_str("@prefix ex: <http://two/#> .\n");
        for i in 0..2000 {
            doc.push_str(&format!("ex:a{i} ex:p ex:b{i} .\n"));
        }
        let g = NamedNode::new("urn:x:g").unwrap();
        let redefined = doc.find("<http://two/#>").unwrap();
        assert!(turtle_cuts(doc.as_bytes(), 2).unwrap().head_end > redefined);
        assert_eq!(parse_in_pieces(doc.as_bytes(), RdfFormat::Turtle, &g, 2, 0), None);
        // A SPARQL-style PREFIX (any case) counts as well.
        let sparql = doc.replace("@prefix ex: <http://two/#> .", "pReFiX ex: <http://two/#>");
        assert!(turtle_cuts(sparql.as_bytes(), 2).unwrap().head_end > redefined);
        assert_eq!(parse_in_pieces(sparql.as_bytes(), RdfFormat::Turtle, &g, 2, 0), None);
    }

    #[test]
    fn what_cannot_be_cut_is_left_whole() {
        let g = NamedNode::new("urn:x:g").unwrap();
        // A syntax error in a piece: the caller parses it whole for the error.
        let mut doc = String::from("@prefix ex: <http://e/#> .\n");
        for i in 0..4000 {
            doc.push_str(&format!("ex:a{i} ex:p ex:b{i} .\n"));
        }
        let broken = format!("{doc}ex:z ex:p \"open .\n");
        assert_eq!(parse_in_pieces(broken.as_bytes(), RdfFormat::Turtle, &g, 2, 0), None);
        let bad_piece = format!("{doc}ex:z ex:p ex:q ex:r .\n{doc}");
        assert_eq!(parse_in_pieces(bad_piece.as_bytes(), RdfFormat::Turtle, &g, 2, 0), None);
        // Too small, one thread, other formats.
        assert_eq!(parse_in_pieces(doc.as_bytes(), RdfFormat::Turtle, &g, 2, MIN_PARALLEL_BYTES), None);
        assert_eq!(parse_in_pieces(doc.as_bytes(), RdfFormat::Turtle, &g, 1, 0), None);
        assert_eq!(parse_in_pieces(doc.as_bytes(), RdfFormat::TriG, &g, 2, 0), None);
        // An unclosed bracket or IRI: no cut at all.
        assert_eq!(turtle_cuts(b"ex:a ex:p [ ex:q ex:r . ", 2), None);
        assert_eq!(turtle_cuts(b"ex:a ex:p <http://e . ", 2), None);
    }

    #[test]
    fn shipped_ontologies_in_pieces_equal_the_whole() {
        for name in ["urban", "indoor"] {
            let text = crate::bundled(name).unwrap();
            // Its directives once, then its statements many times over, so
            // that it is cut many times.
            let (directives, body): (Vec<&str>, Vec<&str>) =
                text.lines().partition(|l| l.trim_start().to_ascii_lowercase().starts_with("@prefix"));
            let body = body.join("\n") + "\n";
            let doc = directives.join("\n") + "\n" + &body.repeat(40);
            assert!(same_as_whole(&doc, RdfFormat::Turtle, 4), "{name}");
        }
    }
}
