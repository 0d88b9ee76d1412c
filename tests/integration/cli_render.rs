//! `wayglass render` and `wayglass stream` end to end, and their bad input.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

const DISPLAY: &str = "custom:320,180,900,900,160,90";

fn sample() -> String {
    crate::common::helsinki_path().display().to_string()
}

fn run(args: &[&str], stdin: Option<&[u8]>, env: &[(&str, &str)]) -> (i32, Vec<u8>, String) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_wayglass"));
    cmd.args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    for (k, v) in env {
        cmd.env(k, v);
    }
    let mut child = cmd.spawn().unwrap();
    let mut sin = child.stdin.take().unwrap();
    if let Some(s) = stdin {
        // A child that refuses its arguments exits before it reads: its
        // closed pipe is not the test's failure.
        match sin.write_all(s) {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
            r => r.unwrap(),
        }
    }
    drop(sin);
    let out = child.wait_with_output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        out.stdout,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn poses_file(dir: &Path, text: &str, name: &str) -> PathBuf {
    let f = dir.join(name);
    std::fs::write(&f, text).unwrap();
    f
}

/// Poses along Kaivokatu towards Ateneum, with broken lines among them.
const POSES: &str = r#"{"t": 0, "lat": 60.17085, "lon": 24.94235, "heading": 120, "pitch": -3}
{"t": 1, "lat": 60.17075, "lon": 24.94260, "heading": 140, "accuracy_m": 2}
this is not json
{"t": 0.5, "lat": 60.17075, "lon": 24.94260, "heading": 140}
{"t": 2, "lat": 61.5, "lon": 24.94, "heading": 0}
{"t": 3, "lat": 60.17075, "lon": 24.94260, "heading": 1e999}
{"t": 4, "e": 0, "n": 0, "height": 1.7, "heading": 90, "roll": 3}
"#;

fn render(dir: &Path, poses: &Path, extra: &[&str]) -> (i32, String, PathBuf) {
    let out = dir.join("frames");
    let osm = sample();
    let mut args = vec![
        "render",
        "--osm",
        &osm,
        "--from",
        "60.17100,24.94210",
        "--to",
        "Ateneum",
        "--poses",
        poses.to_str().unwrap(),
        "--adapter",
        "cpu",
        "--out",
        out.to_str().unwrap(),
    ];
    if !extra.contains(&"--display") {
        args.extend_from_slice(&["--display", DISPLAY]);
    }
    args.extend_from_slice(extra);
    let (c, _, e) = run(&args, None, &[]);
    (c, e, out)
}

