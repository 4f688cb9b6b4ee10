//! The fuzz harnesses (`semmap_ontology::fuzz`, `semmap_store::fuzz` and
//! `semmap_grpc::fuzz`, driven by `cargo fuzz` in `fuzz/`)
//! run over the committed seed corpus and every committed regression input
//! (`fuzz/corpus/<target>/`, `fuzz/regressions/<target>/`), so a finding
//! once fixed stays fixed and the harnesses' oracles are exercised by
//! `cargo test`. The harness itself panics on a violated oracle.
//!
//! `cargo test --test fuzz_corpus -- --ignored write_seed_corpus` rewrites
//! the generated seeds.

use std::path::{Path, PathBuf};

use oxigraph::io::{JsonLdProfileSet, RdfFormat, RdfParser, RdfSerializer};
use prost::Message;
use semmap_grpc::fuzz::TINY_ONTOLOGY;
use semmap_grpc::pb;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz")
}

/// Every input of a target: seeds and regressions.
fn inputs(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    for dir in ["corpus", "regressions"] {
        let Ok(entries) = std::fs::read_dir(root().join(dir).join(target)) else { continue };
        for e in entries {
            let path = e.unwrap().path();
            if path.is_file() {
                out.push((path.clone(), std::fs::read(&path).unwrap()));
            }
        }
    }
    out.sort();
    out
}

fn replay(target: &str, min_seeds: usize, harness: fn(&[u8])) {
    let inputs = inputs(target);
    assert!(inputs.len() >= min_seeds, "{target}: only {} inputs; run write_seed_corpus", inputs.len());
    for (path, data) in inputs {
        if let Err(panic) = std::panic::catch_unwind(|| harness(&data)) {
            let msg = panic.downcast_ref::<String>().cloned().unwrap_or_default();
            panic!("{target}: {} violates the oracle: {msg}", path.display());
        }
    }
}

#[test]
fn ontology_load_corpus() {
    replay("ontology_load", 20, semmap_ontology::fuzz::ontology_load);
}

#[test]
fn sparql_gate_corpus() {
    replay("sparql_gate", 20, semmap_store::fuzz::sparql_gate);
}

#[test]
fn request_conversion_corpus() {
    replay("request_conversion", 30, semmap_grpc::fuzz::request_conversion);
}

/// Garbage, empty and truncated inputs are skipped or refused cleanly.
#[test]
fn harnesses_accept_garbage_without_panicking() {
    for data in [&b""[..], b"\x00", b"\x01<rdf:RDF", b"\xff\xff\xff", b"SELECT * { ?s ?p ?o }"] {
        semmap_ontology::fuzz::ontology_load(data);
        semmap_store::fuzz::sparql_gate(data);
        semmap_grpc::fuzz::request_conversion(data);
    }
}

fn serialise(ttl: &str, format: RdfFormat) -> Vec<u8> {
    let quads: Vec<_> =
        RdfParser::from_format(RdfFormat::Turtle).for_slice(ttl.as_bytes()).map(Result::unwrap).collect();
    let mut s = RdfSerializer::from_format(format).for_writer(Vec::new());
    for q in &quads {
        s.serialize_quad(q).unwrap();
    }
    s.finish().unwrap()
}

fn ontology_seeds() -> Vec<(String, Vec<u8>)> {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let mut seeds = Vec::new();
    let formats = [
        (0u8, RdfFormat::Turtle),
        (1, RdfFormat::RdfXml),
        (2, RdfFormat::NTriples),
        (3, RdfFormat::JsonLd { profile: JsonLdProfileSet::empty() }),
    ];
    for (sel, format) in formats {
        let mut v = vec![sel];
        v.extend(serialise(TINY_ONTOLOGY, format));
        seeds.push((format!("tiny-{}", format.file_extension()), v));
    }
    for name in ["small.ttl", "cycle.ttl", "not_rdf.ttl", "empty.ttl"] {
        let mut v = vec![0u8];
        v.extend(std::fs::read(data.join(name)).unwrap());
        let small = std::fs::read_to_string(data.join("small.ttl")).unwrap();
        seeds.push((format!("data-{name}"), v));
        if name == "small.ttl" {
            for (sel, format) in &formats[1..] {
                let mut v = vec![*sel];
                v.extend(serialise(&small, *format));
                seeds.push((format!("small-{}", format.file_extension()), v));
            }
        }
    }
    for e in std::fs::read_dir(data.join("bad")).unwrap() {
        let path = e.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        let sel = match path.extension().and_then(|x| x.to_str()) {
            Some("rdf") => 1u8,
            Some("nt") => 2,
            Some("jsonld") => 3,
            _ => 0,
        };
        let mut v = vec![sel];
        v.extend(std::fs::read(&path).unwrap());
        seeds.push((format!("bad-{name}"), v));
    }
    let chain: String = (1..40)
        .map(|i| format!("<urn:c{i}> <http://www.w3.org/2000/01/rdf-schema#subClassOf> <urn:c{}> .\n", i - 1))
        .collect();
    seeds.push(("chain-40.nt".into(), [&[2u8][..], chain.as_bytes()].concat()));
    let diamond = "@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n@prefix owl: <http://www.w3.org/2002/07/owl#> .\n\
        <urn:d> rdfs:subClassOf <urn:b>, <urn:c> . <urn:b> rdfs:subClassOf <urn:a> . <urn:c> rdfs:subClassOf <urn:a> .\n\
        <urn:e> owl:equivalentClass <urn:d> ; rdfs:label \"e\"@en, \"d\" . <urn:f> rdfs:subClassOf [ a owl:Restriction ] .\n";
    seeds.push(("diamond.ttl".into(), [&[0u8][..], diamond.as_bytes()].concat()));
    seeds
}

