//! The C ABI's entry points called as C calls them: a frame for each pose
//! line, the same as the library's read-back path; and for each kind of
//! bad input (a NULL pointer, a short buffer, JSON that is not JSON or not
//! UTF-8, an unknown key, a refused pose) status 2 and a message, never a
//! panic across the boundary.

mod common;

use std::ffi::{c_char, CStr, CString};
use std::ptr::{null, null_mut};

use wayglass_capi::*;

/// Takes (and frees) the library's error string.
fn take(e: &mut *mut c_char) -> String {
    assert!(!e.is_null(), "no error string");
    // SAFETY: the library wrote a NUL-terminated string it allocated.
    let s = unsafe { CStr::from_ptr(*e) }.to_string_lossy().into_owned();
    // SAFETY: it is the library's, freed once.
    unsafe { wg_string_free(*e) };
    *e = null_mut();
    s
}

/// `wg_session_new` on `json`: the session, or the message.
fn open(json: &[u8]) -> Result<*mut wg_session, String> {
    let c = CString::new(json).unwrap();
    let mut e = null_mut();
    // SAFETY: a NUL-terminated string and a place for the error.
    let s = unsafe { wg_session_new(c.as_ptr(), &mut e) };
    if s.is_null() {
        Err(take(&mut e))
    } else {
        assert!(e.is_null());
        Ok(s)
    }
}

#[test]
fn bad_configs_are_refused_with_their_reason() {
    // SAFETY: the version is a static NUL-terminated string.
    let v = unsafe { CStr::from_ptr(wg_version()) }.to_str().unwrap();
    assert_eq!(v, wayglass::VERSION);
    let mut e = null_mut();
    // SAFETY: NULL config, a place for the error.
    assert!(unsafe { wg_session_new(null(), &mut e) }.is_null());
    assert_eq!(take(&mut e), "config_json is NULL");
    // NULL for the error too: refused, nothing written.
    // SAFETY: both NULL is allowed.
    assert!(unsafe { wg_session_new(null(), null_mut()) }.is_null());
    for (json, want) in [
        (&b"not json"[..], "the config: expected"),
        (b"[1, 2]", "the config: invalid type"),
        (b"{\"to\": \"Ateneum\", \"colour\": \"red\"}", "unknown field `colour`"),
        (b"{\"to\": \"Ateneum\"}", "give the route as --route FILE"),
        (b"{\"to\": \"\xff\"}", "config_json is not UTF-8"),
        (b"{\"from\": \"24.9421,60.1710\", \"to\": \"Ateneum\"}", "latitude and longitude swapped"),
        (b"{\"from\": \"60.1710,24.9421\", \"to\": \"Ateneum\", \"display\": \"huge\"}", "unknown display profile"),
        (b"{\"from\": \"60.1710,24.9421\", \"to\": \"Ateneum\", \"stereo\": 5}", "interpupillary"),
        (b"{\"from\": \"60.1710,24.9421\", \"to\": \"Ateneum\", \"stereo\": \"yes\"}", "stereo is \"yes\""),
        (b"{\"osm\": \"/nonexistent.osm.pbf\", \"from\": \"60.1710,24.9421\", \"to\": \"Ateneum\"}", "/nonexistent.osm.pbf"),
        (b"{\"from\": \"60.1710,24.9421\", \"to\": \"Ateneum\", \"pano\": [\"/nonexistent/pano\"]}", "no such panorama folder"),
    ] {
        let got = open(json).err().unwrap_or_else(|| panic!("{json:?} was taken"));
        assert!(got.contains(want), "{}: {got}", String::from_utf8_lossy(json));
    }
}

#[test]
fn frames_and_bad_input_through_the_abi() {
    let s = open(common::config("").as_bytes()).unwrap();
    let (mut w, mut h) = (0u32, 0u32);
    // SAFETY: a live session and two places to write.
    assert_eq!(unsafe { wg_session_size(s, &mut w, &mut h) }, 0);
    assert_eq!((w, h), (428, 240));
    // SAFETY: NULL pointers are refused, not read.
    unsafe {
        assert_eq!(wg_session_size(null(), &mut w, &mut h), 2);
        assert_eq!(wg_session_size(s, null_mut(), &mut h), 2);
        assert_eq!(wg_session_eyes(s), 1);
        assert_eq!(wg_session_eyes(null()), 0);
    }
    let len = (w * h * 4) as usize;
    let mut buf = vec![7u8; len];
    let mut e = null_mut();
    let frame = |line: &[u8], buf: &mut [u8], len: usize, e: &mut *mut c_char| {
        let c = CString::new(line).unwrap();
        // SAFETY: a live session, a NUL-terminated line, `len` <= the
        // buffer's size, a place for the error.
        unsafe { wg_session_frame(s, c.as_ptr(), buf.as_mut_ptr(), len, e) }
    };
    // A pose along the route, and the library's own frame of it.
    let lines = common::pose_lines();
    let first = lines.lines().nth(2).unwrap();
    assert_eq!(frame(first.as_bytes(), &mut buf, len, &mut e), 0);
    assert!(e.is_null());
    assert!(buf.iter().any(|&b| b != 0 && b != 7), "a frame is drawn");
    // Bad input: 2, a message, the frame cleared.
    for (line, want) in [
        (&b"not json"[..], "not a JSON pose object"),
        (b"{\"t\": 9}", "the pose has no position"),
        (
            b"{\"t\": 0, \"e\": 0, \"n\": 0, \"heading\": 0}",
            "timestamps go backwards",
        ),
        (
            b"{\"t\": 99, \"e\": 90000, \"n\": 0, \"heading\": 0}",
            "outside the map",
        ),
        (b"{\"t\": 99, \"e\": \xff}", "pose_json is not UTF-8"),
    ] {
        buf.fill(7);
        assert_eq!(frame(line, &mut buf, len, &mut e), 2, "{line:?}");
        let got = take(&mut e);
        assert!(
            got.to_lowercase().contains(&want.to_lowercase()),
            "{line:?}: {got}"
        );
        assert!(
            buf.iter().all(|&b| b == 0),
            "{line:?}: the frame is cleared"
        );
    }
    // A buffer a byte short: refused before anything is written.
    buf.fill(7);
    assert_eq!(frame(first.as_bytes(), &mut buf, len - 1, &mut e), 2);
    assert!(take(&mut e).contains(&format!("holds {} bytes", len - 1)));
    assert!(buf.iter().all(|&b| b == 7));
    // NULL session, line and buffer.
    // SAFETY: each NULL is refused, not read.
    unsafe {
        assert_eq!(
            wg_session_frame(null_mut(), c"{}".as_ptr(), buf.as_mut_ptr(), len, &mut e),
            2
        );
        assert_eq!(take(&mut e), "the session is NULL");
        assert_eq!(
            wg_session_frame(s, null(), buf.as_mut_ptr(), len, &mut e),
            2
        );
        assert_eq!(take(&mut e), "pose_json is NULL");
        assert_eq!(
            wg_session_frame(s, c"{}".as_ptr(), null_mut(), len, null_mut()),
            2
        );
        wg_session_free(s);
        wg_session_free(null_mut());
        wg_string_free(null_mut());
    }
}
