//! The batch manifest: the jobs to plan, as TOML.
//!
//! Takes the manifest's text; gives a [`Manifest`] of [`Job`]s, refusing
//! an unknown key, a kind it does not know, a job without a name or with
//! another's, with what and where. Paths are relative to the manifest's
//! folder. A job is one of:
//!
//! ```toml
//! [[job]]
//! name = "scenes"           # unique
//! kind = "prepare"
//! osm = "city.osm.pbf"      # optional: the embedded Helsinki sample
//! pano = ["panoramas/"]     # panorama folders (or folders of them), or
//! # synthetic = { from = "60.1710,24.9421", to = "Ateneum", every_m = 12 }
//! # synthetic = { bbox = [60.168, 24.940, 60.172, 24.946], every_m = 20 }
//! tile_m = 100              # panoramas in one square are refined together
//!
//! [[job]]
//! name = "matrix"
//! kind = "eval"
//! routes = "matrix"         # the four Helsinki routes, "random:N", or a list
//! route_seed = 1            # for random:N
//! worlds = ["ideal", "realistic"]
//! seeds = [1, 2]
//! noise = ["imago", "imago-realistic"]
//! sensors = ["fixes", "+tracking", "+camera"]
//!
//! [[job]]
//! name = "preview"
//! kind = "render"
//! from = "60.1710,24.9421"
//! to = "Ateneum"
//! walk_hz = 1
//! display = "moverio-bt300"
//! ```

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::Kind;

/// A manifest's jobs.
#[derive(Debug, Clone, PartialEq)]
pub struct Manifest {
    /// The folder its paths are relative to.
    pub base: PathBuf,
    /// Its jobs, in its order.
    pub jobs: Vec<Job>,
}

/// One job.
#[derive(Debug, Clone, PartialEq)]
pub struct Job {
    /// Its name.
    pub name: String,
    /// Its OSM extract (`None`: the embedded sample), resolved.
    pub osm: Option<PathBuf>,
    /// What it does.
    pub spec: JobSpec,
}

/// What a job does, by kind.
#[derive(Debug, Clone, PartialEq)]
pub enum JobSpec {
    /// Scenes prepared.
    Prepare(PrepareJob),
    /// Evaluations.
    Eval(EvalJob),
    /// Preview frames.
    Render(RenderJob),
}

impl JobSpec {
    /// Its kind.
    pub fn kind(&self) -> Kind {
        match self {
            JobSpec::Prepare(_) => Kind::Prepare,
            JobSpec::Eval(_) => Kind::Eval,
            JobSpec::Render(_) => Kind::Render,
        }
    }
}

/// A `prepare` job.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PrepareJob {
    /// Panorama folders (or folders of `pano_*` folders).
    #[serde(default)]
    pub pano: Vec<PathBuf>,
    /// Or synthetic panoramas.
    pub synthetic: Option<Synthetic>,
    /// The side of a tile, metres.
    #[serde(default = "default_tile_m")]
    pub tile_m: f64,
}

fn default_tile_m() -> f64 {
    100.0
}

/// Where synthetic panoramas stand: along a route, or on the streets in a
/// box.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Synthetic {
    /// A route's start, `"LAT,LON"`.
    pub from: Option<String>,
    /// Its destination: a building's name, `id:OSMID` or `"LAT,LON"`.
    pub to: Option<String>,
    /// Or a box: south, west, north, east (degrees).
    pub bbox: Option<[f64; 4]>,
    /// Metres between panoramas.
    #[serde(default = "default_every_m")]
    pub every_m: f64,
    /// The panoramas' size, `"WxH"` (2:1; default 1024x512).
    pub size: Option<String>,
}

fn default_every_m() -> f64 {
    12.0
}

