//! The C ABI over [`crate::engine`]: opaque handles, status codes plus a per-thread message,
//! and no panic crossing the boundary (each entry point catches it and returns
//! `LFSN_STATUS_PANIC`). The header, `include/lfsn.h`, is generated from this file by cbindgen
//! (`tests/suite/c_host.rs` checks it is current and builds and runs the C host of `tools/c-host`).
//!
//! Thread safety: an engine may be used from any thread, but from one thread at a time (calls
//! on one engine must not overlap); different engines are independent. The error message is
//! per thread.

use std::cell::RefCell;
use std::ffi::{c_char, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Mutex;

use crate::bound::{BoundReport, BoundSettings, ErrorBound, ProbePattern, Rerendered};
use crate::engine::{Engine, EngineBackend, EngineConfig, EngineError};
use crate::net::Precision;
use crate::settings::Settings;

/// Result of every call.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LfsnStatus {
    Ok = 0,
    /// A null pointer, a bad value or a call out of order.
    InvalidArgument = 1,
    /// A file (volume, scene, weights) that cannot be used.
    Input = 2,
    /// The Vulkan device failed or is missing.
    Device = 3,
    /// The configured memory limit would be exceeded; nothing was allocated.
    Limit = 4,
    /// A bug inside lfsn (a caught panic); the engine should be destroyed.
    Panic = 5,
    /// `lfsn_verify` found the device computing something other than the reference.
    Mismatch = 6,
    /// The device lacks what the call needs; the message names the other path (frames without
    /// exported memory: `lfsn_engine_render_quilt`).
    Unsupported = 7,
}

/// The version of this header (the library reports its own with `lfsn_version`; a unit test
/// holds these to the crate's version).
pub const LFSN_VERSION_MAJOR: u32 = 0;
pub const LFSN_VERSION_MINOR: u32 = 1;
pub const LFSN_VERSION_PATCH: u32 = 0;

/// The library's version as `major << 16 | minor << 8 | patch`; a host compares it with the
/// header's `LFSN_VERSION_*` to catch a library of another version.
#[no_mangle]
pub extern "C" fn lfsn_version() -> u32 {
    LFSN_VERSION_MAJOR << 16 | LFSN_VERSION_MINOR << 8 | LFSN_VERSION_PATCH
}

/// Called on the calling thread for every failed call, with its status and message (the text
/// `lfsn_last_error` then returns, valid during the call) and the host's `user` pointer.
pub type LfsnErrorCallback =
    Option<unsafe extern "C" fn(status: LfsnStatus, message: *const c_char, user: *mut c_void)>;

/// The callback and its user pointer (kept as an address: the host owns what it points to).
static ERROR_CALLBACK: Mutex<(LfsnErrorCallback, usize)> = Mutex::new((None, 0));

/// Sets (or, with null, clears) the process's error callback beside `lfsn_last_error`.
///
/// # Safety
/// `callback` is null or a function that may be called from any thread that calls lfsn, with
/// `user` as given, until it is replaced.
#[no_mangle]
pub unsafe extern "C" fn lfsn_set_error_callback(callback: LfsnErrorCallback, user: *mut c_void) {
    if let Ok(mut c) = ERROR_CALLBACK.lock() {
        *c = (callback, user as usize);
    }
}

fn report_error(status: LfsnStatus, message: &str) {
    set_error(message);
    let (callback, user) = ERROR_CALLBACK.lock().map(|c| *c).unwrap_or((None, 0));
    if let Some(f) = callback {
        LAST_ERROR.with(|e| {
            let text = e.borrow();
            // SAFETY: the host registered `f` for this, with `user`; the message lives in this
            // thread's store for the duration of the call.
            unsafe { f(status, text.as_ptr(), user as *mut c_void) }
        });
    }
}

/// Backends for `lfsn_engine_create`.
pub const LFSN_BACKEND_AUTO: u32 = 0;
pub const LFSN_BACKEND_VULKAN: u32 = 1;
pub const LFSN_BACKEND_REFERENCE: u32 = 2;

/// Network precisions for `lfsn_engine_create`: the device's fastest (timed at start-up, so it
/// can differ between runs), or fixed.
pub const LFSN_PRECISION_FASTEST: u32 = 0;
pub const LFSN_PRECISION_F32: u32 = 1;
/// f16 storage, f32 arithmetic.
pub const LFSN_PRECISION_F16: u32 = 2;
pub const LFSN_PRECISION_F16_ARITH: u32 = 3;

