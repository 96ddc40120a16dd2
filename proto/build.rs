//! Compiles `farm.proto` for tonic without a system `protoc`: protox parses it in Rust, tonic-prost-build
//! generates the messages, clients and servers, and the descriptor set is written for server reflection.

use std::path::PathBuf;

use prost::Message;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=farm.proto");
    let descriptors = protox::compile(["farm.proto"], ["."])?;
    let out_dir = PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(out_dir.join("tilefarm_descriptor.bin"), descriptors.encode_to_vec())?;
    tonic_prost_build::configure()
        // Chunk payloads are `bytes::Bytes`, so the coordinator sends slices of one shared buffer without copying.
        .bytes(".")
        .compile_fds(descriptors)?;
    Ok(())
}