fn lines(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("frames.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn renders_frames_and_skips_bad_poses_with_warnings() {
    let tmp = tempfile::tempdir().unwrap();
    let poses = poses_file(tmp.path(), POSES, "poses.jsonl");
    let (c, e, out) = render(tmp.path(), &poses, &[]);
    assert_eq!(c, 0, "{e}");
    let l = lines(&out);
    assert_eq!(l.len(), 7);
    let good: Vec<&serde_json::Value> = l.iter().filter(|v| v.get("skipped").is_none()).collect();
    assert_eq!(good.len(), 3, "{l:?}");
    for v in &good {
        for k in ["frame", "t", "state", "layers_drawn"] {
            assert!(!v[k].is_null(), "{k}");
        }
        let f = out.join(v["files"][0].as_str().unwrap());
        let img = image::open(&f).unwrap().to_rgba8();
        assert_eq!(img.dimensions(), (320, 180));
        assert!(v["layers_drawn"]
            .as_array()
            .unwrap()
            .iter()
            .any(|x| x == "hud"));
    }
    assert!(e.contains("poses.jsonl:3: skipped"), "{e}");
    assert!(e.contains("timestamps go backwards"), "{e}");
    assert!(e.contains("outside the map"), "{e}");
    assert!(e.contains("poses.jsonl:6"), "{e}");
    assert!(!e.contains("panicked"));
    let states: Vec<&str> = good.iter().map(|v| v["state"].as_str().unwrap()).collect();
    assert!([
        "on_route",
        "approaching_turn",
        "at_turn",
        "off_route",
        "arrived"
    ]
    .contains(&states[0]));
}

/// Small synthetic panoramas every 20 m along the demo route's start, in
/// `dir/panos`.
fn small_panos(dir: &Path) -> PathBuf {
    let panos = dir.join("panos");
    let osm = sample();
    let (c, _, e) = run(
        &[
            "pano",
            "synth-route",
            "--osm",
            &osm,
            "--along",
            "60.17095,24.94230;60.17060,24.94300",
            "--every",
            "20",
            "--size",
            "512x256",
            "--depth-size",
            "256x128",
            "--out",
            panos.to_str().unwrap(),
        ],
        None,
        &[],
    );
    assert_eq!(c, 0, "{e}");
    panos
}

#[test]
fn stereo_virtual_with_panoramas_and_csv_poses() {
    let tmp = tempfile::tempdir().unwrap();
    let panos = small_panos(tmp.path());
    let poses = poses_file(
        tmp.path(),
        "t,lat,lon,heading,pitch\n0,60.17085,24.94235,120,-3\n1,60.17075,24.94260,140,-3\n",
        "poses.csv",
    );
    let (c, e, out) = render(
        tmp.path(),
        &poses,
        &[
            "--stereo",
            "--background",
            "virtual",
            "--pano",
            panos.to_str().unwrap(),
        ],
    );
    assert_eq!(c, 0, "{e}");
    let l = lines(&out);
    assert_eq!(l.len(), 2);
    assert!(l[0]["pano"].is_number(), "a panorama within 25 m is used");
    let files = l[0]["files"].as_array().unwrap();
    assert_eq!(files.len(), 2);
    let left = image::open(out.join(files[0].as_str().unwrap()))
        .unwrap()
        .to_rgba8();
    let right = image::open(out.join(files[1].as_str().unwrap()))
        .unwrap()
        .to_rgba8();
    assert!(
        left.pixels().all(|p| p[3] == 255),
        "the virtual view is opaque"
    );
    assert_ne!(left, right, "the eyes see from 63 mm apart");
}

#[test]
fn poses_with_the_glasses_tracking_are_fused() {
    let tmp = tempfile::tempdir().unwrap();
    let at = r#""lat": 60.17085, "lon": 24.94235, "accuracy_m": 0.5, "heading_accuracy_deg": 2"#;
    let text = [
        format!(
            r#"{{"t": 0, {at}, "heading": 120, "odometry": {{"x": 0, "y": 0, "heading": 10}}}}"#
        ),
        // 30 degrees off while the tracker saw no turn: set aside (15
        // sigma), the drawn heading stays.
        format!(
            r#"{{"t": 0.1, {at}, "heading": 150, "odometry": {{"x": 0, "y": 0, "heading": 10}}}}"#
        ),
        // A head turn of 30 degrees that the tracker saw: drawn at once.
        format!(
            r#"{{"t": 0.2, {at}, "heading": 150, "odometry": {{"x": 0, "y": 0, "heading": 40}}}}"#
        ),
        format!(r#"{{"t": 0.3, {at}, "heading": 150, "odometry": [0, 0, 40]}}"#),
    ]
    .join("\n");
    let poses = poses_file(tmp.path(), &text, "fused.jsonl");
    let (c, e, out) = render(tmp.path(), &poses, &[]);
    assert_eq!(c, 0, "{e}");
    let l = lines(&out);
    assert_eq!(l.len(), 4, "{l:?}");
    let heading = |i: usize| l[i]["drawn"]["heading_deg"].as_f64().unwrap();
    assert!((heading(0) - 120.0).abs() < 1e-6, "{l:?}");
    assert!((heading(1) - 120.0).abs() < 1e-6, "{l:?}");
    assert!((heading(2) - 150.0).abs() < 1e-6, "{l:?}");
    // Two fixes taken: the heading's sigma is 2 / sqrt(2).
    let acc = l[2]["drawn"]["heading_accuracy_deg"].as_f64().unwrap();
    assert!((acc - 2f64.sqrt()).abs() < 0.01, "{acc}");
    assert!(
        l[3]["skipped"].as_str().unwrap().contains("odometry"),
        "{l:?}"
    );
    assert!(e.contains("fused.jsonl:4: skipped"), "{e}");
}

/// `wayglass stream` on the demo route at `DISPLAY` on the CPU adapter,
/// with `extra` options and `stdin`.
/// `stream`'s arguments after `--osm`: the demo route, small frames, the
/// CPU adapter.
const STREAM_ROUTE: [&str; 8] = [
    "--from",
    "60.17100,24.94210",
    "--to",
    "Ateneum",
    "--display",
    DISPLAY,
    "--adapter",
    "cpu",
];

fn stream(extra: &[&str], stdin: &[u8]) -> (i32, Vec<u8>, String) {
    let osm = sample();
    let mut args = vec!["stream", "--osm", &osm];
    args.extend_from_slice(&STREAM_ROUTE);
    args.extend_from_slice(extra);
    run(&args, Some(stdin), &[])
}

#[test]
fn stream_gives_one_raw_frame_per_pose_line() {
    let input = b"{\"t\": 0, \"lat\": 60.17085, \"lon\": 24.94235, \"heading\": 120}\nbroken\n{\"t\": 1, \"lat\": 60.17075, \"lon\": 24.94260, \"heading\": 140}\n";
    let (c, out, e) = stream(&[], input);
    assert_eq!(c, 0, "{e}");
    assert_eq!(out.len(), 3 * 320 * 180 * 4, "three frames for three lines");
    assert!(e.contains("stdin:2"), "{e}");
    let (c, out, e) = stream(&["--png"], &input[..60]);
    assert_eq!(c, 0, "{e}");
    assert!(image::load_from_memory(&out).is_ok());
}

/// Issue 24: a display pipeline sends poses ahead, so the stream draws one
/// frame while its writer writes the one before. The frames must still
/// come one per line, in order: the same bytes as a lock-step reader gets
/// (one line written, its frame read, then the next line), and the frames
/// differ from each other (the head turns), and are those written to a
/// file (the first reader's handed to its pipe by reference,
/// `--zero-copy`). A reader that closes stdout mid-stream ends it quietly with the
/// SIGPIPE status, not a hang or a panic.
#[test]
fn stream_with_poses_ahead_keeps_order_and_ends_when_stdout_closes() {
    let pose = |t: u32, lon: f64, heading: u32| {
        format!("{{\"t\": {t}, \"lat\": 60.17085, \"lon\": {lon}, \"heading\": {heading}}}\n")
    };
    let lines: Vec<String> = (0..6)
        .map(|i| pose(i, 24.94235 + 0.00002 * f64::from(i), 90 + 25 * i))
        .collect();
    let frame = 320 * 180 * 4;
    let (c, ahead, e) = stream(&["--zero-copy"], lines.concat().as_bytes());
    assert_eq!(c, 0, "{e}");
    assert_eq!(ahead.len(), 6 * frame);
    let osm = sample();
    let spawn_with = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_wayglass"))
            .args(["stream", "--osm", &osm])
            .args(STREAM_ROUTE)
            .args(extra)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let mut child = spawn_with(&[]);
    let mut sin = child.stdin.take().unwrap();
    let mut sout = child.stdout.take().unwrap();
    let mut lockstep = vec![0u8; 6 * frame];
    for (line, got) in lines.iter().zip(lockstep.chunks_mut(frame)) {
        sin.write_all(line.as_bytes()).unwrap();
        sin.flush().unwrap();
        std::io::Read::read_exact(&mut sout, got).unwrap();
    }
    drop(sin);
    assert!(child.wait().unwrap().success());
    for i in 0..6 {
        let range = i * frame..(i + 1) * frame;
        assert!(ahead[range.clone()] == lockstep[range], "frame {i} differs");
    }
    assert_ne!(&ahead[..frame], &ahead[3 * frame..4 * frame]);
    // Into a pipe by reference (--zero-copy, Linux) above, copied into
    // one (lock-step) and written to a file: the same bytes.
    let file = tempfile::NamedTempFile::new().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_wayglass"))
        .args(["stream", "--osm", &osm])
        .args(STREAM_ROUTE)
        .stdin(Stdio::piped())
        .stdout(file.reopen().unwrap())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut sin = child.stdin.take().unwrap();
    sin.write_all(lines.concat().as_bytes()).unwrap();
    drop(sin);
    assert!(child.wait().unwrap().success());
    assert!(
        std::fs::read(file.path()).unwrap() == ahead,
        "a file's frames differ from a pipe's"
    );

    // Stdout closed after one frame, with many poses still to come,
    // copied into the pipe or handed to it.
    for extra in [&[][..], &["--zero-copy"]] {
        let mut child = spawn_with(extra);
        let mut sin = child.stdin.take().unwrap();
        let writer = std::thread::spawn(move || {
            for i in 0..400 {
                if sin
                    .write_all(pose(i, 24.94235, 90 + i % 90).as_bytes())
                    .is_err()
                {
                    break;
                }
            }
        });
        let mut sout = child.stdout.take().unwrap();
        let mut first = vec![0u8; frame];
        std::io::Read::read_exact(&mut sout, &mut first).unwrap();
        drop(sout);
        let out = child.wait_with_output().unwrap();
        writer.join().unwrap();
        let e = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(141), "{extra:?}: {e}");
        // (Lines not ours, such as Mesa's Vulkan loader's "error:
        // XDG_RUNTIME_DIR is invalid" on a machine without a session, do
        // not count.)
        assert!(
            !e.contains("panicked") && !e.contains("wayglass: error"),
            "{e}"
        );
    }
}

/// Issue 23: a blank line is no pose line (no frame); a line that is not
/// UTF-8 or longer than the line limit is one, with a transparent frame and
/// a warning, and the stream goes on past it.
#[test]
fn stream_lines_blank_not_utf8_and_too_long() {
    let pose = b"{\"t\": 0, \"lat\": 60.17085, \"lon\": 24.94235, \"heading\": 120}\n";
    let mut input = pose.to_vec();
    input.extend_from_slice(b"\n   \n");
    input.extend_from_slice(b"\xff\xfe{\"t\": 1}\n");
    input.extend_from_slice(&vec![b'x'; wayglass::limits::MAX_LINE_BYTES + 10]);
    input.push(b'\n');
    input.extend_from_slice(pose);
    let (c, out, e) = stream(&[], &input);
    assert_eq!(c, 0, "{e}");
    let frame = 320 * 180 * 4;
    assert_eq!(out.len(), 4 * frame, "four frames for four non-blank lines");
    assert!(e.contains("stdin:4: the line is not UTF-8"), "{e}");
    assert!(e.contains("stdin:5: the line is 65546 bytes"), "{e}");
    // The bad lines' frames are transparent, the poses' are not.
    assert!(out[frame..3 * frame].iter().all(|&b| b == 0));
    assert!(out[..frame].iter().any(|&b| b != 0));
}

#[test]
fn bad_render_input() {
    let tmp = tempfile::tempdir().unwrap();
    let poses = poses_file(tmp.path(), POSES, "poses.jsonl");
    let bad = |extra: &[&str], expect: &str| {
        let (c, e, _) = render(tmp.path(), &poses, extra);
        assert_eq!(c, 2, "{extra:?}: {e}");
        assert!(e.contains(expect), "{extra:?}: {e}");
        assert!(!e.contains("panicked"), "{e}");
    };
    bad(&["--display", "hololens"], "unknown display profile");
    bad(&["--layers", "arrow,sparkles"], "unknown layer");
    bad(&["--background", "plaid"], "unknown background");
    bad(&["--pano", "/nonexistent/pano"], "no such panorama folder");
    bad(&["--stereo", "5"], "interpupillary");
    let style = poses_file(tmp.path(), "[arrow]\ncolour = [9, 0, 0, 1]\n", "style.toml");
    bad(&["--style", style.to_str().unwrap()], "arrow.colour");
    // A panorama whose depth is not 2:1.
    let pano = tmp.path().join("p");
    let osm = sample();
    let (c, _, e) = run(
        &[
            "pano",
            "synth",
            "--osm",
            &osm,
            "--at",
            "60.17085,24.94235",
            "--size",
            "256x128",
            "--depth-size",
            "128x64",
            "--out",
            pano.to_str().unwrap(),
        ],
        None,
        &[],
    );
    assert_eq!(c, 0, "{e}");
    std::fs::remove_file(pano.join("depth.gsv.txt")).unwrap();
    std::fs::write(
        pano.join("depth.png"),
        wayglass::panorama::depth::gray16_png(30, 20, &vec![1000; 600], &[]),
    )
    .unwrap();
    bad(&["--pano", pano.to_str().unwrap()], "not 2:1");
    // No poses at all.
    let empty = poses_file(tmp.path(), "\n", "empty.jsonl");
    let (c, e, _) = render(tmp.path(), &empty, &[]);
    assert_eq!(c, 2, "{e}");
    assert!(e.contains("no poses"), "{e}");
}

#[test]
fn no_adapter_is_a_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    let poses = poses_file(tmp.path(), POSES, "poses.jsonl");
    let out = tmp.path().join("o");
    let osm = sample();
    // A backend this machine does not have.
    let (c, _, e) = run(
        &[
            "render",
            "--osm",
            &osm,
            "--from",
            "60.17100,24.94210",
            "--to",
            "Ateneum",
            "--poses",
            poses.to_str().unwrap(),
            "--display",
            DISPLAY,
            "--out",
            out.to_str().unwrap(),
        ],
        None,
        &[("WGPU_BACKEND", "metal")],
    );
    assert_ne!(c, 0);
    assert!(e.contains("no graphics adapter"), "{e}");
    assert!(!e.contains("panicked"), "{e}");
}

