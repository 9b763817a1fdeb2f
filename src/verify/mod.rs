//! `lfsn verify`: the kernel families the engine uses, run on a device against their Rust twins
//! following the device's own plan and precision, on ordinary and hard inputs generated from
//! seeds (no files). Each check states its bound: bit-identical where the order of arithmetic
//! is lfsn's, or the freedom Vulkan gives an operation the driver owns (the ray setup's sqrt and
//! division, `pow` in lighting, SSIM's division). The test suite runs the same checks.

use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use crate::eval::{ssim_map_f32, GpuSsim};
use crate::gpu::{upload_buffer, Device, Timeline};
use crate::layered::{
    layer_front_alpha, layer_ranges, layer_tile_flags, reproject, tile_margins, Blend,
    GpuReprojector, Interpolation, Reprojection, SourceLayout,
};
use crate::net::{
    normalise_corners, probe_f16, reference_forward_planned, GpuNet, Graph, Model, Precision,
    Storage, Weights,
};
use crate::rank::{ranked_images, Axis, GpuRanker, Order, RviSettings};
use crate::render::{
    table_scale, ClipPlane, GlobalIllumination, GpuRaycaster, Isosurface, LayerTermination,
    MarchSettings, RayPixel, Raycaster, Rig, Shading, TransferFunction, CORNERS,
};
use crate::train::{
    plan as train_plan, reference as train_reference, Adamax, GpuTrainer, ParamLayout, Sample,
};
use crate::volume::{CellGrid, DeviceVolume, Volume, Window};

/// How much to run, and (for the tests that prove a broken device is caught) which family's
/// device output to perturb before it is compared.
#[derive(Debug, Clone, Default)]
pub struct VerifyOptions {
    /// A subset that fits in about 30 s on a 2-core CPU driver.
    pub quick: bool,
    /// Adds 1 to the first value the named family's kernels return (fault injection).
    pub fault: Option<String>,
}

/// The agreement a check demands.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Bound {
    /// Every value bit for bit.
    BitExact,
    /// The ray caster's: at most `max_u8` per RGBA8 channel, the RGBA8 images' PSNR at least
    /// `min_psnr_db`, at least `min_identical` of the float values bit-identical.
    Raycast {
        max_u8: u8,
        min_psnr_db: f64,
        min_identical: f64,
    },
    /// Lit rendering (`pow`): each float within `max_abs`, at least `min_identical` identical.
    Lit { max_abs: f64, min_identical: f64 },
    /// Each value within `max_relative` of the twin's.
    Relative { max_relative: f64 },
}

/// The ray caster's bound without lighting (only the ray setup's sqrt and division are free).
pub const RAYCAST: Bound = Bound::Raycast {
    max_u8: 2,
    min_psnr_db: 55.0,
    min_identical: 0.99,
};

/// The ray caster's bound with lighting.
pub const LIT: Bound = Bound::Lit {
    max_abs: 1e-5,
    min_identical: 0.98,
};

impl VerifyReport {
    /// What failed, in one line (the command's and the C ABI's error).
    pub fn mismatch(&self) -> String {
        format!(
            "the device differs from the reference: {}",
            self.failed.join("; ")
        )
    }
}

/// One comparison of a kernel family on one input.
#[derive(Debug, Clone, Serialize)]
pub struct KernelCheck {
    pub family: &'static str,
    pub case: String,
    pub bound: Bound,
    pub values: usize,
    /// Fraction of the values that are bit-identical.
    pub identical: f64,
    pub max_abs_diff: f64,
    pub max_relative_diff: f64,
    pub passed: bool,
    /// Why a check could not run or failed beyond its numbers.
    pub error: Option<String>,
}

/// What `verify` found on a device.
#[derive(Debug, Clone, Serialize)]
pub struct VerifyReport {
    pub device: String,
    pub driver: String,
    pub quick: bool,
    /// The device's f16 conversions as probed: denormals kept on load and store, and rounding.
    pub f16: Option<String>,
    pub checks: Vec<KernelCheck>,
    pub passed: bool,
    pub failed: Vec<String>,
    pub ms: f64,
}

struct Comparison {
    values: usize,
    identical: f64,
    max_abs: f64,
    max_relative: f64,
    max_u8: u8,
    psnr_db: f64,
}

fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

fn compare(device: &[f32], twin: &[f32]) -> Result<Comparison, String> {
    if device.len() != twin.len() {
        return Err(format!(
            "{} values from the device, {} from the twin",
            device.len(),
            twin.len()
        ));
    }
    let (mut same, mut max_abs, mut max_relative, mut max_u8, mut se) =
        (0usize, 0f64, 0f64, 0u8, 0f64);
    for (&a, &b) in device.iter().zip(twin) {
        if !a.is_finite() && a.to_bits() != b.to_bits() {
            return Err(format!("the device gave {a} where the twin gave {b}"));
        }
        same += usize::from(a.to_bits() == b.to_bits());
        let d = f64::from((a - b).abs());
        max_abs = max_abs.max(d);
        max_relative = max_relative.max(d / f64::from(b.abs()).max(1e-6));
        let q = to_u8(a).abs_diff(to_u8(b));
        max_u8 = max_u8.max(q);
        se += f64::from(q) * f64::from(q);
    }
    let n = device.len().max(1) as f64;
    let mse = se / n;
    Ok(Comparison {
        values: device.len(),
        identical: same as f64 / n,
        max_abs,
        max_relative,
        max_u8,
        psnr_db: if mse == 0.0 {
            f64::INFINITY
        } else {
            10.0 * (255.0f64 * 255.0 / mse).log10()
        },
    })
}

fn holds(bound: Bound, c: &Comparison) -> bool {
    match bound {
        Bound::BitExact => c.identical == 1.0,
        Bound::Raycast {
            max_u8,
            min_psnr_db,
            min_identical,
        } => c.max_u8 <= max_u8 && c.psnr_db >= min_psnr_db && c.identical >= min_identical,
        Bound::Lit {
            max_abs,
            min_identical,
        } => c.max_abs <= max_abs && c.identical >= min_identical,
        Bound::Relative { max_relative } => c.max_relative <= max_relative,
    }
}

/// Why a check could not run: any layer's error, or a sentence (`?` converts both).
type Failure = Box<dyn std::error::Error>;

/// Collects the checks of one run.
struct Checks<'a> {
    opts: &'a VerifyOptions,
    out: Vec<KernelCheck>,
}

impl Checks<'_> {
    /// Compares what `run` returns (device values, twin values) under `bound`; an error of
    /// `run` is a failed check that says it.
    fn check(
        &mut self,
        family: &'static str,
        case: &str,
        bound: Bound,
        run: impl FnOnce() -> Result<(Vec<f32>, Vec<f32>), Failure>,
    ) {
        let result = run().and_then(|(mut device, twin)| {
            if self.opts.fault.as_deref() == Some(family) {
                if let Some(v) = device.first_mut() {
                    *v += 1.0;
                }
            }
            Ok(compare(&device, &twin)?)
        });
        self.out.push(match result {
            Ok(c) => KernelCheck {
                family,
                case: case.to_string(),
                bound,
                values: c.values,
                identical: c.identical,
                max_abs_diff: c.max_abs,
                max_relative_diff: c.max_relative,
                passed: holds(bound, &c),
                error: None,
            },
            Err(e) => KernelCheck {
                family,
                case: case.to_string(),
                bound,
                values: 0,
                identical: 0.0,
                max_abs_diff: f64::NAN,
                max_relative_diff: f64::NAN,
                passed: false,
                error: Some(e.to_string()),
            },
        });
    }
}

/// 32-bit words as two exact floats each (their 16-bit halves), to be compared bit for bit.
fn exact_words(words: &[u32]) -> Vec<f32> {
    words
        .iter()
        .flat_map(|&w| [(w & 0xffff) as f32, (w >> 16) as f32])
        .collect()
}

fn flat(pixels: Vec<[f32; 4]>) -> Vec<f32> {
    pixels.into_iter().flatten().collect()
}

