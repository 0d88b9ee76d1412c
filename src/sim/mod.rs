//! The simulator: everything that makes a world for testing the pipeline,
//! apart from the pipeline.
//!
//! Takes the map and a route; gives a world that is not the map
//! ([`world`]: the map moved rigidly; [`realistic`]: detailed outlines,
//! missing and unmapped buildings, set-back tops, a graded terrain with
//! kerbs, streets off the map's, and the [`clutter`] of trees, poles,
//! signs, cars and people), synthetic panoramas ray-cast in it with their
//! exact truth ([`synth`]; in the realistic world taken as Street View
//! takes them), a wearer's walk ([`walk`]), the poses a localiser and the
//! glasses' tracker would report for it ([`localiser`]) and the frames the
//! glasses' camera would see ([`camera_frame`]; in the realistic world
//! [`realistic::glasses_camera_frame`], apart from the panoramas). No module of the pipeline
//! imports this one (a test reads the `use` lines): [`crate::eval`] and the
//! tests drive the pipeline with what it makes, and `wayglass pano synth`
//! writes its panoramas ([`folder`]).

pub mod camera_frame;
pub mod clutter;
pub mod folder;
pub mod localiser;
pub mod realistic;
pub mod synth;
pub mod walk;
pub mod world;