#[cfg(feature = "viewer")]
#[test]
fn view_rejects_bad_input_before_opening_a_window() {
    let osm = sample();
    let bad_style = std::env::temp_dir().join("wayglass-view-bad-style.toml");
    std::fs::write(&bad_style, "[arrow]\ncolour = [2, 0, 0, 1]\n").unwrap();
    let bad_style = bad_style.to_string_lossy().into_owned();
    for (args, says) in [
        (vec!["view", "--osm", "no/such.osm.pbf"], "no/such.osm.pbf"),
        (
            vec![
                "view",
                "--osm",
                &osm,
                "--from",
                "60.171,24.942",
                "--to",
                "No Such Building",
            ],
            "No Such Building",
        ),
        (vec!["view", "--size", "0x900"], "width and height"),
        (vec!["view", "--at=-5"], "--at"),
        (vec!["view", "--adapter", "tpu"], "tpu"),
        (vec!["view", "--display", "hologram"], "hologram"),
        (vec!["view", "--style", &bad_style], "arrow.colour"),
        (vec!["view", "--pano", "no/such/folder"], "no/such/folder"),
    ] {
        let (c, _, e) = run(&args, None, &[]);
        assert_eq!(c, 2, "{args:?}: {e}");
        assert!(e.contains(says), "{args:?}: {e}");
        assert!(!e.contains("panicked"), "{args:?}: {e}");
    }
}

