//! The network on Vulkan (the executor): each convolution of the graph is one fused direct dispatch
//! (kernels/conv3x3.comp) or, on the wide layers, three Winograd dispatches (input transform,
//! GEMM, output transform: src/net/winograd_gpu.rs), all recorded in one command buffer with a
//! barrier between them and a timestamp around each, so every kernel invocation's GPU time is
//! known.

use std::sync::Arc;

use serde::Serialize;

use super::conv_gpu::{record_conv, ConvPipelines, Variant, CHANNELS_PER_INVOCATION};
use super::f16::F16Model;
use super::graph::{Conv, Graph};
use super::precision::Precision;
use super::probe::probe_f16;
use super::tuning::Tuning;
use super::weights::Weights;
use super::winograd::{self, Algo};
use super::winograd_gpu::{self, WinogradBindings, WinogradPipelines};
use super::NetError;
use crate::gpu::{
    Buffer, BufferUsage, Commands, ComputePipeline, Device, PipelineDesc, Timeline, TimestampPool,
};
use crate::kernels::Kernel;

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
        let algos = plan(device, &graph, precision, &tuning);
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
                let push = NormalisePush {
                    mean: self.norm.0,
                    inv_std: self.norm.1,
                    pixels,
                };
                cmds.dispatch(
                    &self.normalise,
                    &[views, &self.tensors[g.corners]],
                    bytemuck::bytes_of(&push),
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

/// How each convolution of `graph` runs on `device` at `precision` with `tuning`: Winograd
/// where the layer is wide enough and the device can (subgroups of at least
/// `winograd::GEMM_SHARED_CHANNELS` lanes, 64-bit integers, the bindings and texel counts it
/// needs), direct elsewhere. The reference follows the same plan to be bit-exact.
pub fn plan(device: &Device, graph: &Graph, precision: Precision, tuning: &Tuning) -> Vec<Algo> {
    let caps = device.caps();
    let limit = caps.max_binding_bytes();
    graph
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
        .collect()
}

/// Timestamps a synthesis with these convs writes: two around each dispatch (a direct conv is
/// one, a Winograd conv three).
fn stamps_for(algos: &[Algo]) -> u32 {
    algos
        .iter()
        .map(|a| if a.tile().is_some() { 6 } else { 2 })
        .sum()
}

/// The push constants of kernels/normalise.comp.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct NormalisePush {
    pub mean: [f32; 4],
    pub inv_std: [f32; 4],
    pub pixels: u32,
}
