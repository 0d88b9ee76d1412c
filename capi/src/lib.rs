//! wayglass's C ABI: a session per handle, a frame per pose line.
//!
//! A display pipeline in C, C++, Kotlin (through the NDK) or C# (Unity)
//! loads `libwayglass_capi` and draws through `include/wayglass.h`, which
//! cbindgen writes from this file. A session is made from a JSON config
//! holding what `wayglass stream`'s options hold; each pose line (one of
//! `stream`'s) gives a frame, straight-alpha RGBA8 rows, into the caller's
//! buffer: the same bytes as `stream` writes for that line.
//!
//! The core crate forbids unsafe code; what a C ABI needs of it is here,
//! and only here: reading the caller's strings and buffers, handing out
//! and taking back the session's pointer, and the session's borrow of its
//! own map and route. Every block says why it holds. No panic crosses the
//! boundary: each entry point runs under `catch_unwind`, and a panic is
//! status 1 with its message.
//!
//! Status codes: 0 done, 2 bad input (a NULL pointer, a short buffer, JSON
//! that is not JSON or not UTF-8, an unknown key, a pose the session
//! refuses), 1 anything else (the GPU, a panic). Error strings are
//! allocated here and freed with [`wg_string_free`].

#![deny(unsafe_op_in_unsafe_fn)]
#![warn(missing_docs)]
// `wg_session` is C's name for the handle.
#![allow(non_camel_case_types)]

