//! Image snapshots, in one binary: the overlay frames (`frames`) and the
//! viewer's window (`viewer`), compared with `snapshots/*.png` under the
//! rules in `tests/common/snapshot.rs`. Both pin llvmpipe GL, whose images
//! the references are, by setting `WGPU_BACKEND=gl` for this process
//! unless it is set; so they live apart from the other integration tests,
//! which take the adapter the machine prefers.
//!
//! `UPDATE_SNAPSHOTS=1 cargo test --test snapshots` rewrites the references.

#[path = "../common/mod.rs"]
mod common;

mod frames;
mod viewer;
