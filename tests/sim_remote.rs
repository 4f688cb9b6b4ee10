//! The paper's experiment through the gRPC API (`semmap simulate --server`):
//! every mapped episode a session on a real server on 127.0.0.1:0, every
//! step a Localize call. Same episodes, same engine, doubles unchanged over
//! protobuf: the records and maps must equal the in-process run's exactly,
//! in both modes and for the heading-gain variant; a server whose ontology
//! is not the simulator's is refused.

use std::path::Path;

use oxigraph::model::NamedNode;
use oxigraph::store::Store;
use semmap_ontology::{Ontology, RdfFormat};
use semmap_sim::experiment::{SimParams, Variant, run_experiment, run_experiment_with};
use semmap_sim::remote::RemoteFactory;
use semmap_sim::{World, builtin_worlds, feature_classes};

mod common;
use common::Server;

#[test]
fn the_experiment_through_the_service_equals_the_in_process_run() {
    let path = Path::new("ontologies/urban.ttl");
    let o = Ontology::load_file(&Store::new().unwrap(), NamedNode::new("urn:test:urban").unwrap(), path, None).unwrap();
    let f = feature_classes(&o);
    // One simple and one hard world, one run each: 16 mapped episodes.
    let worlds: Vec<World> = builtin_worlds(&f).unwrap().into_iter().step_by(12).collect();
    let sim = SimParams { runs_per_world: 1, error_levels_deg: vec![1.0, 5.0], seed: 7, ..SimParams::default() };
    let variants = [Variant::preset("default").unwrap(), Variant::preset("heading").unwrap()];

    let local = run_experiment(&o, &worlds, &variants, &sim, &|| {}).unwrap();

    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let server = rt.block_on(Server::start(dir.path()));
    let url = format!("http://{}", server.addr);
    let content = std::fs::read(path).unwrap();
    // The simulator's ontology re-serialised as N-Triples, statements
    // reversed: another document, the same graph, so the same identity.
    let graph = NamedNode::new("urn:test:g").unwrap();
    let quads = semmap_ontology::parse(&content, RdfFormat::Turtle, &graph).unwrap();
    let ntriples: String =
        quads.iter().rev().map(|q| format!("{} {} {} .\n", q.subject, q.predicate, q.object)).collect();
    let hash = semmap_ontology::canonical_hash_of_document(ntriples.as_bytes(), RdfFormat::NTriples).unwrap();
    assert_eq!(hash, semmap_ontology::canonical_hash_of_document(&content, RdfFormat::Turtle).unwrap());
    let factory = RemoteFactory::connect(&url, None, "urban", &hash).unwrap();
    let remote = run_experiment_with(&factory, &o, &worlds, &variants, &sim, &|| {}).unwrap();

    assert_eq!(remote.runs.len(), local.runs.len());
    assert_eq!(local.runs.len(), 2 * 2 * 2 * 2, "worlds × errors × variants × modes");
    for (r, l) in remote.runs.iter().zip(&local.runs) {
        assert_eq!(r, l, "a remote run differs");
    }
    assert_eq!(remote.snapshots, local.snapshots);
    assert_eq!(remote.cells, local.cells);

    // A different ontology under the name is refused before any session.
    let indoor = semmap_ontology::bundled("indoor").unwrap();
    let other = semmap_ontology::canonical_hash_of_document(indoor.as_bytes(), RdfFormat::Turtle).unwrap();
    let e = RemoteFactory::connect(&url, None, "urban", &other).err().expect("refused");
    assert!(e.to_string().contains("is not the simulator's"), "{e}");
    let e = RemoteFactory::connect(&url, None, "no-such", &hash).err().expect("refused");
    assert!(e.to_string().contains("NotFound"), "{e}");
    drop(factory);
    rt.block_on(server.stop());
}
