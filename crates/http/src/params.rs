//! Request parameters (`application/x-www-form-urlencoded`, in the URL or
//! the body) and content negotiation (`Accept`).

use semmap_store::query::{Formats, ResultFormat};

/// Decode `a=1&b=x+y%21` into pairs; `+` is a space, `%XX` a byte; bytes
/// that are not UTF-8 are refused, naming the parameter.
pub fn form_pairs(text: &str) -> Result<Vec<(String, String)>, String> {
    let decode = |s: &str| -> Result<String, String> {
        let spaced = s.replace('+', " ");
        percent_encoding::percent_decode_str(&spaced)
            .decode_utf8()
            .map(|c| c.into_owned())
            .map_err(|_| format!("{s:?} is not UTF-8 once percent-decoded"))
    };
    let mut pairs = Vec::new();
    for part in text.split('&').filter(|p| !p.is_empty()) {
        let (k, v) = part.split_once('=').unwrap_or((part, ""));
        let k = decode(k)?;
        let v = decode(v).map_err(|e| format!("{k}: {e}"))?;
        pairs.push((k, v));
    }
    Ok(pairs)
}

/// One media range of an `Accept` header, with its quality.
struct Range<'a> {
    kind: &'a str,
    q: f32,
}

fn ranges(accept: &str) -> Vec<Range<'_>> {
    accept
        .split(',')
        .filter_map(|part| {
            let mut bits = part.split(';').map(str::trim);
            let kind = bits.next().filter(|k| !k.is_empty())?;
            let q = bits
                .filter_map(|p| p.strip_prefix("q="))
                .next()
                .and_then(|q| q.parse::<f32>().ok())
                .unwrap_or(1.0)
                .clamp(0.0, 1.0);
            Some(Range { kind, q })
        })
        .collect()
}

/// The media types each format is served as, preferred first; the first
/// is the one the response carries.
const SOLUTIONS: &[(ResultFormat, &[&str])] = &[
    (ResultFormat::Json, &["application/sparql-results+json", "application/json"]),
    (ResultFormat::Xml, &["application/sparql-results+xml", "application/xml", "text/xml"]),
    (ResultFormat::Csv, &["text/csv"]),
    (ResultFormat::Tsv, &["text/tab-separated-values"]),
];
const GRAPHS: &[(ResultFormat, &[&str])] = &[
    (ResultFormat::Turtle, &["text/turtle", "application/x-turtle"]),
    (ResultFormat::NTriples, &["application/n-triples", "text/plain"]),
    (ResultFormat::JsonLd, &["application/ld+json", "application/json"]),
    (ResultFormat::RdfXml, &["application/rdf+xml", "application/xml", "text/xml"]),
];

/// How well a range matches a media type: exact 3, `type/*` 2, `*/*` 1.
fn specificity(range: &str, media: &str) -> Option<u8> {
    if range.eq_ignore_ascii_case(media) {
        return Some(3);
    }
    if range == "*/*" {
        return Some(1);
    }
    let (rt, rs) = range.split_once('/')?;
    let (mt, _) = media.split_once('/')?;
    (rs == "*" && rt.eq_ignore_ascii_case(mt)).then_some(2)
}

/// The best format of `table` for `accept` (RFC 9110 §12.5.1: the most
/// specific matching range gives a type its quality; the highest quality
/// wins, ties to the table's order); `Err` if the header accepts none.
fn best(table: &[(ResultFormat, &[&str])], accept: &[Range<'_>]) -> Result<ResultFormat, ()> {
    let mut chosen: Option<(f32, ResultFormat)> = None;
    for (format, medias) in table {
        for media in *medias {
            let q = accept
                .iter()
                .filter_map(|r| specificity(r.kind, media).map(|s| (s, r.q)))
                .max_by_key(|(s, _)| *s)
                .map(|(_, q)| q);
            if let Some(q) = q.filter(|q| *q > 0.0)
                && chosen.is_none_or(|(b, _)| q > b)
            {
                chosen = Some((q, *format));
            }
        }
    }
    chosen.map(|(_, f)| f).ok_or(())
}

/// The formats to answer in, for either form of query, from an `Accept`
/// header (absent: every format). `None` when it accepts none of them. A
/// form it accepts no format for gets the other form's choice, so that a
/// query of that form is refused with 406 once its form is known.
pub fn negotiate(accept: Option<&str>, graphs_only: bool) -> Option<Formats> {
    let Some(accept) = accept.filter(|a| !a.trim().is_empty()) else {
        return Some(Formats::default());
    };
    let accept = ranges(accept);
    let graph = best(GRAPHS, &accept).ok();
    if graphs_only {
        return graph.map(|g| Formats { solutions: None, graph: Some(g) });
    }
    match (best(SOLUTIONS, &accept).ok(), graph) {
        (None, None) => None,
        (s, g) => Some(Formats { solutions: s.or(g), graph: g.or(s) }),
    }
}

/// What this face serves, for a 406's message.
pub fn offered(graphs_only: bool) -> String {
    let list = |t: &[(ResultFormat, &[&str])]| t.iter().map(|(_, m)| m[0]).collect::<Vec<_>>().join(", ");
    if graphs_only {
        list(GRAPHS)
    } else {
        format!("{} (SELECT, ASK); {} (CONSTRUCT, DESCRIBE)", list(SOLUTIONS), list(GRAPHS))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forms_decode_plus_and_percent_and_refuse_bad_utf8() {
        let p = form_pairs("query=SELECT+*+%7B%3Fs+%3Fp+%3Fo%7D&session=a&session=b&flag").unwrap();
        assert_eq!(p[0], ("query".into(), "SELECT * {?s ?p ?o}".into()));
        assert_eq!(p[1].1, "a");
        assert_eq!(p[2].1, "b");
        assert_eq!(p[3], ("flag".into(), String::new()));
        let e = form_pairs("query=%FF").unwrap_err();
        assert!(e.starts_with("query:"), "{e}");
    }

    #[test]
    fn accept_picks_by_quality_and_specificity() {
        let f = |a: &str| negotiate(Some(a), false);
        assert_eq!(f("text/csv").unwrap().solutions, Some(ResultFormat::Csv));
        // rdflib's SPARQLStore asks for XML results and RDF/XML graphs.
        let both = f("application/sparql-results+xml, application/rdf+xml").unwrap();
        assert_eq!((both.solutions, both.graph), (Some(ResultFormat::Xml), Some(ResultFormat::RdfXml)));
        let q = f("text/csv;q=0.5, text/tab-separated-values").unwrap();
        assert_eq!(q.solutions, Some(ResultFormat::Tsv));
        assert_eq!(f("*/*").unwrap().solutions, Some(ResultFormat::Json));
        assert_eq!(f("*/*").unwrap().graph, Some(ResultFormat::Turtle));
        // A browser's Accept: text/html is not served, */* is.
        let browser = f("text/html,application/xhtml+xml,application/xml;q=0.9,*/*;q=0.8").unwrap();
        assert_eq!(browser.solutions, Some(ResultFormat::Xml));
        assert!(f("image/png").is_none());
        // `*/*;q=0` refuses what is not named.
        assert!(f("text/html, */*;q=0").is_none());
        // Only a graph format: a SELECT is refused later (406), by its form.
        let g = f("text/turtle").unwrap();
        assert_eq!((g.solutions, g.graph), (Some(ResultFormat::Turtle), Some(ResultFormat::Turtle)));
        assert_eq!(negotiate(Some("text/csv"), true), None);
        assert_eq!(negotiate(None, false), Some(Formats::default()));
    }
}