fn query_seeds() -> Vec<(String, Vec<u8>)> {
    let mut seeds = Vec::new();
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/queries");
    for e in std::fs::read_dir(dir).unwrap() {
        let path = e.unwrap().path();
        if path.extension().is_some_and(|x| x == "rq") {
            let name = path.file_name().unwrap().to_string_lossy().to_string();
            seeds.push((format!("golden-{name}"), std::fs::read(&path).unwrap()));
        }
    }
    let ex = "PREFIX ex: <http://example.org/> ";
    let hand = [
        ("select-all", "SELECT * WHERE { ?s ?p ?o }".to_string()),
        ("graph-var", "SELECT ?g ?s ?o WHERE { GRAPH ?g { ?s ?p ?o } }".into()),
        ("graph-secret", "SELECT * WHERE { GRAPH <urn:semmap:fuzz:secret> { ?s ?p ?o } }".into()),
        ("from-secret", "SELECT * FROM <urn:semmap:fuzz:secret> WHERE { ?s ?p ?o }".into()),
        ("from-named", "SELECT * FROM NAMED <urn:semmap:fuzz:secret> WHERE { GRAPH ?g { ?s ?p ?o } }".into()),
        ("path", format!("{ex}SELECT ?a ?b WHERE {{ ?a (ex:subClassOf|^ex:subClassOf)* ?b }}")),
        ("path-next", format!("{ex}SELECT ?x WHERE {{ ex:place1 ex:next+ ?x }}")),
        (
            "optional-filter",
            format!("{ex}SELECT ?s ?l WHERE {{ ?s ex:x ?x OPTIONAL {{ ?s ex:label ?l }} FILTER(?x > 1) }}"),
        ),
        ("regex", format!("{ex}SELECT ?l WHERE {{ ?s ex:label ?l FILTER regex(?l, \"^(a+)+$\", \"i\") }}")),
        ("aggregate", "SELECT ?g (COUNT(*) AS ?n) WHERE { GRAPH ?g { ?s ?p ?o } } GROUP BY ?g ORDER BY ?g".into()),
        ("subquery", "SELECT * WHERE { { SELECT ?s WHERE { ?s ?p ?o } LIMIT 2 } ?s ?q ?r }".into()),
        ("values", format!("{ex}SELECT * WHERE {{ VALUES ?s {{ ex:place1 ex:place3 }} ?s ?p ?o }}")),
        ("construct", "CONSTRUCT { ?s ?p ?o } WHERE { GRAPH ?g { ?s ?p ?o } }".into()),
        ("describe", format!("{ex}DESCRIBE ex:place1")),
        ("ask", format!("{ex}ASK {{ ?s ex:label \"s3cret-home\" }}")),
        ("exists", "SELECT ?s WHERE { ?s ?p ?o FILTER EXISTS { GRAPH ?g { ?s ?q ?r } } }".into()),
        ("minus-union", "SELECT * WHERE { { ?s ?p ?o } UNION { GRAPH ?g { ?s ?p ?o } } MINUS { ?s ?p 1 } }".into()),
        ("service", "SELECT * WHERE { SERVICE <http://example.org/sparql> { ?s ?p ?o } }".into()),
        ("insert", "INSERT DATA { <urn:a> <urn:b> <urn:c> }".into()),
        ("load", "LOAD <http://example.org/x.ttl>".into()),
        ("bind-concat", format!("{ex}SELECT ?v WHERE {{ ?s ex:label ?l BIND(CONCAT(STR(?s), ?l) AS ?v) }}")),
        ("syntax-error", "SELECT * WHERE { ?s ?p ".into()),
        ("custom-function", "SELECT (<http://example.org/f>(1) AS ?x) WHERE {}".into()),
        (
            "functions",
            format!("{ex}SELECT (STRLEN(?l) AS ?n) (UCASE(?l) AS ?u) (LANG(?l) AS ?g) WHERE {{ ?s ex:label ?l }}"),
        ),
    ];
    for (name, q) in hand {
        seeds.push((format!("hand-{name}.rq"), q.into_bytes()));
    }
    seeds
}

