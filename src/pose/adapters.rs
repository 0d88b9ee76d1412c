//! Adapters for the formats localisers write: CSV, COLMAP `images.txt` and
//! VisualSFM NVM v3 (IMAGO's), the latter two with a similarity transform
//! from the model's frame to the map's.
//!
//! Takes a file's text (and, for reconstructions, the transform), gives
//! [`Pose`]s in the map's frame.
//!
//! - CSV: a header row naming the JSON Lines fields (`t`, `lat`, `lon` or
//!   `e`, `n`, `height`, `heading`, `pitch`, `roll`, `accuracy_m`,
//!   `heading_accuracy_deg`; a quaternion as `qw`, `qx`, `qy`, `qz`), one
//!   pose per row; empty cells are absent fields.
//! - COLMAP `images.txt`: per image `IMAGE_ID QW QX QY QZ TX TY TZ
//!   CAMERA_ID NAME` (the rotation and translation take world points into
//!   the camera: `x_cam = R x + t`, camera x right, y down, z forward) and a
//!   line of 2D points, which is skipped.
//! - NVM v3: per camera `NAME FOCAL QW QX QY QZ CX CY CZ RADIAL 0`, the
//!   rotation taking world points into the camera (`x_cam = R (x - C)`, the
//!   same camera axes) and the camera centre.
//!
//! Reconstructions have no clock: poses are ordered by image name and get
//! `t = index * frame_interval_s`.

use glam::{DMat3, DQuat, DVec3};
use serde::Deserialize;

use super::{read_pose_line, Pose, PoseError};
use crate::frame::LocalFrame;

/// The similarity from a reconstruction's frame to the map's ENU frame:
/// `x_map = scale * R * x_model + translation` (as IMAGO aligns its models
/// to OSM footprints). `z` of the map frame is the height above the ground.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelTransform {
    /// Scale.
    pub scale: f64,
    /// Rotation as a quaternion `[w, x, y, z]` ...
    #[serde(default)]
    pub rotation_wxyz: Option<[f64; 4]>,
    /// ... or as a row-major 3 x 3 matrix.
    #[serde(default)]
    pub rotation_matrix: Option<[[f64; 3]; 3]>,
    /// Translation, metres in the map's frame.
    pub translation: [f64; 3],
    /// Seconds between consecutive images (default 1).
    #[serde(default)]
    pub frame_interval_s: Option<f64>,
}

/// What is wrong with a pose file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AdapterError {
    /// A line or row is malformed.
    #[error("line {line}: {why}")]
    Line {
        /// 1-based line (or row) number.
        line: usize,
        /// What is wrong.
        why: String,
    },
    /// The transform is malformed.
    #[error("bad model transform: {0}")]
    Transform(String),
    /// The file holds no poses.
    #[error("no poses in the file")]
    Empty,
    /// More lines than [`crate::limits::MAX_POSES`] poses.
    #[error("the file has {0} lines, more than the {max} poses read at once (limits::MAX_POSES); split it, or stream it", max = crate::limits::MAX_POSES)]
    TooMany(usize),
}

impl ModelTransform {
    /// Parses the transform's JSON.
    pub fn from_json(text: &str) -> Result<Self, AdapterError> {
        let t: ModelTransform = serde_json::from_str(text)
            .map_err(|e| AdapterError::Transform(crate::limits::clip_message(&e.to_string())))?;
        if !(t.scale.is_finite() && t.scale > 0.0) {
            return Err(AdapterError::Transform(format!(
                "scale {} is not positive",
                t.scale
            )));
        }
        if t.translation.iter().any(|v| !v.is_finite()) {
            return Err(AdapterError::Transform(
                "the translation is not finite".into(),
            ));
        }
        let r = t.rotation()?;
        if (r.determinant() - 1.0).abs() > 1e-3
            || (r.transpose() * r - DMat3::IDENTITY)
                .to_cols_array()
                .iter()
                .any(|v| v.abs() > 1e-3)
        {
            return Err(AdapterError::Transform(
                "the rotation is not a rotation".into(),
            ));
        }
        Ok(t)
    }

