//! The network on Vulkan: one fused conv3x3 dispatch per convolution of the graph
//! (kernels/conv3x3.comp), all recorded in one command buffer with a barrier between them and a
//! timestamp around each, so every kernel invocation's GPU time is known.

use std::collections::HashMap;
use std::sync::Arc;

use serde::Serialize;

use super::f16::F16Model;
use super::graph::{Conv, Graph, Input};
use super::precision::Precision;
use super::probe::probe_f16;
use super::reference::upsample_scale;
use super::weights::Weights;
use super::winograd::{self, Algo, Tile};
use super::winograd_gpu::{self, WinogradBindings, WinogradPipelines};
use super::NetError;
use crate::gpu::{
    Buffer, BufferUsage, Commands, ComputePipeline, Device, PipelineDesc, SpecValue, TexelFormat,
    Timeline, TimestampPool,
};
use crate::kernels::Kernel;

/// Output channels one invocation of conv3x3.comp computes (it divides every layer's).
pub const CHANNELS_PER_INVOCATION: u32 = 4;

/// The default Winograd threshold: layers of 16 x 16 pixels and more (16 tiles, half of one
/// 8-lane GEMM workgroup's columns; at 256 x 256 LFSN-Direct's two 16 x 16 layers of 256
/// channels take 11.2 ms in Winograd against 18.8-18.9 ms direct, and LFSN-Direct 128 144-156 ms
/// against 159-162, `lfsn profile` with `LFSN_WINOGRAD=16` against `=64`, two rounds). Below,
/// the GEMM's columns would be mostly padding.
pub const WINOGRAD_MIN_TILES: usize = 16;

/// Tile sizes of the conv kernel (specialization constants) and where Winograd takes over,
/// per device kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Tuning {
    /// Workgroup tile (x, y) in blocks of 2 x 4 pixels.
    pub local: [u32; 2],
    /// Layers of at least this many 4 x 4 tiles' worth of pixels run Winograd where it suits
    /// them (`winograd::suits`); None: every layer direct.
    pub winograd_min_tiles: Option<usize>,
    /// The Winograd variants a layer may take: of those that suit it, the one with the least
    /// GEMM work (`winograd::choose`).
    pub winograd_tiles: &'static [Tile],
    /// A lane of the Winograd input transform takes a pair of input channels (storing 8
    /// floats at once) rather than one (half the live values).
    pub winograd_channel_pairs: bool,
}

/// The value environment variable `name` picks among `choices` (its spelling, the value); an
/// unset variable gives None, any other spelling None and a warning, said once per process
/// (`warned`), however many networks are built.
fn env_choice<T: Copy>(
    name: &str,
    choices: &[(&str, T)],
    warned: &'static std::sync::Once,
) -> Option<T> {
    let value = std::env::var(name).ok()?;
    let found = choices.iter().find(|(spelling, _)| *spelling == value);
    if found.is_none() {
        let names: Vec<&str> = choices.iter().map(|(spelling, _)| *spelling).collect();
        let (last, rest) = names.split_last()?;
        let allowed = if rest.is_empty() {
            last.to_string()
        } else {
            format!("{} or {last}", rest.join(", "))
        };
        warned.call_once(|| eprintln!("lfsn: {name}={value:?} is not {allowed}; ignored"));
    }
    found.map(|(_, v)| *v)
}

/// Both Winograd variants, F(4x4) first (it wins ties).
pub const WINOGRAD_TILES: &[Tile] = &Tile::ALL;