/// Runs every check on `device`.
pub fn verify(device: &Arc<Device>, opts: &VerifyOptions) -> VerifyReport {
    let start = Instant::now();
    let mut checks = Checks {
        opts,
        out: Vec::new(),
    };
    raycast(device, opts.quick, &mut checks);
    layered(device, opts.quick, &mut checks);
    rank(device, opts.quick, &mut checks);
    networks(device, opts.quick, &mut checks);
    f16_extremes(device, &mut checks);
    normalise(device, &mut checks);
    training(device, opts.quick, &mut checks);
    ssim(device, &mut checks);
    let f16 = probe_f16(device).ok().map(|m| format!("{m:?}"));
    let failed: Vec<String> = checks
        .out
        .iter()
        .filter(|c| !c.passed)
        .map(|c| format!("{}: {}", c.family, c.case))
        .collect();
    let caps = device.caps();
    VerifyReport {
        device: caps.name.clone(),
        driver: format!("{} {}", caps.driver_name, caps.driver_info),
        quick: opts.quick,
        f16,
        passed: failed.is_empty(),
        failed,
        checks: checks.out,
        ms: start.elapsed().as_secs_f64() * 1e3,
    }
}

/// The ray caster (`kernels/raycast.comp`, macro cells, illumination) against
/// `render::raycast_ref`: every effect, whole views and pixel lists, and the hard cases: rays
/// along an axis, rays split over many dispatches, a volume split over bindings.
fn raycast(device: &Arc<Device>, quick: bool, checks: &mut Checks) {
    let (n, size) = if quick { (40, 20) } else { (80, 40) };
    let volume = match Volume::open(&format!("phantom:head:{n}"), Window::Range) {
        Ok(v) => Arc::new(v),
        Err(e) => {
            checks.check("raycast", "phantom volume", Bound::BitExact, || {
                Err(e.into())
            });
            return;
        }
    };
    let tf = TransferFunction::preset("phantom").expect("a built-in preset");
    let rig = Rig::framing(volume.extent_mm(), size);
    let plain = MarchSettings::default();
    let lit = Shading::default();
    let mut cases: Vec<(&str, Rig, MarchSettings, Bound)> = vec![
        (
            "no skipping",
            rig.clone(),
            MarchSettings {
                skip: false,
                ..plain
            },
            RAYCAST,
        ),
        (
            "clipping plane",
            rig.clone(),
            MarchSettings {
                clip: [
                    Some(ClipPlane {
                        normal: [1.0, 0.0, 0.0],
                        offset: 0.0,
                    }),
                    None,
                    None,
                    None,
                ],
                ..plain
            },
            RAYCAST,
        ),
        (
            "shading",
            rig.clone(),
            MarchSettings {
                shading: Some(lit),
                ..plain
            },
            LIT,
        ),
        (
            "isosurface",
            rig.clone(),
            MarchSettings {
                iso: Some(Isosurface {
                    value: 0.5,
                    color: [1.0, 0.8, 0.6],
                    opacity: 1.0,
                }),
                ..plain
            },
            LIT,
        ),
        (
            "single-pixel views",
            Rig {
                width: 1,
                height: 1,
                ..rig.clone()
            },
            plain,
            RAYCAST,
        ),
        (
            "axis-parallel rays",
            Rig {
                azimuth_deg: 90.0,
                ..rig.clone()
            },
            plain,
            RAYCAST,
        ),
    ];
    if !quick {
        cases.push((
            "global illumination",
            rig.clone(),
            MarchSettings {
                gi: Some(GlobalIllumination { ao_radius: 3.0 }),
                ..plain
            },
            LIT,
        ));
    }
    let mut reference = Raycaster::reference(volume.clone());
    // The plain views once: the twin of the plain kernel and of its hard cases below.
    let plain_twin = reference
        .render(&rig, &CORNERS, &plain, &tf)
        .map(|(b, _)| flat(b));
    let twin = || -> Result<Vec<f32>, Failure> {
        Ok(plain_twin.as_ref().map_err(|e| e.to_string())?.clone())
    };
    checks.check("raycast", "plain", RAYCAST, || {
        let (a, _) = Raycaster::vulkan(device, &volume)?.render(&rig, &CORNERS, &plain, &tf)?;
        Ok((flat(a), twin()?))
    });
    for (case, rig, march, bound) in &cases {
        checks.check("raycast", case, *bound, || {
            let mut vk = Raycaster::vulkan(device, &volume)?;
            let (a, _) = vk.render(rig, &CORNERS, march, &tf)?;
            let (b, _) = reference.render(rig, &CORNERS, march, &tf)?;
            Ok((flat(a), flat(b)))
        });
    }
    checks.check("raycast", "rays over many dispatches", RAYCAST, || {
        let mut rc = GpuRaycaster::new(device, &volume, None)?;
        rc.set_iteration_budget(7)?;
        let (a, _) = rc.render(&rig, &CORNERS, &plain, &tf)?;
        Ok((flat(a), twin()?))
    });
    checks.check("raycast", "volume over 3 bindings", RAYCAST, || {
        let [nx, ny, nz] = volume.dims;
        let limit = (nx * ny * 4 * (nz / 3 + 2)) as u64;
        let mut rc = GpuRaycaster::new(device, &volume, Some(limit))?;
        let (a, _) = rc.render(&rig, &CORNERS, &plain, &tf)?;
        Ok((flat(a), twin()?))
    });
    checks.check(
        "macrocells",
        "ranges and classification",
        Bound::BitExact,
        || {
            let cpu = CellGrid::build(&volume);
            let mut rc = GpuRaycaster::new(device, &volume, None)?;
            rc.render(&rig, &[0], &plain, &tf)?;
            let ranges = rc.volume().read_ranges(device)?;
            let empty = rc.read_empty_flags()?;
            let expect = cpu.classify(&tf.table(plain.step_voxels), table_scale(), None);
            let words = |r: &[[u32; 2]], e: &[u32]| -> Vec<u32> {
                r.iter().flatten().chain(e).copied().collect()
            };
            Ok((
                exact_words(&words(&ranges, &empty)),
                exact_words(&words(&cpu.ranges, &expect)),
            ))
        },
    );
    // Built here, not in the closure: struct-update syntax on MarchSettings inside this closure
    // makes rustc 1.95 report broken MIR (an internal compiler error).
    let mut with_gi = plain;
    with_gi.gi = Some(GlobalIllumination { ao_radius: 3.0 });
    checks.check(
        "illumination",
        "shadows and ambient occlusion",
        Bound::BitExact,
        || {
            let march = with_gi;
            let mut vk = Raycaster::vulkan(device, &volume)?;
            let mut rf = Raycaster::reference(volume.clone());
            vk.render(&rig, &[0], &march, &tf)?;
            rf.render(&rig, &[0], &march, &tf)?;
            Ok((
                exact_words(&vk.illumination()?),
                exact_words(&rf.illumination()?),
            ))
        },
    );
    checks.check("raycast", "pixel list", RAYCAST, || {
        let pixels: Vec<RayPixel> = (0..size)
            .map(|i| RayPixel {
                view: CORNERS[i as usize % 4],
                x: (i * 7) % size,
                y: (i * 3) % size,
            })
            .collect();
        let mut vk = Raycaster::vulkan(device, &volume)?;
        let (a, _) = vk.render_pixels(&rig, &pixels, &plain, &tf)?;
        let (b, _) =
            Raycaster::reference(volume.clone()).render_pixels(&rig, &pixels, &plain, &tf)?;
        Ok((flat(a), flat(b)))
    });
}

