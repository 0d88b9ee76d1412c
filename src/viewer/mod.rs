//! The designer's viewer (`wayglass view`, cargo feature `viewer`): an
//! egui app on the same map, route, overlay scene and wgpu renderer as the
//! command line.
//!
//! Takes a map and a [`ViewerOptions`] (start, destination, panorama
//! folders, style, display); gives a window with the 2D map (pan, zoom,
//! click to set the start, right-click a building or type its name for the
//! destination), the route and its turns, a timeline along it (play,
//! pause, speed), the head's turn and pitch, pose noise, panoramas made in
//! the background, a live style editor, and the first-person preview,
//! exported as PNG (and the route as GeoJSON).
//!
//! - [`model`]: the designer's choices, without UI (tested directly).
//! - [`panos`]: synthetic or on-disk panoramas, prepared off the UI thread.
//! - [`map_view`]: the 2D map.
//! - [`preview`]: the first-person frame into an egui texture.
//! - [`style_editor`]: the style's every field.
//! - [`app`]: the window that ties them together.

pub mod app;
pub mod map_view;
pub mod model;
pub mod panos;
pub mod preview;
pub mod style_editor;

pub use app::{ViewerApp, ViewerOptions};
pub use model::Model;
