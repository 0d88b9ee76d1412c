//! The style editor: every colour (picker, hex and alpha), size, font and
//! threshold of [`Style`], section by section as in the style file.

use egui::{Slider, Ui};

use crate::overlay::Style;
use crate::render::text::Weight;

pub use crate::overlay::style::{colour_to_hex as to_hex, parse_hex_colour as from_hex};

/// One colour: a picker, its hex code (editable) and an alpha slider.
fn colour_row(ui: &mut Ui, label: &str, c: &mut [f32; 4]) -> bool {
    let mut changed = false;
    ui.horizontal(|ui| {
        let name = ui.label(label);
        // The picker goes through HSVA and back: take its value only when
        // the designer changed it, so an untouched colour stays exact.
        let mut picked = *c;
        if ui
            .color_edit_button_rgba_unmultiplied(&mut picked)
            .changed()
        {
            *c = picked;
            changed = true;
        }
        let id = ui.scope_id().with(label).with("hex");
        let mut text = ui
            .data_mut(|d| d.get_temp::<String>(id))
            .unwrap_or_else(|| to_hex(*c));
        let resp = ui.add(
            egui::TextEdit::singleline(&mut text)
                .desired_width(78.0)
                .id(id.with("edit")),
        );
        let resp = resp.labelled_by(name.id).on_hover_text("#rrggbbaa");
        if resp.changed() {
            if let Some(v) = from_hex(&text) {
                *c = v;
                changed = true;
            }
        }
        if resp.has_focus() {
            ui.data_mut(|d| d.insert_temp(id, text));
        } else {
            ui.data_mut(|d| d.remove::<String>(id));
        }
    });
    changed |= ui
        .add(Slider::new(&mut c[3], 0.0..=1.0).text(format!("{label} alpha")))
        .changed();
    changed
}

fn slider(ui: &mut Ui, v: &mut f64, range: std::ops::RangeInclusive<f64>, label: &str) -> bool {
    ui.add(Slider::new(v, range).text(label)).changed()
}

fn slider32(ui: &mut Ui, v: &mut f32, range: std::ops::RangeInclusive<f32>, label: &str) -> bool {
    ui.add(Slider::new(v, range).text(label)).changed()
}