use std::ffi::{c_char, c_int, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::ptr::NonNull;

use wayglass::map::Map;
use wayglass::pose::read_pose_line;
use wayglass::route::Route;
use wayglass::session::setup::StreamSpec;
use wayglass::session::{FrameError, Session};

/// Done.
const OK: c_int = 0;
/// What may pass on another try (the GPU, a panic).
const FAILED: c_int = 1;
/// Bad input.
const BAD_INPUT: c_int = 2;

/// A session: the map, the route, the prepared panoramas and a renderer,
/// warm for a sequence of poses. Opaque to C; made by [`wg_session_new`],
/// freed by [`wg_session_free`].
pub struct wg_session {
    /// Borrows `map` and `route`; dropped before them ([`Drop`]).
    session: Option<Session<'static>>,
    map: NonNull<Map>,
    route: NonNull<Route>,
    /// One eye's frame.
    eye_size: (u32, u32),
    eyes: u32,
}

impl Drop for wg_session {
    fn drop(&mut self) {
        // The session borrows the map and the route: it goes first.
        self.session = None;
        // SAFETY: `map` and `route` came from `Box::leak` in `open` and
        // were never freed; the only borrow of them, the session, was
        // dropped above, and this is the one place they are taken back.
        unsafe {
            drop(Box::from_raw(self.route.as_ptr()));
            drop(Box::from_raw(self.map.as_ptr()));
        }
    }
}

/// A failure: its status and message.
struct Failure(c_int, String);

impl Failure {
    fn bad(msg: impl Into<String>) -> Self {
        Self(BAD_INPUT, msg.into())
    }
}

/// The version of wayglass this library was built from, as a static
/// NUL-terminated string (not to be freed).
#[no_mangle]
pub extern "C" fn wg_version() -> *const c_char {
    static VERSION: std::sync::OnceLock<CString> = std::sync::OnceLock::new();
    VERSION
        .get_or_init(|| CString::new(wayglass::VERSION).unwrap_or_default())
        .as_ptr()
}

/// Makes a session from `config_json`: a JSON object with the keys
/// `osm` (a path; absent: the embedded Helsinki sample), `route` (a route
/// file) or `from` ("LAT,LON") and `to` (a building's name), `pano` (a
/// list of panorama folders), `display`, `stereo` (true, false or metres),
/// `style` (a path), `background`, `layers` and `adapter`, as `wayglass
/// stream`'s options take them (with `--all-panoramas`: every panorama is
/// prepared here).
///
/// Returns NULL on failure, with `*error` set (where `error` is not NULL)
/// to a message to free with [`wg_string_free`].
///
/// # Safety
/// `config_json` is NULL or a NUL-terminated string; `error` is NULL or
/// points to a `char *` this may write.
#[no_mangle]
pub unsafe extern "C" fn wg_session_new(
    config_json: *const c_char,
    error: *mut *mut c_char,
) -> *mut wg_session {
    let made = guarded(|| {
        // SAFETY: the caller's promise above.
        let text = unsafe { c_str(config_json, "config_json") }?;
        open(text)
    });
    match made {
        Ok(s) => Box::into_raw(Box::new(s)),
        Err(f) => {
            // SAFETY: the caller's promise above.
            unsafe { set_error(error, &f.1) };
            std::ptr::null_mut()
        }
    }
}

/// The size of the session's whole frame: in stereo both eyes side by
/// side (left, then right, each row), so twice an eye's width. 0, or 2
/// where a pointer is NULL.
///
/// # Safety
/// `s` is NULL or a session from [`wg_session_new`] not yet freed;
/// `width` and `height` are NULL or point to writable `uint32_t`s.
#[no_mangle]
pub unsafe extern "C" fn wg_session_size(
    s: *const wg_session,
    width: *mut u32,
    height: *mut u32,
) -> c_int {
    // SAFETY: the caller's promise above: valid or NULL.
    let Some(s) = (unsafe { s.as_ref() }) else {
        return BAD_INPUT;
    };
    if width.is_null() || height.is_null() {
        return BAD_INPUT;
    }
    let (w, h) = s.eye_size;
    // SAFETY: both checked not NULL; the caller promises they are
    // writable.
    unsafe {
        *width = w * s.eyes;
        *height = h;
    }
    OK
}

/// How many eyes the session draws: 1 (mono) or 2 (stereo); 0 where `s`
/// is NULL. A caller that hands each eye to its own display splits
/// [`wg_session_size`]'s frame by it.
///
/// # Safety
/// `s` is NULL or a session from [`wg_session_new`] not yet freed.
#[no_mangle]
pub unsafe extern "C" fn wg_session_eyes(s: *const wg_session) -> u32 {
    // SAFETY: the caller's promise above: valid or NULL.
    unsafe { s.as_ref() }.map_or(0, |s| s.eyes)
}

/// Draws the frame of `pose_json` (one of `wayglass stream`'s pose lines)
/// into `rgba`: [`wg_session_size`]'s width times height pixels, RGBA8,
/// straight alpha, rows top to bottom without padding; `len` is the
/// buffer's size in bytes, at least width x height x 4.
///
/// Returns 0; 2 for bad input (a NULL pointer, a short buffer, a line
/// that is not UTF-8, not JSON or not a pose, a pose the session refuses:
/// not finite, far off the map, earlier than the last), with the frame
/// cleared to transparent where the buffer is there to clear, as `stream`
/// sends a blank frame; 1 for anything else. On failure `*error` is set
/// (where `error` is not NULL) to a message to free with
/// [`wg_string_free`].
///
/// # Safety
/// `s` is NULL or a session from [`wg_session_new`] not yet freed and not
/// in use on another thread; `pose_json` is NULL or NUL-terminated;
/// `rgba` is NULL or points to `len` writable bytes; `error` is NULL or
/// points to a writable `char *`.
#[no_mangle]
pub unsafe extern "C" fn wg_session_frame(
    s: *mut wg_session,
    pose_json: *const c_char,
    rgba: *mut u8,
    len: usize,
    error: *mut *mut c_char,
) -> c_int {
    let drawn = guarded(|| {
        // SAFETY: the caller's promise above: valid or NULL, not shared.
        let s = unsafe { s.as_mut() }.ok_or_else(|| Failure::bad("the session is NULL"))?;
        if rgba.is_null() {
            return Err(Failure::bad("the frame buffer is NULL"));
        }
        let (w, h) = s.eye_size;
        let need = w as usize * h as usize * 4 * s.eyes as usize;
        if len < need {
            return Err(Failure::bad(format!(
                "the frame buffer holds {len} bytes; a {} x {h} frame needs {need}",
                w * s.eyes
            )));
        }
        // SAFETY: not NULL, and the caller promises `len` writable bytes,
        // of which `need` are used; nothing else refers to them meanwhile.
        let out = unsafe { std::slice::from_raw_parts_mut(rgba, need) };
        // SAFETY: the caller's promise above.
        let line = unsafe { c_str(pose_json, "pose_json") };
        let result = line.and_then(|line| draw(s, line, out));
        if result.as_ref().is_err_and(|f| f.0 == BAD_INPUT) {
            out.fill(0);
        }
        result
    });
    match drawn {
        Ok(()) => OK,
        Err(f) => {
            // SAFETY: the caller's promise above.
            unsafe { set_error(error, &f.1) };
            f.0
        }
    }
}

/// Frees a session; NULL is fine.
///
/// # Safety
/// `s` is NULL or a session from [`wg_session_new`], not freed before and
/// not used after.
#[no_mangle]
pub unsafe extern "C" fn wg_session_free(s: *mut wg_session) {
    if s.is_null() {
        return;
    }
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: the caller's promise above: it came from
        // `Box::into_raw` in `wg_session_new` and is freed once.
        drop(unsafe { Box::from_raw(s) });
    }));
}