/// `render --camera DIR`: a pose with its camera frame is drawn with the
/// heading the frame measured against the panorama; a pose without one is
/// drawn as given; a frame that cannot be read is a warning, not the end.
#[test]
fn render_registers_the_cameras_frames() {
    use wayglass::camera::{Camera, DisplayProfile, Eye};
    use wayglass::sim::synth::SynthScene;

    let tmp = tempfile::tempdir().unwrap();
    let osm = sample();
    let pano = tmp.path().join("pano");
    let (c, _, e) = run(
        &[
            "pano",
            "synth",
            "--osm",
            &osm,
            "--at",
            "60.17085,24.94235",
            "--heading",
            "120",
            "--size",
            "1024x512",
            "--out",
            pano.to_str().unwrap(),
        ],
        None,
        &[],
    );
    assert_eq!(c, 0, "{e}");
    // The true pose 2 m from the panorama; the localiser reports it 1.5
    // degrees off, claiming IMAGO's accuracy.
    let truth_line = r#"{"t": 0, "lat": 60.17084, "lon": 24.94238, "heading": 120, "pitch": -3}"#;
    let map = crate::common::helsinki();
    let truth = wayglass::pose::read_pose_line(truth_line, &map.frame).unwrap();
    let reported = |t: u32| {
        format!(
            r#"{{"t": {t}, "lat": 60.17084, "lon": 24.94238, "heading": 121.5, "pitch": -3, "accuracy_m": 0.5, "heading_accuracy_deg": 2}}"#
        )
    };
    let poses = poses_file(
        tmp.path(),
        &format!("{}\n{}\n{}\n", reported(0), reported(1), reported(2)),
        "poses.jsonl",
    );
    // The camera is the display's field of view: frame 0 sees the world
    // from the true pose, frame 1 has none, frame 2's file is broken.
    let camera_dir = tmp.path().join("camera");
    std::fs::create_dir_all(&camera_dir).unwrap();
    let k: wayglass::camera::Intrinsics = DISPLAY.parse::<DisplayProfile>().unwrap().intrinsics();
    let view =
        SynthScene::from_map(&map).render_view(&Camera::new(&truth, k, Eye::Mono, 0.063), 300.0);
    view.image
        .save(camera_dir.join("camera_000000.png"))
        .unwrap();
    std::fs::write(camera_dir.join("camera_000002.png"), b"not a png").unwrap();

    let (c, e, out) = render(
        tmp.path(),
        &poses,
        &[
            "--pano",
            pano.to_str().unwrap(),
            "--camera",
            camera_dir.to_str().unwrap(),
        ],
    );
    assert_eq!(c, 0, "{e}");
    let l = lines(&out);
    assert_eq!(l.len(), 3, "{l:?}");
    let r = &l[0]["registration"];
    let offset = r["heading_offset_deg"]
        .as_f64()
        .unwrap_or_else(|| panic!("{r}"));
    assert!((offset + 1.5).abs() <= 0.15, "measured {offset}");
    // The match claims Street View's panoramas (the default: 0.7 degrees
    // of the panorama's own, beside 0.375 of parallax) against the pose's
    // 2 degrees, so the heading drawn keeps 0.63 / 4.63 = 14% of the
    // error, 0.2 degrees, and the match's own.
    let drawn = l[0]["drawn"]["heading_deg"].as_f64().unwrap();
    assert!((drawn - 120.0).abs() < 0.3, "drawn at {drawn}");
    // Told its panorama is where it claims to be (survey grade, 0.2
    // degrees), the match weighs 0.43 against the pose's 2: the drawn
    // heading keeps 0.18 / 4.18 = 4% of the error, 0.07 degrees, and the
    // match's own.
    let survey_dir = tmp.path().join("survey");
    let (c, e, survey) = render(
        &survey_dir,
        &poses,
        &[
            "--pano",
            pano.to_str().unwrap(),
            "--camera",
            camera_dir.to_str().unwrap(),
            "--register-options",
            r#"{"reference_sigma_m": 0.2, "reference_sigma_deg": 0.2}"#,
        ],
    );
    assert_eq!(c, 0, "{e}");
    let survey_drawn = lines(&survey)[0]["drawn"]["heading_deg"].as_f64().unwrap();
    assert!(
        (survey_drawn - 120.0).abs() < 0.15 && (survey_drawn - 120.0).abs() < (drawn - 120.0).abs(),
        "survey grade drawn at {survey_drawn}, Street View's at {drawn}"
    );
    assert!(l[1]["registration"].is_null());
    let refused = l[2]["registration"]["refused"].as_str().unwrap();
    assert!(refused.contains("cannot read"), "{refused}");
    assert!(
        e.contains("camera_000002.png") && e.contains("drawn without it"),
        "{e}"
    );
    assert_eq!(l[2]["files"].as_array().unwrap().len(), 1);

    // `stream --camera`: a pose line names its frame. The first frame is
    // the one `render` drew from the same pose and camera frame, and not
    // the one drawn without the camera.
    let rendered = image::open(out.join("frame_000000.png"))
        .unwrap()
        .to_rgba8();
    let naming = |line: &str, file: &str| {
        let mut v: serde_json::Value = serde_json::from_str(line).unwrap();
        v["camera"] = serde_json::json!(camera_dir.join(file));
        v.to_string()
    };
    let input = format!(
        "{}\n{}\n",
        naming(&reported(0), "camera_000000.png"),
        naming(&reported(1), "camera_000002.png")
    );
    let pano_arg = pano.to_str().unwrap();
    let stream_with_pano = |extra: &[&str]| {
        let args = [&["--pano", pano_arg], extra].concat();
        let (c, out, e) = stream(&args, input.as_bytes());
        assert_eq!(c, 0, "{e}");
        assert_eq!(out.len(), 2 * 320 * 180 * 4, "two frames for two lines");
        (out, e)
    };
    let (registered, e) = stream_with_pano(&["--camera"]);
    assert_eq!(&registered[..320 * 180 * 4], rendered.as_raw().as_slice());
    assert!(
        e.contains("stdin:2") && e.contains("drawn without it"),
        "{e}"
    );
    let (unregistered, _) = stream_with_pano(&[]);
    assert_ne!(&unregistered[..320 * 180 * 4], rendered.as_raw().as_slice());

    // Bad input: exit status 2, before anything is drawn.
    let bad = |extra: &[&str], expect: &str| {
        let (c, e, _) = render(tmp.path(), &poses, extra);
        assert_eq!(c, 2, "{extra:?}: {e}");
        assert!(e.contains(expect), "{extra:?}: {e}");
    };
    bad(&["--camera", camera_dir.to_str().unwrap()], "needs --pano");
    bad(
        &[
            "--camera",
            "/nonexistent/camera",
            "--pano",
            pano.to_str().unwrap(),
        ],
        "no such folder",
    );
    bad(&["--register-position-step-m", "0.4"], "needs --camera");
    bad(&["--register-options", "{}"], "needs --camera");
    let with_camera = |options: &'static str| {
        [
            "--camera",
            camera_dir.to_str().unwrap(),
            "--pano",
            pano.to_str().unwrap(),
            "--register-options",
            options,
        ]
        .map(str::to_owned)
    };
    for (options, expect) in [
        ("[1]", "not a JSON object"),
        ("{\"reference_sigma_deg\": -1}", "--register-options"),
        ("{\"no_such_field\": 1}", "unknown field"),
        ("{not json", "--register-options"),
    ] {
        let args = with_camera(options);
        bad(&args.iter().map(String::as_str).collect::<Vec<_>>(), expect);
    }
    bad(
        &[
            "--camera",
            camera_dir.to_str().unwrap(),
            "--pano",
            pano.to_str().unwrap(),
            "--register-position-step-m",
            "9",
        ],
        "out of range",
    );
}

