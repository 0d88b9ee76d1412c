//! The integration tests, in one binary: one link of the whole dependency
//! tree instead of one per file, which kept the test build within CI's disk
//! and time. Each module is one area (its own doc says which).
//!
//! The GL-pinned image snapshots are in `tests/snapshots/`: they choose
//! the backend for their whole process.

#[path = "../common/mod.rs"]
mod common;

mod batch;
mod cli_map;
mod cli_pano;
mod cli_render;
mod cli_route;
mod cli_segment;
mod docs_examples;
mod embedding;
mod eval;
mod feed;
mod fuzz_corpus;
mod guidance_judge;
mod hostile;
mod junctions;
mod layout;
mod map_model;
mod osm_formats;
mod overlays;
mod panorama_cloud;
mod realistic;
mod register;
mod render;
mod route_guidance;
mod segment_quality;
mod shaders;
