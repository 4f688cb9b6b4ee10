//! cargo fuzz target: see `semmap_store::fuzz` for the harness and its oracle.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| semmap_store::fuzz::sparql_gate(data));