/// Layered synthesis: the ray caster's layered variant against the twin's layers, the tile
/// flags (`kernels/layer_tiles.comp`) and the reprojection (`kernels/reproject.comp`) against
/// `layered::reproject`, bilinear and Catmull-Rom, with and without early termination.
fn layered(device: &Arc<Device>, quick: bool, checks: &mut Checks) {
    let Ok(volume) = Volume::open("phantom:head:40", Window::Range) else {
        return;
    };
    let volume = Arc::new(volume);
    let tf = TransferFunction::preset("phantom").expect("a built-in preset");
    let rig = Rig::framing(volume.extent_mm(), if quick { 21 } else { 37 });
    let march = MarchSettings::default();
    let layers = 4;
    let Ok(layout) = SourceLayout::grid(&rig, &CORNERS) else {
        return;
    };
    let render_layers = |rc: &mut Raycaster| {
        rc.render_layers(
            &layout.rig,
            &layout.views,
            &march,
            &tf,
            layers,
            LayerTermination::PerLayer,
        )
    };
    let twin = render_layers(&mut Raycaster::reference(volume.clone()));
    let (twin_layers, planes) = match twin {
        Ok((l, planes, _)) => (l, planes),
        Err(e) => {
            checks.check("layered", "layers", Bound::BitExact, || Err(e.into()));
            return;
        }
    };
    checks.check("layered", "layered ray casting", RAYCAST, || {
        let mut vk = Raycaster::vulkan(device, &volume)?;
        let (l, _, _) = render_layers(&mut vk)?;
        Ok((flat(l), flat(twin_layers.clone())))
    });
    let targets: Vec<usize> = (0..36).collect();
    let images = layout.views.len() as u32 * layers;
    let src = [layout.rig.width, layout.rig.height];
    // The twin's layers on the device, and one reprojector, for every check below.
    let device_side = upload_buffer(device, "verify layers", bytemuck::cast_slice(&twin_layers))
        .and_then(|buf| Ok((buf, GpuReprojector::new(device)?)));
    let (buf, mut gr) = match device_side {
        Ok(d) => d,
        Err(e) => {
            checks.check("layered", "reprojector", Bound::BitExact, || Err(e.into()));
            return;
        }
    };
    let src_px = (src[0] * src[1]) as usize;
    let twin_front = layer_front_alpha(&twin_layers, src_px, layers as usize);
    checks.check("layered", "front alpha", Bound::BitExact, || {
        let got = gr.front_alpha(&buf, src, layout.views.len() as u32, layers)?;
        Ok((got, twin_front.clone()))
    });
    for interpolation in [Interpolation::Bilinear, Interpolation::CatmullRom] {
        // The twin's flags, for the flags check and as the ranges twin's input.
        let twin_flags = layer_tile_flags(
            &twin_layers,
            src[0] as usize,
            src[1] as usize,
            images as usize,
            tile_margins(interpolation),
        );
        let case = format!("tile flags, {interpolation:?}");
        checks.check("layered", &case, Bound::BitExact, || {
            let flags = gr.tile_flags(&buf, src, images, interpolation)?;
            Ok((flags, twin_flags.clone()))
        });
        let r = Reprojection::from_layout(&rig, &planes, &layout, &targets, interpolation);
        let case = format!("layer ranges of the target tiles, {interpolation:?}");
        checks.check("layered", &case, Bound::BitExact, || {
            let r = r.as_ref().map_err(|e| e.to_string())?;
            let got = gr.layer_ranges(r, &buf)?;
            Ok((got.concat(), layer_ranges(r, &twin_flags).concat()))
        });
        for blend in [Blend::Weights, Blend::Visibility] {
            let r = r.clone().map(|r| Reprojection { blend, ..r });
            for ert in [0.99f32, 1.0] {
                let case = format!(
                    "reprojection, {interpolation:?}, blend by {blend:?}, termination at {ert}"
                );
                checks.check("layered", &case, Bound::BitExact, || {
                    let r = r.as_ref().map_err(|e| e.to_string())?;
                    let (got, _) = gr.run(r, &buf, ert)?;
                    Ok((flat(got.concat()), flat(reproject(r, &twin_layers, ert))))
                });
            }
        }
    }
}