/// An engine (opaque to C).
pub struct LfsnEngine {
    engine: Engine,
    /// The last `lfsn_verify` report, as JSON.
    verify_report: Option<String>,
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_error(message: &str) {
    let text = CString::new(message.replace('\0', " ")).unwrap_or_default();
    LAST_ERROR.with(|e| *e.borrow_mut() = text);
}

fn status_of(e: &EngineError) -> LfsnStatus {
    match e {
        EngineError::InvalidArgument(_) => LfsnStatus::InvalidArgument,
        EngineError::Input(_) => LfsnStatus::Input,
        EngineError::Device(_) => LfsnStatus::Device,
        EngineError::Limit(_) => LfsnStatus::Limit,
        EngineError::Mismatch(_) => LfsnStatus::Mismatch,
        EngineError::Unsupported(_) => LfsnStatus::Unsupported,
    }
}

/// Runs `f`, turning errors and panics into a status and the thread's message.
fn guard(f: impl FnOnce() -> Result<(), EngineError>) -> LfsnStatus {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => {
            set_error("");
            LfsnStatus::Ok
        }
        Ok(Err(e)) => {
            let status = status_of(&e);
            report_error(status, &e.to_string());
            status
        }
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            report_error(
                LfsnStatus::Panic,
                &format!("internal error (please report): {what}"),
            );
            LfsnStatus::Panic
        }
    }
}

fn null(what: &str) -> EngineError {
    EngineError::InvalidArgument(format!("{what} is a null pointer"))
}

/// A C string argument as UTF-8.
///
/// # Safety
/// `s` is null or points to a NUL-terminated string.
unsafe fn text<'a>(s: *const c_char, what: &str) -> Result<&'a str, EngineError> {
    if s.is_null() {
        return Err(null(what));
    }
    // SAFETY: the caller passes a NUL-terminated string (documented in the header).
    unsafe { CStr::from_ptr(s) }
        .to_str()
        .map_err(|_| EngineError::InvalidArgument(format!("{what} is not UTF-8")))
}

/// The engine behind a handle.
///
/// # Safety
/// `e` is null or a handle from `lfsn_engine_create` not yet destroyed, used by one thread.
unsafe fn engine<'a>(e: *mut LfsnEngine) -> Result<&'a mut Engine, EngineError> {
    // SAFETY: the contract above is `handle`'s.
    unsafe { handle(e) }.map(|h| &mut h.engine)
}

/// The handle itself (with what the C ABI keeps beside the engine).
///
/// # Safety
/// As for `engine`.
unsafe fn handle<'a>(e: *mut LfsnEngine) -> Result<&'a mut LfsnEngine, EngineError> {
    // SAFETY: per the contract above the pointer is valid and not aliased during the call.
    unsafe { e.as_mut() }.ok_or_else(|| null("engine"))
}

/// Checks the engine's device against lfsn's reference, kernel by kernel (what `lfsn verify`
/// runs; `quick` non-zero for the short subset). The report (JSON) is kept in the engine for
/// `lfsn_verify_report`; `*report_bytes` gets its size, NUL included. LFSN_STATUS_MISMATCH when
/// a check failed (the report says which), LFSN_STATUS_INVALID_ARGUMENT when the engine has no
/// device.
///
/// # Safety
/// `engine` is a live handle; `report_bytes` points to writable storage.
#[no_mangle]
pub unsafe extern "C" fn lfsn_verify(
    engine: *mut LfsnEngine,
    quick: u32,
    report_bytes: *mut usize,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: a live handle per the contract.
        let handle = unsafe { self::handle(engine) }?;
        if report_bytes.is_null() {
            return Err(null("report_bytes"));
        }
        let r = handle.engine.verify(&crate::verify::VerifyOptions {
            quick: quick != 0,
            fault: None,
        })?;
        let json = serde_json::to_string(&r).map_err(|e| EngineError::Device(e.to_string()))?;
        // SAFETY: `report_bytes` is non-null and writable per the contract.
        unsafe { *report_bytes = json.len() + 1 };
        handle.verify_report = Some(json);
        if r.passed {
            Ok(())
        } else {
            Err(EngineError::Mismatch(r.mismatch()))
        }
    })
}

/// Copies the last `lfsn_verify` report, NUL-terminated, into `buffer` (`capacity` bytes, at
/// least the size `lfsn_verify` gave). LFSN_STATUS_INVALID_ARGUMENT when there is no report or
/// the buffer is too small (nothing written).
///
/// # Safety
/// `engine` is a live handle; `buffer` points to `capacity` writable bytes.
#[no_mangle]
pub unsafe extern "C" fn lfsn_verify_report(
    engine: *mut LfsnEngine,
    buffer: *mut c_char,
    capacity: usize,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: a live handle per the contract.
        let handle = unsafe { self::handle(engine) }?;
        let json = handle.verify_report.as_ref().ok_or_else(|| {
            EngineError::InvalidArgument("no report: call lfsn_verify first".into())
        })?;
        let need = json.len() + 1;
        if buffer.is_null() || capacity < need {
            return Err(EngineError::InvalidArgument(format!(
                "the report needs {need} bytes, the buffer has {capacity}"
            )));
        }
        // SAFETY: `buffer` holds `capacity` >= `need` writable bytes per the contract.
        unsafe {
            std::ptr::copy_nonoverlapping(json.as_ptr(), buffer.cast::<u8>(), json.len());
            *buffer.add(json.len()) = 0;
        }
        Ok(())
    })
}