/// An `eval` job: routes x worlds x seeds x noise x sensors.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalJob {
    /// `"matrix"` (the matrix's four Helsinki routes), `"random:N"`, or a
    /// list.
    pub routes: RoutesSpec,
    /// The seed `random:N` samples with.
    #[serde(default = "one")]
    pub route_seed: u64,
    /// `ideal`, `realistic`.
    pub worlds: Vec<String>,
    /// World (and noise) seeds.
    pub seeds: Vec<u64>,
    /// `imago`, `imago-realistic`.
    pub noise: Vec<String>,
    /// `fixes`, `+tracking`, `+camera`.
    pub sensors: Vec<String>,
    /// `gpu` or `cpu` (default `cpu`: the same pixels on every worker).
    #[serde(default = "cpu")]
    pub adapter: String,
}

fn one() -> u64 {
    1
}

fn cpu() -> String {
    "cpu".into()
}

/// Routes of an eval job.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum RoutesSpec {
    /// `"matrix"` or `"random:N"`.
    Named(String),
    /// Routes given.
    List(Vec<RouteSpec>),
}

/// A route given in a manifest.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RouteSpec {
    /// Its name in tables.
    pub name: String,
    /// Its start, `"LAT,LON"`.
    pub from: String,
    /// A building's name, `id:OSMID` or `"LAT,LON"`.
    pub to: String,
}

/// A `render` job: a walk's frames.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderJob {
    /// The route's start, `"LAT,LON"`.
    pub from: String,
    /// Its destination.
    pub to: String,
    /// Poses a second along the walk (default 1).
    #[serde(default = "one_f")]
    pub walk_hz: f64,
    /// The display profile (default `moverio-bt300`).
    #[serde(default = "moverio")]
    pub display: String,
    /// Frames per task (default 60).
    #[serde(default = "sixty")]
    pub frames_per_task: usize,
    /// `gpu` or `cpu` (default `cpu`).
    #[serde(default = "cpu")]
    pub adapter: String,
}

fn one_f() -> f64 {
    1.0
}

fn moverio() -> String {
    "moverio-bt300".into()
}

fn sixty() -> usize {
    60
}

/// Keys every job has.
#[derive(Debug, Deserialize)]
struct Common {
    name: String,
    kind: String,
    osm: Option<PathBuf>,
}

/// Parses a manifest's text; `base`: the folder its paths are relative
/// to; `file`: its name in errors.
pub fn parse(text: &str, base: &Path, file: &str) -> Result<Manifest, String> {
    let doc: toml::Table = toml::from_str(text).map_err(|e| format!("{file}: {e}"))?;
    for k in doc.keys() {
        if k != "job" {
            return Err(format!(
                "{file}: unknown key {k:?} (a manifest holds [[job]] tables)"
            ));
        }
    }
    let jobs = match doc.get("job") {
        Some(toml::Value::Array(a)) => a.clone(),
        Some(_) => return Err(format!("{file}: job must be an array of tables ([[job]])")),
        None => return Err(format!("{file}: no [[job]]")),
    };
    let mut out = Vec::new();
    for (i, j) in jobs.into_iter().enumerate() {
        let at = format!("{file}: job {}", i + 1);
        let toml::Value::Table(mut t) = j else {
            return Err(format!("{at}: not a table"));
        };
        let common = Common {
            name: take_str(&mut t, "name", &at)?,
            kind: take_str(&mut t, "kind", &at)?,
            osm: match t.remove("osm") {
                None => None,
                Some(toml::Value::String(s)) => Some(base.join(s)),
                Some(_) => return Err(format!("{at}: osm must be a path")),
            },
        };
        let at = format!("{file}: job {:?}", common.name);
        if common.name.is_empty()
            || !common
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        {
            return Err(format!(
                "{at}: a job's name is letters, digits, '-', '_' and '.'"
            ));
        }
        if out.iter().any(|o: &Job| o.name == common.name) {
            return Err(format!("{at}: duplicate job (two jobs have this name)"));
        }
        let rest = toml::Value::Table(t);
        let err = |e: toml::de::Error| format!("{at}: {}", e.message());
        let spec = match common.kind.as_str() {
            "prepare" => {
                let mut p: PrepareJob = rest.try_into().map_err(err)?;
                p.pano = p.pano.iter().map(|d| base.join(d)).collect();
                check_prepare(&p, &at)?;
                JobSpec::Prepare(p)
            }
            "eval" => JobSpec::Eval(rest.try_into().map_err(err)?),
            "render" => {
                let r: RenderJob = rest.try_into().map_err(err)?;
                if r.frames_per_task == 0 {
                    return Err(format!("{at}: frames_per_task must be 1 or more"));
                }
                JobSpec::Render(r)
            }
            k => {
                return Err(format!(
                    "{at}: unknown kind {k:?} (prepare, eval or render)"
                ))
            }
        };
        out.push(Job {
            name: common.name,
            osm: common.osm,
            spec,
        });
    }
    Ok(Manifest {
        base: base.to_owned(),
        jobs: out,
    })
}