/// Ranked volume images (`kernels/rankpool.comp`: histograms, then pooling in the order they
/// give) against `rank::ranked_images`, in axis and entropy order.
fn rank(device: &Arc<Device>, quick: bool, checks: &mut Checks) {
    let Ok(volume) = Volume::open("phantom:torso:40", Window::Range) else {
        return;
    };
    let axes: &[Axis] = if quick {
        &[Axis::Z]
    } else {
        &[Axis::X, Axis::Y, Axis::Z]
    };
    for &axis in axes {
        for order in [Order::Axis, Order::Entropy] {
            let case = format!("{axis:?} axis, {order:?} order");
            checks.check("rank", &case, Bound::BitExact, || {
                let dv = DeviceVolume::upload(device, &volume, None)?;
                let ranker = GpuRanker::new(device, &dv)?;
                let s = RviSettings {
                    axis,
                    order,
                    count: 8,
                    size: 24,
                    exact: None,
                };
                let (g, _) = ranker.ranked_images(&dv, &s)?;
                let r = ranked_images(&volume, &s)?;
                if g.orders != r.orders {
                    return Err("the slice orders differ".into());
                }
                Ok((g.images.concat(), r.images.concat()))
            });
        }
    }
}

/// The networks with the device's own plan (direct and Winograd layers as `GpuNet` chooses
/// them) and each precision it supports, against `net::reference_forward_planned` with the
/// same plan and the device's probed f16 conversions.
fn networks(device: &Arc<Device>, quick: bool, checks: &mut Checks) {
    let mut cases = vec![(Model::Direct, 32)];
    if !quick {
        // The full size too: Winograd on the wide layers, the largest bindings.
        cases.push((Model::Direct, 128));
        cases.push((Model::Direct, 256));
        cases.push((Model::Orvi, 64));
    }
    // f16 storage needs the conversions the probe measures (16-bit storage and f16 types).
    let caps = device.caps();
    let mut precisions = vec![Precision::F32];
    if caps.shader_float16 && caps.storage_buffer_16bit {
        precisions.push(Precision::F16);
    }
    for (model, size) in cases {
        for &precision in &precisions {
            let case = format!("{model:?} {size}x{size} {precision:?}");
            checks.check("network", &case, Bound::BitExact, || {
                let k = if model == Model::Direct { 0 } else { 8 };
                let graph = Graph::new(model, size, size, k)?;
                let weights = Weights::he_init(model, k, 7);
                let corners = seeded(16 * size * size, 11);
                let rvi = (k > 0).then(|| seeded(k * size * size, 13));
                let mut net = GpuNet::new(device, graph.clone(), &weights, precision)?;
                let (out, _) = net.run(&corners, rvi.as_deref())?;
                let storage = match net.f16_model() {
                    Some(m) => Storage::F16(m),
                    None => Storage::F32,
                };
                let expect = reference_forward_planned(
                    &graph,
                    &weights,
                    &corners,
                    rvi.as_deref(),
                    storage,
                    net.algos(),
                )?;
                Ok((out, expect))
            });
        }
    }
}