/// The message of the last failed call on this thread ("" after a success). Valid until the
/// next call on this thread.
#[no_mangle]
pub extern "C" fn lfsn_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

/// Creates an engine with the default settings (the default device choice, no validation layer,
/// no pipeline cache on disk). `backend` is one of LFSN_BACKEND_*, `precision` one of
/// LFSN_PRECISION_*; `device` is null (the default choice) or a device index or part of its
/// name; `memory_limit` is the most device memory in bytes the engine may use, 0 for none. On
/// success `*out` holds the handle.
///
/// # Safety
/// `device` is null or a NUL-terminated string; `out` points to writable storage.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_create(
    backend: u32,
    precision: u32,
    device: *const c_char,
    memory_limit: u64,
    out: *mut *mut LfsnEngine,
) -> LfsnStatus {
    guard(|| {
        let mut settings = Settings::default();
        if !device.is_null() {
            // SAFETY: non-null, NUL-terminated per the contract.
            settings.device = Some(unsafe { text(device, "device") }?.to_string());
        }
        // SAFETY: `out` is the caller's, per the contract.
        unsafe { create(backend, precision, settings, memory_limit, out) }
    })
}

/// Creates an engine as `lfsn_engine_create` does, with `settings`: null, or `NAME=VALUE` lines
/// of the settings the README's table lists (`LFSN_DEVICE`, `LFSN_VALIDATION`,
/// `LFSN_PIPELINE_CACHE`, `LFSN_DATA_DIR`, the tuning); an unknown name or a bad value is
/// LFSN_STATUS_INVALID_ARGUMENT. The engine never reads the process's environment: a host that
/// wants it passes it here.
///
/// # Safety
/// `settings` is null or a NUL-terminated string; `out` points to writable storage.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_create_with_settings(
    backend: u32,
    precision: u32,
    settings: *const c_char,
    memory_limit: u64,
    out: *mut *mut LfsnEngine,
) -> LfsnStatus {
    guard(|| {
        let settings = if settings.is_null() {
            Settings::default()
        } else {
            // SAFETY: non-null, NUL-terminated per the contract.
            let text = unsafe { text(settings, "settings") }?;
            Settings::parse(text).map_err(EngineError::InvalidArgument)?
        };
        // SAFETY: `out` is the caller's, per the contract.
        unsafe { create(backend, precision, settings, memory_limit, out) }
    })
}

/// # Safety
/// `out` is null or points to writable storage.
unsafe fn create(
    backend: u32,
    precision: u32,
    settings: Settings,
    memory_limit: u64,
    out: *mut *mut LfsnEngine,
) -> Result<(), EngineError> {
    if out.is_null() {
        return Err(null("out"));
    }
    let backend = match backend {
        LFSN_BACKEND_AUTO => EngineBackend::Auto,
        LFSN_BACKEND_VULKAN => EngineBackend::Vulkan,
        LFSN_BACKEND_REFERENCE => EngineBackend::Reference,
        other => {
            return Err(EngineError::InvalidArgument(format!(
                "backend {other} is not one of LFSN_BACKEND_*"
            )))
        }
    };
    let precision = match precision {
        LFSN_PRECISION_FASTEST => None,
        LFSN_PRECISION_F32 => Some(Precision::F32),
        LFSN_PRECISION_F16 => Some(Precision::F16),
        LFSN_PRECISION_F16_ARITH => Some(Precision::F16Arith),
        other => {
            return Err(EngineError::InvalidArgument(format!(
                "precision {other} is not one of LFSN_PRECISION_*"
            )))
        }
    };
    let engine = Engine::new(EngineConfig {
        backend,
        memory_limit: (memory_limit > 0).then_some(memory_limit),
        precision,
        settings,
    })?;
    let handle = Box::into_raw(Box::new(LfsnEngine {
        engine,
        verify_report: None,
    }));
    // SAFETY: `out` is non-null and writable per the contract.
    unsafe { *out = handle };
    Ok(())
}

/// Destroys an engine and everything it holds (null is allowed and does nothing).
///
/// # Safety
/// `engine` is null or a live handle from `lfsn_engine_create`, not used afterwards.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_destroy(engine: *mut LfsnEngine) {
    if !engine.is_null() {
        // SAFETY: the handle came from Box::into_raw in lfsn_engine_create and is dropped once.
        let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(engine) })));
    }
}