/// Issue 24: `stream --pano` prepares its panoramas off the frame loop
/// (the feed) and says how many; `--all-panoramas` prepares them first, as
/// before; a `--resident` of 0 or a negative `--prefetch-m` is refused.
#[test]
fn stream_feeds_its_panoramas_or_prepares_them_all() {
    let tmp = tempfile::tempdir().unwrap();
    let panos = small_panos(tmp.path());
    let p = panos.to_str().unwrap();
    let input = b"{\"t\": 0, \"lat\": 60.17085, \"lon\": 24.94235, \"heading\": 120}\n{\"t\": 1, \"lat\": 60.17075, \"lon\": 24.94260, \"heading\": 140}\n";
    let (c, fed, e) = stream(&["--pano", p, "--resident", "2"], input);
    assert_eq!(c, 0, "{e}");
    assert_eq!(fed.len(), 2 * 320 * 180 * 4);
    assert!(e.contains("panoramas prepared off the frame loop"), "{e}");
    let (c, all, e) = stream(&["--pano", p, "--all-panoramas"], input);
    assert_eq!(c, 0, "{e}");
    assert_eq!(all.len(), fed.len());
    assert!(!e.contains("off the frame loop"), "{e}");
    for bad in [&["--resident", "0"][..], &["--prefetch-m", "-5"][..]] {
        let mut args = vec!["--pano", p];
        args.extend_from_slice(bad);
        let (c, _, e) = stream(&args, input);
        assert_eq!(c, 2, "{bad:?}: {e}");
    }
    // A panorama whose image is broken is left out with a warning naming
    // it, and the stream goes on; a broken pano.json is bad input.
    let first = std::fs::read_dir(&panos)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|d| d.join("pano.json").exists())
        .min()
        .unwrap();
    std::fs::write(first.join("pano.png"), b"\x89PNG broken").unwrap();
    let (c, out, e) = stream(&["--pano", p], input);
    assert_eq!(c, 0, "{e}");
    assert_eq!(out.len(), fed.len());
    assert!(e.contains("not used") && e.contains("pano.png"), "{e}");
    std::fs::write(first.join("pano.json"), b"{\"lat\": ").unwrap();
    let (c, _, e) = stream(&["--pano", p], input);
    assert_eq!(c, 2, "{e}");
    assert!(e.contains("pano.json"), "{e}");
}

