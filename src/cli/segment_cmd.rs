//! `wayglass segment`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use wayglass::cloud::{camera_centre, ply, reframe};
use wayglass::panorama::folder::{read_meta, read_pano_folder, DepthChoice};
use wayglass::segment::eval::{predicted_classes, score, truth_of_points};
use wayglass::segment::outliers::OutlierOptions;
use wayglass::segment::report::report;
use wayglass::segment::{segment, Label, SegmentOptions};

use super::map_cmd::load_map;
use super::write_output;

pub struct SegmentArgs {
    pub osm: Option<PathBuf>,
    pub cloud: PathBuf,
    pub pano: Option<PathBuf>,
    pub truth: Option<PathBuf>,
    pub tolerance_m: f64,
    pub remove_outliers: bool,
    pub align: bool,
    pub color_by_label: bool,
    pub out: PathBuf,
    pub report: PathBuf,
}

pub fn run(a: &SegmentArgs) -> Result<()> {
    let (map, _) = load_map(a.osm.as_deref())?;
    let bytes =
        wayglass::limits::read_file(&a.cloud, wayglass::limits::MAX_CLOUD_BYTES, "a point cloud")?;
    let (mut cloud, _) = ply::read_ply(&bytes).with_context(|| a.cloud.display().to_string())?;
    if cloud.origin.is_none() {
        // Without a stated origin, the cloud's frame is the panorama's map
        // frame if it names one, else the map's.
        if let Some(dir) = &a.pano {
            let meta = read_meta(dir)?;
            if let Some([lat, lon]) = meta.map_origin {
                cloud.origin = Some(wayglass::frame::LatLon::new(lat, lon));
            }
        }
        if cloud.origin.is_none() {
            eprintln!(
                "wayglass: warning: {} states no origin; taking it to be in the map's frame",
                a.cloud.display()
            );
        }
    }
    reframe(&mut cloud, &map.frame);
    let camera = match &a.pano {
        Some(dir) => Some(camera_centre(
            &read_pano_folder(dir, DepthChoice::Auto)?.panorama,
            &map.frame,
        )),
        None => None,
    };
    let options = SegmentOptions {
        tolerance_m: a.tolerance_m,
        remove_outliers: a.remove_outliers.then(OutlierOptions::default),
        align: if a.align {
            SegmentOptions::default().align
        } else {
            None
        },
        ..SegmentOptions::default()
    };
    let mut seg =
        segment(&cloud, &map, camera, &options).with_context(|| a.cloud.display().to_string())?;
    let mut rep = report(&seg, &map, a.remove_outliers);
    if let Some(dir) = &a.truth {
        let loaded = read_pano_folder(dir, DepthChoice::Auto)?;
        let truth = loaded.truth.with_context(|| {
            format!(
                "{}: the folder has no truth image (pano.json names none)",
                dir.display()
            )
        })?;
        if seg.cloud.pixels.len() != seg.cloud.len() {
            anyhow::bail!(
                "{}: the cloud has no px/py source pixels to compare with the truth",
                a.cloud.display()
            );
        }
        let t = truth_of_points(&seg.cloud, &truth);
        rep.truth = Some(score(&predicted_classes(&seg, &map), &t, &map));
    }
    if a.color_by_label {
        for i in 0..seg.cloud.len() {
            seg.cloud.colors[i] = Label::from_u8(seg.labels.labels[i])
                .unwrap_or(Label::Other)
                .colour();
        }
    }
    let mut out = Vec::new();
    ply::write_ply(&seg.cloud, Some(&seg.labels), &mut out)?;
    write_output(&a.out, &out)?;
    write_output(&a.report, serde_json::to_string_pretty(&rep)?.as_bytes())?;
    eprintln!(
        "labelled {} points ({} building, {} intersection, {} ground and street) in {:.1} ms; wrote {} and {}",
        seg.cloud.len(),
        rep.counts.get(&Label::Building).unwrap_or(&0),
        rep.counts.get(&Label::Intersection).unwrap_or(&0),
        rep.counts.get(&Label::Ground).unwrap_or(&0) + rep.counts.get(&Label::Street).unwrap_or(&0),
        seg.times.label_ms,
        a.out.display(),
        a.report.display()
    );
    if let Some(t) = &rep.truth {
        eprintln!(
            "truth: building P {:.3} R {:.3}; intersection P {:.3} R {:.3}",
            t.building.precision.unwrap_or(f64::NAN),
            t.building.recall.unwrap_or(f64::NAN),
            t.intersection.precision.unwrap_or(f64::NAN),
            t.intersection.recall.unwrap_or(f64::NAN)
        );
    }
    Ok(())
}