impl Tuning {
    /// Measured on lavapipe (CPU drivers); a real GPU gets larger workgroups (and the same
    /// Winograd threshold, not measured there). `LFSN_CONV_LOCAL=X,Y` overrides the workgroup,
    /// `LFSN_WINOGRAD=off|N` the threshold and `LFSN_WINOGRAD_TILE=4|6|both` the Winograd
    /// variants (for tuning on a new device, and to compare).
    pub fn for_device(device: &Device) -> Self {
        let cpu = device.caps().device_type == ash::vk::PhysicalDeviceType::CPU;
        let local = if cpu { [8, 4] } else { [16, 8] };
        // On lavapipe F(6x6)'s GEMMs are 8% faster than F(4x4)'s at 128 x 128 and up, but its
        // transforms are slower by more (the output transform's 8 x 8 arithmetic and 4-vector
        // stores, and an input transform slower than F(4x4)'s for the same work per pixel):
        // LFSN-Direct 256 f32 takes 367.5 against 396.9 ms with it (best of 6 runs alternating
        // in one process: GEMMs 259.0 -> 239.2 ms, input transforms 30.9 -> 35.7, upsampling
        // ones 34.9 -> 41.9, output transforms 41.9 -> 62.5; benches/net.rs rows `device` and
        // `both` compare the same, one after the other). A real GPU keeps both, by work (not
        // measured there).
        let winograd_tiles: &'static [Tile] = if cpu { &[Tile::F4] } else { WINOGRAD_TILES };
        // On lavapipe a store is a loop over the lanes whose cost is per lane and component:
        // two channels a lane store 8 floats at once (benches/stores.rs), which took
        // LFSN-Direct 256's input transforms from 49.5 to 29.4 ms. On a GPU the 72 (F(6x6):
        // 128) live 4-vectors of two channels would spill out of a thread's registers: one
        // channel there (not measured).
        let winograd_channel_pairs = cpu;
        let mut t = Tuning {
            local,
            winograd_min_tiles: Some(WINOGRAD_MIN_TILES),
            winograd_tiles,
            winograd_channel_pairs,
        };
        if let Some([x, y]) = std::env::var("LFSN_CONV_LOCAL").ok().and_then(|v| {
            let p: Vec<u32> = v.split(',').filter_map(|t| t.trim().parse().ok()).collect();
            (p.len() == 2 && p.iter().all(|&n| (1..=64).contains(&n))).then(|| [p[0], p[1]])
        }) {
            t.local = [x, y];
        }
        match std::env::var("LFSN_WINOGRAD").ok().as_deref() {
            Some("off") => t.winograd_min_tiles = None,
            Some(n) => match n.trim().parse() {
                Ok(n) => t.winograd_min_tiles = Some(n),
                Err(_) => {
                    // Said once per process, however many networks are built.
                    static WARNED: std::sync::Once = std::sync::Once::new();
                    WARNED.call_once(|| {
                        eprintln!(
                            "lfsn: LFSN_WINOGRAD={n:?} is neither `off` nor a tile count; ignored"
                        )
                    });
                }
            },
            None => {}
        }
        static LANE_WARNED: std::sync::Once = std::sync::Once::new();
        let lanes = [("1", false), ("2", true)];
        if let Some(pairs) = env_choice("LFSN_WINOGRAD_LANE_CHANNELS", &lanes, &LANE_WARNED) {
            t.winograd_channel_pairs = pairs;
        }
        static TILE_WARNED: std::sync::Once = std::sync::Once::new();
        let tiles: [(&str, &'static [Tile]); 3] = [
            ("4", &[Tile::F4]),
            ("6", &[Tile::F6]),
            ("both", WINOGRAD_TILES),
        ];
        if let Some(tiles) = env_choice("LFSN_WINOGRAD_TILE", &tiles, &TILE_WARNED) {
            t.winograd_tiles = tiles;
        }
        t
    }

    /// The same tuning with every convolution direct.
    pub fn direct_only(self) -> Self {
        Tuning {
            winograd_min_tiles: None,
            ..self
        }
    }

    /// The workgroup tile (in blocks) for a layer of `width` x `height` output pixels: the
    /// device's, narrowed to the layer's blocks where the layer is smaller (an invocation past
    /// the edge still runs the whole input-channel loop: at 8 x 8 the device's workgroup would
    /// be three quarters idle), and grown back to at least one full subgroup.
    pub fn local_for(&self, width: usize, height: usize, subgroup: u32) -> [u32; 2] {
        let x = (width as u32)
            .div_ceil(4)
            .next_power_of_two()
            .min(self.local[0]);
        let mut y = (height as u32)
            .div_ceil(2)
            .next_power_of_two()
            .min(self.local[1]);
        while x * y < subgroup {
            y *= 2;
        }
        [x, y]
    }
}

/// One kernel invocation of a run.
#[derive(Debug, Clone, Serialize)]
pub struct KernelTiming {
    /// The convolution (weight-name prefix).
    pub name: String,
    /// The kernel variant.
    pub kernel: &'static str,
    /// Start, from the first kernel's start.
    pub start_ms: f64,
    pub ms: f64,
    pub flops: u64,
    /// Bytes read and written (inputs, weights, outputs).
    pub bytes: u64,
}

/// Where a synthesis takes its corner input from.
enum Source<'a> {
    /// Tensors copied from staging: (tensor, offset, bytes).
    Host(Vec<(usize, u64, u64)>),
    /// The 4 corner views in a device buffer, normalised by kernels/normalise.comp.
    Views(&'a Buffer),
}

/// The specialisation of conv3x3.comp a convolution needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) struct Variant {
    pub upsample: bool,
    pub pool: bool,
    pub residual: bool,
    pub write_out: bool,
}