    /// The rotation matrix.
    pub fn rotation(&self) -> Result<DMat3, AdapterError> {
        match (self.rotation_wxyz, self.rotation_matrix) {
            (Some(q), None) => {
                let q = DQuat::from_xyzw(q[1], q[2], q[3], q[0]);
                if !q.is_finite() || q.length() < 1e-6 {
                    return Err(AdapterError::Transform(
                        "the rotation quaternion is degenerate".into(),
                    ));
                }
                Ok(DMat3::from_quat(q.normalize()))
            }
            (None, Some(m)) => Ok(DMat3::from_cols(
                DVec3::new(m[0][0], m[1][0], m[2][0]),
                DVec3::new(m[0][1], m[1][1], m[2][1]),
                DVec3::new(m[0][2], m[1][2], m[2][2]),
            )),
            (None, None) => Ok(DMat3::IDENTITY),
            (Some(_), Some(_)) => Err(AdapterError::Transform(
                "give rotation_wxyz or rotation_matrix, not both".into(),
            )),
        }
    }

    fn apply(
        &self,
        centre_model: DVec3,
        world_from_camera_model: DMat3,
    ) -> Result<(DVec3, DQuat), AdapterError> {
        let r = self.rotation()?;
        let c = self.scale * (r * centre_model) + DVec3::from_array(self.translation);
        let q = DQuat::from_mat3(&(r * world_from_camera_model)).normalize();
        Ok((c, q))
    }
}

/// Parses CSV poses.
pub fn read_csv(text: &str, frame: &LocalFrame) -> Result<Vec<Pose>, AdapterError> {
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let headers = reader
        .headers()
        .map_err(|e| AdapterError::Line {
            line: 1,
            why: e.to_string(),
        })?
        .clone();
    let mut out = Vec::new();
    for (i, rec) in reader.records().enumerate() {
        let line = i + 2;
        let rec = rec.map_err(|e| AdapterError::Line {
            line,
            why: e.to_string(),
        })?;
        let mut obj = serde_json::Map::new();
        let mut q = [None; 4];
        for (h, v) in headers.iter().zip(rec.iter()) {
            if v.is_empty() {
                continue;
            }
            let num: f64 = v.parse().map_err(|_| AdapterError::Line {
                line,
                why: format!("{h} = {v:?} is not a number"),
            })?;
            match h {
                "qw" => q[0] = Some(num),
                "qx" => q[1] = Some(num),
                "qy" => q[2] = Some(num),
                "qz" => q[3] = Some(num),
                _ => {
                    obj.insert(h.to_owned(), serde_json::json!(num));
                }
            }
        }
        if let [Some(w), Some(x), Some(y), Some(z)] = q {
            obj.insert(
                "q_world_from_camera".into(),
                serde_json::json!([w, x, y, z]),
            );
        }
        let pose = read_pose_line(&serde_json::Value::Object(obj).to_string(), frame).map_err(
            |e: PoseError| AdapterError::Line {
                line,
                why: e.to_string(),
            },
        )?;
        out.push(pose);
    }
    if out.is_empty() {
        return Err(AdapterError::Empty);
    }
    Ok(out)
}

fn nums(words: &[&str], line: usize) -> Result<Vec<f64>, AdapterError> {
    words
        .iter()
        .map(|w| {
            w.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| AdapterError::Line {
                    line,
                    why: format!("{w:?} is not a finite number"),
                })
        })
        .collect()
}

fn finish(
    mut named: Vec<(String, DVec3, DQuat)>,
    t: &ModelTransform,
) -> Result<Vec<Pose>, AdapterError> {
    if named.is_empty() {
        return Err(AdapterError::Empty);
    }
    named.sort_by(|a, b| a.0.cmp(&b.0));
    let dt = t.frame_interval_s.unwrap_or(1.0);
    Ok(named
        .into_iter()
        .enumerate()
        .map(|(i, (_, c, q))| Pose {
            t: i as f64 * dt,
            pos_enu: c,
            world_from_camera: q,
            accuracy_m: None,
            heading_accuracy_deg: None,
            odometry: None,
        })
        .collect())
}

