//! The 2D map: buildings filled (named ones labelled), streets,
//! intersections with their arms, the route with its turns, the start and
//! the pose with its field-of-view wedge. Pans by dragging, zooms with the
//! wheel about the cursor; clicks come back as [`MapEvent`]s.

use egui::{Color32, FontId, Pos2, Rect, Sense, Shape, Stroke, Vec2};
use glam::DVec2;

use crate::frame::dir_from_bearing;
use crate::map::Map;
use crate::overlay::geometry::triangulate;
use crate::route::Route;
use crate::viewer::model::building_at;

/// Most metres per pixel (zoomed out).
pub const MAX_M_PER_PX: f64 = 20.0;
/// Fewest metres per pixel (zoomed in).
pub const MIN_M_PER_PX: f64 = 0.05;
/// Names are drawn below this many metres per pixel.
pub const LABEL_BELOW_M_PER_PX: f64 = 1.0;

/// A building's footprint, triangulated once.
struct BuildingShape {
    /// Vertices, ENU metres.
    vertices: Vec<DVec2>,
    /// Triangles.
    indices: Vec<u32>,
    /// Outline rings, ENU metres.
    rings: Vec<Vec<DVec2>>,
    /// Where its name goes.
    label_at: DVec2,
    /// Its name.
    name: Option<String>,
}

/// What a click on the map asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MapEvent {
    /// A primary click at a point (ENU metres).
    Click(DVec2),
    /// A secondary click at a point (ENU metres).
    SecondaryClick(DVec2),
}

/// What the map draws besides the map itself.
pub struct MapOverlay<'a> {
    /// The route.
    pub route: Option<&'a Route>,
    /// The start (ENU metres).
    pub start_enu: DVec2,
    /// The destination building.
    pub destination: Option<usize>,
    /// The previewed pose: ground position (ENU metres), heading (degrees)
    /// and horizontal field of view (degrees).
    pub pose: Option<(DVec2, f64, f64)>,
    /// The true pose's position when noise moves the previewed one.
    pub true_pos_enu: Option<DVec2>,
    /// Panorama centres (ENU metres).
    pub panos: Vec<DVec2>,
    /// The destination's fill (the style's highlight colour).
    pub destination_colour: Color32,
}

/// The colours of the map's marks, shared by the painting and the legend.
const START: Color32 = Color32::from_rgb(30, 160, 60);
const POSE: Color32 = Color32::from_rgb(230, 110, 0);
const ROUTE: Color32 = Color32::from_rgb(0, 150, 220);
const TURN: Color32 = Color32::from_rgb(0, 90, 160);
/// Opaque in the legend; the outlines on the map are drawn at alpha 150.
const JUNCTION_OUTLINE: Color32 = Color32::from_rgb(230, 170, 20);
const PANORAMA: Color32 = Color32::from_rgb(60, 60, 60);
const TRUE_POSITION: Color32 = Color32::from_rgb(40, 40, 40);

/// A legend row's mark.
enum LegendMark {
    Dot(Color32),
    Ring(Color32),
    Line(Color32),
}

/// The map view: its camera and the map's shapes.
pub struct MapView {
    /// Centre of the view (ENU metres).
    pub centre_enu: DVec2,
    /// Zoom: metres per screen point.
    pub m_per_px: f64,
    /// Whether the view recentres on the pose when the pose moves out of
    /// the view (a view panned away from a pose that stands still stays).
    pub follow_pose: bool,
    followed_enu: Option<DVec2>,
    /// A box (ENU, south-west and north-east corners) to fit the view to
    /// at the next draw, when its size is known: a new route.
    fit_to: Option<(DVec2, DVec2)>,
    /// Whether the legend is drawn.
    pub legend: bool,
    buildings: Vec<BuildingShape>,
    streets: Vec<(Vec<DVec2>, f32, bool)>,
}