/// Loads a scene: a TOML file or a built-in name (phantom-head, mni-head, mni-gi).
///
/// # Safety
/// `engine` is a live handle; `scene` is a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_load_scene(
    engine: *mut LfsnEngine,
    scene: *const c_char,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        let (e, s) = unsafe { (self::engine(engine)?, text(scene, "scene")?) };
        e.load_scene(s)
    })
}

/// Replaces the loaded scene's volume (a .nii, .nii.gz, .nrrd, .nhdr, .mha, .mhd or .dat file, a
/// DICOM directory or .dcm file of a series, or phantom:NAME).
///
/// # Safety
/// `engine` is a live handle; `volume` is a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_load_volume(
    engine: *mut LfsnEngine,
    volume: *const c_char,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        let (e, v) = unsafe { (self::engine(engine)?, text(volume, "volume")?) };
        e.load_volume(v)
    })
}

/// The device memory (bytes) a scene and optional weights (null for none) would need, known
/// before any engine or device allocation exists.
///
/// # Safety
/// `scene` is a NUL-terminated string, `weights` null or one; `bytes` is writable.
#[no_mangle]
pub unsafe extern "C" fn lfsn_estimate_memory(
    scene: *const c_char,
    weights: *const c_char,
    bytes: *mut u64,
) -> LfsnStatus {
    guard(|| {
        if bytes.is_null() {
            return Err(null("bytes"));
        }
        // SAFETY: per the function's contract.
        let scene = unsafe { text(scene, "scene") }?;
        let weights = if weights.is_null() {
            None
        } else {
            // SAFETY: non-null, NUL-terminated per the contract.
            Some(std::path::Path::new(unsafe { text(weights, "weights") }?))
        };
        let m = Engine::estimate(scene, &Settings::default().data_dir, weights)?;
        // SAFETY: checked non-null above.
        unsafe { *bytes = m.total() };
        Ok(())
    })
}

/// Loads network weights (safetensors); frames then synthesise the 32 inner views.
///
/// # Safety
/// `engine` is a live handle; `path` is a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_load_weights(
    engine: *mut LfsnEngine,
    path: *const c_char,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        let (e, p) = unsafe { (self::engine(engine)?, text(path, "path")?) };
        e.load_weights(std::path::Path::new(p))
    })
}

/// Chooses layered synthesis: frames are then made from the 4 corners ray cast in `layers`
/// depth layers (1..=128) and reprojected into every view; 0 goes back to the network (or to ray
/// casting every view when no weights are loaded).
///
/// # Safety
/// `engine` is a live handle.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_set_layers(
    engine: *mut LfsnEngine,
    layers: u32,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        let e = unsafe { self::engine(engine)? };
        e.set_layered((layers > 0).then_some(layers))
    })
}

/// The source views of layered synthesis: `count` grid indices (0..36, row-major, none twice) at
/// `views`, or with `count` 0 (`views` may be null) one camera at the rig's centre whose frustum
/// is widened to hold every view's. Kept while layered synthesis is off; the default is the 4
/// corners.
///
/// # Safety
/// `engine` is a live handle; `views` points to `count` readable integers when `count` > 0.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_set_layer_sources(
    engine: *mut LfsnEngine,
    views: *const u32,
    count: usize,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        let e = unsafe { self::engine(engine)? };
        let sources = if count == 0 {
            crate::layered::SourceSet::Centre
        } else {
            if views.is_null() {
                return Err(null("views"));
            }
            // SAFETY: `views` holds `count` readable integers per the contract.
            let v = unsafe { std::slice::from_raw_parts(views, count) };
            crate::layered::SourceSet::Grid(v.iter().map(|&i| i as usize).collect())
        };
        e.set_layer_sources(sources)
    })
}

/// Early termination in the sources' layers (`lfsn_engine_set_layer_termination`).
pub const LFSN_LAYER_TERMINATION_RAY: u32 = 0;
pub const LFSN_LAYER_TERMINATION_PER_LAYER: u32 = 1;

/// Early termination in layered synthesis's source layers: `LFSN_LAYER_TERMINATION_RAY` (the
/// default: a ray stops where the plain one does) or `LFSN_LAYER_TERMINATION_PER_LAYER` (each
/// slab stops on its own, keeping what a front hides from the sources: the choice for the
/// centre camera on a display's wide view cone). Kept while layered synthesis is off.
///
/// # Safety
/// `engine` is a live handle.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_set_layer_termination(
    engine: *mut LfsnEngine,
    termination: u32,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        let e = unsafe { self::engine(engine)? };
        let t = match termination {
            LFSN_LAYER_TERMINATION_RAY => crate::render::LayerTermination::Ray,
            LFSN_LAYER_TERMINATION_PER_LAYER => crate::render::LayerTermination::PerLayer,
            other => {
                return Err(EngineError::InvalidArgument(format!(
                    "layer termination {other} is neither LFSN_LAYER_TERMINATION_RAY (0) nor LFSN_LAYER_TERMINATION_PER_LAYER (1)"
                )))
            }
        };
        e.set_layer_termination(t);
        Ok(())
    })
}