/// Parses COLMAP `images.txt` into map poses.
pub fn read_colmap_images(text: &str, t: &ModelTransform) -> Result<Vec<Pose>, AdapterError> {
    let mut named = Vec::new();
    let mut expect_points = false;
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let l = raw.trim();
        if l.starts_with('#') {
            continue;
        }
        if expect_points {
            expect_points = false;
            continue;
        }
        if l.is_empty() {
            continue;
        }
        let w: Vec<&str> = l.split_whitespace().collect();
        if w.len() < 10 {
            return Err(AdapterError::Line {
                line,
                why: format!(
                    "{} fields; COLMAP images have IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME",
                    w.len()
                ),
            });
        }
        let v = nums(&w[1..8], line)?;
        let q = DQuat::from_xyzw(v[1], v[2], v[3], v[0]);
        if q.length() < 1e-6 {
            return Err(AdapterError::Line {
                line,
                why: "degenerate quaternion".into(),
            });
        }
        let cam_from_world = DMat3::from_quat(q.normalize());
        let tr = DVec3::new(v[4], v[5], v[6]);
        let centre = -(cam_from_world.transpose() * tr);
        let (c, r) = t.apply(centre, cam_from_world.transpose())?;
        named.push((w[9..].join(" "), c, r));
        expect_points = true;
    }
    finish(named, t)
}

