//! wayglass renders AR navigation overlays for smart glasses.
//!
//! # The pipeline
//!
//! Data flows through the modules in this order; each module's doc says
//! what it takes and what it gives.
//!
//! 1. [`frame`]: WGS84 <-> the local East-North-Up frame in metres that every
//!    later stage works in.
//! 2. [`map`]: an OpenStreetMap extract -> buildings (footprint, name,
//!    height), the walkable street graph, and consolidated intersections
//!    with their paved-area polygons and arms.
//!
//! Later stages (panorama and depth -> point cloud; segmentation of the
//! cloud with the map's polygons; routes and guidance; poses and cameras;
//! overlays; the wgpu renderer) build on these.
//!
//! # Conventions
//!
//! Written once, here, and used everywhere:
//! - Positions are `pos_enu` in metres (x east, y north, z up) around the
//!   map's origin; geodetic input is WGS84 degrees ([`frame::LatLon`]).
//! - Headings and bearings are `heading_deg` / `bearing_deg`: degrees
//!   clockwise from north.
//! - Names carry frames and units: `world_from_camera`, `range_m`.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod camera;
pub mod cloud;
pub mod eval;
pub mod frame;
pub mod guidance;
pub mod map;
pub mod overlay;
pub mod panorama;
pub mod pose;
pub mod render;
pub mod route;
pub mod segment;
pub mod session;