impl MapView {
    /// A view of `map` centred on `centre_enu`.
    pub fn new(map: &Map, centre_enu: DVec2) -> Self {
        use geo::InteriorPoint;
        let mut buildings = Vec::with_capacity(map.buildings.len());
        for b in &map.buildings {
            let mut vertices = Vec::new();
            let mut indices = Vec::new();
            let mut rings = Vec::new();
            for poly in &b.footprint.0 {
                if let Some((flat, tris)) = triangulate(poly) {
                    let base = vertices.len() as u32;
                    vertices.extend(flat.chunks_exact(2).map(|p| DVec2::new(p[0], p[1])));
                    indices.extend(tris.iter().map(|&i| base + i as u32));
                }
                for ring in std::iter::once(poly.exterior()).chain(poly.interiors()) {
                    rings.push(ring.0.iter().map(|c| DVec2::new(c.x, c.y)).collect());
                }
            }
            let label_at = b
                .footprint
                .interior_point()
                .map_or(DVec2::ZERO, |p| DVec2::new(p.x(), p.y()));
            buildings.push(BuildingShape {
                vertices,
                indices,
                rings,
                label_at,
                name: b.display_name().map(str::to_owned),
            });
        }
        let streets = map
            .streets
            .iter()
            .map(|s| {
                let pts = s
                    .nodes
                    .iter()
                    .filter_map(|&n| map.graph.nodes.get(n as usize).map(|g| g.pos_enu))
                    .collect();
                (pts, s.width_m as f32, s.is_footway)
            })
            .collect();
        Self {
            centre_enu,
            m_per_px: 0.6,
            follow_pose: true,
            followed_enu: None,
            fit_to: None,
            legend: true,
            buildings,
            streets,
        }
    }

    fn to_screen(&self, rect: Rect, p: DVec2) -> Pos2 {
        let d = (p - self.centre_enu) / self.m_per_px;
        rect.center() + Vec2::new(d.x as f32, -d.y as f32)
    }

    fn to_enu(&self, rect: Rect, s: Pos2) -> DVec2 {
        let d = s - rect.center();
        self.centre_enu + DVec2::new(d.x as f64, -d.y as f64) * self.m_per_px
    }