/// Refinement of layered frames: where a pixel's reprojected composite reaches `alpha` (in
/// (0, 1]), the rest of its ray is ray cast from the slab in front of the one where it does
/// (surfaces from the views' own rays, at the cost of that march; lower alphas refine more
/// pixels); 0 turns it off (the default). Other values are an error. Kept while layered
/// synthesis is off.
///
/// # Safety
/// `engine` is a live handle.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_set_layer_refinement(
    engine: *mut LfsnEngine,
    alpha: f32,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        let e = unsafe { self::engine(engine)? };
        e.set_layer_refinement((alpha != 0.0).then_some(alpha))
    })
}

/// The refinement's floor: a pixel whose reprojected composite ends at or above `alpha` (in
/// (0, 1]) without reaching the refinement's alpha is ray cast whole (silhouette fringes and
/// faint structures, which the layers resample least well);
/// 0 leaves those pixels to the layers. Default 1/255. Other values are an error. Kept while
/// refinement is off.
///
/// # Safety
/// `engine` is a live handle.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_set_layer_refinement_floor(
    engine: *mut LfsnEngine,
    alpha: f32,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        let e = unsafe { self::engine(engine)? };
        e.set_layer_refinement_floor((alpha != 0.0).then_some(alpha))
    })
}

/// What the bound did to a view (`LfsnBoundView::rerendered`).
pub const LFSN_RERENDERED_NOTHING: u32 = 0;
pub const LFSN_RERENDERED_TILES: u32 = 1;
pub const LFSN_RERENDERED_VIEW: u32 = 2;

/// The last frame's bound, over its synthesised views.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct LfsnBoundFrame {
    /// Views synthesised and probed.
    pub views_probed: u32,
    /// Views ray cast whole, and tiles ray cast in the others.
    pub views_rerendered: u32,
    pub tiles_rerendered: u32,
    /// Views whose probes still break the bound (0 when a bound is set).
    pub failing_views: u32,
    /// Side of the tiles, pixels.
    pub tile: u32,
    pub probe_rays: u64,
    pub rerendered_rays: u64,
    pub probes_ms: f64,
    pub rerender_ms: f64,
    pub total_ms: f64,
}

/// One view of the last frame under the bound. Errors are of R, G and B in 8-bit units.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct LfsnBoundView {
    /// 1 when the view was synthesised and probed; 0 for a ray-cast view (the rest is 0).
    pub probed: u32,
    /// One of LFSN_RERENDERED_*.
    pub rerendered: u32,
    pub tiles: u32,
    /// 1 when the returned view meets the bound at its probes (always without a bound).
    pub meets_bound: u32,
    pub rerendered_pixels: u64,
    pub probes: u64,
    /// The synthesised view at its probes.
    pub probe_psnr_db: f64,
    pub probe_max_error: f64,
    /// The returned view at the same probes.
    pub after_psnr_db: f64,
    pub after_max_error: f64,
}

/// Probes every synthesised view of each frame with one ray per `probe_block` x `probe_block`
/// pixels (placed by `seed`) and ray casts the `tile` x `tile` tiles (or whole views) whose
/// probes break the bound: a PSNR floor `min_psnr_db` (0 for none) and/or a largest per-channel
/// error `max_error` in 8-bit units (negative for none). With neither, the probes only estimate.
/// `probe_block` 0 turns probing off; `tile` 0 takes the default (16).
///
/// # Safety
/// `engine` is a live handle.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_set_bound(
    engine: *mut LfsnEngine,
    min_psnr_db: f64,
    max_error: f64,
    probe_block: u32,
    tile: u32,
    seed: u64,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        let e = unsafe { self::engine(engine)? };
        if probe_block == 0 {
            return e.set_bound(None);
        }
        let floor = (min_psnr_db != 0.0).then_some(min_psnr_db);
        let largest = (max_error >= 0.0 || max_error.is_nan()).then_some(max_error);
        let defaults = BoundSettings::default();
        e.set_bound(Some(BoundSettings {
            bound: (floor.is_some() || largest.is_some()).then_some(ErrorBound {
                min_psnr_db: floor,
                max_error: largest,
            }),
            probes: ProbePattern {
                block: probe_block,
                seed,
            },
            tile: if tile == 0 { defaults.tile } else { tile },
            ..defaults
        }))
    })
}

/// The last frame's report.
fn bound_report(e: &Engine) -> Result<&BoundReport, EngineError> {
    e.last_bound_report().ok_or_else(|| {
        EngineError::InvalidArgument(
            "no frame has been rendered with probes (lfsn_engine_set_bound, then lfsn_engine_render)"
                .into(),
        )
    })
}