/// The networks in f16 storage on inputs at f16's edges: values that round to the largest
/// finite f16 and beyond (saturating), denormals, and zeros, against the reference with the
/// device's probed conversions.
fn f16_extremes(device: &Arc<Device>, checks: &mut Checks) {
    let caps = device.caps();
    if !(caps.shader_float16 && caps.storage_buffer_16bit) {
        return;
    }
    checks.check(
        "network",
        "f16 extremes and denormals",
        Bound::BitExact,
        || {
            let size = 16;
            let graph = Graph::new(Model::Direct, size, size, 0)?;
            let weights = Weights::he_init(Model::Direct, 0, 3);
            let edge = [
                65504.0f32, -65504.0, 70000.0, 6.0e-8, -3.0e-8, 1.0e-5, 0.0, -0.0,
            ];
            let corners: Vec<f32> = seeded(16 * size * size, 19)
                .iter()
                .enumerate()
                .map(|(i, &v)| {
                    if i % 5 == 0 {
                        edge[i / 5 % edge.len()]
                    } else {
                        v
                    }
                })
                .collect();
            let mut net = GpuNet::new(device, graph.clone(), &weights, Precision::F16)?;
            let (out, _) = net.run(&corners, None)?;
            let storage = Storage::F16(net.f16_model().ok_or("no f16 model")?);
            let expect =
                reference_forward_planned(&graph, &weights, &corners, None, storage, net.algos())?;
            Ok((out, expect))
        },
    );
}