impl Variant {
    pub fn of(c: &Conv) -> Self {
        Variant {
            upsample: matches!(c.input, Input::Upsampled(_)),
            pool: c.pool.is_some(),
            residual: c.residual.is_some(),
            write_out: c.output.is_some(),
        }
    }

    fn kernel(self, p: Precision) -> Kernel {
        match (p, self.upsample) {
            (Precision::F32, false) => Kernel::Conv3x3F32,
            (Precision::F32, true) => Kernel::Conv3x3F32Up,
            (Precision::F16, false) => Kernel::Conv3x3F16,
            (Precision::F16, true) => Kernel::Conv3x3F16Up,
            (Precision::F16Arith, false) => Kernel::Conv3x3F16a,
            (Precision::F16Arith, true) => Kernel::Conv3x3F16aUp,
        }
    }
}

/// A network bound to a device, a size and weights.
pub struct GpuNet {
    /// First, so it is dropped first: its Drop waits for the queue, and only then are the
    /// buffers below freed (a submission may still use them).
    commands: Commands,
    device: Arc<Device>,
    graph: Graph,
    precision: Precision,
    f16: Option<F16Model>,
    tuning: Tuning,
    /// Per conv: how it is computed.
    algos: Vec<Algo>,
    pipelines: ConvPipelines,
    /// The Winograd stages, where a conv uses them.
    winograd: Option<WinogradPipelines>,
    /// Winograd's V and M, sized for the largest Winograd conv.
    scratch: Option<(Buffer, Buffer)>,
    /// Corner views on the device -> the normalised input tensor (kernels/normalise.comp).
    normalise: ComputePipeline,
    /// Per RGBA channel: mean and 1 / std.
    norm: ([f32; 4], [f32; 4]),
    /// Per conv: weights (reordered for its kernel: `reorder`, or Winograd's U by
    /// `winograd_gpu::gemm_weights`) and bias.
    params: Vec<(Buffer, Buffer)>,
    tensors: Vec<Buffer>,
    /// Bound where a kernel variant does not use a binding.
    unused: Buffer,
    staging: Buffer,
    readback: Buffer,
    timeline: Timeline,
    stamps: TimestampPool,
}

/// Weights [out, in, 3, 3] reordered as [out block][in][tap][out in block].
fn reorder(c: &Conv, w: &[f32], ocb: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; w.len()];
    for o in 0..c.cout {
        for ci in 0..c.cin {
            for k in 0..9 {
                let (ob, j) = (o / ocb, o % ocb);
                out[((ob * c.cin + ci) * 9 + k) * ocb + j] = w[(o * c.cin + ci) * 9 + k];
            }
        }
    }
    out
}

impl GpuNet {
    /// The network with the device's tuning (`Tuning::for_device`).
    pub fn new(
        device: &Arc<Device>,
        graph: Graph,
        weights: &Weights,
        precision: Precision,
    ) -> Result<Self, NetError> {
        Self::with_tuning(
            device,
            graph,
            weights,
            precision,
            Tuning::for_device(device),
        )
    }