fn take_str(t: &mut toml::Table, key: &str, at: &str) -> Result<String, String> {
    match t.remove(key) {
        Some(toml::Value::String(s)) => Ok(s),
        Some(_) => Err(format!("{at}: {key} must be a string")),
        None => Err(format!("{at}: no {key}")),
    }
}

fn check_prepare(p: &PrepareJob, at: &str) -> Result<(), String> {
    if !(p.tile_m.is_finite() && p.tile_m > 0.0) {
        return Err(format!("{at}: tile_m {} is not a length", p.tile_m));
    }
    match (&p.synthetic, p.pano.is_empty()) {
        (None, true) => Err(format!(
            "{at}: give pano = [folders] or synthetic = {{...}}"
        )),
        (Some(_), false) => Err(format!("{at}: give pano or synthetic, not both")),
        (Some(s), true) => {
            if !(s.every_m.is_finite() && s.every_m >= 0.1) {
                return Err(format!("{at}: every_m {} must be 0.1 m or more", s.every_m));
            }
            match (&s.from, &s.to, &s.bbox) {
                (Some(_), Some(_), None) | (None, None, Some(_)) => Ok(()),
                _ => Err(format!(
                    "{at}: synthetic needs from and to (a route), or bbox, not both"
                )),
            }
        }
        (None, false) => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_s(s: &str) -> Result<Manifest, String> {
        parse(s, Path::new("/m"), "m.toml")
    }

    #[test]
    fn jobs_of_each_kind() {
        let m = parse_s(
            r#"
[[job]]
name = "scenes"
kind = "prepare"
synthetic = { from = "60.1710,24.9421", to = "Ateneum", every_m = 12 }

[[job]]
name = "m"
kind = "eval"
osm = "x.osm"
routes = "random:2"
worlds = ["ideal"]
seeds = [1]
noise = ["imago"]
sensors = ["fixes"]

[[job]]
name = "preview"
kind = "render"
from = "60.1710,24.9421"
to = "Ateneum"
"#,
        )
        .unwrap();
        assert_eq!(m.jobs.len(), 3);
        assert_eq!(m.jobs[1].osm.as_deref(), Some(Path::new("/m/x.osm")));
        assert_eq!(m.jobs[2].spec.kind(), Kind::Render);
    }

    #[test]
    fn bad_manifests_say_what_and_where() {
        let job = "[[job]]\nname = \"a\"\nkind = \"render\"\nfrom = \"1,2\"\nto = \"X\"\n";
        for (text, why) in [
            (format!("{job}colour = 1\n"), "unknown field `colour`"),
            (format!("{job}{job}"), "duplicate job"),
            (
                "[[job]]\nname = \"a\"\nkind = \"bake\"\n".into(),
                "unknown kind \"bake\"",
            ),
            ("[[job]]\nkind = \"eval\"\n".into(), "job 1: no name"),
            ("title = 1\n".into(), "unknown key \"title\""),
            (
                "[[job]]\nname = \"p\"\nkind = \"prepare\"\n".into(),
                "give pano",
            ),
            ("[[job]\n".into(), "m.toml"),
        ] {
            let e = parse_s(&text).unwrap_err();
            assert!(e.contains(why) && e.starts_with("m.toml"), "{why}: {e}");
        }
    }
}
