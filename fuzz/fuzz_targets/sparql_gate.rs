//! cargo fuzz target: see `semmap::fuzz` docs for the harness and its oracle.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| semmap::fuzz::sparql_gate(data));
