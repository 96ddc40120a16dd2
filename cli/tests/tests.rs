//! `farm` as a user runs it: the built binary on real files, each topic a module of this one test binary.

mod render;
mod trace_rays;