    /// The network with a given tuning (benchmarks compare them).
    pub fn with_tuning(
        device: &Arc<Device>,
        graph: Graph,
        weights: &Weights,
        precision: Precision,
        tuning: Tuning,
    ) -> Result<Self, NetError> {
        if weights.model != graph.model || weights.rvi_count != graph.rvi_channels {
            return Err(NetError::Invalid(format!(
                "weights are for {} with {} ranked volume images, the graph is {} with {}",
                weights.model.name(),
                weights.rvi_count,
                graph.model.name(),
                graph.rvi_channels
            )));
        }
        let f16 = match precision {
            Precision::F32 => None,
            _ => Some(probe_f16(device)?),
        };
        let limit = device.caps().max_binding_bytes();
        let bytes_of = |n: usize| (n as u64 * precision.bytes()).next_multiple_of(4);
        let mut tensors = Vec::with_capacity(graph.tensors.len());
        for t in &graph.tensors {
            if bytes_of(t.len()) > limit {
                return Err(NetError::Invalid(format!(
                    "tensor {} ({} x {} x {}) needs {} bytes, above the device's storage-binding limit of {limit}: use a smaller size",
                    t.name, t.channels, t.height, t.width, bytes_of(t.len())
                )));
            }
            tensors.push(Buffer::new(
                device,
                &t.name,
                bytes_of(t.len()),
                BufferUsage::Storage,
            )?);
        }
        let caps = device.caps();
        let algos: Vec<Algo> = graph
            .convs
            .iter()
            .map(|c| match tuning.winograd_min_tiles {
                // The GEMM shares weights across 8 lanes; the transforms store u64vec4s.
                Some(min)
                    if caps.subgroup_size as usize >= winograd::GEMM_SHARED_CHANNELS
                        && caps.shader_int64 =>
                {
                    winograd::choose(
                        c,
                        precision,
                        tuning.winograd_tiles,
                        min,
                        limit,
                        caps.limits.max_texel_buffer_elements.into(),
                    )
                }
                _ => Algo::Direct,
            })
            .collect();
        let winograd_convs = graph
            .convs
            .iter()
            .zip(&algos)
            .filter_map(|(c, a)| a.tile().map(|t| (c, t)));
        let (winograd, scratch) = match winograd::scratch_sizes(winograd_convs) {
            Some((v, m)) => (
                Some(WinogradPipelines::new(
                    device,
                    precision,
                    tuning.winograd_channel_pairs,
                )),
                Some((
                    Buffer::new(device, "winograd V", v, BufferUsage::Storage)?,
                    Buffer::new(device, "winograd M", m, BufferUsage::Storage)?,
                )),
            ),
            None => (None, None),
        };
        let stamps = TimestampPool::new(device, stamps_for(&algos))?;
        let normalise = ComputePipeline::new(
            device,
            &PipelineDesc {
                kernel: if precision == Precision::F32 {
                    Kernel::NormaliseF32
                } else {
                    Kernel::NormaliseF16
                },
                bindings: 2,
                texels: vec![],
                push_constant_bytes: 36,
                spec: vec![],
            },
        )?;
        let mut net = GpuNet {
            device: device.clone(),
            normalise,
            norm: (weights.norm_mean, super::io::inverse_std(weights)),
            precision,
            f16,
            tuning,
            algos,
            pipelines: ConvPipelines::new(device, tuning, precision),
            winograd,
            scratch,
            params: Vec::new(),
            tensors,
            unused: Buffer::new(device, "unused binding", 16, BufferUsage::Storage)?,
            staging: Buffer::new(device, "net staging", 16, BufferUsage::Upload)?,
            readback: Buffer::new(
                device,
                "net readback",
                bytes_of(graph.tensors[graph.output].len()),
                BufferUsage::Readback,
            )?,
            commands: Commands::new(device)?,
            timeline: Timeline::new(device)?,
            stamps,
            graph,
        };
        net.upload_weights(weights)?;
        Ok(net)
    }

    /// Values as the device stores them.
    fn encode(&self, v: &[f32]) -> Vec<u8> {
        match self.f16 {
            None => bytemuck::cast_slice(v).to_vec(),
            Some(m) => v.iter().flat_map(|x| m.store(*x).to_le_bytes()).collect(),
        }
    }

    fn upload(&self, name: &str, bytes: &[u8]) -> Result<Buffer, NetError> {
        let mut padded = bytes.to_vec();
        padded.resize(bytes.len().next_multiple_of(4), 0);
        Ok(crate::gpu::upload_buffer(&self.device, name, &padded)?)
    }

    fn upload_weights(&mut self, weights: &Weights) -> Result<(), NetError> {
        let ocb = CHANNELS_PER_INVOCATION as usize;
        for (c, algo) in self.graph.convs.iter().zip(&self.algos) {
            let (w, b) = weights.conv(&c.name)?;
            let wt = match algo.tile() {
                None => self.upload(&c.name, &self.encode(&reorder(c, w, ocb)))?,
                Some(tile) => {
                    // U from the weights as the device stores them, like the reference's.
                    let stored: Vec<f32> = match self.f16 {
                        None => w.to_vec(),
                        Some(m) => w.iter().map(|x| m.round_trip(*x)).collect(),
                    };
                    let u = winograd::transform_weights(tile, &stored, c.cout, c.cin);
                    let u = winograd_gpu::gemm_weights(&u, c.cout, c.cin);
                    self.upload(&c.name, bytemuck::cast_slice(&u))?
                }
            };
            let bias = self.upload(&c.name, bytemuck::cast_slice(b))?;
            self.params.push((wt, bias));
        }
        for (c, algo) in self.graph.convs.iter().zip(&self.algos) {
            match (algo.tile(), self.winograd.as_mut()) {
                (Some(tile), Some(w)) => w.prepare(c, tile)?,
                _ => self.pipelines.prepare(Variant::of(c), true, c)?,
            }
        }
        Ok(())
    }

