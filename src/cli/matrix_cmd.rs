//! `wayglass eval --matrix`.

use anyhow::{bail, Result};
use wayglass::eval::matrix::{matrix_table, Matrix, MatrixRoute};
use wayglass::render::Renderer;

use super::eval_cmd::EvalArgs;
use super::map_cmd::load_map;
use super::write_output;

pub fn run(a: &EvalArgs) -> Result<()> {
    if a.poses.is_some()
        || a.walk.walk
        || (a.route.route.is_some() || a.route.from.is_some() || a.route.to.is_some())
        || a.register
        || a.world != "ideal"
    {
        bail!("--matrix sets the routes, poses, worlds, noise and sensors itself: give only --osm, --routes, --seed, --out, --only and --adapter");
    }
    let adapter = super::render_cmd::parse_adapter(&a.adapter)?;
    let (map, _) = load_map(a.osm.as_deref())?;
    let mut renderer = Renderer::new(adapter, wayglass::render::text::Fonts::shipped())?;
    let only: Vec<String> = a.only.iter().map(|s| s.to_lowercase()).collect();
    let keep = |names: &[&str]| {
        only.is_empty()
            || only
                .iter()
                .all(|w| names.iter().any(|n| n.to_lowercase().contains(w.as_str())))
    };
    let t0 = std::time::Instant::now();
    let mut matrix = Matrix::default();
    if let Some(spec) = &a.routes {
        let n = super::eval_cmd::parse_random_routes(spec)?;
        let sampled = wayglass::eval::routes::random_routes(&map, n, a.seed)?;
        eprintln!(
            "{n} random routes (seed {}), {} draws resampled",
            a.seed,
            sampled.resampled.total()
        );
        matrix.routes = MatrixRoute::sampled(&map, &sampled);
    }
    let rows = matrix.run(&map, &mut renderer, keep, |r| {
        eprintln!(
            "{:>6.0} s  {} / {} / seed {} / {} / {}: destination {}",
            t0.elapsed().as_secs_f64(),
            r.route,
            r.world,
            r.seed,
            r.noise,
            r.sensors,
            r.summary
                .destination_success_rate
                .map_or("-".into(), |v| format!("{:.1}%", 100.0 * v))
        );
    })?;
    if rows.is_empty() {
        bail!(
            "--only {:?} matches no cell of the matrix",
            a.only.join(",")
        );
    }
    write_output(&a.out, serde_json::to_string_pretty(&rows)?.as_bytes())?;
    out!("{}", matrix_table(&rows));
    eprintln!(
        "wrote {} ({:.1} s)",
        a.out.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
