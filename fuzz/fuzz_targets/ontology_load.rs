//! cargo fuzz target: see `semmap_ontology::fuzz` for the harness and its oracle.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| semmap_ontology::fuzz::ontology_load(data));
