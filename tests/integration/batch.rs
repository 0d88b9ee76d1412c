//! Batch work and the scene cache from the command line: `wayglass
//! prepare` and `--scenes`, `wayglass batch plan|run|reduce|status` on
//! `file://` and on a local S3 server (moto), through Ray
//! (`scripts/batch_ray.py`) and through a serial loop of shards, and their
//! refusals of bad input.
//!
//! The Python parts (Ray, moto) run in a virtual environment made once in
//! `target/batch-venv` from `scripts/requirements-batch.txt` (PyPI is a
//! package registry, the one network a test may use); where Python is
//! absent they are skipped with a message.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_wayglass")
}

/// Runs wayglass with `args` (and `env`); its exit status and stderr.
fn wayglass_env(args: &[&str], env: &[(&str, &str)]) -> (i32, String) {
    let out = Command::new(bin())
        .args(args)
        .envs(env.iter().copied())
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn wayglass(args: &[&str]) -> (i32, String) {
    wayglass_env(args, &[])
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every file under `dir` (relative path -> SHA-256), leaving out the
/// logs and failure records (timings differ from run to run).
fn tree(dir: &Path) -> BTreeMap<String, String> {
    fn walk(base: &Path, d: &Path, out: &mut BTreeMap<String, String>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(base, &p, out);
            } else {
                let rel = p.strip_prefix(base).unwrap().display().to_string();
                if rel.starts_with("logs/") || rel.starts_with("failed/") {
                    continue;
                }
                let bytes = std::fs::read(&p).unwrap();
                out.insert(rel, wayglass::session::setup::sha256_hex(&bytes));
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

/// Modification times of every file under `dir`, to tell that nothing
/// was rewritten.
fn mtimes(dir: &Path) -> BTreeMap<String, std::time::SystemTime> {
    fn walk(base: &Path, d: &Path, out: &mut BTreeMap<String, std::time::SystemTime>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(base, &p, out);
            } else {
                let rel = p.strip_prefix(base).unwrap().display().to_string();
                out.insert(rel, std::fs::metadata(&p).unwrap().modified().unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

/// A manifest of one prepare tile and one eval: quick to run, and
/// long enough in its eval to be killed in.
const QUICK: &str = r#"
[[job]]
name = "scenes"
kind = "prepare"
synthetic = { from = "60.1710,24.9421", to = "Ateneum", every_m = 80, size = "256x128" }
tile_m = 1000

[[job]]
name = "matrix"
kind = "eval"
routes = [{ name = "station -> Ateneum", from = "60.1710,24.9421", to = "Ateneum" }]
worlds = ["ideal"]
seeds = [1]
noise = ["imago"]
sensors = ["fixes"]
"#;

/// `wayglass batch plan MANIFEST --store STORE --out OUT`.
fn plan_cmd(manifest: &Path, store: &Path, out: &Path) -> (i32, String) {
    wayglass(&[
        "batch",
        "plan",
        manifest.to_str().unwrap(),
        "--store",
        store.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
}

/// The plan of `manifest` (its text) for `store`, in `dir`.
fn plan(dir: &Path, manifest: &str, store: &Path) -> PathBuf {
    let m = dir.join("m.toml");
    std::fs::write(&m, manifest).unwrap();
    let plan = dir.join("plan.json");
    let (code, err) = plan_cmd(&m, store, &plan);
    assert_eq!(code, 0, "{err}");
    plan
}

#[test]
fn bad_manifests_are_refused_at_planning() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    let job =
        "[[job]]\nname = \"p\"\nkind = \"render\"\nfrom = \"60.1710,24.9421\"\nto = \"Ateneum\"\n";
    for (manifest, why) in [
        (format!("{job}speed = 2\n"), "unknown field `speed`"),
        (format!("{job}{job}"), "duplicate job"),
        (
            "[[job]]\nname = \"s\"\nkind = \"prepare\"\npano = [\"no-such-folder\"]\n".to_owned(),
            "no-such-folder",
        ),
        (
            "[[job]]\nname = \"e\"\nkind = \"eval\"\nosm = \"missing.osm.pbf\"\nroutes = \"matrix\"\nworlds = [\"ideal\"]\nseeds = [1]\nnoise = [\"imago\"]\nsensors = [\"fixes\"]\n".to_owned(),
            "missing.osm.pbf",
        ),
        (
            "[[job]]\nname = \"e\"\nkind = \"eval\"\nroutes = \"matrix\"\nworlds = [\"sunny\"]\nseeds = [1]\nnoise = [\"imago\"]\nsensors = [\"fixes\"]\n".to_owned(),
            "world \"sunny\"",
        ),
        (
            "[[job]]\nname = \"r\"\nkind = \"render\"\nfrom = \"60.1710,24.9421\"\nto = \"Nowhere Hall\"\n".to_owned(),
            "Nowhere Hall",
        ),
    ] {
        let m = dir.path().join("m.toml");
        std::fs::write(&m, &manifest).unwrap();
        let out = dir.path().join("plan.json");
        let (code, err) = plan_cmd(&m, &store, &out);
        assert_eq!(code, 2, "{why}: {err}");
        assert!(err.contains(why), "{why}: {err}");
        assert!(!out.exists(), "{why}: a plan was written");
    }
}

#[test]
fn a_plan_edited_by_hand_is_refused_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    let p = plan(dir.path(), QUICK, &store);
    let text = std::fs::read_to_string(&p).unwrap();
    // Another seed in the eval task, its key left as it was.
    let edited = text.replace("\"seed\":1", "\"seed\":3");
    assert_ne!(edited, text);
    std::fs::write(&p, edited).unwrap();
    let (code, err) = wayglass(&["batch", "run", p.to_str().unwrap(), "--shard", "0/1"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("does not match its key"), "{err}");
    assert!(!store.join("out").exists() && !store.join("done").exists());
    // A plan that is not one, and a bad shard.
    std::fs::write(&p, "{\"tasks\": 3}").unwrap();
    let (code, err) = wayglass(&["batch", "run", p.to_str().unwrap(), "--shard", "0/1"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("not a wayglass batch plan"), "{err}");
    let (code, err) = wayglass(&["batch", "run", p.to_str().unwrap(), "--shard", "2/2"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("0 <= I < N"), "{err}");
}

#[test]
fn a_worker_killed_mid_task_leaves_nothing_half_written_and_a_rerun_completes() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    let p = plan(dir.path(), QUICK, &store);
    let mut child = Command::new(bin())
        .args(["batch", "run", p.to_str().unwrap(), "--shard", "0/1"])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Killed once the prepare task is done, in the eval.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while !store.join("done/prepare").is_dir() {
        assert!(std::time::Instant::now() < deadline, "no task finished");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    std::thread::sleep(std::time::Duration::from_millis(500));
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !store.join("done/eval").exists(),
        "the eval finished before the kill"
    );
    // Nothing but whole files: no temporary file of object_store's.
    let files = tree(&store);
    assert!(files.keys().all(|k| !k.contains('#')), "{files:?}");
    let (code, err) = wayglass(&["batch", "status", p.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let (code, err) = wayglass(&["batch", "run", p.to_str().unwrap(), "--shard", "0/1"]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("1 done, 1 done already"), "{err}");
    let (code, err) = wayglass(&["batch", "reduce", p.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(store.join("reduce/matrix/matrix.txt").is_file());
    assert!(store.join("scenes/index.json").is_file());
}

#[test]
fn a_store_that_refuses_writes_fails_the_task_and_holds_nothing_half_written() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    let p = plan(dir.path(), QUICK, &store);
    // `out` a file where the store wants a folder: every output write
    // fails, as on a full or read-only disk.
    std::fs::create_dir_all(&store).unwrap();
    std::fs::write(store.join("out"), b"in the way").unwrap();
    std::fs::write(store.join("scenes"), b"in the way").unwrap();
    let (code, err) = wayglass(&["batch", "run", p.to_str().unwrap(), "--shard", "0/1"]);
    assert_eq!(code, 1, "may pass on retry: {err}");
    assert!(err.contains("tasks failed"), "{err}");
    assert!(!store.join("done").exists(), "a task counted done: {err}");
    let (code, out) = {
        let o = Command::new(bin())
            .args(["batch", "status", p.to_str().unwrap()])
            .output()
            .unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stdout).into_owned(),
        )
    };
    assert_eq!(code, Some(0));
    assert!(out.contains("failed prepare/"), "{out}");
    // Out of the way, a rerun completes.
    std::fs::remove_file(store.join("out")).unwrap();
    std::fs::remove_file(store.join("scenes")).unwrap();
    let (code, err) = wayglass(&["batch", "run", p.to_str().unwrap(), "--shard", "0/1"]);
    assert_eq!(code, 0, "{err}");
}

/// A full disk: a 1 MiB tmpfs, where this test may mount one (root on
/// Linux); skipped with a message elsewhere.
#[test]
fn a_full_disk_fails_the_task_and_holds_nothing_half_written() {
    let dir = tempfile::tempdir().unwrap();
    let mnt = dir.path().join("tiny");
    std::fs::create_dir_all(&mnt).unwrap();
    let mounted = Command::new("mount")
        .args([
            "-t",
            "tmpfs",
            "-o",
            "size=1m",
            "tmpfs",
            mnt.to_str().unwrap(),
        ])
        .output()
        .is_ok_and(|o| o.status.success());
    if !mounted {
        eprintln!("skipped: cannot mount a tmpfs here (needs root)");
        return;
    }
    let result = std::panic::catch_unwind(|| {
        let p = plan(dir.path(), QUICK, &mnt);
        let (code, err) = wayglass(&["batch", "run", p.to_str().unwrap(), "--shard", "0/1"]);
        assert_eq!(code, 1, "{err}");
        assert!(err.to_lowercase().contains("space"), "{err}");
        // The scenes that fitted are whole; those that did not are absent.
        for (k, _) in tree(&mnt) {
            assert!(!k.contains('#'), "a temporary file left: {k}");
            if k.ends_with(".wgscene") {
                let bytes = std::fs::read(mnt.join(&k)).unwrap();
                wayglass::scenes::decode(&bytes, &k).unwrap();
            }
        }
        assert!(!mnt.join("done/prepare").exists());
    });
    let _ = Command::new("umount").arg(&mnt).status();
    if let Err(e) = result {
        std::panic::resume_unwind(e);
    }
}

/// Panorama folders along the demo's route, written once.
fn pano_folders() -> &'static Path {
    static D: OnceLock<PathBuf> = OnceLock::new();
    D.get_or_init(|| {
        let d = std::env::temp_dir().join(format!("wayglass-batch-panos-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let (code, err) = wayglass(&[
            "pano",
            "synth-route",
            "--along",
            "60.17100,24.94210;60.17075,24.94270;60.17030,24.94280",
            "--every",
            "20",
            "--size",
            "512x256",
            "--depth-size",
            "256x128",
            "--out",
            d.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{err}");
        d
    })
}

/// `wayglass prepare` of `panos` into `store`, tiles of `tile_m`; its
/// stderr.
fn prepare_scenes(panos: &Path, store: &Path, tile_m: &str) -> String {
    let (code, err) = wayglass(&[
        "prepare",
        "--pano",
        panos.to_str().unwrap(),
        "--scenes",
        store.to_str().unwrap(),
        "--tile-m",
        tile_m,
    ]);
    assert_eq!(code, 0, "{err}");
    err
}

/// `wayglass render` of the demo's walk at `hz` on the CPU into `out`,
/// with `extra` options.
fn render_walk(hz: &str, extra: &[&str], out: &Path) -> (i32, String) {
    let mut args = vec![
        "render",
        "--from",
        "60.17100,24.94210",
        "--to",
        "Ateneum",
        "--walk",
        "--walk-hz",
        hz,
        "--adapter",
        "cpu",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    wayglass(&args)
}

#[test]
fn frames_from_prepared_scenes_are_the_frames_from_the_panoramas() {
    let dir = tempfile::tempdir().unwrap();
    let panos = pano_folders();
    let store = dir.path().join("scenes");
    // One tile: refined together, as render refines the folders it reads.
    prepare_scenes(panos, &store, "10000");
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    for (extra, out) in [
        (["--pano", panos.to_str().unwrap()], &a),
        (["--scenes", store.to_str().unwrap()], &b),
    ] {
        let (code, err) = render_walk("0.5", &extra, out);
        assert_eq!(code, 0, "{err}");
    }
    let (ta, tb) = (tree(&a), tree(&b));
    assert!(ta.len() > 10, "{} frames", ta.len());
    assert_eq!(ta, tb, "frames differ between --pano and --scenes");
    let rows = std::fs::read_to_string(b.join("frames.jsonl")).unwrap();
    assert!(rows.contains("\"pano\":0"), "no frame drew a panorama");
    // A rerun of prepare writes no scene again.
    let err = prepare_scenes(panos, &store, "10000");
    assert!(err.contains("0 scenes written"), "{err}");
}

#[test]
fn broken_and_stale_scenes_are_refused_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let panos = pano_folders();
    let store = dir.path().join("scenes");
    prepare_scenes(panos, &store, "100");
    let scene = std::fs::read_dir(store.join("scenes"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "wgscene"))
        .unwrap();
    let good = std::fs::read(&scene).unwrap();
    let name = scene.file_name().unwrap().to_string_lossy().into_owned();
    let out = dir.path().join("f");
    let render = || render_walk("1", &["--scenes", store.to_str().unwrap()], &out);
    let mut flipped = good.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0x55;
    for (bytes, why) in [
        (good[..good.len() / 3].to_vec(), "truncated"),
        (flipped, "corrupt"),
        (b"not a scene".to_vec(), "not a wayglass scene file"),
    ] {
        std::fs::write(&scene, &bytes).unwrap();
        let (code, err) = render();
        assert_eq!(code, 2, "{why}: {err}");
        assert!(err.contains(why) && err.contains(&name), "{why}: {err}");
    }
    std::fs::write(&scene, &good).unwrap();
    // The index for another map: stale.
    let index = store.join("scenes/index.json");
    let text = std::fs::read_to_string(&index).unwrap();
    let sha = wayglass::session::setup::map_sha256(None).unwrap();
    std::fs::write(&index, text.replace(&sha, &"0".repeat(64))).unwrap();
    let (code, err) = render();
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("stale") && err.contains("another map"),
        "{err}"
    );
    std::fs::remove_file(&index).unwrap();
    let (code, err) = render();
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("no scene index"), "{err}");
}

#[test]
fn an_unreachable_s3_endpoint_fails_quickly_with_why() {
    let dir = tempfile::tempdir().unwrap();
    let p = plan(dir.path(), QUICK, &dir.path().join("store"));
    // A port nothing listens on.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let endpoint = format!("http://127.0.0.1:{port}");
    let t0 = std::time::Instant::now();
    let (code, err) = wayglass_env(
        &[
            "batch",
            "run",
            p.to_str().unwrap(),
            "--shard",
            "0/1",
            "--store",
            "s3://nowhere/run",
        ],
        &[
            ("AWS_ENDPOINT", &endpoint),
            ("AWS_ACCESS_KEY_ID", "test"),
            ("AWS_SECRET_ACCESS_KEY", "test"),
        ],
    );
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("s3://nowhere/run"), "{err}");
    assert!(t0.elapsed().as_secs() < 60, "{:?}", t0.elapsed());
}

/// The Python with Ray and moto: `target/batch-venv`, made from
/// `scripts/requirements-batch.txt` where it is not there; `None` where
/// there is no Python.
fn batch_python() -> Option<PathBuf> {
    static P: OnceLock<Option<PathBuf>> = OnceLock::new();
    P.get_or_init(|| {
        let python = ["python3", "python"].into_iter().find(|p| {
            Command::new(p)
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success())
        })?;
        let venv = root().join("target/batch-venv");
        let py = venv.join("bin/python");
        let reqs = root().join("scripts/requirements-batch.txt");
        let stamp = venv.join("requirements.txt");
        let wanted = std::fs::read_to_string(&reqs).unwrap();
        if std::fs::read_to_string(&stamp).ok().as_deref() != Some(wanted.as_str()) {
            let ok = Command::new(python)
                .args(["-m", "venv", "--clear", venv.to_str().unwrap()])
                .status()
                .is_ok_and(|s| s.success());
            assert!(
                ok,
                "cannot make a virtual environment with {python} -m venv"
            );
            let ok = Command::new(&py)
                .args(["-m", "pip", "install", "-q", "-r", reqs.to_str().unwrap()])
                .status()
                .is_ok_and(|s| s.success());
            assert!(ok, "pip cannot install {}", reqs.display());
            std::fs::write(&stamp, wanted).unwrap();
        }
        Some(py)
    })
    .clone()
}

/// A local S3 server (moto) on a free port, stopped when dropped.
struct Moto(std::process::Child, String);

impl Drop for Moto {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn moto(py: &Path) -> Moto {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let server = py.with_file_name("moto_server");
    let child = Command::new(server)
        .args(["-H", "127.0.0.1", "-p", &port.to_string()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let endpoint = format!("http://127.0.0.1:{port}");
    let m = Moto(child, endpoint.clone());
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            std::time::Instant::now() < deadline,
            "moto_server did not start"
        );
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let ok = Command::new(py)
        .args([
            "-c",
            "import boto3,sys; boto3.client('s3', endpoint_url=sys.argv[1], region_name='us-east-1', aws_access_key_id='t', aws_secret_access_key='t').create_bucket(Bucket='wayglass')",
            &endpoint,
        ])
        .status()
        .is_ok_and(|s| s.success());
    assert!(ok, "cannot make the bucket");
    m
}

fn ray_run(
    py: &Path,
    plan: &Path,
    store: &str,
    binary: &str,
    env: &[(&str, &str)],
    home: &Path,
) -> (i32, String) {
    let out = Command::new(py)
        .args([
            root().join("scripts/batch_ray.py").to_str().unwrap(),
            plan.to_str().unwrap(),
            "--workers",
            "2",
            "--store",
            store,
            "--wayglass",
            binary,
        ])
        .env("RAY_USAGE_STATS_ENABLED", "0")
        .env("HOME", home)
        .envs(env.iter().copied())
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `examples/batch/small.toml` through Ray on `file://` (one transient
/// failure injected and retried), again (nothing rewritten), through a
/// serial loop of `batch run --shard i/3` (the same bytes), and through Ray
/// on moto's `s3://` (the same bytes again).
#[test]
fn the_small_batch_runs_on_ray_and_in_a_loop_to_the_same_bytes() {
    let Some(py) = batch_python() else {
        eprintln!("skipped: no Python here (Ray and moto need it)");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let home = dir.path().join("home");
    std::fs::create_dir_all(&home).unwrap();
    let ray_store = dir.path().join("ray");
    let manifest = root().join("examples/batch/small.toml");
    let plan = dir.path().join("plan.json");
    let (code, err) = plan_cmd(&manifest, &ray_store, &plan);
    assert_eq!(code, 0, "{err}");
    let tasks: serde_json::Value = serde_json::from_slice(&std::fs::read(&plan).unwrap()).unwrap();
    let n = tasks["tasks"].as_array().unwrap().len();
    assert!((4..=8).contains(&n), "{n} tasks");
    // A wayglass whose first shard fails once as a store would (exit 1).
    let flaky = dir.path().join("flaky.sh");
    let flag = dir.path().join("failed-once");
    std::fs::write(
        &flaky,
        format!(
            "#!/bin/sh\nif [ \"$2\" = run ] && [ ! -e {flag} ] && [ \"$5\" = 0/{n} ]; then touch {flag}; echo 'injected: store unreachable' >&2; exit 1; fi\nexec {bin} \"$@\"\n",
            flag = flag.display(),
            bin = bin(),
        ),
    )
    .unwrap();
    Command::new("chmod")
        .args(["+x", flaky.to_str().unwrap()])
        .status()
        .unwrap();
    let (code, err) = ray_run(
        &py,
        &plan,
        ray_store.to_str().unwrap(),
        flaky.to_str().unwrap(),
        &[],
        &home,
    );
    assert_eq!(code, 0, "{err}");
    assert!(flag.exists(), "the failure was not injected");
    assert!(err.contains(&format!("shard 0/{n} passed")), "{err}");
    let first = tree(&ray_store);
    assert!(first.contains_key("reduce/matrix/matrix.txt"), "{first:?}");
    assert!(first.contains_key("scenes/index.json"));
    // Again: every task is done, nothing is rewritten.
    let before = mtimes(&ray_store);
    let (code, err) = ray_run(&py, &plan, ray_store.to_str().unwrap(), bin(), &[], &home);
    assert_eq!(code, 0, "{err}");
    let after = mtimes(&ray_store);
    for (k, t) in &before {
        if k.starts_with("out/")
            || k.starts_with("done/")
            || k.starts_with("scenes/") && k.ends_with(".wgscene")
        {
            assert_eq!(after.get(k), Some(t), "{k} rewritten");
        }
    }
    // A serial loop of three shards, no Ray: the same bytes.
    let loop_store = dir.path().join("loop");
    for i in 0..3 {
        let shard = format!("{i}/3");
        let (code, err) = wayglass(&[
            "batch",
            "run",
            plan.to_str().unwrap(),
            "--shard",
            &shard,
            "--store",
            loop_store.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{err}");
    }
    let (code, err) = wayglass(&[
        "batch",
        "reduce",
        plan.to_str().unwrap(),
        "--store",
        loop_store.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(
        tree(&loop_store),
        first,
        "the loop's outputs differ from Ray's"
    );
    // On moto's S3, through Ray: the same bytes, read back through the
    // store.
    let server = moto(&py);
    let env = [
        ("AWS_ENDPOINT", server.1.as_str()),
        ("AWS_ACCESS_KEY_ID", "test"),
        ("AWS_SECRET_ACCESS_KEY", "test"),
        ("AWS_REGION", "us-east-1"),
    ];
    let (code, err) = ray_run(&py, &plan, "s3://wayglass/small", bin(), &env, &home);
    assert_eq!(code, 0, "{err}");
    let (code, err) = wayglass_env(
        &[
            "batch",
            "status",
            plan.to_str().unwrap(),
            "--store",
            "s3://wayglass/small",
        ],
        &env,
    );
    assert_eq!(code, 0, "{err}");
    for (k, v) in &env {
        std::env::set_var(k, v);
    }
    let s3 = wayglass::store::Store::open("s3://wayglass/small").unwrap();
    let mut on_s3 = BTreeMap::new();
    for k in s3
        .list("out")
        .unwrap()
        .into_iter()
        .chain(s3.list("done").unwrap())
        .chain(s3.list("scenes").unwrap())
        .chain(s3.list("reduce").unwrap())
    {
        let bytes = s3.get(&k, 1 << 30).unwrap().unwrap();
        on_s3.insert(k, wayglass::session::setup::sha256_hex(&bytes));
    }
    assert_eq!(on_s3, first, "S3's outputs differ from file://'s");
    // Create-only on S3 too: a second write of a key leaves the first.
    let k = "probe/once";
    assert_eq!(
        s3.put_create(k, b"1".to_vec()).unwrap(),
        wayglass::store::Put::Written
    );
    assert_eq!(
        s3.put_create(k, b"2".to_vec()).unwrap(),
        wayglass::store::Put::AlreadyThere
    );
    assert_eq!(s3.get(k, 10).unwrap().unwrap(), b"1");
}

/// A batch's prepare job of panorama folders makes the scenes, keys and
/// index `wayglass prepare` makes of them (its inputs' hashes are the
/// plan's, not read again).
#[test]
fn a_batch_prepare_of_folders_is_wayglass_prepare() {
    let dir = tempfile::tempdir().unwrap();
    let panos = pano_folders();
    let batch_store = dir.path().join("batch");
    let manifest = format!(
        "[[job]]\nname = \"f\"\nkind = \"prepare\"\npano = [{:?}]\ntile_m = 100\n",
        panos.display().to_string()
    );
    let p = plan(dir.path(), &manifest, &batch_store);
    for args in [
        ["batch", "run", p.to_str().unwrap(), "--shard", "0/1"].as_slice(),
        ["batch", "reduce", p.to_str().unwrap()].as_slice(),
    ] {
        let (code, err) = wayglass(args);
        assert_eq!(code, 0, "{err}");
    }
    let cli_store = dir.path().join("cli");
    prepare_scenes(panos, &cli_store, "100");
    let scenes = |store: &Path| {
        let mut t = tree(store);
        t.retain(|k, _| k.starts_with("scenes/"));
        t
    };
    let from_batch = scenes(&batch_store);
    assert!(from_batch.len() > 2, "{from_batch:?}");
    assert_eq!(from_batch, scenes(&cli_store));
}