/// What the bound did in the last frame.
///
/// # Safety
/// `engine` is a live handle; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_bound_frame(
    engine: *mut LfsnEngine,
    out: *mut LfsnBoundFrame,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        let e = unsafe { self::engine(engine) }?;
        if out.is_null() {
            return Err(null("out"));
        }
        let r = bound_report(e)?;
        let f = LfsnBoundFrame {
            views_probed: r.views.len() as u32,
            views_rerendered: r.rerendered_views as u32,
            tiles_rerendered: r.rerendered_tiles as u32,
            failing_views: r.failing_views as u32,
            tile: r.settings.tile,
            probe_rays: r.timings.probe_rays,
            rerendered_rays: r.timings.rerendered_rays,
            probes_ms: r.timings.probes_ms,
            rerender_ms: r.timings.rerender_ms,
            total_ms: r.timings.total_ms,
        };
        // SAFETY: checked non-null above.
        unsafe { *out = f };
        Ok(())
    })
}

/// View `view` (grid index 0..36) of the last frame under the bound; with `tiles` non-null, up
/// to `capacity` of the indices of its ray-cast tiles (row-major, `tile` x `tile` pixels) are
/// written there. `*count` (when non-null) is told how many tiles there are.
///
/// # Safety
/// `engine` is a live handle; `out` is writable; `tiles` is null or holds `capacity` writable
/// u32; `count` is null or writable.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_bound_view(
    engine: *mut LfsnEngine,
    view: u32,
    out: *mut LfsnBoundView,
    tiles: *mut u32,
    capacity: usize,
    count: *mut usize,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        let e = unsafe { self::engine(engine) }?;
        if out.is_null() {
            return Err(null("out"));
        }
        let views = e.rig()?.view_count();
        if view as usize >= views {
            return Err(EngineError::InvalidArgument(format!(
                "view {view} is not a view index 0..{views} of the rig"
            )));
        }
        let r = bound_report(e)?;
        let (v, list) = match r.views.iter().find(|v| v.view == view as usize) {
            None => (LfsnBoundView::default(), &[][..]),
            Some(v) => (
                LfsnBoundView {
                    probed: 1,
                    rerendered: match v.rerendered {
                        Rerendered::Nothing => LFSN_RERENDERED_NOTHING,
                        Rerendered::Tiles => LFSN_RERENDERED_TILES,
                        Rerendered::View => LFSN_RERENDERED_VIEW,
                    },
                    tiles: v.tiles.len() as u32,
                    meets_bound: u32::from(v.meets_bound),
                    rerendered_pixels: v.rerendered_pixels,
                    probes: v.probe_error.probes as u64,
                    probe_psnr_db: v.probe_error.psnr_db,
                    probe_max_error: v.probe_error.max,
                    after_psnr_db: v.after.psnr_db,
                    after_max_error: v.after.max,
                },
                &v.tiles[..],
            ),
        };
        // SAFETY: checked non-null above; `tiles` holds `capacity` u32 and `count` is writable
        // when non-null, per the contract.
        unsafe {
            *out = v;
            if !tiles.is_null() {
                for (k, &t) in list.iter().take(capacity).enumerate() {
                    *tiles.add(k) = t as u32;
                }
            }
            if !count.is_null() {
                *count = list.len();
            }
        }
        Ok(())
    })
}

/// Moves the camera rig: azimuth and elevation in degrees, distance in mm.
///
/// # Safety
/// `engine` is a live handle.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_set_camera(
    engine: *mut LfsnEngine,
    azimuth_deg: f32,
    elevation_deg: f32,
    distance_mm: f32,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        unsafe { self::engine(engine) }?.set_camera(azimuth_deg, elevation_deg, distance_mm)
    })
}

/// The size of every view, and the floats a frame buffer must hold (views x height x width x 4;
/// 36 views on the default 6 x 6 rig).
///
/// # Safety
/// `engine` is a live handle; the out pointers are writable.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_frame_size(
    engine: *mut LfsnEngine,
    width: *mut u32,
    height: *mut u32,
    floats: *mut usize,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        let e = unsafe { self::engine(engine) }?;
        if width.is_null() || height.is_null() || floats.is_null() {
            return Err(null("width, height or floats"));
        }
        let (w, h) = e.frame_size()?;
        let n = e.frame_len()?;
        // SAFETY: checked non-null above; writable per the contract.
        unsafe {
            *width = w;
            *height = h;
            *floats = n;
        }
        Ok(())
    })
}

