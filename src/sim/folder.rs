//! The simulator's panoramas written as panorama folders (with their
//! truth image and legend), as `wayglass pano synth` does.
//!
//! Takes a [`SynthPanorama`] and its scene; gives the folder
//! [`crate::panorama::folder`] reads back.

use std::collections::BTreeMap;
use std::path::Path;

use super::synth::{SynthPanorama, SynthScene, TruthLabel};
use crate::frame::LocalFrame;
use crate::panorama::depth::{depth_to_png, gray16_png};
use crate::panorama::folder::{write, FolderError, PanoMeta, TruthClass};
use crate::panorama::DepthMap;

/// The truth classes of a synthetic panorama's legend.
pub fn truth_classes(synth: &SynthPanorama, scene: &SynthScene) -> BTreeMap<u16, TruthClass> {
    synth
        .legend
        .iter()
        .filter_map(|(v, l)| {
            let class = match l {
                TruthLabel::Sky => TruthClass::Sky,
                TruthLabel::Ground => TruthClass::Ground,
                TruthLabel::Street => TruthClass::Street,
                TruthLabel::Intersection(i) => TruthClass::Intersection(*i),
                TruthLabel::Building(b) => TruthClass::Building(scene.building_id(*b)?),
                // The folder format has no class for clutter; `pano synth`
                // renders the map's own world, which has none.
                TruthLabel::Clutter(_) => return None,
            };
            Some((*v, class))
        })
        .collect()
}

/// Writes a synthetic panorama as a folder.
pub fn write_synth_folder(
    dir: &Path,
    synth: &SynthPanorama,
    scene: &SynthScene,
    frame: &LocalFrame,
) -> Result<PanoMeta, FolderError> {
    std::fs::create_dir_all(dir).map_err(|source| FolderError::Io {
        path: dir.to_owned(),
        source,
    })?;
    let p = &synth.panorama;
    let (w, h) = (p.image.width(), p.image.height());
    let legend: BTreeMap<String, String> = truth_classes(synth, scene)
        .into_iter()
        .map(|(v, c)| (v.to_string(), c.to_string()))
        .collect();
    let legend_json = serde_json::to_string(&legend).unwrap_or_default();
    let mut png = Vec::new();
    p.image
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| FolderError::Image {
            path: dir.join("pano.png"),
            reason: e.to_string(),
        })?;
    write(&dir.join("pano.png"), &png)?;
    write(
        &dir.join("depth.png"),
        &depth_to_png(
            &synth.depth_image,
            &[("units", "millimetres, 0 = no depth")],
        ),
    )?;
    let DepthMap::Planes(planes) = &p.depth else {
        unreachable!("synthetic panoramas carry plane maps")
    };
    write(&dir.join("depth.gsv.txt"), planes.encode().as_bytes())?;
    write(
        &dir.join("truth.png"),
        &gray16_png(w, h, &synth.truth, &[("legend", &legend_json)]),
    )?;
    let o = frame.origin();
    let meta = PanoMeta {
        lat: p.pose.pos.lat,
        lon: p.pose.pos.lon,
        heading_deg: p.pose.heading_deg,
        camera_height_m: p.pose.camera_height_m,
        image: Some("pano.png".into()),
        image_size: Some([w, h]),
        depth_png: Some("depth.png".into()),
        depth_png_size: Some([synth.depth_image.width, synth.depth_image.height]),
        depth_gsv: Some("depth.gsv.txt".into()),
        depth_gsv_size: Some([planes.width, planes.height]),
        truth: Some("truth.png".into()),
        truth_legend: Some(legend),
        map_origin: Some([o.lat, o.lon]),
        gsv_dropped_cells: Some(synth.gsv_dropped_cells),
        generator: Some(format!("wayglass {} pano synth", env!("CARGO_PKG_VERSION"))),
    };
    let json = serde_json::to_vec_pretty(&meta).unwrap_or_default();
    write(&dir.join("pano.json"), &json)?;
    Ok(meta)
}
