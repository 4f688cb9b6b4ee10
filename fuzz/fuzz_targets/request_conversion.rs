//! cargo fuzz target: see `semmap_grpc::fuzz` for the harness and its oracle.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| semmap_grpc::fuzz::request_conversion(data));