/// The device memory (bytes) the loaded scene and weights need.
///
/// # Safety
/// `engine` is a live handle; `bytes` is writable.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_memory_estimate(
    engine: *mut LfsnEngine,
    bytes: *mut u64,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        let e = unsafe { self::engine(engine) }?;
        if bytes.is_null() {
            return Err(null("bytes"));
        }
        let m = e
            .memory_estimate()
            .ok_or_else(|| EngineError::InvalidArgument("no scene is loaded".into()))?;
        // SAFETY: checked non-null above.
        unsafe { *bytes = m.total() };
        Ok(())
    })
}

/// Renders one frame into `views` (`floats` floats: every view of the rig in row-major order,
/// each height x width premultiplied RGBA); on failure the buffer's contents are unspecified.
///
/// # Safety
/// `engine` is a live handle; `views` points to `floats` writable floats.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_render(
    engine: *mut LfsnEngine,
    views: *mut f32,
    floats: usize,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        let e = unsafe { self::engine(engine) }?;
        if views.is_null() {
            return Err(null("views"));
        }
        // SAFETY: `views` holds `floats` writable floats per the contract.
        let out = unsafe { std::slice::from_raw_parts_mut(views, floats) };
        e.render_frame(out).map(|_| ())
    })
}

/// Sets rig keys over the loaded scene's: `keys` is the text of a scene file's `[rig]` section
/// (TOML, e.g. "display = \"looking-glass-portrait\"\nsize = [210, 280]"): a display preset,
/// views = [rows, columns], size, view_cone_deg, focal_distance, parallax_limits, aspect, quilt,
/// fov_deg, distance, camera_spacing, azimuth_deg, elevation_deg. An empty text goes back to
/// the scene's rig. Frames then hold every view of the rig (`lfsn_engine_frame_size`).
///
/// # Safety
/// `engine` is a live handle; `keys` is a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_set_rig(
    engine: *mut LfsnEngine,
    keys: *const c_char,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        let e = unsafe { self::engine(engine) }?;
        // SAFETY: per the function's contract.
        let keys = unsafe { text(keys, "keys") }?;
        let spec = crate::render::RigSpec::parse(keys)
            .map_err(|m| EngineError::InvalidArgument(format!("rig keys: {m}")))?;
        e.set_rig(&spec)
    })
}

/// The views of a frame (`lfsn_engine_render` fills them in row-major rig order).
///
/// # Safety
/// `engine` is a live handle; `rows` and `columns` are writable.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_rig_views(
    engine: *mut LfsnEngine,
    rows: *mut u32,
    columns: *mut u32,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        let e = unsafe { self::engine(engine) }?;
        if rows.is_null() || columns.is_null() {
            return Err(null("rows or columns"));
        }
        let rig = e.rig()?;
        // SAFETY: checked non-null above; writable per the contract.
        unsafe {
            *rows = rig.rows;
            *columns = rig.cols;
        }
        Ok(())
    })
}

/// The quilt of a frame: its columns and rows of tiles, the quilt image's width and height in
/// pixels, and the bytes an RGBA8 quilt buffer must hold (width x height x 4).
///
/// # Safety
/// `engine` is a live handle; the out pointers are writable.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_quilt_size(
    engine: *mut LfsnEngine,
    columns: *mut u32,
    rows: *mut u32,
    width: *mut u32,
    height: *mut u32,
    bytes: *mut usize,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        let e = unsafe { self::engine(engine) }?;
        if [columns, rows, width, height].iter().any(|p| p.is_null()) || bytes.is_null() {
            return Err(null("columns, rows, width, height or bytes"));
        }
        let q = e.quilt()?;
        let [w, h] = q.size();
        // SAFETY: checked non-null above; writable per the contract.
        unsafe {
            *columns = q.columns;
            *rows = q.rows;
            *width = w;
            *height = h;
            *bytes = q.bytes();
        }
        Ok(())
    })
}

/// Renders one frame straight into the caller's quilt buffer: RGBA8, the image's top row
/// first, views composited over black, view 0 (the leftmost camera) in the bottom-left tile,
/// left to right, then upwards. `bytes` must be `lfsn_engine_quilt_size`'s.
///
/// # Safety
/// `engine` is a live handle; `quilt` points to `bytes` writable bytes.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_render_quilt(
    engine: *mut LfsnEngine,
    quilt: *mut u8,
    bytes: usize,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        let e = unsafe { self::engine(engine) }?;
        if quilt.is_null() {
            return Err(null("quilt"));
        }
        // SAFETY: `quilt` holds `bytes` writable bytes per the contract.
        let out = unsafe { std::slice::from_raw_parts_mut(quilt, bytes) };
        e.render_quilt(out).map(|_| ())
    })
}