/// Frees a string this library gave (an error message); NULL is fine.
///
/// # Safety
/// `s` is NULL or a string from this library, not freed before.
#[no_mangle]
pub unsafe extern "C" fn wg_string_free(s: *mut c_char) {
    if !s.is_null() {
        // SAFETY: the caller's promise above: it came from
        // `CString::into_raw` in `set_error`.
        drop(unsafe { CString::from_raw(s) });
    }
}

/// Runs `f`, a panic in it a failure with its message.
fn guarded<T>(f: impl FnOnce() -> Result<T, Failure>) -> Result<T, Failure> {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|panic| {
        let msg = panic
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| panic.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown".into());
        Err(Failure(FAILED, format!("wayglass panicked: {msg}")))
    })
}

/// The UTF-8 text of the caller's string `p`, named `what` in messages.
///
/// # Safety
/// `p` is NULL or NUL-terminated, and outlives the text's use.
unsafe fn c_str<'a>(p: *const c_char, what: &str) -> Result<&'a str, Failure> {
    if p.is_null() {
        return Err(Failure::bad(format!("{what} is NULL")));
    }
    // SAFETY: not NULL, and NUL-terminated by the caller's promise.
    let bytes = unsafe { CStr::from_ptr(p) };
    bytes
        .to_str()
        .map_err(|e| Failure::bad(format!("{what} is not UTF-8: {e}")))
}

/// Writes `msg` to `*error` as a string the caller frees with
/// [`wg_string_free`]; nothing where `error` is NULL.
///
/// # Safety
/// `error` is NULL or points to a writable `char *`.
unsafe fn set_error(error: *mut *mut c_char, msg: &str) {
    if error.is_null() {
        return;
    }
    let c = CString::new(msg.replace('\0', " ")).unwrap_or_default();
    // SAFETY: not NULL; writable by the caller's promise.
    unsafe { *error = c.into_raw() };
}

/// A session from a JSON config.
fn open(config_json: &str) -> Result<wg_session, Failure> {
    let spec = StreamSpec::from_json(config_json).map_err(|e| Failure::bad(e.to_string()))?;
    let loaded = spec.load().map_err(|e| Failure::bad(e.to_string()))?;
    let k = loaded.config.display.intrinsics();
    let eyes = loaded.config.eyes().len() as u32;
    let map: &'static Map = Box::leak(Box::new(loaded.map));
    let route: &'static Route = Box::leak(Box::new(loaded.route));
    let mut s = wg_session {
        session: None,
        map: NonNull::from(map),
        route: NonNull::from(route),
        eye_size: (k.width, k.height),
        eyes,
    };
    // (From here on, dropping `s` frees the map and route.)
    let session = Session::new(map, route, &loaded.panos.prepared, loaded.config)
        .map_err(|e| Failure(FAILED, e.to_string()))?;
    s.session = Some(session);
    Ok(s)
}

/// Draws `line`'s frame into `out` (the whole frame: eyes side by side).
fn draw(s: &mut wg_session, line: &str, out: &mut [u8]) -> Result<(), Failure> {
    let session = s
        .session
        .as_mut()
        .ok_or_else(|| Failure(FAILED, "the session is not open".into()))?;
    let pose =
        read_pose_line(line, &session.map().frame).map_err(|e| Failure::bad(e.to_string()))?;
    let frame = session.frame(&pose).map_err(|e| match e {
        FrameError::Render(e) => Failure(FAILED, e.to_string()),
        e => Failure::bad(e.to_string()),
    })?;
    let (w, h) = s.eye_size;
    let eyes = frame.images.len();
    let row = w as usize * 4;
    for (e, (_, img)) in frame.images.iter().enumerate() {
        if img.dimensions() != (w, h) {
            return Err(Failure(FAILED, "a frame of another size".into()));
        }
        for (y, src) in img.as_raw().chunks_exact(row).enumerate() {
            let at = (y * eyes + e) * row;
            out[at..at + row].copy_from_slice(src);
        }
    }
    session.recycle(frame);
    Ok(())
}
