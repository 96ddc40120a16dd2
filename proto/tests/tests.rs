//! `farm-proto`'s integration tests, each topic a module of this one test binary.

mod blob_determinism;
mod fuzz_inputs;