/// A frame's quilt in exported device memory (`lfsn_engine_export_quilt`).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct LfsnQuiltExport {
    /// An opaque POSIX file descriptor of the memory (VK_KHR_external_memory_fd,
    /// VK_EXTERNAL_MEMORY_HANDLE_TYPE_OPAQUE_FD_BIT); the host owns it: importing it (Vulkan's
    /// VkImportMemoryFdInfoKHR, OpenGL's glImportMemoryFdEXT) hands it over, else close it.
    pub fd: i32,
    /// The allocation's size and memory type, as the import needs them.
    pub allocation_size: u64,
    pub memory_type_index: u32,
    /// The device and driver the memory lives on (an importer must match them).
    pub device_uuid: [u8; 16],
    pub driver_uuid: [u8; 16],
    /// The quilt image: width x height RGBA8 pixels, `row_bytes` apart, top row first, at
    /// offset 0.
    pub width: u32,
    pub height: u32,
    pub row_bytes: u32,
    pub columns: u32,
    pub rows: u32,
}

/// Exports the memory frames are rendered into by `lfsn_engine_render_quilt_exported`, so that
/// a compositor or GL host reads each frame in place. LFSN_STATUS_UNSUPPORTED where the device
/// cannot export memory (or on the reference backend): use `lfsn_engine_render_quilt`, which
/// copies the frame into the host's buffer. Each call gives a new descriptor of the same memory;
/// a rig with another quilt size needs a new export.
///
/// # Safety
/// `engine` is a live handle; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_export_quilt(
    engine: *mut LfsnEngine,
    out: *mut LfsnQuiltExport,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        let e = unsafe { self::engine(engine) }?;
        if out.is_null() {
            return Err(null("out"));
        }
        let x = e.export_quilt()?;
        let [width, height] = x.quilt.size();
        // SAFETY: checked non-null above; writable per the contract.
        unsafe {
            *out = LfsnQuiltExport {
                fd: x.fd,
                allocation_size: x.info.allocation_size,
                memory_type_index: x.info.memory_type_index,
                device_uuid: x.info.device_uuid,
                driver_uuid: x.info.driver_uuid,
                width,
                height,
                row_bytes: width * 4,
                columns: x.quilt.columns,
                rows: x.quilt.rows,
            };
        }
        Ok(())
    })
}

/// Renders one frame into the exported quilt memory, laid out as `lfsn_engine_render_quilt`
/// lays out the host's buffer; the frame is complete when the call returns, and the frame
/// semaphore (`lfsn_engine_export_frame_semaphore`), where one is exported, is signalled.
///
/// # Safety
/// `engine` is a live handle.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_render_quilt_exported(engine: *mut LfsnEngine) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        unsafe { self::engine(engine) }?
            .render_quilt_exported()
            .map(|_| ())
    })
}

/// Exports a binary semaphore (VK_KHR_external_semaphore_fd, opaque descriptor) that every
/// `lfsn_engine_render_quilt_exported` signals once, after the frame is written: import it
/// (OpenGL's glImportSemaphoreFdEXT, Vulkan's VkImportSemaphoreFdInfoKHR) and wait on it once
/// per frame before reading. The host owns `*fd`. LFSN_STATUS_UNSUPPORTED where the device
/// cannot export semaphores (or on the reference backend): the render call returns when the
/// frame is written, so read it then.
///
/// # Safety
/// `engine` is a live handle; `fd` is writable.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_export_frame_semaphore(
    engine: *mut LfsnEngine,
    fd: *mut i32,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        let e = unsafe { self::engine(engine) }?;
        if fd.is_null() {
            return Err(null("fd"));
        }
        let x = e.export_frame_semaphore()?;
        // SAFETY: checked non-null above; writable per the contract.
        unsafe { *fd = x };
        Ok(())
    })
}

/// Validation-layer messages so far (0 unless LFSN_VALIDATION=1 loaded the layer).
///
/// # Safety
/// `engine` is a live handle; `count` is writable.
#[no_mangle]
pub unsafe extern "C" fn lfsn_engine_validation_messages(
    engine: *mut LfsnEngine,
    count: *mut u32,
) -> LfsnStatus {
    guard(|| {
        // SAFETY: per the function's contract.
        let e = unsafe { self::engine(engine) }?;
        if count.is_null() {
            return Err(null("count"));
        }
        let n = e.validation_messages().len() as u32;
        // SAFETY: checked non-null above.
        unsafe { *count = n };
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_header_version_is_the_crate_version() {
        let v = |s: &str| s.parse::<u32>().unwrap();
        assert_eq!(
            super::LFSN_VERSION_MAJOR,
            v(env!("CARGO_PKG_VERSION_MAJOR"))
        );
        assert_eq!(
            super::LFSN_VERSION_MINOR,
            v(env!("CARGO_PKG_VERSION_MINOR"))
        );
        assert_eq!(
            super::LFSN_VERSION_PATCH,
            v(env!("CARGO_PKG_VERSION_PATCH"))
        );
        assert_eq!(super::lfsn_version(), 1 << 8);
    }
}