    pub fn graph(&self) -> &Graph {
        &self.graph
    }

    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// The device's f16 conversions (f16 precisions only).
    pub fn f16_model(&self) -> Option<F16Model> {
        self.f16
    }

    pub fn tuning(&self) -> Tuning {
        self.tuning
    }

    /// How each conv of the graph is computed (the reference follows it:
    /// `reference_forward_planned`).
    pub fn algos(&self) -> &[Algo] {
        &self.algos
    }

    fn conv_bytes(&self, c: &Conv) -> u64 {
        let g = &self.graph;
        let e = self.precision.bytes();
        let input = g.tensors[c.input.tensor()].len() as u64;
        let out = (c.cout * c.height * c.width) as u64;
        let mut n = input + (c.cin * c.cout * 9) as u64;
        n += if c.output.is_some() { out } else { 0 };
        n += if c.pool.is_some() { out / 4 } else { 0 };
        n += if c.residual.is_some() { out } else { 0 };
        n * e + c.cout as u64 * 4
    }

    /// Runs the network on prepared inputs (`corners` [16, H, W], `rvi` [K, H, W]): the raw
    /// output [128, H, W] and the GPU time of every kernel invocation.
    pub fn run(
        &mut self,
        corners: &[f32],
        rvi: Option<&[f32]>,
    ) -> Result<(Vec<f32>, Vec<KernelTiming>), NetError> {
        let g = &self.graph;
        let inputs = g.inputs(corners, rvi).map_err(NetError::Invalid)?;
        // The staging memory is rewritten below: the last submission must be done with it.
        self.commands.wait_pending()?;
        let mut upload = Vec::new();
        let mut copies = Vec::new();
        for (id, data) in inputs {
            let bytes = self.encode(data);
            copies.push((id, upload.len() as u64, bytes.len() as u64));
            upload.extend_from_slice(&bytes);
        }
        if self.staging.size() < upload.len() as u64 {
            self.staging = Buffer::new(
                &self.device,
                "net staging",
                upload.len() as u64,
                BufferUsage::Upload,
            )?;
        }
        self.staging
            .mapped_mut()
            .ok_or_else(|| NetError::Invalid("staging memory is not host-visible".into()))?
            [..upload.len()]
            .copy_from_slice(&upload);

        self.record_and_submit(Source::Host(copies), &[], None)?;
        let g = &self.graph;
        let t = self.stamps.read_ns(self.stamps_used())?;
        let mut timings = Vec::new();
        for (c, algo) in g.convs.iter().zip(&self.algos) {
            let stages: Vec<(&'static str, u64, u64)> = match (algo.tile(), &self.winograd) {
                (Some(tile), Some(w)) => {
                    let input_len = g.tensors[c.input.tensor()].len();
                    let costs =
                        winograd_gpu::stage_costs(c, tile, input_len, self.precision.bytes());
                    w.kernels(Variant::of(c), tile)
                        .iter()
                        .zip(costs)
                        .map(|(k, (flops, bytes))| (k.name(), flops, bytes))
                        .collect()
                }
                _ => vec![(
                    Variant::of(c).kernel(self.precision).name(),
                    c.flops(),
                    self.conv_bytes(c),
                )],
            };
            for (kernel, flops, bytes) in stages {
                let k = timings.len();
                timings.push(KernelTiming {
                    name: c.name.clone(),
                    kernel,
                    start_ms: (t[2 * k] - t[0]) / 1e6,
                    ms: (t[2 * k + 1] - t[2 * k]) / 1e6,
                    flops,
                    bytes,
                });
            }
        }
        Ok((self.read_output()?, timings))
    }

    /// Timestamps one synthesis writes.
    fn stamps_used(&self) -> u32 {
        stamps_for(&self.algos)
    }