fn request_seeds() -> Vec<(String, Vec<u8>)> {
    use pb::odometry::Motion;
    let legs = |l: &[(f64, f64)]| {
        Some(pb::Odometry {
            motion: Some(Motion::Legs(pb::Legs {
                legs: l
                    .iter()
                    .map(|&(heading_rad, distance_m)| pb::Leg { heading_rad, distance_m, ..Default::default() })
                    .collect(),
            })),
        })
    };
    let step = |id: &str, odometry, labels: &[&str]| pb::LocalizeRequest {
        session_id: id.into(),
        odometry,
        labels: labels.iter().map(|s| s.to_string()).collect(),
    };
    let params = pb::EngineParams {
        semantic: Some(true),
        sigma0_m: Some(5.0),
        threshold: Some(0.3),
        likelihood_model: pb::LikelihoodModel::HopDecay as i32,
        top_k: Some(3),
        ..Default::default()
    };
    let create = |id: &str, p: Option<pb::EngineParams>| pb::CreateSessionRequest {
        ontology: "tiny".into(),
        params: p,
        session_id: id.into(),
        language: "it".into(),
        origin: None,
    };
    let mut seeds: Vec<(&str, u8, Vec<u8>)> = vec![
        ("localize-loop", 0, step("walk", legs(&[(std::f64::consts::PI, 100.0)]), &["bakery"]).encode_to_vec()),
        ("localize-new", 0, step("walk", legs(&[(0.0, 50.0), (1.0, 20.0)]), &["chemist", "Pharmacy"]).encode_to_vec()),
        (
            "localize-displacement",
            0,
            pb::LocalizeRequest {
                session_id: "walk".into(),
                odometry: Some(pb::Odometry { motion: Some(Motion::Displacement(pb::Displacement { dx_m: 3.0, dy_m: -4.0 })) }),
                labels: vec!["http://example.org/tiny#Church".into()],
            }
            .encode_to_vec(),
        ),
        ("localize-nan", 0, step("walk", legs(&[(f64::NAN, 1.0)]), &["bakery"]).encode_to_vec()),
        ("localize-unknown-label", 0, step("walk", None, &["bakkery"]).encode_to_vec()),
        ("localize-no-labels", 0, step("walk", None, &[]).encode_to_vec()),
        ("localize-other-tenant", 0x80, step("walk", None, &["bakery"]).encode_to_vec()),
        ("localize-bad-id", 0, step("no/such id", None, &["bakery"]).encode_to_vec()),
        ("create", 1, create("s2", Some(params)).encode_to_vec()),
        ("create-tenant", 0x81, create("s2", None).encode_to_vec()),
        ("create-exists", 1, create("walk", None).encode_to_vec()),
        ("create-bad-params", 1, create("s3", Some(pb::EngineParams { sigma0_m: Some(-1.0), threshold: Some(2.0), rule: 9, ..Default::default() })).encode_to_vec()),
        ("export-turtle", 3, pb::ExportMapRequest { session_id: "walk".into(), format: pb::MapFormat::Turtle as i32 }.encode_to_vec()),
        ("export-geojson", 3, pb::ExportMapRequest { session_id: "walk".into(), format: pb::MapFormat::Geojson as i32 }.encode_to_vec()),
        ("get-map", 4, pb::GetMapRequest { session_id: "walk".into() }.encode_to_vec()),
        ("get-session", 5, pb::GetSessionRequest { session_id: "walk".into() }.encode_to_vec()),
        ("migrate-same-version", 15, pb::MigrateSessionRequest { session_id: "walk".into(), ontology_version: 0 }.encode_to_vec()),
        ("migrate-no-such-version", 15, pb::MigrateSessionRequest { session_id: "walk".into(), ontology_version: 99 }.encode_to_vec()),
        ("migrate-other-tenant", 0x8f, pb::MigrateSessionRequest { session_id: "walk".into(), ontology_version: 1 }.encode_to_vec()),
        ("list", 6, pb::ListSessionsRequest { page_size: 1, page_token: String::new() }.encode_to_vec()),
        ("list-bad-token", 6, pb::ListSessionsRequest { page_size: 1, page_token: "zz".into() }.encode_to_vec()),
        ("delete", 7, pb::DeleteSessionRequest { session_id: "walk".into() }.encode_to_vec()),
        ("delete-tenant", 0x87, pb::DeleteSessionRequest { session_id: "walk".into() }.encode_to_vec()),
        (
            "load",
            8,
            pb::LoadOntologyRequest { name: "tiny2".into(), content: TINY_ONTOLOGY.into(), format: 0, file_name: "t.ttl".into(), graphs: Vec::new(), reasoning: 0, preferred_namespaces: Vec::new() }
                .encode_to_vec(),
        ),
        (
            "load-non-admin",
            0x88,
            pb::LoadOntologyRequest { name: "tiny2".into(), content: TINY_ONTOLOGY.into(), format: 1, file_name: String::new(), graphs: Vec::new(), reasoning: 0, preferred_namespaces: Vec::new() }
                .encode_to_vec(),
        ),
        (
            "load-cycle",
            8,
            pb::LoadOntologyRequest {
                name: "c".into(),
                content: b"<urn:a> <http://www.w3.org/2000/01/rdf-schema#subClassOf> <urn:b> . <urn:b> <http://www.w3.org/2000/01/rdf-schema#subClassOf> <urn:a> .".to_vec(),
                format: pb::RdfFormat::NTriples as i32,
                file_name: String::new(),
                graphs: Vec::new(),
                reasoning: 0,
            preferred_namespaces: Vec::new(),
            }
            .encode_to_vec(),
        ),
        ("delete-ontology-in-use", 9, pb::DeleteOntologyRequest { name: "tiny".into() }.encode_to_vec()),
        ("get-ontology", 10, pb::GetOntologyRequest { name: "tiny".into(), version: 0 }.encode_to_vec()),
        ("resolve", 11, pb::ResolveLabelRequest { ontology: "tiny".into(), label: "Panetteria".into(), language: "it".into() }.encode_to_vec()),
        ("resolve-empty", 11, pb::ResolveLabelRequest { ontology: "tiny".into(), label: " ".into(), language: String::new() }.encode_to_vec()),
        ("relate", 12, pb::RelateRequest { ontology: "tiny".into(), a: "bakery".into(), b: "place".into(), language: String::new() }.encode_to_vec()),
        ("likelihood", 13, pb::LikelihoodRequest { ontology: "tiny".into(), observed: "shop".into(), seen: vec!["bakery".into(), "church".into()], language: String::new() }.encode_to_vec()),
        ("query-select", 14, pb::QueryRequest { query: "SELECT * WHERE { ?s ?p ?o } LIMIT 5".into(), format: pb::ResultFormat::Tsv as i32, ..Default::default() }.encode_to_vec()),
        ("query-sessions", 14, pb::QueryRequest { query: "SELECT ?g (COUNT(*) AS ?n) WHERE { GRAPH ?g { ?s ?p ?o } } GROUP BY ?g".into(), sessions: vec!["walk".into()], ontologies: vec!["tiny".into()], ..Default::default() }.encode_to_vec()),
        ("query-update", 14, pb::QueryRequest { query: "DELETE WHERE { ?s ?p ?o }".into(), ..Default::default() }.encode_to_vec()),
        ("query-rows", 14, pb::QueryRequest { query: "SELECT * WHERE { ?a ?b ?c . ?d ?e ?f }".into(), row_limit: 3, ..Default::default() }.encode_to_vec()),
    ];
    // ImportMap of the fixture's own export, from the request_conversion harness's world.
    let export = b"@prefix smm: <https://w3id.org/semmap#> .\n".to_vec();
    seeds.push((
        "import-bad",
        2,
        pb::ImportMapRequest { content: export, format: 1, session: Some(create("s4", None)), start_place_id: 1 }
            .encode_to_vec(),
    ));
    let mut out: Vec<(String, Vec<u8>)> =
        seeds.into_iter().map(|(name, sel, body)| (name.to_string(), [&[sel][..], &body].concat())).collect();
    // Every SPARQL seed as a Query request over the fixture's session.
    for (name, text) in query_seeds() {
        let req = pb::QueryRequest {
            query: String::from_utf8(text).unwrap(),
            sessions: vec!["walk".into()],
            ontologies: vec!["tiny".into()],
            format: pb::ResultFormat::Tsv as i32,
            ..Default::default()
        };
        out.push((format!("query-{name}"), [&[14u8][..], &req.encode_to_vec()].concat()));
    }
    out
}

#[test]
#[ignore]
fn write_seed_corpus() {
    for (target, seeds) in
        [("ontology_load", ontology_seeds()), ("sparql_gate", query_seeds()), ("request_conversion", request_seeds())]
    {
        let dir = root().join("corpus").join(target);
        std::fs::create_dir_all(&dir).unwrap();
        for (name, data) in seeds {
            std::fs::write(dir.join(format!("seed-{name}")), data).unwrap();
        }
    }
}
