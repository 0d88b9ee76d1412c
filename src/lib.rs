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
//! 3. [`panorama`]: a street-level panorama with its depth (Street View
//!    depth maps, 16-bit depth images, or synthetic street view ray-cast
//!    from the map with exact truth).
//! 4. [`cloud`]: a panorama -> its point cloud in the map's frame (PLY I/O).
//! 5. [`segment`]: the footprints laid on the cloud's walls, then the cloud
//!    labelled with the map's ground, intersection, street and building
//!    polygons (and scored against truth).
//! 6. [`route`] and [`guidance`]: a walking route on the street graph (or a
//!    given GPX/GeoJSON/OSRM one) with its turns, and per pose the
//!    guidance state (IMAGO's states plus arrival; a turn done once past
//!    its junction, a wrong arm off route) and the turn's gap.
//! 7. [`pose`] and [`camera`]: any localiser's pose (JSON Lines, CSV,
//!    COLMAP, NVM), smoothed, or fused with the glasses' own tracking where
//!    the pose carries it, its heading (and optionally position) refined by
//!    registering the glasses' camera frame against the nearest panorama
//!    ([`pose::register`]), and the display's camera.
//! 8. [`overlay`]: the turn arrow, contour, alarm arrow, destination
//!    highlight and HUD of one frame, as draw data, with a record of what
//!    each layer drew on screen ([`overlay::LayerRecords`]).
//! 9. [`render`]: the headless wgpu renderer that draws it.
//!
//! [`session`] keeps stages 6-9 warm for a stream of poses (the glasses'
//! display pipeline, `wayglass render` and `stream`), registering the
//! camera frame given with a pose when there is one
//! ([`session::Session::frame_with_camera`]); [`eval`] measures the
//! overlays against ground truth, the guidance against a judge that sees
//! only the true pose and the route ([`eval::judge`]); `viewer` (feature `viewer`) is the
//! designers' egui app.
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
pub mod sim;
#[cfg(feature = "viewer")]
pub mod viewer;