    /// Records the whole network after its input (copied from staging, or normalised from
    /// corner views on the device) and submits it: waited for when `signal` is None, else
    /// after `waits` and signalling `signal` (returns the signalled value).
    fn record_and_submit(
        &mut self,
        source: Source,
        waits: &[(&Timeline, u64)],
        signal: Option<&mut Timeline>,
    ) -> Result<u64, NetError> {
        let g = &self.graph;
        let cmds = self.commands.begin()?;
        cmds.reset_timestamps(&self.stamps);
        match source {
            Source::Host(copies) => {
                for (id, offset, len) in &copies {
                    cmds.copy(&self.staging, *offset, &self.tensors[*id], 0, *len);
                }
            }
            Source::Views(views) => {
                let pixels = (g.height * g.width) as u32;
                let mut push = Vec::with_capacity(36);
                for v in self.norm.0.iter().chain(&self.norm.1) {
                    push.extend_from_slice(&v.to_le_bytes());
                }
                push.extend_from_slice(&pixels.to_le_bytes());
                cmds.dispatch(
                    &self.normalise,
                    &[views, &self.tensors[g.corners]],
                    &push,
                    [(4 * pixels).div_ceil(64), 1, 1],
                )?;
            }
        }
        cmds.barrier();
        let mut stamp = 0u32;
        for (k, c) in g.convs.iter().enumerate() {
            let v = Variant::of(c);
            let res_c = c.residual.map_or(1, |r| g.tensors[r].channels);
            let opt = |t: Option<usize>| t.map_or(&self.unused, |id| &self.tensors[id]);
            let src = &g.tensors[c.input.tensor()];
            let input = &self.tensors[c.input.tensor()];
            match (self.algos[k].tile(), &self.winograd, &self.scratch) {
                (Some(tile), Some(w), Some((vs, ms))) => {
                    let b = WinogradBindings {
                        input,
                        weights: &self.params[k].0,
                        bias: &self.params[k].1,
                        output: opt(c.output),
                        pooled: opt(c.pool),
                        residual: opt(c.residual),
                        v: vs,
                        m: ms,
                    };
                    w.record(cmds, (&self.stamps, stamp), c, tile, src, res_c, &b)?;
                    stamp += 6;
                }
                _ => {
                    let bindings = [
                        input,
                        &self.params[k].0,
                        &self.params[k].1,
                        opt(c.output),
                        opt(c.pool),
                        opt(c.residual),
                    ];
                    cmds.timestamp(&self.stamps, stamp);
                    record_conv(
                        cmds,
                        self.pipelines.get(v, true, c)?,
                        c,
                        src,
                        res_c,
                        &bindings,
                    )?;
                    cmds.barrier().timestamp(&self.stamps, stamp + 1);
                    stamp += 2;
                }
            }
        }
        let out_bytes = self.readback.size();
        cmds.copy(&self.tensors[g.output], 0, &self.readback, 0, out_bytes);
        match signal {
            Some(timeline) => Ok(self.commands.submit(waits, timeline)?),
            None => {
                self.commands.submit_and_wait(&mut self.timeline)?;
                Ok(0)
            }
        }
    }

    /// Uploads the ranked volume images once, for frames synthesised by `submit_from_views`.
    pub fn set_rvi(&mut self, rvi: &[f32]) -> Result<(), NetError> {
        let id = self
            .graph
            .rvi
            .ok_or_else(|| NetError::Invalid("this model has no volume branch".into()))?;
        self.graph
            .check_input(id, rvi.len())
            .map_err(NetError::Invalid)?;
        self.commands.wait_pending()?;
        let mut bytes = self.encode(rvi);
        bytes.resize(bytes.len().next_multiple_of(4), 0);
        crate::gpu::write_buffer(&self.device, &self.tensors[id], &bytes)?;
        Ok(())
    }

    /// Submits a synthesis from the 4 corner views in `views` (premultiplied RGBA on the
    /// device, as the ray caster leaves them) after `waits`, signalling `signal`; the host
    /// does not wait. `read_output` gives the result once `signal` has reached the value.
    pub fn submit_from_views(
        &mut self,
        views: &Buffer,
        waits: &[(&Timeline, u64)],
        signal: &mut Timeline,
    ) -> Result<u64, NetError> {
        self.record_and_submit(Source::Views(views), waits, Some(signal))
    }

    /// The raw output of the last finished synthesis.
    pub fn read_output(&self) -> Result<Vec<f32>, NetError> {
        let g = &self.graph;
        let bytes = self
            .readback
            .mapped()
            .ok_or_else(|| NetError::Invalid("readback memory is not host-visible".into()))?;
        let n = g.tensors[g.output].len();
        Ok(match self.f16 {
            None => bytemuck::cast_slice::<u8, f32>(&bytes[..n * 4]).to_vec(),
            Some(m) => bytes[..n * 2]
                .chunks_exact(2)
                .map(|b| m.load(u16::from_le_bytes([b[0], b[1]])))
                .collect(),
        })
    }

