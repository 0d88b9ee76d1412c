//! Fuzz target `scene_file`: see `tests/common/readers.rs`.
#![no_main]

use libfuzzer_sys::fuzz_target;

#[path = "../../tests/common/readers.rs"]
#[allow(dead_code)]
mod readers;

fuzz_target!(|data: &[u8]| readers::run("scene_file", data));
