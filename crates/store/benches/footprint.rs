//! What a map costs, per place: the engine's `MapState` (RSS), its JSON
//! snapshot as the step log keeps it (bytes, encode and restore time), and
//! its RDF graph as a query or an export makes it on demand
//! (`SessionGraph`: time to make, RSS while held, Turtle, a COUNT query
//! over it). One session of N places made by the engine (a straight walk,
//! every step a new place, two labels each); RSS is the process's VmRSS.
//!
//! `cargo bench --profile dev -p semmap-store --bench footprint` runs
//! N = 10⁵ (`SEMMAP_FOOTPRINT_PLACES` overrides); without `--bench` it is a
//! smoke run with N = 10³.

use std::path::Path;
use std::time::Instant;

use oxigraph::io::RdfFormat;
use semmap_core::mapping::{EngineParams, Leg, MapState, ObservedLabel, Odometry, StateSnapshot, StepInput, localize};
use semmap_ontology::Ontology;
use semmap_store::Storage;
use semmap_store::graph::SessionGraph;
use semmap_store::rdf::SessionMeta;

fn rss_bytes() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|kb| kb.parse::<f64>().ok())
        .unwrap_or(0.0)
        * 1024.0
}

/// A map of `n` places made by the engine: every step 150 m on, so every
/// step makes a place; two labels a step.
fn walked_map(ontology: &Ontology, n: usize) -> MapState {
    let params = EngineParams::default();
    let words = ["bakery", "church", "pharmacy", "school", "cinema", "fountain", "bus stop", "pizzeria"];
    let mut state = MapState::new();
    for i in 0..n {
        let legs = if i == 0 { vec![] } else { vec![Leg::new(0.0, 150.0)] };
        let labels = [words[i % words.len()], words[(i / 3) % words.len()]]
            .iter()
            .map(|w| ObservedLabel {
                class: ontology.resolve_one(w, Some("en")).expect("bundled word"),
                word: w.to_string(),
            })
            .collect();
        localize(&params, ontology.relations(), &mut state, &StepInput { odometry: Odometry::Legs(legs), labels })
            .expect("step");
    }
    assert_eq!(state.map.len(), n, "every step made a place");
    state
}

fn meta() -> SessionMeta {
    SessionMeta {
        id: "footprint".into(),
        ontology_name: "urban".into(),
        ontology_version: 1,
        ontology_hash: "0".repeat(64),
        params: EngineParams::default(),
        language: "en".into(),
        created_at: "2026-01-01T00:00:00.000Z".into(),
        origin: None,
    }
}

fn main() {
    let full = std::env::args().any(|a| a == "--bench");
    let n: usize = std::env::var("SEMMAP_FOOTPRINT_PLACES").ok().and_then(|v| v.parse().ok()).unwrap_or(if full {
        100_000
    } else {
        1_000
    });
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let ontology = Ontology::read_file(&root.join("ontologies/urban.ttl"), None).expect("urban.ttl");
    let rss0 = rss_bytes();
    let state = walked_map(&ontology, n);
    let map_rss = rss_bytes() - rss0;
    let meta = meta();
    println!("stored map footprint, N = {n} places, {} transitions", state.map.transitions().len());
    println!("engine's MapState: {:.0} B RSS per place", map_rss / n as f64);
    // The state as a snapshot would keep it (JSON of StateSnapshot).
    let t = Instant::now();
    let snapshot = serde_json::to_vec(&StateSnapshot::from(&state)).expect("serialise");
    let encode = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let restored: StateSnapshot = serde_json::from_slice(&snapshot).expect("parse");
    let restored = MapState::try_from(restored).expect("restore");
    let decode = t.elapsed().as_secs_f64();
    assert_eq!(restored.map.len(), n);
    println!(
        "snapshot (JSON): {:.0} B per place; encode {:.2} µs/place, parse + restore {:.2} µs/place",
        snapshot.len() as f64 / n as f64,
        encode * 1e6 / n as f64,
        decode * 1e6 / n as f64
    );

    // The session's RDF graph, made on demand for a query or an export
    // (nothing of it is stored): what making it costs, and its memory while
    // a query holds it.
    let before = rss_bytes();
    let t = Instant::now();
    let graph = SessionGraph::new(&meta, &state, &ontology);
    let make = t.elapsed().as_secs_f64();
    let grown = rss_bytes() - before;
    let t = Instant::now();
    let turtle = graph.serialize(RdfFormat::Turtle).expect("serialise");
    let serialise = t.elapsed().as_secs_f64();
    let storage = Storage::in_memory().expect("in-memory store");
    let mut graphs = semmap_store::QueryGraphs::default();
    let graph = std::sync::Arc::new(graph);
    graphs.add_session(graph.clone());
    let t = Instant::now();
    let out = storage
        .query(
            "PREFIX smm: <https://w3id.org/semmap/vocab#> SELECT (COUNT(?p) AS ?n) WHERE { ?p a smm:Place }",
            &graphs,
            Some(semmap_store::query::ResultFormat::Csv),
            semmap_store::query::Limits::new(10, 1 << 20, std::time::Duration::from_secs(60)),
            semmap_store::query::CancellationToken::new(),
        )
        .expect("query");
    let count = t.elapsed().as_secs_f64();
    assert!(String::from_utf8_lossy(&out.data).contains(&n.to_string()), "the query counts every place");
    println!(
        "session graph (made on demand): {} triples ({:.1} per place); make {:.1} µs/place, RSS +{:.0} B/place \
         while held; Turtle {:.1} µs/place ({:.0} B/place); COUNT of places {:.1} ms",
        graph.len(),
        graph.len() as f64 / n as f64,
        make * 1e6 / n as f64,
        grown / n as f64,
        serialise * 1e6 / n as f64,
        turtle.len() as f64 / n as f64,
        count * 1e3
    );
}
