//! wayglass renders AR navigation overlays for smart glasses.
//!
//! # The pipeline
//!
//! Data flows through the modules in this order, and each uses only those
//! before it (a test reads the `use` lines); each module's doc says what
//! it takes and what it gives.
//!
//! 0. [`limits`]: the bounds on every input and the bounded readers at the
//!    edges (file sizes, line lengths, image and frame sizes, map extent,
//!    route and pose counts), in one place.
//! 1. [`frame`]: WGS84 <-> the local East-North-Up frame in metres that every
//!    later stage works in.
//! 2. [`pose`] and [`camera`]: any localiser's pose (JSON Lines, CSV,
//!    COLMAP, NVM), smoothed, or fused with the glasses' own tracking where
//!    the pose carries it, taking in measurements of it
//!    ([`pose::registration`]); and the display's camera.
//! 3. [`map`]: an OpenStreetMap extract -> buildings (footprint, name,
//!    height), the walkable street graph, and consolidated intersections
//!    with their paved-area polygons and arms (and the paved road
//!    junctions no walker turns at).
//! 4. [`panorama`]: a street-level panorama with its depth (Street View
//!    depth maps or 16-bit depth images, from folders).
//! 5. [`cloud`]: a panorama -> its point cloud in the map's frame (PLY I/O).
//! 6. [`segment`]: the footprints laid on the cloud's walls, then the cloud
//!    labelled with the map's ground, intersection, street and building
//!    polygons (and scored against truth); overlapping panoramas' clouds
//!    registered to each other ([`segment::pairs`]), for their poses'
//!    joint correction.
//! 7. [`register`]: the glasses' camera frame matched against the nearest
//!    panorama, measuring the pose's heading (and optionally position).
//! 8. [`route`] and [`guidance`]: a walking route on the street graph (or a
//!    given GPX/GeoJSON/OSRM one) with its turns, and per pose the
//!    guidance state (IMAGO's states plus arrival; a turn done once past
//!    its junction, a wrong arm off route) and the turn's gap.
//! 9. [`draw`]: the draw data one frame is made of (meshes, point sets,
//!    screen shapes, text), between the overlay and the renderer.
//! 10. [`overlay`]: the turn arrow, contour, alarm arrow, destination
//!     highlight and HUD of one frame, as draw data, with a record of what
//!     each layer drew on screen ([`overlay::LayerRecords`]).
//! 11. [`render`]: the headless wgpu renderer that draws it.
//! 12. [`session`]: the one place a pose becomes a frame. It keeps stages
//!     7-11 warm for a stream of poses (the glasses' display pipeline,
//!     `wayglass render` and `stream`, the viewer's preview and eval),
//!     registering the camera frame given with a pose when there is one
//!     ([`session::Session::frame_with_camera`]). Its panoramas are
//!     prepared up front, or by [`session::feed`] on a worker thread as
//!     the walk reaches them (a few held at a time).
//! 13. [`store`] and [`scenes`]: a prepared panorama as a versioned scene
//!     file, kept in a folder or an S3 bucket, so that the glasses load a
//!     prepared scene instead of preparing it as they walk (`--scenes`).
//!
//! After the pipeline, and never imported by it: [`sim`], the simulator
//! (a world that is not the map, synthetic panoramas ray-cast in it, walks,
//! localiser and tracker noise, the glasses' camera); [`eval`], which drives
//! a [`session::Session`] with what `sim` makes and measures the frames it
//! returns against the world's truth, and the guidance against a judge that
//! sees only the true pose and the route ([`eval::judge`]); [`batch`],
//! which plans a manifest of `prepare`, `eval` and `render` jobs into
//! tasks and runs them a shard at a time (under Ray, a Kubernetes Indexed
//! Job or a Slurm array) into a store; and `viewer` (feature `viewer`),
//! the designers' egui app.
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

pub mod limits;
pub mod frame;
pub mod pose;
pub mod camera;
pub mod map;
pub mod panorama;
pub mod cloud;
pub mod segment;
pub mod register;
pub mod route;
pub mod guidance;
pub mod draw;
pub mod overlay;
pub mod render;
pub mod session;
pub mod store;
pub mod scenes;
pub mod sim;
pub mod eval;
pub mod batch;
#[cfg(feature = "viewer")]
pub mod viewer;

/// wayglass's version (the crate's).
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