/// `render --walk` and `stream --walk`: a walk made from the route, in
/// place of a pose file. By default a person's walk (no look-arounds, no
/// wrong turns): at 1 Hz a pose every 1.4 m from the start to the end, a
/// second apart, ending on arrival; the stream draws the same frames.
/// `--look-arounds` and `--wrong-turns` add eval's detours.
#[test]
fn render_and_stream_walk_the_route() {
    use wayglass::frame::LatLon;
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("walk");
    let plain = ["--walk", "--walk-hz", "1"];
    let mut args = vec!["render", "--out", out.to_str().unwrap()];
    args.extend_from_slice(&STREAM_ROUTE);
    args.extend_from_slice(&plain);
    let (c, _, e) = run(&args, None, &[]);
    assert_eq!(c, 0, "{e}");
    let rows = lines(&out);

    let map = crate::common::helsinki();
    let route = wayglass::route::router::route(
        &map,
        map.frame.to_enu(LatLon::new(60.171, 24.9421)),
        &wayglass::route::router::Target::Name("Ateneum".into()),
    )
    .unwrap();
    let (mut s, mut want) = (0.0, 0);
    while s <= route.length_m() {
        want += 1;
        s += 1.4;
    }
    assert_eq!(
        rows.len(),
        want,
        "a pose every 1.4 m of {} m",
        route.length_m()
    );
    let at = |r: &serde_json::Value| {
        map.frame.to_enu(LatLon::new(
            r["lat"].as_f64().unwrap(),
            r["lon"].as_f64().unwrap(),
        ))
    };
    for (k, w) in rows.windows(2).enumerate() {
        let dt = w[1]["t"].as_f64().unwrap() - w[0]["t"].as_f64().unwrap();
        assert!((dt - 1.0).abs() < 1e-9, "frame {k}: {dt} s");
        // 1.4 m along the route: as the crow flies, no more (less across
        // a corner).
        let step = (at(&w[1]) - at(&w[0])).length();
        assert!(step <= 1.4 + 1e-6 && step > 0.9, "frame {k}: {step} m");
    }
    let last = rows.last().unwrap()["instruction"].as_str().unwrap();
    assert!(last.starts_with("Arrived: Ateneum"), "{last}");

    // With its look-arounds the walk turns the head 60 degrees and more
    // off the route, and takes longer.
    let out2 = tmp.path().join("looks");
    let mut args = vec!["render", "--out", out2.to_str().unwrap()];
    args.extend_from_slice(&STREAM_ROUTE);
    args.extend_from_slice(&["--walk", "--walk-hz", "1", "--look-arounds"]);
    let (c, _, e) = run(&args, None, &[]);
    assert_eq!(c, 0, "{e}");
    let looks = lines(&out2);
    assert!(
        looks.len() > rows.len() + 10,
        "{} vs {}",
        looks.len(),
        rows.len()
    );

    // The stream's walk: the same frames, as raw RGBA.
    let (c, bytes, e) = stream(&plain, b"");
    assert_eq!(c, 0, "{e}");
    let frame_bytes = 320 * 180 * 4;
    assert_eq!(bytes.len(), want * frame_bytes);
    for k in [0, want / 2, want - 1] {
        let png = image::open(out.join(format!("frame_{k:06}.png")))
            .unwrap()
            .into_rgba8();
        assert!(
            png.as_raw()[..] == bytes[k * frame_bytes..(k + 1) * frame_bytes],
            "frame {k} differs between render and stream"
        );
    }

    // Its options need --walk; --walk and --poses do not go together.
    let poses = poses_file(tmp.path(), POSES, "poses.jsonl");
    let (c, e, _) = render(tmp.path(), &poses, &["--walk-hz", "2"]);
    assert_eq!(c, 2, "{e}");
    assert!(e.contains("--walk-hz needs --walk"), "{e}");
    let (c, e, _) = render(tmp.path(), &poses, &["--walk"]);
    assert_eq!(c, 2, "{e}");
    let (c, _, e) = stream(&["--walk", "--walk-speed", "100"], b"");
    assert_eq!(c, 2, "{e}");
    assert!(e.contains("out of range"), "{e}");
}