    /// GPU ns of the last synthesis: first kernel start, last kernel end.
    pub fn last_span_ns(&self) -> Result<(f64, f64), NetError> {
        let n = self.stamps_used();
        let t = self.stamps.read_ns(n)?;
        Ok((t[0], t[n as usize - 1]))
    }
}

/// Timestamps a synthesis with these convs writes: two around each dispatch (a direct conv is
/// one, a Winograd conv three).
fn stamps_for(algos: &[Algo]) -> u32 {
    algos
        .iter()
        .map(|a| if a.tile().is_some() { 6 } else { 2 })
        .sum()
}

/// A conv3x3 pipeline and the workgroup (in blocks) it was built for.
pub(crate) struct ConvPipeline {
    pipeline: ComputePipeline,
    local: [u32; 2],
}

/// The conv3x3 pipelines a network needs at one precision, one per variant, ReLU and
/// workgroup shape (`Tuning::local_for` of the layer), built up front.
pub(crate) struct ConvPipelines {
    device: Arc<Device>,
    tuning: Tuning,
    precision: Precision,
    map: HashMap<(Variant, bool, [u32; 2]), ConvPipeline>,
}

impl ConvPipelines {
    pub(crate) fn new(device: &Arc<Device>, tuning: Tuning, precision: Precision) -> Self {
        ConvPipelines {
            device: device.clone(),
            tuning,
            precision,
            map: HashMap::new(),
        }
    }

    fn key(&self, v: Variant, relu: bool, c: &Conv) -> (Variant, bool, [u32; 2]) {
        let sg = self.device.caps().subgroup_size;
        (v, relu, self.tuning.local_for(c.width, c.height, sg))
    }

    /// Builds the pipeline of `v` for layer `c` unless it exists; `relu` off gives the plain
    /// convolution.
    pub(crate) fn prepare(&mut self, v: Variant, relu: bool, c: &Conv) -> Result<(), NetError> {
        let key = self.key(v, relu, c);
        if self.map.contains_key(&key) {
            return Ok(());
        }
        let local = key.2;
        let desc = PipelineDesc {
            kernel: v.kernel(self.precision),
            bindings: 6,
            texels: if self.precision == Precision::F32 {
                vec![(0, TexelFormat::R32F), (1, TexelFormat::Rgba32F)]
            } else {
                vec![(0, TexelFormat::R16F), (1, TexelFormat::Rgba16F)]
            },
            push_constant_bytes: 40,
            spec: vec![
                (0, SpecValue::U32(local[0] * local[1])),
                (8, SpecValue::U32(local[0])),
                (3, SpecValue::Bool(v.pool)),
                (4, SpecValue::Bool(v.residual)),
                (5, SpecValue::Bool(v.write_out)),
                (7, SpecValue::Bool(relu)),
            ],
        };
        let pipeline = ComputePipeline::new(&self.device, &desc)?;
        self.map.insert(key, ConvPipeline { pipeline, local });
        Ok(())
    }

    /// The pipeline `prepare` built for `v`, `relu` and layer `c`.
    pub(crate) fn get(&self, v: Variant, relu: bool, c: &Conv) -> Result<&ConvPipeline, NetError> {
        self.map
            .get(&self.key(v, relu, c))
            .ok_or_else(|| NetError::Invalid(format!("{}: no conv pipeline was prepared", c.name)))
    }
}

/// The push constants conv3x3.comp and winograd.comp share for layer `c` reading `src` (half
/// size when upsampling) with `res_c` residual channels: cin, cout, the output and input sizes,
/// res_c, `extra` (winograd.comp's padded tile count), and the upsampling's source steps.
pub(crate) fn conv_push(
    c: &Conv,
    src: &super::graph::TensorDesc,
    res_c: usize,
    extra: usize,
) -> Vec<u8> {
    let mut push = Vec::with_capacity(40);
    for x in [
        c.cin, c.cout, c.height, c.width, src.height, src.width, res_c, extra,
    ] {
        push.extend_from_slice(&(x as u32).to_le_bytes());
    }
    let (sy, sx) = if matches!(c.input, Input::Upsampled(_)) {
        (
            upsample_scale(src.height, c.height),
            upsample_scale(src.width, c.width),
        )
    } else {
        (0.0, 0.0)
    };
    push.extend_from_slice(&sy.to_le_bytes());
    push.extend_from_slice(&sx.to_le_bytes());
    push
}