    /// Fits the view to `points` (a new route) at the next draw, with a
    /// margin; no points, no change.
    pub fn fit(&mut self, points: &[DVec2]) {
        let Some(first) = points.first() else { return };
        let (lo, hi) = points
            .iter()
            .fold((*first, *first), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
        self.fit_to = Some((lo, hi));
    }

    fn apply_fit(&mut self, rect: Rect) {
        let Some((lo, hi)) = self.fit_to.take() else {
            return;
        };
        self.centre_enu = 0.5 * (lo + hi);
        let span = (hi - lo).max(DVec2::splat(20.0));
        let room = (rect.size() - Vec2::splat(60.0)).max(Vec2::splat(32.0));
        self.m_per_px = (span.x / room.x as f64)
            .max(span.y / room.y as f64)
            .clamp(MIN_M_PER_PX, MAX_M_PER_PX);
        // The pose is on the route: following it keeps this view.
        self.followed_enu = None;
    }

    /// The legend: what each mark on the map is.
    fn paint_legend(&self, painter: &egui::Painter, rect: Rect, o: &MapOverlay<'_>) {
        let rows: [(&str, LegendMark); 8] = [
            ("start", LegendMark::Dot(START)),
            ("pose and field of view", LegendMark::Dot(POSE)),
            ("route", LegendMark::Line(ROUTE)),
            ("turn (its way out)", LegendMark::Dot(TURN)),
            ("destination", LegendMark::Dot(o.destination_colour)),
            ("junction outline", LegendMark::Ring(JUNCTION_OUTLINE)),
            ("panorama", LegendMark::Ring(PANORAMA)),
            (
                "true position (with noise)",
                LegendMark::Ring(TRUE_POSITION),
            ),
        ];
        let row_h = 15.0;
        let size = Vec2::new(178.0, row_h * rows.len() as f32 + 8.0);
        let r = Rect::from_min_size(rect.right_top() + Vec2::new(-size.x - 8.0, 8.0), size);
        painter.rect_filled(r, 4.0, Color32::from_rgba_unmultiplied(255, 255, 255, 215));
        for (k, (label, mark)) in rows.iter().enumerate() {
            let y = r.top() + 4.0 + row_h * (k as f32 + 0.5);
            let c = Pos2::new(r.left() + 12.0, y);
            match mark {
                LegendMark::Dot(col) => painter.circle_filled(c, 4.5, *col),
                LegendMark::Ring(col) => painter.circle_stroke(c, 4.0, Stroke::new(1.5, *col)),
                LegendMark::Line(col) => painter.line_segment(
                    [c - Vec2::new(7.0, 0.0), c + Vec2::new(7.0, 0.0)],
                    Stroke::new(4.0, *col),
                ),
            };
            painter.text(
                Pos2::new(r.left() + 26.0, y),
                egui::Align2::LEFT_CENTER,
                *label,
                FontId::proportional(11.0),
                Color32::from_rgb(40, 40, 40),
            );
        }
    }

    /// Zooms by `factor` (above 1 zooms in) keeping `about` fixed on screen.
    pub fn zoom(&mut self, rect: Rect, factor: f64, about: Pos2) {
        if !(factor.is_finite() && factor > 0.0) {
            return;
        }
        let before = self.to_enu(rect, about);
        self.m_per_px = (self.m_per_px / factor).clamp(MIN_M_PER_PX, MAX_M_PER_PX);
        let after = self.to_enu(rect, about);
        self.centre_enu += before - after;
    }

    /// Draws the map into the rest of `ui` and handles panning, zooming and
    /// clicks.
    pub fn show(&mut self, ui: &mut egui::Ui, map: &Map, o: &MapOverlay<'_>) -> Option<MapEvent> {
        let size = ui.available_size().max(Vec2::splat(64.0));
        let (rect, response) = ui.allocate_exact_size(size, Sense::click_and_drag());
        response.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Canvas, true, "Map"));
        self.apply_fit(rect);
        if response.dragged() {
            let d = response.drag_delta();
            self.centre_enu -= DVec2::new(d.x as f64, -d.y as f64) * self.m_per_px;
        }
        if response.hovered() {
            let (zoom, scroll) = ui.input(|i| (i.zoom_delta(), i.smooth_scroll_delta()));
            let factor = zoom as f64 * (scroll.y as f64 * 0.003).exp();
            if (factor - 1.0).abs() > 1e-4 {
                let about = response.hover_pos().unwrap_or(rect.center());
                self.zoom(rect, factor, about);
            }
        }
        if let (true, false, Some((p, _, _))) = (self.follow_pose, response.dragged(), o.pose) {
            let moved = self.followed_enu.is_none_or(|q| (q - p).length() > 1e-3);
            if moved && !rect.shrink(30.0).contains(self.to_screen(rect, p)) {
                self.centre_enu = p;
            }
            self.followed_enu = Some(p);
        }
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 0.0, Color32::from_rgb(236, 234, 228));
        let hovered_building = response
            .hover_pos()
            .map(|s| self.to_enu(rect, s))
            .and_then(|p| building_at(map, p));
        self.paint_streets(&painter, rect);
        self.paint_buildings(&painter, rect, o, hovered_building);
        self.paint_intersections(&painter, rect, map);
        self.paint_route(&painter, rect, map, o);
        if self.m_per_px < LABEL_BELOW_M_PER_PX {
            self.paint_labels(&painter, rect, o.destination);
        }
        // Scale bar.
        let bar_m = nice_length(self.m_per_px * 120.0);
        let px = (bar_m / self.m_per_px) as f32;
        let a = rect.left_bottom() + Vec2::new(12.0, -14.0);
        painter.line_segment(
            [a, a + Vec2::new(px, 0.0)],
            Stroke::new(3.0, Color32::BLACK),
        );
        painter.text(
            a + Vec2::new(px + 6.0, 0.0),
            egui::Align2::LEFT_CENTER,
            format!("{bar_m:.0} m"),
            FontId::proportional(12.0),
            Color32::BLACK,
        );
        if self.legend {
            self.paint_legend(&painter, rect, o);
        }
        let at = |s: Option<Pos2>| s.map(|s| self.to_enu(rect, s));
        if response.clicked() {
            return at(response.interact_pointer_pos()).map(MapEvent::Click);
        }
        if response.secondary_clicked() {
            return at(response.interact_pointer_pos()).map(MapEvent::SecondaryClick);
        }
        None
    }

    fn paint_streets(&self, painter: &egui::Painter, rect: Rect) {
        for (pts, width_m, footway) in &self.streets {
            let w = ((*width_m as f64 / self.m_per_px) as f32).clamp(1.0, 40.0);
            let colour = if *footway {
                Color32::from_rgb(250, 248, 240)
            } else {
                Color32::WHITE
            };
            let line: Vec<Pos2> = pts.iter().map(|p| self.to_screen(rect, *p)).collect();
            if line.len() >= 2 && line.iter().any(|p| rect.expand(200.0).contains(*p)) {
                painter.add(Shape::line(line, Stroke::new(w, colour)));
            }
        }
    }

    fn paint_buildings(
        &self,
        painter: &egui::Painter,
        rect: Rect,
        o: &MapOverlay<'_>,
        hovered: Option<usize>,
    ) {
        let destination = o.destination;
        let mut mesh = egui::Mesh::default();
        let mut strokes = Vec::new();
        for (i, b) in self.buildings.iter().enumerate() {
            let colour = if Some(i) == destination {
                o.destination_colour
            } else if b.name.is_some() {
                Color32::from_rgb(200, 190, 175)
            } else {
                Color32::from_rgb(216, 208, 196)
            };
            let base = mesh.vertices.len() as u32;
            for v in &b.vertices {
                mesh.colored_vertex(self.to_screen(rect, *v), colour);
            }
            mesh.indices.extend(b.indices.iter().map(|k| base + k));
            let stroke = if Some(i) == hovered {
                Stroke::new(2.0, Color32::from_rgb(120, 40, 110))
            } else {
                Stroke::new(0.6, Color32::from_rgb(160, 150, 140))
            };
            for ring in &b.rings {
                let pts: Vec<Pos2> = ring.iter().map(|p| self.to_screen(rect, *p)).collect();
                strokes.push(Shape::closed_line(pts, stroke));
            }
        }
        painter.add(Shape::mesh(mesh));
        painter.extend(strokes);
    }

    fn paint_intersections(&self, painter: &egui::Painter, rect: Rect, map: &Map) {
        let [r, g, b, _] = JUNCTION_OUTLINE.to_array();
        let stroke = Stroke::new(1.0, Color32::from_rgba_unmultiplied(r, g, b, 150));
        let arm = Stroke::new(1.0, Color32::from_rgba_unmultiplied(210, 120, 20, 150));
        for isect in &map.intersections {
            let c = self.to_screen(rect, isect.centre_enu);
            if !rect.expand(100.0).contains(c) {
                continue;
            }
            for part in &isect.polygon.0 {
                let ring: Vec<Pos2> = part
                    .exterior()
                    .0
                    .iter()
                    .map(|p| self.to_screen(rect, DVec2::new(p.x, p.y)))
                    .collect();
                painter.add(Shape::closed_line(ring, stroke));
            }
            for a in &isect.arms {
                painter.line_segment([c, self.to_screen(rect, a.mouth_enu)], arm);
            }
            painter.circle_filled(c, 2.5, Color32::from_rgb(210, 120, 20));
        }
    }

    fn paint_route(&self, painter: &egui::Painter, rect: Rect, map: &Map, o: &MapOverlay<'_>) {
        for p in &o.panos {
            painter.circle_stroke(self.to_screen(rect, *p), 4.0, Stroke::new(1.0, PANORAMA));
        }
        if let Some(r) = o.route {
            let line: Vec<Pos2> = r
                .points_enu
                .iter()
                .map(|p| self.to_screen(rect, *p))
                .collect();
            painter.add(Shape::line(line, Stroke::new(5.0, ROUTE)));
            for (k, t) in r.turns.iter().enumerate() {
                let c = self.to_screen(rect, t.at_enu);
                painter.circle_filled(c, 9.0, TURN);
                painter.text(
                    c,
                    egui::Align2::CENTER_CENTER,
                    format!("{}", k + 1),
                    FontId::proportional(11.0),
                    Color32::WHITE,
                );
                if let Some(isect) = map.intersections.get(t.intersection) {
                    if let Some(a) = isect.arms.get(t.out_arm) {
                        painter.line_segment(
                            [c, self.to_screen(rect, a.mouth_enu)],
                            Stroke::new(3.0, Color32::from_rgb(0, 200, 255)),
                        );
                    }
                }
            }
            if let Some(d) = &r.destination {
                painter.circle_filled(
                    self.to_screen(rect, d.point_enu),
                    6.0,
                    Color32::from_rgb(200, 30, 160),
                );
            }
        }
        painter.circle_filled(self.to_screen(rect, o.start_enu), 7.0, START);
        if let Some(t) = o.true_pos_enu {
            painter.circle_stroke(
                self.to_screen(rect, t),
                5.0,
                Stroke::new(1.5, TRUE_POSITION),
            );
        }
        if let Some((p, heading_deg, hfov_deg)) = o.pose {
            let c = self.to_screen(rect, p);
            let reach_m = 60.0;
            let mut wedge = vec![c];
            for k in 0..=12 {
                let b = heading_deg - hfov_deg / 2.0 + hfov_deg * k as f64 / 12.0;
                wedge.push(self.to_screen(rect, p + dir_from_bearing(b) * reach_m));
            }
            painter.add(Shape::convex_polygon(
                wedge,
                Color32::from_rgba_unmultiplied(255, 140, 0, 60),
                Stroke::new(1.0, POSE),
            ));
            painter.circle_filled(c, 6.0, POSE);
            let tip = self.to_screen(
                rect,
                p + dir_from_bearing(heading_deg) * 8.0 * self.m_per_px,
            );
            painter.line_segment([c, tip], Stroke::new(2.0, Color32::from_rgb(120, 50, 0)));
        }
    }

    fn paint_labels(&self, painter: &egui::Painter, rect: Rect, destination: Option<usize>) {
        for (i, b) in self.buildings.iter().enumerate() {
            let Some(name) = &b.name else {
                continue;
            };
            let p = self.to_screen(rect, b.label_at);
            if !rect.contains(p) {
                continue;
            }
            let colour = if Some(i) == destination {
                Color32::from_rgb(110, 0, 90)
            } else {
                Color32::from_rgb(70, 60, 50)
            };
            painter.text(
                p,
                egui::Align2::CENTER_CENTER,
                name,
                FontId::proportional(11.0),
                colour,
            );
        }
    }
}