/// Training (`kernels/train_ops.comp`, `wgrad.comp`, the transposed `conv3x3.comp`): every
/// parameter's gradient of one step against `train::reference::step`, bit for bit.
fn training(device: &Arc<Device>, quick: bool, checks: &mut Checks) {
    let shapes: &[(Model, usize, usize, usize)] = if quick {
        &[(Model::Direct, 16, 16, 0)]
    } else {
        &[(Model::Direct, 48, 16, 0), (Model::Orvi, 32, 32, 3)]
    };
    for &(model, h, w, k) in shapes {
        let case = format!("{model:?} {h}x{w} gradients");
        checks.check("training", &case, Bound::BitExact, || {
            let g = Graph::new(model, h, w, k)?;
            let layout = ParamLayout::of(&g);
            let weights = Weights::he_init(model, k, 3);
            let mut p = layout.flatten(&g, &weights)?;
            // Non-zero biases, so no ReLU is dead everywhere.
            let noise = seeded(layout.len, 29);
            for (c, &(_, bo)) in g.convs.iter().zip(&layout.offsets) {
                for (b, n) in p[bo..bo + c.cout].iter_mut().zip(&noise[bo..]) {
                    *b = 0.1 * n - 0.05;
                }
            }
            let px = h * w;
            let sample = Sample {
                corners: seeded(16 * px, 31),
                rvi: (k > 0).then(|| seeded(k * px, 37)),
                target: seeded(128 * px, 41),
            };
            let norm = ([0.1, 0.2, 0.15, 0.3], [0.5, 0.4, 0.45, 0.6]);
            let mut t = GpuTrainer::new(device, g.clone(), &p, norm, Adamax::default())?;
            let (grads, _) = t.gradients(std::slice::from_ref(&sample))?;
            let scale = 1.0 / g.tensors[g.output].len() as f32;
            let mut want = vec![0.0f32; layout.len];
            train_reference::step(
                &g,
                &train_plan(&g),
                &layout,
                &p,
                &sample.corners,
                sample.rvi.as_deref(),
                &sample.target,
                norm,
                scale,
                &mut want,
            )?;
            Ok((grads, want))
        });
    }
}

/// The network's input from corner views on the device (`kernels/normalise.comp`, as the
/// frame loop feeds it) against the host's `net::normalise_corners`: the syntheses from the two
/// inputs agree bit for bit when the normalisation does.
fn normalise(device: &Arc<Device>, checks: &mut Checks) {
    checks.check(
        "normalise",
        "corner views on the device",
        Bound::BitExact,
        || {
            let size = 16;
            let px = size * size;
            let graph = Graph::new(Model::Direct, size, size, 0)?;
            let mut weights = Weights::he_init(Model::Direct, 0, 5);
            weights.norm_mean = [0.1, 0.2, 0.3, 0.4];
            weights.norm_std = [0.5, 0.25, 0.75, 1.5];
            let views: Vec<Vec<[f32; 4]>> = (0..4)
                .map(|v| {
                    seeded(4 * px, 17 + v as u64)
                        .chunks_exact(4)
                        .map(|c| [c[0], c[1], c[2], c[3]])
                        .collect()
                })
                .collect();
            let refs: Vec<&[[f32; 4]]> = views.iter().map(Vec::as_slice).collect();
            let mut net = GpuNet::new(device, graph, &weights, Precision::F32)?;
            let host_input = normalise_corners(&refs, (weights.norm_mean, weights.norm_std), px);
            let (from_host, _) = net.run(&host_input, None)?;
            let on_device: Vec<[f32; 4]> = views.concat();
            let buf = upload_buffer(device, "verify views", bytemuck::cast_slice(&on_device))?;
            let mut done = Timeline::new(device)?;
            let value = net.submit_from_views(&buf, &[], &mut done)?;
            done.wait(value)?;
            let from_device = net.read_output()?;
            Ok((from_device, from_host))
        },
    );
}

/// SSIM maps (`kernels/ssim.comp`) against `eval::ssim_map_f32`, within the division's freedom.
fn ssim(device: &Arc<Device>, checks: &mut Checks) {
    let (w, h) = (40, 32);
    let a: Vec<[f32; 4]> = (0..w * h)
        .map(|i| {
            let v = ((i * 7 + i / w * 13) % 17) as f32 / 17.0;
            [v, 1.0 - v, 0.5, 1.0]
        })
        .collect();
    let flat_grey = vec![[0.5f32; 4]; w * h];
    for (case, x, y) in [("textures", &a, &flat_grey), ("identical images", &a, &a)] {
        checks.check("ssim", case, Bound::Relative { max_relative: 1e-6 }, || {
            let mut gpu = GpuSsim::new(device)?;
            let map = gpu
                .map(x, y, w, h)?
                .ok_or("the images are smaller than the window")?;
            Ok((map, ssim_map_f32(x, y, w, h)))
        });
    }
}

/// Values in [0, 1) from a seed (SplitMix64), for network inputs.
fn seeded(n: usize, seed: u64) -> Vec<f32> {
    let mut rng = crate::rng::SplitMix64::new(seed);
    (0..n).map(|_| rng.uniform(0.0, 1.0)).collect()
}