/// `see-through` and `transparent` are one background (as are `black`
/// and `additive`), in `render` as in `view`.
#[test]
fn background_names_are_one_set_with_aliases() {
    let tmp = tempfile::tempdir().unwrap();
    let poses = poses_file(tmp.path(), POSES, "poses.jsonl");
    let mut frames = Vec::new();
    for bg in ["see-through", "transparent", "black", "additive"] {
        let dir = tmp.path().join(bg);
        std::fs::create_dir_all(&dir).unwrap();
        let (c, e, out) = render(&dir, &poses, &["--background", bg]);
        assert_eq!(c, 0, "{bg}: {e}");
        frames.push(std::fs::read(out.join("frame_000000.png")).unwrap());
    }
    assert!(frames[0] == frames[1], "see-through and transparent differ");
    assert!(frames[2] == frames[3], "black and additive differ");
    assert!(frames[0] != frames[2]);
    let (c, e, _) = render(tmp.path(), &poses, &["--background", "clear"]);
    assert_eq!(c, 2);
    assert!(e.contains("see-through (or transparent)"), "{e}");
}

/// The layer names the commands' help lists are `overlay::Layer`'s, in
/// drawing order: the help's text is the one place beside that table they
/// are written, and this keeps the two together.
#[test]
fn the_help_lists_the_layers_of_the_layer_table() {
    let names = wayglass::overlay::Layers::ALL.to_string();
    for cmd in ["render", "stream", "demo"] {
        let out = Command::new(env!("CARGO_BIN_EXE_wayglass"))
            .args([cmd, "--help"])
            .output()
            .unwrap();
        let help = String::from_utf8_lossy(&out.stdout).replace('\n', " ");
        let help = help.split_whitespace().collect::<Vec<_>>().join(" ");
        assert!(
            help.contains(&names),
            "{cmd} --help lacks {names:?}: {help}"
        );
    }
}
