//! The ontology's costs: a likelihood from the cached relation index vs the
//! same relation by SPARQL queries on the store, and loading throughput
//! (triples/s) on a generated ontology: indexed only, indexed and committed
//! to an in-memory store, and indexed with the version's canonical hash
//! (what LoadOntology runs before it writes to its store).
//!
//! `cargo bench --profile dev --bench ontology`. The loading benchmark uses
//! 100,000 classes under `cargo bench` and 2,000 in test mode (`cargo test
//! --all-targets` runs each benchmark once); `SEMMAP_BENCH_CLASSES`
//! overrides the size.

use std::fmt::Write as _;
use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use oxigraph::io::RdfFormat;
use oxigraph::model::NamedNode;
use oxigraph::store::Store;
use semmap_core::semantics::{ClassRelations, LikelihoodModel, Likelihoods};
use semmap_ontology::{Ontology, Reasoning, relation_by_sparql};

fn likelihood_cached_vs_sparql(c: &mut Criterion) {
    let store = Store::new().unwrap();
    let graph = NamedNode::new("urn:bench:urban").unwrap();
    let o = Ontology::load_file(&store, graph.clone(), Path::new("ontologies/urban.ttl"), None).unwrap();
    let model = Likelihoods::default();
    let bakery = o.resolve_one("bakery", Some("en")).unwrap();
    let shop = o.resolve_one("shop", Some("en")).unwrap();
    let (ia, ib) = (o.class_iri(bakery).to_string(), o.class_iri(shop).to_string());
    assert_eq!(relation_by_sparql(&store, &graph, &ia, &ib).unwrap(), o.relate(bakery, shop));
    let mut g = c.benchmark_group("likelihood");
    g.sample_size(20).measurement_time(Duration::from_secs(2)).warm_up_time(Duration::from_millis(300));
    g.bench_function("cached_index", |b| b.iter(|| black_box(model.likelihood(o.relate(black_box(bakery), shop)))));
    g.bench_function("sparql_queries", |b| {
        b.iter(|| black_box(model.likelihood(relation_by_sparql(&store, &graph, black_box(&ia), &ib).unwrap())))
    });
    g.finish();
}

/// A tree of `n` classes, 10 children per class, each with an English and
/// an Italian label: 4 triples per class (type, subClassOf, 2 labels).
fn generated_ontology(n: usize) -> String {
    let mut s = String::from(
        "@prefix owl: <http://www.w3.org/2002/07/owl#> .\n@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n\
         @prefix g: <https://example.org/gen#> .\n",
    );
    for i in 0..n {
        let _ = write!(s, "g:C{i} a owl:Class ; rdfs:label \"class {i}\"@en , \"classe {i}\"@it");
        if i > 0 {
            let _ = write!(s, " ; rdfs:subClassOf g:C{}", (i - 1) / 10);
        }
        s.push_str(" .\n");
    }
    s
}

fn loading_throughput(c: &mut Criterion) {
    let bench_mode = std::env::args().any(|a| a == "--bench");
    let n: usize = std::env::var("SEMMAP_BENCH_CLASSES").ok().and_then(|v| v.parse().ok()).unwrap_or(if bench_mode {
        100_000
    } else {
        2_000
    });
    let data = generated_ontology(n);
    let store = Store::new().unwrap();
    let graph = NamedNode::new("urn:bench:generated").unwrap();
    let o = Ontology::load(&store, graph.clone(), data.as_bytes(), RdfFormat::Turtle).unwrap();
    assert_eq!(o.class_count(), n);
    let triples = o.triple_count() as u64;
    let mut g = c.benchmark_group("ontology_load");
    g.sample_size(10).measurement_time(Duration::from_secs(5)).warm_up_time(Duration::from_millis(100));
    g.throughput(Throughput::Elements(triples));
    // Each measures the time until the result is there; freeing it (400,000
    // quads, and a whole store) is left out of the timing
    // (`iter_with_large_drop`): it is not what a caller waits for.
    // Parse, validation and the index (from the parsed quads), nothing
    // stored: what turns a document into what localization uses.
    g.bench_function(format!("{n}_classes_{triples}_triples_indexed"), |b| {
        b.iter_with_large_drop(|| Ontology::prepare(data.as_bytes(), RdfFormat::Turtle, graph.clone()).unwrap())
    });
    // The same and the quads committed into an in-memory store.
    g.bench_function(format!("{n}_classes_{triples}_triples"), |b| {
        b.iter_with_large_drop(|| {
            let store = Store::new().unwrap();
            let ontology = Ontology::load(&store, graph.clone(), data.as_bytes(), RdfFormat::Turtle).unwrap();
            (store, ontology)
        })
    });
    // What LoadOntology runs before it stores: parse, index and the
    // version's canonical hash (RDFC-1.0, on a thread beside the index).
    g.bench_function(format!("{n}_classes_{triples}_triples_with_canonical_hash"), |b| {
        b.iter_with_large_drop(|| {
            Ontology::prepare_reasoned(data.as_bytes(), RdfFormat::Turtle, graph.clone(), 64, &[], Reasoning::None)
                .unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, likelihood_cached_vs_sparql, loading_throughput);
criterion_main!(benches);