/// A round length near `m`: 1, 2 or 5 times a power of ten.
fn nice_length(m: f64) -> f64 {
    let p = 10f64.powf(m.max(1e-3).log10().floor());
    [5.0, 2.0, 1.0]
        .into_iter()
        .map(|k| k * p)
        .find(|&v| v <= m)
        .unwrap_or(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_lengths_and_zoom_about_a_point() {
        assert_eq!(nice_length(72.0), 50.0);
        assert_eq!(nice_length(130.0), 100.0);
        assert_eq!(nice_length(2.5), 2.0);
        let mut v = MapView {
            centre_enu: DVec2::new(10.0, 20.0),
            m_per_px: 1.0,
            follow_pose: true,
            followed_enu: None,
            fit_to: None,
            legend: true,
            buildings: Vec::new(),
            streets: Vec::new(),
        };
        let rect = Rect::from_min_size(Pos2::ZERO, Vec2::new(200.0, 100.0));
        // The point under (150, 50) is 50 m east of the centre.
        let about = Pos2::new(150.0, 50.0);
        assert_eq!(v.to_enu(rect, about), DVec2::new(60.0, 20.0));
        v.zoom(rect, 2.0, about);
        assert_eq!(v.m_per_px, 0.5);
        assert_eq!(v.to_enu(rect, about), DVec2::new(60.0, 20.0));
        assert_eq!(
            v.to_screen(rect, DVec2::new(60.0, 25.0)),
            Pos2::new(150.0, 40.0)
        );
    }
}