/// Parses a VisualSFM NVM v3 file (its first model) into map poses.
pub fn read_nvm(text: &str, t: &ModelTransform) -> Result<Vec<Pose>, AdapterError> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, head) = lines.next().ok_or(AdapterError::Empty)?;
    if !head.trim_start().starts_with("NVM_V3") {
        return Err(AdapterError::Line {
            line: 1,
            why: "not an NVM_V3 file".into(),
        });
    }
    let (ln, count) = lines.next().ok_or(AdapterError::Empty)?;
    let count: usize = count.trim().parse().map_err(|_| AdapterError::Line {
        line: ln + 1,
        why: format!("{:?} is not a camera count", count.trim()),
    })?;
    if count > 1_000_000 {
        return Err(AdapterError::Line {
            line: ln + 1,
            why: format!("{count} cameras is implausible"),
        });
    }
    let mut named = Vec::with_capacity(count.min(10_000));
    for _ in 0..count {
        let (i, l) = lines.next().ok_or(AdapterError::Line {
            line: ln + 1,
            why: format!("the file ends before its {count} cameras"),
        })?;
        let line = i + 1;
        let w: Vec<&str> = l.split_whitespace().collect();
        if w.len() < 10 {
            return Err(AdapterError::Line {
                line,
                why: format!(
                    "{} fields; NVM cameras have NAME FOCAL QW QX QY QZ CX CY CZ RADIAL 0",
                    w.len()
                ),
            });
        }
        let v = nums(&w[1..9], line)?;
        let q = DQuat::from_xyzw(v[2], v[3], v[4], v[1]);
        if q.length() < 1e-6 {
            return Err(AdapterError::Line {
                line,
                why: "degenerate quaternion".into(),
            });
        }
        let cam_from_world = DMat3::from_quat(q.normalize());
        let (c, r) = t.apply(DVec3::new(v[5], v[6], v[7]), cam_from_world.transpose())?;
        named.push((w[0].to_owned(), c, r));
    }
    finish(named, t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::LatLon;

    /// A reconstruction whose frame is the map's turned 90 degrees about
    /// up (model x = map north, model y = map west), scaled by 2 and moved
    /// 100 m east: x_map = 2 R x_model + (100, 0, 0).
    fn transform() -> ModelTransform {
        ModelTransform::from_json(
            r#"{"scale": 2.0, "rotation_matrix": [[0, -1, 0], [1, 0, 0], [0, 0, 1]], "translation": [100, 0, 0], "frame_interval_s": 0.5}"#,
        )
        .unwrap()
    }

    #[test]
    fn colmap_pose_with_a_known_answer() {
        // A camera at model (5, 0, 0.8) looking along model +x (map north),
        // upright: world_from_camera_model has columns (x_cam, y_cam, z_cam)
        // = (-model y, -model z, model x) = right, down, forward.
        let wfc = DMat3::from_cols(-DVec3::Y, -DVec3::Z, DVec3::X);
        let cfw = wfc.transpose();
        let q = DQuat::from_mat3(&cfw);
        let c = DVec3::new(5.0, 0.0, 0.8);
        let tr = -(cfw * c);
        let text = format!(
            "# Image list\n# comment\n2 {} {} {} {} {} {} {} 1 b.jpg\n10.0 20.0 -1\n1 {} {} {} {} {} {} {} 1 a.jpg\n\n",
            q.w, q.x, q.y, q.z, tr.x, tr.y, tr.z, q.w, q.x, q.y, q.z, tr.x, tr.y, tr.z
        );
        let poses = read_colmap_images(&text, &transform()).unwrap();
        assert_eq!(poses.len(), 2);
        // Model (5, 0, 0.8) -> map 2 * (0, 5, 0.8) + (100, 0, 0).
        assert!(
            (poses[0].pos_enu - DVec3::new(100.0, 10.0, 1.6)).length() < 1e-9,
            "{}",
            poses[0].pos_enu
        );
        // Looking along model +x = map north, level.
        assert!(
            poses[0].heading_deg().abs() < 1e-6 || (poses[0].heading_deg() - 360.0).abs() < 1e-6
        );
        assert!(poses[0].pitch_deg().abs() < 1e-6);
        assert_eq!(poses[1].t, 0.5);
        assert!(read_colmap_images("1 1 0 0\n", &transform()).is_err());
        assert!(read_colmap_images("1 a 0 0 0 0 0 0 1 x.jpg\n", &transform()).is_err());
        assert_eq!(
            read_colmap_images("# nothing\n", &transform()),
            Err(AdapterError::Empty)
        );
    }

    #[test]
    fn nvm_pose_with_a_known_answer() {
        // A camera at model (0, 3, 0.8) looking along model -y (map east).
        let wfc = DMat3::from_cols(-DVec3::X, -DVec3::Z, -DVec3::Y);
        let q = DQuat::from_mat3(&wfc.transpose());
        let text = format!(
            "NVM_V3\n\n1\nimg0001.jpg 1200 {} {} {} {} 0 3 0.8 0 0\n0\n",
            q.w, q.x, q.y, q.z
        );
        let poses = read_nvm(&text, &transform()).unwrap();
        assert!(
            (poses[0].pos_enu - DVec3::new(94.0, 0.0, 1.6)).length() < 1e-9,
            "{}",
            poses[0].pos_enu
        );
        assert!(
            (poses[0].heading_deg() - 90.0).abs() < 1e-6,
            "{}",
            poses[0].heading_deg()
        );
        assert!(read_nvm("NVM_V2\n1\n", &transform()).is_err());
        assert!(
            read_nvm("NVM_V3\n\n3\nimg 1 1 0 0 0 0 0 0 0 0\n", &transform())
                .unwrap_err()
                .to_string()
                .contains("ends before")
        );
        assert!(read_nvm("NVM_V3\n\nmany\n", &transform()).is_err());
    }

    #[test]
    fn csv_poses() {
        let f = LocalFrame::new(LatLon::new(60.17, 24.94));
        let p = read_csv("t,e,n,heading,pitch\n0,1,2,90,-5\n1.5,3,4,180,\n", &f).unwrap();
        assert_eq!(p.len(), 2);
        assert_eq!(p[1].pos_enu, DVec3::new(3.0, 4.0, 1.6));
        assert!((p[1].heading_deg() - 180.0).abs() < 1e-9);
        let q = crate::pose::world_from_camera(45.0, 0.0, 0.0);
        let text = format!(
            "t,lat,lon,qw,qx,qy,qz\n0,60.17,24.94,{},{},{},{}\n",
            q.w, q.x, q.y, q.z
        );
        let p = read_csv(&text, &f).unwrap();
        assert!((p[0].heading_deg() - 45.0).abs() < 1e-9);
        let e = read_csv("t,e,n,heading\n0,1,x,3\n", &f)
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2") && e.contains("not a number"), "{e}");
        let e = read_csv("t,e,n\n0,1,2\n", &f).unwrap_err().to_string();
        assert!(e.contains("orientation"), "{e}");
        assert_eq!(read_csv("t,e,n,heading\n", &f), Err(AdapterError::Empty));
    }

    #[test]
    fn bad_transforms() {
        assert!(ModelTransform::from_json("{").is_err());
        assert!(ModelTransform::from_json(r#"{"scale": -1, "translation": [0,0,0]}"#).is_err());
        assert!(ModelTransform::from_json(
            r#"{"scale": 1, "translation": [0,0,0], "rotation_matrix": [[2,0,0],[0,1,0],[0,0,1]]}"#
        )
        .is_err());
        assert!(
            ModelTransform::from_json(r#"{"scale": 1, "translation": [0,0,0], "shear": 3}"#)
                .is_err()
        );
    }
}

/// The formats [`read_poses`] reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseFormat {
    /// JSON Lines.
    JsonLines,
    /// CSV with a header.
    Csv,
    /// COLMAP `images.txt`.
    Colmap,
    /// VisualSFM NVM v3.
    Nvm,
}

impl PoseFormat {
    /// The format of a file by its name: `.csv`, `.nvm`, `images.txt`,
    /// else JSON Lines.
    pub fn of_path(path: &std::path::Path) -> Self {
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        if name.ends_with(".csv") {
            Self::Csv
        } else if name.ends_with(".nvm") {
            Self::Nvm
        } else if name.ends_with("images.txt") {
            Self::Colmap
        } else {
            Self::JsonLines
        }
    }
}

/// One pose of a file, or why its line was skipped.
pub type PoseLine = (usize, Result<Pose, String>);

/// Reads poses of any format from text. JSON Lines and CSV keep going past
/// a bad line (it comes back as an error with its line number, for the
/// caller to skip with a warning); reconstructions are read whole.
pub fn read_poses(
    text: &str,
    format: PoseFormat,
    frame: &LocalFrame,
    transform: Option<&ModelTransform>,
) -> Result<Vec<PoseLine>, AdapterError> {
    // COLMAP has two lines per image, NVM one per camera: counting lines
    // bounds every format before a pose is made.
    let lines = text.lines().count();
    let per_pose = if format == PoseFormat::Colmap { 2 } else { 1 };
    if lines > per_pose * crate::limits::MAX_POSES {
        return Err(AdapterError::TooMany(lines));
    }
    match format {
        PoseFormat::JsonLines => Ok(text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(i, l)| (i + 1, read_pose_line(l, frame).map_err(|e| e.to_string())))
            .collect()),
        PoseFormat::Csv => {
            // Row by row, so that one bad row does not lose the rest.
            let mut lines = text.lines();
            let header = lines.next().ok_or(AdapterError::Empty)?;
            Ok(lines
                .enumerate()
                .filter(|(_, l)| !l.trim().is_empty())
                .map(|(i, l)| {
                    let one = format!("{header}\n{l}\n");
                    (
                        i + 2,
                        read_csv(&one, frame).map(|mut v| v.remove(0)).map_err(|e| {
                            e.to_string()
                                .replacen("line 2", &format!("line {}", i + 2), 1)
                        }),
                    )
                })
                .collect())
        }
        PoseFormat::Colmap | PoseFormat::Nvm => {
            let t = transform.ok_or_else(|| AdapterError::Transform("COLMAP and NVM poses need the model-to-map transform (--model-transform FILE.json)".into()))?;
            let poses = if format == PoseFormat::Colmap {
                read_colmap_images(text, t)?
            } else {
                read_nvm(text, t)?
            };
            Ok(poses
                .into_iter()
                .enumerate()
                .map(|(i, p)| (i + 1, Ok(p)))
                .collect())
        }
    }
}
