//! The semantic core's ontology layer on real oxigraph stores: the bundled
//! ontologies, the paper's relation values, label resolution, typed errors,
//! and the relation index checked against per-pair SPARQL.

use std::path::{Path, PathBuf};

use oxigraph::io::RdfFormat;
use oxigraph::model::NamedNode;
use oxigraph::store::Store;
use semmap_core::semantics::{ClassRelations, LikelihoodModel, PaperTable, Relation};
use semmap_ontology::{Ontology, OntologyError, OntologyWarning, format_from_name, relation_by_sparql};

fn path(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn graph(name: &str) -> NamedNode {
    NamedNode::new(format!("urn:semmap:test:{name}")).unwrap()
}

fn load(rel: &str) -> (Store, Ontology) {
    let store = Store::new().unwrap();
    let o = Ontology::load_file(&store, graph("o"), &path(rel), None).unwrap();
    (store, o)
}

fn rel(o: &Ontology, a: &str, b: &str) -> Relation {
    o.relate(o.resolve_one(a, Some("en")).unwrap(), o.resolve_one(b, Some("en")).unwrap())
}

#[test]
fn bundled_ontologies_load_cleanly_without_cycles() {
    for (file, iri) in [
        ("ontologies/urban.ttl", "https://w3id.org/semmap/ontology/urban"),
        ("ontologies/indoor.ttl", "https://w3id.org/semmap/ontology/indoor"),
    ] {
        let (_, o) = load(file);
        assert!(o.class_count() >= 40, "{file}: {} classes", o.class_count());
        assert!((3..=4).contains(&o.max_depth()), "{file}: depth {}", o.max_depth());
        assert_eq!(o.iri(), Some(iri));
        assert_eq!(o.version(), Some("1.0.0"));
        assert!(o.warnings().is_empty(), "{file}: {:?}", o.warnings());
        // Every class has an English and an Italian label.
        for c in o.classes() {
            for lang in ["en", "it"] {
                assert!(c.labels.iter().any(|(_, l)| l == lang), "{file}: {} has no @{lang} label", c.iris[0]);
            }
        }
    }
}

#[test]
fn the_papers_relations_and_likelihoods_on_urban() {
    let (_, o) = load("ontologies/urban.ttl");
    let table = PaperTable::default();
    let cases = [
        ("Shop", "Shop", Relation::Same, 1.0),
        ("Supermarket", "Shop", Relation::Child, 0.5),
        ("Shop", "Supermarket", Relation::Parent, 0.5),
        ("Supermarket", "Bakery", Relation::Sibling, 0.25),
        ("Clinic", "Hospital", Relation::Sibling, 0.25),
        ("Pizzeria", "Clinic", Relation::Unrelated, 0.05),
        ("Church", "Shop", Relation::Unrelated, 0.05),
        // A grandparent scores as unrelated under the literal rule.
        ("Amenity", "Bakery", Relation::Ancestor { hops: 2 }, 0.05),
        ("Bakery", "Amenity", Relation::Descendant { hops: 2 }, 0.05),
        // Top-level categories share only the root: not siblings.
        ("Amenity", "Transport", Relation::Unrelated, 0.05),
        // Multiple inheritance: a Pharmacy is a Shop and a HealthFacility.
        ("Pharmacy", "Clinic", Relation::Sibling, 0.25),
        ("Pharmacy", "Bakery", Relation::Sibling, 0.25),
        ("HealthFacility", "Pharmacy", Relation::Parent, 0.5),
        // owl:equivalentClass is the same class.
        ("Gelateria", "IceCreamShop", Relation::Same, 1.0),
    ];
    for (a, b, expected, likelihood) in cases {
        let r = rel(&o, a, b);
        assert_eq!(r, expected, "{a} / {b}");
        assert_eq!(table.likelihood(r), likelihood, "{a} / {b}");
    }
}

#[test]
fn synonyms_italian_labels_and_local_names_resolve() {
    let (_, o) = load("ontologies/urban.ttl");
    let iri = |label: &str, lang: Option<&str>| o.class_iri(o.resolve_one(label, lang).unwrap()).to_string();
    let u = |local: &str| format!("https://w3id.org/semmap/ontology/urban#{local}");
    assert_eq!(iri("chemist", None), u("Pharmacy"));
    assert_eq!(iri("stoplight", None), u("TrafficLights"));
    assert_eq!(iri("  traffic   LIGHTS ", None), u("TrafficLights"));
    assert_eq!(iri("Semaforo", Some("it")), u("TrafficLights"));
    assert_eq!(iri("panetteria", Some("it")), u("Bakery"));
    assert_eq!(iri("trafficlights", None), u("TrafficLights"));
    assert_eq!(iri(&u("Church"), None), u("Church"));
    assert_eq!(o.display_label(o.resolve_one("bakery", None).unwrap(), Some("it")), "Panetteria");
    let (_, indoor) = load("ontologies/indoor.ttl");
    let i = |l: &str| indoor.class_iri(indoor.resolve_one(l, None).unwrap()).to_string();
    assert_eq!(i("lift"), "https://w3id.org/semmap/ontology/indoor#Elevator");
    assert_eq!(i("estintore"), "https://w3id.org/semmap/ontology/indoor#FireExtinguisher");
}

#[test]
fn unknown_and_empty_labels_are_typed_errors_with_suggestions() {
    let (_, o) = load("ontologies/urban.ttl");
    match o.resolve("bakrey", None) {
        Err(OntologyError::UnknownLabel { label, suggestions }) => {
            assert_eq!(label, "bakrey");
            assert_eq!(suggestions.first().map(String::as_str), Some("Bakery"), "{suggestions:?}");
        }
        other => panic!("expected UnknownLabel, got {other:?}"),
    }
    assert!(matches!(o.resolve("   ", None), Err(OntologyError::EmptyLabel { .. })));
}

#[test]
fn a_subclass_cycle_is_one_class_with_a_warning_not_a_refusal() {
    // A ⊑ C ⊑ B ⊑ A: in OWL the three are equivalent; Root stays above them.
    let store = Store::new().unwrap();
    let o = Ontology::load_file(&store, graph("c"), &path("tests/data/cycle.ttl"), None).unwrap();
    let merged: Vec<&OntologyWarning> =
        o.warnings().iter().filter(|w| matches!(w, OntologyWarning::CycleMerged { .. })).collect();
    let [OntologyWarning::CycleMerged { classes, count }] = merged.as_slice() else { panic!("{:?}", o.warnings()) };
    let names: Vec<&str> = classes.iter().map(|c| c.rsplit('#').next().unwrap()).collect();
    assert_eq!((names, *count), (vec!["A", "B", "C"], 3));
    assert!(merged[0].to_string().contains("taken as one class"), "{}", merged[0]);
    let id = |n: &str| o.resolve_one(n, None).unwrap();
    assert_eq!(id("A"), id("B"));
    assert_eq!(id("B"), id("C"));
    assert_eq!(o.relations().relate(id("A"), id("C")), Relation::Same);
    assert_eq!(o.relations().relate(id("Root"), id("B")), Relation::Parent);
    assert_eq!(o.classes().len(), 2, "Root and the merged class");
    // A cycle that closes through owl:equivalentClass: one class too.
    let o = Ontology::load_file(&store, graph("ce"), &path("tests/data/bad/cycle_equivalent.ttl"), None).unwrap();
    assert_eq!(o.classes().len(), 1, "{:?}", o.classes());
    // DBpedia's own: dbo:Case ⊑ dbo:LegalCase ⊑ dbo:Case, under dbo:UnitOfWork.
    let dbo = "@prefix owl: <http://www.w3.org/2002/07/owl#> .\n\
               @prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n\
               @prefix dbo: <http://dbpedia.org/ontology/> .\n\
               dbo:UnitOfWork a owl:Class .\n\
               dbo:Case a owl:Class ; rdfs:subClassOf dbo:UnitOfWork , dbo:LegalCase .\n\
               dbo:LegalCase a owl:Class ; rdfs:subClassOf dbo:Case .\n\
               dbo:SupremeCourtOfTheUnitedStatesCase a owl:Class ; rdfs:subClassOf dbo:LegalCase .\n";
    let o = Ontology::read(dbo.as_bytes(), RdfFormat::Turtle).unwrap();
    let id = |n: &str| o.resolve_one(n, None).unwrap();
    assert_eq!(o.relations().relate(id("Case"), id("LegalCase")), Relation::Same);
    assert_eq!(o.relations().relate(id("Case"), id("SupremeCourtOfTheUnitedStatesCase")), Relation::Parent);
    assert_eq!(
        o.relations().relate(id("UnitOfWork"), id("SupremeCourtOfTheUnitedStatesCase")),
        Relation::Ancestor { hops: 2 }
    );
}

#[test]
fn empty_files_and_non_rdf_are_typed_errors() {
    let store = Store::new().unwrap();
    assert!(matches!(
        Ontology::load_file(&store, graph("e"), &path("tests/data/empty.ttl"), None),
        Err(OntologyError::NoClasses)
    ));
    match Ontology::load_file(&store, graph("n"), &path("tests/data/not_rdf.ttl"), None) {
        Err(OntologyError::Syntax { line, column, .. }) => {
            assert_eq!(line, 3);
            assert!(column >= 1);
        }
        other => panic!("expected Syntax, got {other:?}"),
    }
    assert!(matches!(format_from_name("map.xlsx"), Err(OntologyError::UnknownFormat { .. })));
    // Nothing of the rejected loads reached the store.
    assert!(store.is_empty().unwrap());
}

#[test]
fn a_rejected_reload_leaves_the_previous_ontology_in_place() {
    let store = Store::new().unwrap();
    let g = graph("keep");
    Ontology::load_file(&store, g.clone(), &path("tests/data/small.ttl"), None).unwrap();
    let before = store.len().unwrap();
    assert!(Ontology::load_file(&store, g.clone(), &path("tests/data/not_rdf.ttl"), None).is_err());
    assert_eq!(store.len().unwrap(), before);
    let again = Ontology::from_store(&store, g.clone()).unwrap();
    assert!(again.resolve("Bakery", None).is_ok());
    // A document that parses but that the index refuses (triples, no class):
    // its quads were written beside the index, and are rolled back.
    let no_classes = b"<urn:x:a> <urn:x:b> <urn:x:c> .\n<urn:x:a> <http://www.w3.org/2000/01/rdf-schema#label> \"a\" .";
    match Ontology::load(&store, g.clone(), no_classes, RdfFormat::NTriples) {
        Err(OntologyError::NoClasses) => {}
        other => panic!("expected NoClasses, got {other:?}"),
    }
    assert_eq!(store.len().unwrap(), before);
    assert!(Ontology::from_store(&store, g).unwrap().resolve("Bakery", None).is_ok());
}

#[test]
fn equivalence_anonymous_superclasses_and_ambiguity_in_a_small_ontology() {
    let (_, o) = load("tests/data/small.ttl");
    assert_eq!(rel(&o, "Boulangerie", "Bakery"), Relation::Same);
    assert_eq!(rel(&o, "Sourdough bakery", "Boulangerie"), Relation::Child);
    assert_eq!(rel(&o, "Deli", "Bakery"), Relation::Sibling);
    assert_eq!(rel(&o, "Food", "Shop"), Relation::Unrelated);
    // owl:Thing and the restriction are not parents.
    let restricted = o.resolve_one("Restricted", None).unwrap();
    assert_eq!(o.relations().parents(restricted).len(), 1);
    // ... and the load says what it left out.
    let kinds = o.warnings().iter().find_map(|w| match w {
        OntologyWarning::Expressions { kinds } => Some(kinds.clone()),
        _ => None,
    });
    assert_eq!(kinds, Some(vec![("owl:Restriction".to_string(), 1)]));
    let text = o.warnings().iter().find(|w| matches!(w, OntologyWarning::Expressions { .. })).unwrap().to_string();
    assert!(text.starts_with("1 superclasses are class expressions (1 owl:Restriction)"), "{text}");
    // "shop"@fr names another class: a warning, and English wins for en.
    assert!(o.warnings().iter().any(|w| matches!(w, OntologyWarning::AmbiguousLabel { label, .. } if label == "shop")));
    assert_eq!(o.class_iri(o.resolve_one("shop", Some("en")).unwrap()), "http://example.org/small#Shop");
    assert_eq!(o.class_iri(o.resolve_one("shop", Some("fr")).unwrap()), "http://example.org/small#Ambiguous");
}

#[test]
fn every_format_gives_the_same_relations() {
    // Serialise the small ontology to each format with oxigraph and reload.
    let (store, o) = load("tests/data/small.ttl");
    for format in
        [RdfFormat::NTriples, RdfFormat::RdfXml, RdfFormat::JsonLd { profile: oxigraph::io::JsonLdProfileSet::empty() }]
    {
        let mut bytes = Vec::new();
        store.dump_graph_to_writer(o.graph(), format, &mut bytes).unwrap();
        let other = Store::new().unwrap();
        let o2 = Ontology::load(&other, graph("f"), &bytes, format).unwrap();
        assert_eq!(o2.class_count(), o.class_count(), "{format}");
        assert_eq!(o2.relations(), o.relations(), "{format}");
    }
}

#[test]
fn rocksdb_store_survives_reopening() {
    let dir = tempfile::tempdir().unwrap();
    let g = graph("urban");
    let before = {
        let store = Store::open(dir.path()).unwrap();
        let o = Ontology::load_file(&store, g.clone(), &path("ontologies/urban.ttl"), None).unwrap();
        rel(&o, "Supermarket", "Bakery")
    };
    let store = Store::open(dir.path()).unwrap();
    let o = Ontology::from_store(&store, g).unwrap();
    assert_eq!(rel(&o, "Supermarket", "Bakery"), before);
    assert!(o.class_count() >= 40);
}

/// The index must give, for every pair of IRIs (equivalent IRIs included),
/// exactly what the SPARQL definitions give when asked pair by pair.
#[test]
fn relation_index_equals_per_pair_sparql_on_both_bundled_ontologies() {
    for file in ["ontologies/urban.ttl", "ontologies/indoor.ttl", "tests/data/small.ttl"] {
        let (store, o) = load(file);
        let iris: Vec<&str> = o.classes().iter().flat_map(|c| c.iris.iter().map(String::as_str)).collect();
        let mut checked = 0;
        for a in &iris {
            for b in &iris {
                let from_index = o.relate(o.class_of_iri(a).unwrap(), o.class_of_iri(b).unwrap());
                let from_sparql = relation_by_sparql(&store, o.graph(), a, b).unwrap();
                assert_eq!(from_index, from_sparql, "{file}: {a} / {b}");
                checked += 1;
            }
        }
        assert_eq!(checked, iris.len() * iris.len());
    }
}

#[test]
fn words_people_say_name_schema_org_style_classes() {
    // schema.org's labels are the CamelCase names; its "Or" names are two
    // things people say.
    let ttl = "@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n\
               @prefix schema: <https://schema.org/> .\n\
               schema:LocalBusiness a rdfs:Class ; rdfs:label \"LocalBusiness\" .\n\
               schema:FoodEstablishment a rdfs:Class ; rdfs:label \"FoodEstablishment\" ; rdfs:subClassOf schema:LocalBusiness .\n\
               schema:CafeOrCoffeeShop a rdfs:Class ; rdfs:label \"CafeOrCoffeeShop\" ; rdfs:subClassOf schema:FoodEstablishment .\n\
               schema:BarOrPub a rdfs:Class ; rdfs:label \"BarOrPub\" ; rdfs:subClassOf schema:FoodEstablishment .\n\
               schema:Bakery a rdfs:Class ; rdfs:label \"Bakery\" ; rdfs:subClassOf schema:FoodEstablishment .\n";
    let o = Ontology::read(ttl.as_bytes(), RdfFormat::Turtle).unwrap();
    let iri = |said: &str| o.class_iri(o.resolve_one(said, Some("en")).unwrap()).to_string();
    assert_eq!(iri("coffee shop"), "https://schema.org/CafeOrCoffeeShop");
    assert_eq!(iri("Cafe"), "https://schema.org/CafeOrCoffeeShop");
    assert_eq!(iri("cafe or coffee shop"), "https://schema.org/CafeOrCoffeeShop");
    assert_eq!(iri("pub"), "https://schema.org/BarOrPub");
    assert_eq!(iri("food establishment"), "https://schema.org/FoodEstablishment");
    let id = |said: &str| o.resolve_one(said, None).unwrap();
    // Under FoodEstablishment (itself under the root LocalBusiness): siblings.
    assert_eq!(o.relations().relate(id("pub"), id("coffee shop")), Relation::Sibling);
    assert!(o.warnings().is_empty(), "{:?}", o.warnings());
}

#[test]
fn n_quads_and_trig_load_every_graph_or_the_chosen_ones_as_one_ontology() {
    // Two graphs and the default graph, as a vocabulary package ships them.
    let nq = "<http://e/A> <http://www.w3.org/1999/02/22-rdf-syntax-ns#type> <http://www.w3.org/2002/07/owl#Class> <http://e/g1> .\n\
              <http://e/B> <http://www.w3.org/2000/01/rdf-schema#subClassOf> <http://e/A> <http://e/g1> .\n\
              <http://e/C> <http://www.w3.org/2000/01/rdf-schema#subClassOf> <http://e/A> <http://e/g2> .\n\
              <http://e/D> <http://www.w3.org/1999/02/22-rdf-syntax-ns#type> <http://www.w3.org/2002/07/owl#Class> .\n";
    let g = graph("q");
    let (all, quads) = Ontology::prepare_selected(nq.as_bytes(), RdfFormat::NQuads, g.clone(), 100, &[]).unwrap();
    assert_eq!(all.classes().len(), 4, "A, B, C from both graphs and D from the default graph");
    assert!(quads.iter().all(|q| q.graph_name == g.clone().into()), "one ontology, in its own graph");
    let id = |o: &Ontology, n: &str| o.resolve_one(n, None).unwrap();
    assert_eq!(all.relations().relate(id(&all, "B"), id(&all, "C")), Relation::Unrelated, "children of the root A");
    let (one, _) =
        Ontology::prepare_selected(nq.as_bytes(), RdfFormat::NQuads, g.clone(), 100, &["http://e/g1".into()]).unwrap();
    assert_eq!(one.classes().len(), 2, "A and B only");
    let (dflt, _) =
        Ontology::prepare_selected(nq.as_bytes(), RdfFormat::NQuads, g.clone(), 100, &[String::new()]).unwrap();
    assert_eq!(dflt.classes().len(), 1, "D, the default graph's");
    match Ontology::prepare_selected(nq.as_bytes(), RdfFormat::NQuads, g.clone(), 100, &["http://e/nope".into()]) {
        Err(e @ OntologyError::UnknownGraph { .. }) => {
            let text = e.to_string();
            assert!(text.contains("http://e/nope") && text.contains("http://e/g2"), "{text}");
        }
        other => panic!("expected UnknownGraph, got {other:?}"),
    }
    assert!(matches!(
        Ontology::prepare_selected(
            b"<http://e/A> a <http://www.w3.org/2002/07/owl#Class> .",
            RdfFormat::Turtle,
            g.clone(),
            100,
            &["x".into()]
        ),
        Err(OntologyError::GraphsOfTriples { .. })
    ));
    let trig = "@prefix owl: <http://www.w3.org/2002/07/owl#> .\n\
                @prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n\
                <http://e/g1> { <http://e/A> a owl:Class . <http://e/B> rdfs:subClassOf <http://e/A> . }\n\
                <http://e/g2> { <http://e/C> rdfs:subClassOf <http://e/B> . }\n";
    let (t, _) = Ontology::prepare_selected(trig.as_bytes(), RdfFormat::TriG, g, 100, &[]).unwrap();
    assert_eq!(t.relations().relate(id(&t, "A"), id(&t, "C")), Relation::Ancestor { hops: 2 }, "across the graphs");
    assert_eq!(format_from_name("dbo.nq").unwrap(), RdfFormat::NQuads);
    assert_eq!(format_from_name("vocab.trig").unwrap(), RdfFormat::TriG);
}