/// Records one conv3x3 dispatch of `c` reading `src` (the input tensor, half size when
/// upsampling) with `res_c` residual channels; bindings: input, weights (blocked), bias,
/// output, pooled output, residual.
pub(crate) fn record_conv(
    cmds: &mut Commands,
    pipeline: &ConvPipeline,
    c: &Conv,
    src: &super::graph::TensorDesc,
    res_c: usize,
    bindings: &[&Buffer; 6],
) -> Result<(), NetError> {
    let push = conv_push(c, src, res_c, 0);
    let groups = [
        c.cout as u32 / CHANNELS_PER_INVOCATION,
        (c.width as u32).div_ceil(4).div_ceil(pipeline.local[0]),
        (c.height as u32).div_ceil(2).div_ceil(pipeline.local[1]),
    ];
    cmds.dispatch(&pipeline.pipeline, bindings, &push, groups)?;
    Ok(())
}

/// The precision whose kernels run fastest on `device`: LFSN-Direct at 64 x 64, the best of 3
/// timed runs per supported precision after a warm-up run (one run alone picks by the noise of
/// a shared machine), remembered per device for the process.
pub fn fastest_precision(device: &Arc<Device>) -> Result<Precision, NetError> {
    static CHOSEN: std::sync::Mutex<Option<(String, Precision)>> = std::sync::Mutex::new(None);
    let name = device.caps().name.clone();
    let mut chosen = CHOSEN.lock().unwrap_or_else(|p| p.into_inner());
    if let Some((n, p)) = chosen.as_ref() {
        if *n == name {
            return Ok(*p);
        }
    }
    let graph = Graph::new(super::Model::Direct, 64, 64, 0).map_err(NetError::Invalid)?;
    let weights = Weights::he_init(super::Model::Direct, 0, 0);
    let corners = vec![0.5f32; graph.tensors[graph.corners].len()];
    let mut best = (f64::INFINITY, Precision::F32);
    for p in Precision::ALL {
        let Ok(mut net) = GpuNet::new(device, graph.clone(), &weights, p) else {
            continue;
        };
        net.run(&corners, None)?;
        let mut ms = f64::INFINITY;
        for _ in 0..3 {
            ms = ms.min(net.run(&corners, None)?.1.iter().map(|t| t.ms).sum());
        }
        if ms < best.0 {
            best = (ms, p);
        }
    }
    *chosen = Some((name, best.1));
    Ok(best.1)
}

/// The device's f32 multiply-add ceiling in GFLOP/s, from kernels/fma_peak.comp (64 multiply-
/// adds of vec4 per loop iteration, 2 flops each), best of `runs` dispatches.
pub fn fma_ceiling_gflops(device: &Arc<Device>, runs: usize) -> Result<f64, NetError> {
    const INVOCATIONS: u32 = 64 * 512;
    const ITERATIONS: u32 = 2048;
    let pipeline = ComputePipeline::new(
        device,
        &PipelineDesc {
            kernel: Kernel::FmaPeak,
            bindings: 1,
            texels: vec![],
            push_constant_bytes: 8,
            spec: vec![],
        },
    )?;
    let sink = Buffer::new(
        device,
        "fma sink",
        u64::from(INVOCATIONS) * 16,
        BufferUsage::Storage,
    )?;
    let stamps = TimestampPool::new(device, 2)?;
    let mut commands = Commands::new(device)?;
    let mut timeline = Timeline::new(device)?;
    let mut push = ITERATIONS.to_le_bytes().to_vec();
    push.extend_from_slice(&0.999f32.to_le_bytes());
    let mut best = f64::INFINITY;
    for _ in 0..runs.max(1) + 1 {
        commands
            .begin()?
            .reset_timestamps(&stamps)
            .timestamp(&stamps, 0)
            .dispatch(&pipeline, &[&sink], &push, [INVOCATIONS / 64, 1, 1])?
            .timestamp(&stamps, 1);
        commands.submit_and_wait(&mut timeline)?;
        let t = stamps.read_ns(2)?;
        best = best.min(t[1] - t[0]);
    }
    let flops = f64::from(INVOCATIONS) * f64::from(ITERATIONS) * 64.0 * 4.0 * 2.0;
    Ok(flops / best)
}