/// Draws the editor; returns whether the style changed. The result always
/// passes [`Style::validate`] (ordered thresholds are kept ordered).
pub fn style_editor(ui: &mut Ui, style: &mut Style) -> bool {
    let mut ch = false;
    egui::CollapsingHeader::new("Arrow")
        .default_open(true)
        .show(ui, |ui| {
            let a = &mut style.arrow;
            use crate::overlay::style::ArrowKind;
            egui::ComboBox::from_label("arrow kind")
                .selected_text(match a.kind {
                    ArrowKind::Raised => "raised",
                    ArrowKind::Ground => "ground",
                })
                .show_ui(ui, |ui| {
                    ch |= ui
                        .selectable_value(&mut a.kind, ArrowKind::Raised, "raised")
                        .changed();
                    ch |= ui
                        .selectable_value(&mut a.kind, ArrowKind::Ground, "ground")
                        .changed();
                });
            ch |= slider(ui, &mut a.within_m, 5.0..=100.0, "shown within m");
            ch |= colour_row(ui, "arrow colour", &mut a.colour);
            ch |= colour_row(ui, "arrow outline", &mut a.outline);
            ch |= slider32(ui, &mut a.hidden_alpha, 0.0..=1.0, "hidden: fill alpha");
            ch |= colour_row(ui, "hidden: outline", &mut a.hidden_outline);
            ch |= slider(ui, &mut a.raise_m, 0.1..=3.0, "raised: height m");
            ch |= slider(ui, &mut a.length_m, 0.3..=5.0, "raised: length m");
            ch |= slider(ui, &mut a.tilt_deg, 0.0..=90.0, "raised: tilt deg");
            ch |= slider(
                ui,
                &mut a.min_size_fraction,
                0.02..=0.5,
                "raised: min / frame",
            );
            ch |= slider(
                ui,
                &mut a.max_size_fraction,
                0.02..=1.0,
                "raised: max / frame",
            );
            ch |= slider32(ui, &mut a.shade, 0.0..=1.0, "raised: side shade");
            if a.min_size_fraction > a.max_size_fraction {
                a.max_size_fraction = a.min_size_fraction;
            }
            ch |= slider(ui, &mut a.width_fraction, 0.05..=1.0, "width / arm width");
            ch |= slider(ui, &mut a.min_width_m, 0.2..=5.0, "min width m");
            ch |= slider(ui, &mut a.max_width_m, 0.2..=8.0, "max width m");
            ch |= slider(ui, &mut a.lift_m, 0.0..=0.5, "lift m");
            ch |= ui
                .checkbox(&mut a.straight_chevron, "chevron on straight stretches")
                .changed();
            if a.min_width_m > a.max_width_m {
                a.max_width_m = a.min_width_m;
            }
        });
    egui::CollapsingHeader::new("Contour").show(ui, |ui| {
        let c = &mut style.contour;
        ch |= colour_row(ui, "contour colour", &mut c.colour);
        ch |= slider(ui, &mut c.width_m, 0.02..=1.0, "line width m");
    });
    egui::CollapsingHeader::new("Alarm").show(ui, |ui| {
        let a = &mut style.alarm;
        ch |= colour_row(ui, "alarm colour", &mut a.colour);
        ch |= slider32(ui, &mut a.size_fraction, 0.05..=0.5, "size / frame height");
        ch |= slider(ui, &mut a.hysteresis_deg, 0.0..=15.0, "hysteresis deg");
    });
    egui::CollapsingHeader::new("Highlight")
        .default_open(true)
        .show(ui, |ui| {
            let h = &mut style.highlight;
            ch |= colour_row(ui, "highlight colour", &mut h.colour);
            ch |= colour_row(ui, "highlight outline", &mut h.outline);
            ch |= slider(ui, &mut h.max_distance_m, 10.0..=500.0, "max distance m");
            ch |= slider32(
                ui,
                &mut h.max_cover_fraction,
                0.05..=1.0,
                "max cover / frame",
            );
            ch |= slider32(ui, &mut h.min_alpha, 0.0..=1.0, "min alpha");
        });
    egui::CollapsingHeader::new("Text (HUD)").show(ui, |ui| {
        let h = &mut style.hud;
        ch |= colour_row(ui, "text colour", &mut h.colour);
        ch |= colour_row(ui, "text backing", &mut h.backing);
        ch |= slider32(ui, &mut h.size_fraction, 0.02..=0.15, "size / frame height");
        ch |= slider(ui, &mut h.vergence_m, 0.5..=20.0, "stereo vergence m");
        egui::ComboBox::from_label("weight")
            .selected_text(match h.weight {
                Weight::Regular => "regular",
                Weight::Bold => "bold",
            })
            .show_ui(ui, |ui| {
                ch |= ui
                    .selectable_value(&mut h.weight, Weight::Regular, "regular")
                    .changed();
                ch |= ui
                    .selectable_value(&mut h.weight, Weight::Bold, "bold")
                    .changed();
            });
        ch |= ui
            .checkbox(&mut h.system_fonts, "system fonts too")
            .changed();
        ui.horizontal(|ui| {
            let l = ui.label("name language");
            let mut lang = h.name_language.clone().unwrap_or_default();
            if ui
                .add(egui::TextEdit::singleline(&mut lang).desired_width(40.0))
                .labelled_by(l.id)
                .changed()
            {
                let lang = lang.trim().to_owned();
                h.name_language = (!lang.is_empty()).then_some(lang);
                ch = true;
            }
        });
    });
    egui::CollapsingHeader::new("Virtual view").show(ui, |ui| {
        let v = &mut style.virtual_view;
        ch |= slider32(ui, &mut v.saturation, 0.0..=1.0, "facade saturation");
        ch |= colour_row(ui, "ground", &mut v.ground);
        ch |= colour_row(ui, "sky", &mut v.sky);
    });
    egui::CollapsingHeader::new("Confidence").show(ui, |ui| {
        let c = &mut style.confidence;
        ch |= slider(ui, &mut c.show_below_m, 0.5..=50.0, "show below m");
        ch |= slider(ui, &mut c.hide_above_m, 0.5..=50.0, "hide above m");
        ch |= slider(ui, &mut c.show_below_deg, 1.0..=90.0, "show below deg");
        ch |= slider(ui, &mut c.hide_above_deg, 1.0..=90.0, "hide above deg");
        ch |= colour_row(ui, "weak marker", &mut c.marker);
        c.hide_above_m = c.hide_above_m.max(c.show_below_m);
        c.hide_above_deg = c.hide_above_deg.max(c.show_below_deg);
    });
    egui::CollapsingHeader::new("Smoothing").show(ui, |ui| {
        let s = &mut style.smoothing;
        ch |= ui.checkbox(&mut s.enabled, "One Euro smoothing").changed();
        ch |= slider(
            ui,
            &mut s.position_min_cutoff_hz,
            0.01..=5.0,
            "position min cutoff Hz",
        );
        ch |= slider(ui, &mut s.position_beta, 0.0..=2.0, "position beta");
        ch |= slider(
            ui,
            &mut s.heading_min_cutoff_hz,
            0.01..=5.0,
            "heading min cutoff Hz",
        );
        ch |= slider(ui, &mut s.heading_beta, 0.0..=2.0, "heading beta");
        ch |= slider(
            ui,
            &mut s.derivative_cutoff_hz,
            0.05..=5.0,
            "speed cutoff Hz",
        );
        ch |= slider(
            ui,
            &mut s.position_jitter_m,
            0.01..=2.0,
            "position jitter m",
        );
        ch |= slider(
            ui,
            &mut s.heading_jitter_deg,
            0.05..=10.0,
            "heading jitter deg",
        );
    });
    egui::CollapsingHeader::new("Guidance").show(ui, |ui| {
        let g = &mut style.guidance;
        ch |= slider(ui, &mut g.off_route_m, 2.0..=60.0, "off route beyond m");
        ch |= slider(ui, &mut g.rejoin_m, 1.0..=60.0, "back on within m");
        ch |= slider(ui, &mut g.approach_m, 5.0..=100.0, "approaching within m");
        ch |= slider(
            ui,
            &mut g.approach_exit_m,
            5.0..=120.0,
            "approaching until m",
        );
        ch |= slider(ui, &mut g.at_turn_m, 1.0..=30.0, "at turn within m");
        ch |= slider(ui, &mut g.arrive_m, 2.0..=50.0, "arrived within m");
        ch |= slider(ui, &mut g.arrive_exit_m, 2.0..=60.0, "arrived until m");
        g.rejoin_m = g.rejoin_m.min(g.off_route_m);
        g.approach_exit_m = g.approach_exit_m.max(g.approach_m);
        g.arrive_exit_m = g.arrive_exit_m.max(g.arrive_m);
    });
    ch
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hex_round_trip_and_bad_codes() {
        let c = [1.0, 0.2, 0.85, 0.45];
        assert_eq!(to_hex(c), "#ff33d973");
        let back = from_hex("#ff33d973").unwrap();
        for (a, b) in back.iter().zip(c) {
            assert!((a - b).abs() <= 0.5 / 255.0 + 1e-6);
        }
        assert_eq!(from_hex("00ff00"), Some([0.0, 1.0, 0.0, 1.0]));
        assert_eq!(from_hex("#00ff0"), None);
        assert_eq!(from_hex("#gg0000"), None);
        assert_eq!(from_hex("#ééé"), None);
    }
}
