//! The tilefarm wire contract.
//!
//! The gRPC services between clients, the coordinator and workers are defined in `proto/*.proto` and compiled
//! here once the farm exists (issue 5); until then this crate only reserves its place in the workspace.
