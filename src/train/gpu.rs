//! The training step on Vulkan: the plan's ops (src/train/plan.rs) recorded for a whole
//! minibatch into one command buffer (per sample: inputs copied in, forward, loss, backward
//! accumulating into the flat gradient), then Adamax on the f32 master weights and the weights
//! laid out again for the conv kernel, forward and transposed. One submission per minibatch.

use std::collections::HashMap;
use std::sync::Arc;

use super::plan::{
    check_target, is_input, plan, relu_slot, transposed_conv, wgrad_tiling, Op, ParamLayout, Slot,
    WgradTiling, WGRAD_CHANNEL_BLOCK,
};
use super::reference::GROUP;
use super::{Adamax, TrainError};
use crate::gpu::{
    Buffer, BufferUsage, Commands, ComputePipeline, Device, PipelineDesc, TexelFormat, Timeline,
    TimestampPool,
};
use crate::kernels::Kernel;
use crate::net::{
    record_conv, upsample_scale, Conv, ConvPipelines, ConvVariant, Graph, Input, Precision,
    TensorDesc, Tuning,
};

/// One training sample, prepared: the normalised corners [16, H, W], the ranked volume images
/// [K, H, W] for models with a volume branch, and the 32 target views [128, H, W].
#[derive(Debug, Clone)]
pub struct Sample {
    pub corners: Vec<f32>,
    pub rvi: Option<Vec<f32>>,
    pub target: Vec<f32>,
}

/// The push constants of kernels/train_ops.comp: words and floats by op, and the data
/// normalisation.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct OpsPush {
    pub u0: [u32; 4],
    pub u1: [u32; 4],
    pub f0: [f32; 4],
    pub mean: [f32; 4],
    pub std: [f32; 4],
}

/// The push constants of kernels/wgrad.comp: up to eight words, by op.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct WgradPush {
    pub u0: [u32; 4],
    pub u1: [u32; 4],
}

impl WgradPush {
    fn new(words: &[u32]) -> Self {
        let mut w = [0u32; 8];
        w[..words.len()].copy_from_slice(words);
        WgradPush {
            u0: [w[0], w[1], w[2], w[3]],
            u1: [w[4], w[5], w[6], w[7]],
        }
    }
}

/// The push constants of kernels/optim.comp.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct OptimPush {
    pub u0: [u32; 4],
    pub f0: [f32; 4],
}

/// The conv3x3 variant a forward convolution runs as in training: on its input at its own size
/// (an upsampled input is materialised first), its full ReLU output always written (the ReLU's
/// backward reads it), the residual added apart.
fn training_variant(c: &Conv) -> ConvVariant {
    ConvVariant {
        upsample: false,
        write_out: true,
        residual: false,
        ..ConvVariant::of(c)
    }
}

/// The plain convolution (no ReLU, nothing fused) that input gradients run as.
const LINEAR: ConvVariant = ConvVariant {
    upsample: false,
    pool: false,
    residual: false,
    write_out: true,
};

/// Workgroups of 64 for `n` elements, spread over x and y (x is limited per dimension).
fn grid(n: usize) -> [u32; 3] {
    let groups = n.div_ceil(GROUP).max(1) as u32;
    let x = groups.min(32768);
    [x, groups.div_ceil(x), 1]
}

/// The f32 master weights, Adamax's moments and its step count.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainState {
    pub params: Vec<f32>,
    /// First moments.
    pub m: Vec<f32>,
    /// Infinity norms.
    pub u: Vec<f32>,
    pub step: u64,
}

/// A network's training state on a device.
pub struct GpuTrainer {
    /// First, so it is dropped first: its Drop waits for the queue before the buffers go.
    commands: Commands,
    device: Arc<Device>,
    adamax: Adamax,
    /// Adamax steps taken.
    step: u64,
    res: Resources,
    staging: Buffer,
    readback: Buffer,
    timeline: Timeline,
    /// Around each op of a minibatch's first sample, and around the optimiser step.
    stamps: TimestampPool,
}

/// GPU time of the last minibatch: each op of its first sample, and the optimiser step.
#[derive(Debug, Clone)]
pub struct StepTimes {
    pub ops: Vec<(Op, f64)>,
    pub optimiser_ms: f64,
}

/// What the recorded ops read and write.
struct Resources {
    graph: Graph,
    ops: Vec<Op>,
    layout: ParamLayout,
    norm: ([f32; 4], [f32; 4]),
    conv: ConvPipelines,
    kernels: HashMap<Kernel, ComputePipeline>,
    tensors: Vec<Buffer>,
    grads_t: Vec<Buffer>,
    extra: HashMap<Slot, Buffer>,
    partial: Buffer,
    target: Buffer,
    fwd_w: Vec<Buffer>,
    bwd_w: Vec<Option<Buffer>>,
    bias: Vec<Buffer>,
    zero_bias: Buffer,
    params: Buffer,
    grads: Buffer,
    m: Buffer,
    u: Buffer,
    loss_partials: Buffer,
    unused: Buffer,
}

/// The training kernels with their bindings and the bindings they read as texels.
const KERNELS: [(Kernel, u32, &[u32]); 14] = [
    (Kernel::TrainOpsUpsample, 2, &[]),
    (Kernel::TrainOpsUpsampleBack, 2, &[]),
    (Kernel::TrainOpsResidualAdd, 3, &[]),
    (Kernel::TrainOpsReluBack, 5, &[]),
    (Kernel::TrainOpsTileSum, 2, &[]),
    (Kernel::TrainOpsAdd, 2, &[]),
    (Kernel::TrainOpsL1Loss, 4, &[]),
    (Kernel::WgradPartial, 3, &[0, 1]),
    (Kernel::WgradPartialNarrow, 3, &[0, 1]),
    (Kernel::WgradReduce, 2, &[0]),
    (Kernel::WgradBias, 2, &[0]),
    (Kernel::WgradByChannel, 3, &[0, 1]),
    (Kernel::OptimAdamax, 4, &[]),
    (Kernel::OptimLayout, 3, &[0]),
];

fn kernel_desc((kernel, bindings, texels): (Kernel, u32, &[u32])) -> PipelineDesc {
    PipelineDesc {
        kernel,
        bindings,
        texels: texels.iter().map(|&b| (b, TexelFormat::R32F)).collect(),
        spec: vec![],
    }
}

impl GpuTrainer {
    /// A trainer for `graph` starting from the flat parameters `params` (ParamLayout order),
    /// with the data normalisation `norm` (mean, std per RGBA channel).
    pub fn new(
        device: &Arc<Device>,
        graph: Graph,
        params: &[f32],
        norm: ([f32; 4], [f32; 4]),
        adamax: Adamax,
    ) -> Result<Self, TrainError> {
        let layout = ParamLayout::of(&graph);
        if params.len() != layout.len {
            return Err(TrainError::Invalid(format!(
                "{} parameters given, the {} network has {}",
                params.len(),
                graph.model.name(),
                layout.len
            )));
        }
        let ops = plan(&graph);
        let n_ops = ops.len() as u32;
        let tuning = Tuning::for_device(device);
        let limit = device.caps().max_binding_bytes();
        let storage = |name: &str, floats: usize| -> Result<Buffer, TrainError> {
            let bytes = 4 * floats as u64;
            if bytes > limit {
                return Err(TrainError::Invalid(format!(
                    "{name} needs {bytes} bytes, above the device's storage-binding limit of {limit}: train at a smaller size"
                )));
            }
            Ok(Buffer::new(device, name, bytes, BufferUsage::Storage)?)
        };
        // Per conv: its forward variant, and the plain (ReLU-less) convolution of its
        // input gradient.
        let mut conv = ConvPipelines::new(device, tuning, Precision::F32);
        for c in &graph.convs {
            conv.prepare(training_variant(c), true, c)?;
            conv.prepare(LINEAR, false, &transposed_conv(c))?;
        }
        let mut kernels = HashMap::new();
        for entry in KERNELS {
            kernels.insert(entry.0, ComputePipeline::new(device, &kernel_desc(entry))?);
        }
        let tensors = graph
            .tensors
            .iter()
            .map(|t| storage(&t.name, t.len()))
            .collect::<Result<Vec<_>, _>>()?;
        let grads_t = graph
            .tensors
            .iter()
            .map(|t| storage(&format!("grad {}", t.name), t.len()))
            .collect::<Result<Vec<_>, _>>()?;
        let mut extra = HashMap::new();
        let (mut max_out, mut max_in, mut max_partial) = (1, 1, 1);
        for (k, c) in graph.convs.iter().enumerate() {
            let px = c.height * c.width;
            if let Slot::Relu(_) = relu_slot(k, c) {
                extra.insert(
                    Slot::Relu(k),
                    storage(&format!("{} relu", c.name), c.cout * px)?,
                );
            }
            if let Input::Upsampled(_) = c.input {
                extra.insert(Slot::Up(k), storage(&format!("{} up", c.name), c.cin * px)?);
            }
            let parts = wgrad_tiling(c.height, c.width).parts();
            max_out = max_out.max(c.cout * px);
            max_in = max_in.max(c.cin * px);
            max_partial = max_partial.max(parts * c.cout * c.cin * 9);
        }
        extra.insert(Slot::Dv, storage("dv", max_out)?);
        extra.insert(Slot::Da, storage("da", max_out)?);
        extra.insert(Slot::Dx, storage("dx", max_in)?);
        let out_len = graph.tensors[graph.output].len();
        let loss_groups = grid(out_len);
        let n_partials = (loss_groups[0] * loss_groups[1]) as usize;
        let mut fwd_w = Vec::new();
        let mut bwd_w = Vec::new();
        let mut bias = Vec::new();
        for c in &graph.convs {
            let w_len = c.cout * c.cin * 9;
            fwd_w.push(storage(&c.name, w_len)?);
            bwd_w.push(if is_input(&graph, c.input.tensor()) {
                None
            } else {
                Some(storage(&format!("{} transposed", c.name), w_len)?)
            });
            bias.push(storage(&format!("{} bias", c.name), c.cout)?);
        }
        let max_cin = graph.convs.iter().map(|c| c.cin).max().unwrap_or(1);
        let res = Resources {
            ops,
            norm,
            conv,
            kernels,
            tensors,
            grads_t,
            extra,
            partial: storage("wgrad partials", max_partial)?,
            target: storage("target", out_len)?,
            fwd_w,
            bwd_w,
            bias,
            zero_bias: storage("zero bias", max_cin)?,
            params: storage("master weights", layout.len)?,
            grads: storage("gradients", layout.len)?,
            m: storage("adamax m", layout.len)?,
            u: storage("adamax u", layout.len)?,
            loss_partials: storage("loss partials", n_partials)?,
            unused: Buffer::new(device, "unused binding", 16, BufferUsage::Storage)?,
            layout,
            graph,
        };
        let mut t = GpuTrainer {
            commands: Commands::new(device)?,
            device: device.clone(),
            adamax,
            step: 0,
            res,
            staging: Buffer::new(device, "train staging", 16, BufferUsage::Upload)?,
            readback: Buffer::new(device, "train readback", 16, BufferUsage::Readback)?,
            timeline: Timeline::new(device)?,
            stamps: TimestampPool::new(device, 2 * n_ops + 2)?,
        };
        t.set_state(params, None, 0)?;
        Ok(t)
    }

    pub fn graph(&self) -> &Graph {
        &self.res.graph
    }

    pub fn layout(&self) -> &ParamLayout {
        &self.res.layout
    }

    /// Adamax steps taken.
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// Replaces the master weights (and the Adamax moments, zero when None) and the step count.
    pub fn set_state(
        &mut self,
        params: &[f32],
        moments: Option<(&[f32], &[f32])>,
        step: u64,
    ) -> Result<(), TrainError> {
        let n = self.res.layout.len;
        let ok = params.len() == n && moments.is_none_or(|(m, u)| m.len() == n && u.len() == n);
        if !ok {
            return Err(TrainError::Invalid(format!(
                "training state of the wrong size: the network has {n} parameters"
            )));
        }
        let zeros = vec![0.0f32; n];
        let (m, u) = moments.unwrap_or((&zeros, &zeros));
        let mut bytes: Vec<u8> = Vec::with_capacity(12 * n);
        for part in [params, m, u] {
            bytes.extend_from_slice(bytemuck::cast_slice(part));
        }
        self.ensure_staging(bytes.len())?;
        self.stage(&bytes)?;
        let b = 4 * n as u64;
        let cmds = self.commands.begin()?;
        cmds.copy(&self.staging, 0, &self.res.params, 0, b)
            .copy(&self.staging, b, &self.res.m, 0, b)
            .copy(&self.staging, 2 * b, &self.res.u, 0, b)
            .fill(&self.res.zero_bias, 0, self.res.zero_bias.size(), 0);
        for (k, w) in self.res.fwd_w.iter().enumerate() {
            cmds.fill(w, 0, w.size(), 0);
            if let Some(bw) = &self.res.bwd_w[k] {
                cmds.fill(bw, 0, bw.size(), 0);
            }
        }
        cmds.barrier();
        self.res.record_layout(cmds)?;
        self.commands.submit_and_wait(&mut self.timeline)?;
        self.step = step;
        Ok(())
    }

    /// The master weights and the Adamax moments.
    pub fn state(&mut self) -> Result<TrainState, TrainError> {
        let n = 4 * self.res.layout.len as u64;
        self.ensure_readback(3 * n)?;
        let cmds = self.commands.begin()?;
        cmds.copy(&self.res.params, 0, &self.readback, 0, n)
            .copy(&self.res.m, 0, &self.readback, n, n)
            .copy(&self.res.u, 0, &self.readback, 2 * n, n);
        self.commands.submit_and_wait(&mut self.timeline)?;
        let all = self.read_floats(3 * self.res.layout.len)?;
        let (p, rest) = all.split_at(self.res.layout.len);
        let (m, u) = rest.split_at(self.res.layout.len);
        Ok(TrainState {
            params: p.to_vec(),
            m: m.to_vec(),
            u: u.to_vec(),
            step: self.step,
        })
    }

    /// One minibatch: gradients of the mean L1 loss over the batch, then an Adamax step. Returns
    /// the mean absolute error per output value of each sample (before the step).
    pub fn train_batch(&mut self, batch: &[Sample]) -> Result<Vec<f64>, TrainError> {
        self.run(batch, true)
    }

    /// The gradient of the mean L1 loss over `batch` (no step taken) and each sample's mean
    /// absolute error; the per-tensor gradients of the last sample stay readable through
    /// `tensor_gradient`.
    pub fn gradients(&mut self, batch: &[Sample]) -> Result<(Vec<f32>, Vec<f64>), TrainError> {
        let losses = self.run(batch, false)?;
        let n = 4 * self.res.layout.len as u64;
        self.ensure_readback(n)?;
        self.commands
            .begin()?
            .copy(&self.res.grads, 0, &self.readback, 0, n);
        self.commands.submit_and_wait(&mut self.timeline)?;
        Ok((self.read_floats(self.res.layout.len)?, losses))
    }

    /// The gradient of graph tensor `t` from the last sample run.
    pub fn tensor_gradient(&mut self, t: usize) -> Result<Vec<f32>, TrainError> {
        let len = self.res.graph.tensors[t].len();
        self.ensure_readback(4 * len as u64)?;
        self.commands
            .begin()?
            .copy(&self.res.grads_t[t], 0, &self.readback, 0, 4 * len as u64);
        self.commands.submit_and_wait(&mut self.timeline)?;
        self.read_floats(len)
    }

    /// The GPU time of the last minibatch's ops (its first sample) and optimiser step.
    pub fn last_times(&self) -> Result<StepTimes, TrainError> {
        let n = self.res.ops.len();
        let t = self.stamps.read_ns(2 * n as u32 + 2)?;
        Ok(StepTimes {
            ops: self
                .res
                .ops
                .iter()
                .enumerate()
                .map(|(i, op)| (*op, (t[2 * i + 1] - t[2 * i]) / 1e6))
                .collect(),
            optimiser_ms: (t[2 * n + 1] - t[2 * n]) / 1e6,
        })
    }

    fn read_floats(&self, n: usize) -> Result<Vec<f32>, TrainError> {
        let bytes = self
            .readback
            .mapped()
            .ok_or_else(|| TrainError::Invalid("readback memory is not host-visible".into()))?;
        Ok(bytemuck::cast_slice::<u8, f32>(&bytes[..4 * n]).to_vec())
    }

    fn ensure_staging(&mut self, bytes: usize) -> Result<(), TrainError> {
        if self.staging.size() < bytes as u64 {
            self.commands.wait_pending()?;
            self.staging = Buffer::new(
                &self.device,
                "train staging",
                bytes as u64,
                BufferUsage::Upload,
            )?;
        }
        Ok(())
    }

    fn ensure_readback(&mut self, bytes: u64) -> Result<(), TrainError> {
        if self.readback.size() < bytes {
            self.commands.wait_pending()?;
            self.readback =
                Buffer::new(&self.device, "train readback", bytes, BufferUsage::Readback)?;
        }
        Ok(())
    }

    fn stage(&mut self, bytes: &[u8]) -> Result<(), TrainError> {
        self.commands.wait_pending()?;
        self.staging
            .mapped_mut()
            .ok_or_else(|| TrainError::Invalid("staging memory is not host-visible".into()))?
            [..bytes.len()]
            .copy_from_slice(bytes);
        Ok(())
    }

    /// Records and runs forward + backward for every sample, then (with `update`) Adamax.
    fn run(&mut self, batch: &[Sample], update: bool) -> Result<Vec<f64>, TrainError> {
        let (bytes, copies) = stage_batch(&self.res.graph, batch)?;
        self.ensure_staging(bytes.len())?;
        self.stage(&bytes)?;
        let partials_per_sample = (self.res.loss_partials.size() / 4) as usize;
        self.ensure_readback(4 * (partials_per_sample * batch.len()) as u64)?;
        let out_len = self.res.graph.tensors[self.res.graph.output].len();
        let scale = 1.0 / (batch.len() * out_len) as f32;

        let n_ops = self.res.ops.len() as u32;
        let cmds = self.commands.begin()?;
        cmds.reset_timestamps(&self.stamps)
            .fill(&self.res.grads, 0, self.res.grads.size(), 0);
        for (b, sample) in copies.iter().enumerate() {
            for &(id, offset, len) in sample {
                let dst = id.map_or(&self.res.target, |t| &self.res.tensors[t]);
                cmds.copy(&self.staging, offset, dst, 0, len);
            }
            for gt in &self.res.grads_t {
                cmds.fill(gt, 0, gt.size(), 0);
            }
            cmds.barrier();
            for (i, op) in self.res.ops.iter().enumerate() {
                if b == 0 {
                    cmds.timestamp(&self.stamps, 2 * i as u32);
                }
                self.res.record_op(cmds, *op, scale)?;
                cmds.barrier();
                if b == 0 {
                    cmds.timestamp(&self.stamps, 2 * i as u32 + 1);
                }
            }
            let bytes = self.res.loss_partials.size();
            cmds.copy(
                &self.res.loss_partials,
                0,
                &self.readback,
                b as u64 * bytes,
                bytes,
            )
            .barrier();
        }
        cmds.timestamp(&self.stamps, 2 * n_ops);
        if update {
            self.step += 1;
            let a = self.adamax;
            // The layout's length is a multiple of 4 (ParamLayout::of): Adamax takes vec4s.
            let n = self.res.layout.len / 4;
            let p = OptimPush {
                u0: [n as u32, 0, 0, 0],
                f0: [a.beta1, a.beta2, a.eps, a.corrected_lr(self.step)],
            };
            cmds.dispatch(
                &self.res.kernels[&Kernel::OptimAdamax],
                &[&self.res.params, &self.res.grads, &self.res.m, &self.res.u],
                bytemuck::bytes_of(&p),
                grid(n),
            )?
            .barrier();
            self.res.record_layout(cmds)?;
        }
        cmds.timestamp(&self.stamps, 2 * n_ops + 1);
        self.commands.submit_and_wait(&mut self.timeline)?;
        let all = self.read_floats(partials_per_sample * batch.len())?;
        Ok(all
            .chunks(partials_per_sample)
            .map(|c| c.iter().map(|&v| f64::from(v)).sum::<f64>() / out_len as f64)
            .collect())
    }
}

/// Where each sample's tensor goes: (graph tensor, or None for the target; staging offset;
/// bytes).
type SampleCopies = Vec<(Option<usize>, u64, u64)>;

/// A minibatch checked against the graph and laid out for staging: per sample its corners,
/// ranked volume images and target.
fn stage_batch(g: &Graph, batch: &[Sample]) -> Result<(Vec<u8>, Vec<SampleCopies>), TrainError> {
    if batch.is_empty() {
        return Err(TrainError::Invalid("an empty minibatch".into()));
    }
    let mut bytes = Vec::new();
    let mut copies = Vec::new();
    for s in batch {
        let mut list: Vec<(Option<usize>, &[f32])> = g
            .inputs(&s.corners, s.rvi.as_deref())
            .map_err(TrainError::Invalid)?
            .into_iter()
            .map(|(id, data)| (Some(id), data))
            .collect();
        check_target(g, s.target.len()).map_err(TrainError::Invalid)?;
        list.push((None, &s.target));
        let mut sample = Vec::new();
        for (id, data) in list {
            sample.push((id, bytes.len() as u64, 4 * data.len() as u64));
            bytes.extend_from_slice(bytemuck::cast_slice(data));
        }
        copies.push(sample);
    }
    Ok((bytes, copies))
}

impl Resources {
    /// The master weights into the conv kernel's layouts (and the biases copied out).
    fn record_layout(&self, cmds: &mut Commands) -> Result<(), TrainError> {
        for (k, c) in self.graph.convs.iter().enumerate() {
            let (wo, bo) = self.layout.offsets[k];
            let bw = self.bwd_w[k].as_ref();
            let p = OptimPush {
                u0: [
                    c.cout as u32,
                    c.cin as u32,
                    wo as u32,
                    u32::from(bw.is_some()),
                ],
                f0: [0.0; 4],
            };
            cmds.dispatch(
                &self.kernels[&Kernel::OptimLayout],
                &[&self.params, &self.fwd_w[k], bw.unwrap_or(&self.unused)],
                bytemuck::bytes_of(&p),
                grid(c.cout * c.cin * 9 / 4),
            )?;
            cmds.copy(
                &self.params,
                4 * bo as u64,
                &self.bias[k],
                0,
                4 * c.cout as u64,
            );
        }
        cmds.barrier();
        Ok(())
    }

    fn slot(&self, s: Slot) -> &Buffer {
        match s {
            Slot::Tensor(t) => &self.tensors[t],
            Slot::Grad(t) => &self.grads_t[t],
            other => &self.extra[&other],
        }
    }

    fn ops_push(&self, u0: [usize; 4], f0: [f32; 4]) -> OpsPush {
        OpsPush {
            u0: u0.map(|v| v as u32),
            u1: [0; 4],
            f0,
            mean: self.norm.0,
            std: self.norm.1,
        }
    }

    /// Push constants of the upsampling from `d` to convolution `c`'s size and of its backward.
    fn upsample_push(&self, d: &TensorDesc, c: &Conv) -> OpsPush {
        let steps = [
            upsample_scale(d.height, c.height),
            upsample_scale(d.width, c.width),
            0.0,
            0.0,
        ];
        self.ops_push([d.channels, d.height, d.width, 0], steps)
    }

    fn record_op(&self, cmds: &mut Commands, op: Op, scale: f32) -> Result<(), TrainError> {
        let g = &self.graph;
        let k = |kernel: Kernel| &self.kernels[&kernel];
        match op {
            Op::Upsample { conv, src } => {
                let (d, c) = (&g.tensors[src], &g.convs[conv]);
                let p = self.upsample_push(d, c);
                cmds.dispatch(
                    k(Kernel::TrainOpsUpsample),
                    &[self.slot(Slot::Tensor(src)), self.slot(Slot::Up(conv))],
                    bytemuck::bytes_of(&p),
                    grid(d.channels * c.height * c.width),
                )?;
            }
            Op::Conv { conv, input } => {
                let c = &g.convs[conv];
                let v = training_variant(c);
                let plain = Conv {
                    input: Input::Plain(0),
                    residual: None,
                    ..c.clone()
                };
                let src = TensorDesc {
                    name: String::new(),
                    channels: c.cin,
                    height: c.height,
                    width: c.width,
                };
                let pool = c.pool.map_or(&self.unused, |t| &self.tensors[t]);
                record_conv(
                    cmds,
                    self.conv.get(v, true, c)?,
                    &plain,
                    &src,
                    1,
                    &[
                        self.slot(input),
                        &self.fwd_w[conv],
                        &self.bias[conv],
                        self.slot(relu_slot(conv, c)),
                        pool,
                        &self.unused,
                    ],
                )?;
            }
            Op::ResidualAdd { conv } => {
                let c = &g.convs[conv];
                let res = c.residual.expect("planned for a residual");
                let out = c.output.expect("a residual conv has an output");
                let px = c.height * c.width;
                let p = self.ops_push([c.cout, px, g.tensors[res].channels, 0], [0.0; 4]);
                cmds.dispatch(
                    k(Kernel::TrainOpsResidualAdd),
                    &[
                        self.slot(Slot::Relu(conv)),
                        self.slot(Slot::Tensor(res)),
                        self.slot(Slot::Tensor(out)),
                    ],
                    bytemuck::bytes_of(&p),
                    grid(c.cout * px),
                )?;
            }
            Op::Loss => {
                let n = g.tensors[g.output].len();
                let p = self.ops_push([n, g.height * g.width, 0, 0], [scale, 0.0, 0.0, 0.0]);
                cmds.dispatch(
                    k(Kernel::TrainOpsL1Loss),
                    &[
                        self.slot(Slot::Tensor(g.output)),
                        &self.target,
                        self.slot(Slot::Grad(g.output)),
                        &self.loss_partials,
                    ],
                    bytemuck::bytes_of(&p),
                    grid(n),
                )?;
            }
            Op::ReluBack { conv } => {
                let c = &g.convs[conv];
                let flags = usize::from(c.output.is_some())
                    | (usize::from(c.pool.is_some()) << 1)
                    | (usize::from(c.residual.is_some()) << 2);
                let p = self.ops_push([c.cout, c.height, c.width, flags], [0.0; 4]);
                let grad_of = |t: Option<usize>| t.map_or(&self.unused, |t| &self.grads_t[t]);
                cmds.dispatch(
                    k(Kernel::TrainOpsReluBack),
                    &[
                        grad_of(c.output),
                        grad_of(c.pool),
                        self.slot(relu_slot(conv, c)),
                        self.slot(Slot::Dv),
                        self.slot(Slot::Da),
                    ],
                    bytemuck::bytes_of(&p),
                    grid(c.cout * c.height * c.width),
                )?;
            }
            Op::TileSum { conv } => {
                let c = &g.convs[conv];
                let res = c.residual.expect("planned for a residual");
                let rc = g.tensors[res].channels;
                let px = c.height * c.width;
                let p = self.ops_push([rc, px, c.cout / rc, 0], [0.0; 4]);
                cmds.dispatch(
                    k(Kernel::TrainOpsTileSum),
                    &[self.slot(Slot::Dv), self.slot(Slot::Grad(res))],
                    bytemuck::bytes_of(&p),
                    grid(rc * px),
                )?;
            }
            Op::BiasGrad { conv } => {
                let c = &g.convs[conv];
                let bo = self.layout.offsets[conv].1;
                let p = WgradPush::new(&[c.cout as u32, (c.height * c.width) as u32, bo as u32, 0]);
                cmds.dispatch(
                    k(Kernel::WgradBias),
                    &[self.slot(Slot::Da), &self.grads],
                    bytemuck::bytes_of(&p),
                    [c.cout as u32, 1, 1],
                )?;
            }
            Op::WeightGrad { conv, input } => {
                let c = &g.convs[conv];
                let wo = self.layout.offsets[conv].0;
                let dims = [c.cin as u32, c.cout as u32, c.height as u32, c.width as u32];
                let tiling = wgrad_tiling(c.height, c.width);
                match tiling {
                    WgradTiling::ByChannel => {
                        let p = WgradPush::new(&[dims[0], dims[1], dims[2], dims[3], wo as u32]);
                        cmds.dispatch(
                            k(Kernel::WgradByChannel),
                            &[self.slot(Slot::Da), self.slot(input), &self.grads],
                            bytemuck::bytes_of(&p),
                            grid(c.cout / WGRAD_CHANNEL_BLOCK * c.cin),
                        )?;
                    }
                    WgradTiling::Tiles {
                        band,
                        xtiles,
                        ytiles,
                        rows_per_pass,
                    } => {
                        let p = WgradPush::new(&[
                            dims[0],
                            dims[1],
                            dims[2],
                            dims[3],
                            band as u32,
                            xtiles as u32,
                            rows_per_pass as u32,
                        ]);
                        cmds.dispatch(
                            k(if rows_per_pass > 1 {
                                Kernel::WgradPartialNarrow
                            } else {
                                Kernel::WgradPartial
                            }),
                            &[self.slot(Slot::Da), self.slot(input), &self.partial],
                            bytemuck::bytes_of(&p),
                            [
                                c.cin as u32,
                                (c.cout / WGRAD_CHANNEL_BLOCK) as u32,
                                (xtiles * ytiles) as u32,
                            ],
                        )?
                        .barrier();
                        let n = c.cout * c.cin * 9;
                        let parts = tiling.parts();
                        let p = WgradPush::new(&[n as u32, parts as u32, wo as u32, 0]);
                        cmds.dispatch(
                            k(Kernel::WgradReduce),
                            &[&self.partial, &self.grads],
                            bytemuck::bytes_of(&p),
                            grid(n),
                        )?;
                    }
                }
            }
            Op::InputGrad { conv } => {
                let c = &g.convs[conv];
                let transposed = transposed_conv(c);
                let src = TensorDesc {
                    name: String::new(),
                    channels: c.cout,
                    height: c.height,
                    width: c.width,
                };
                let bw = self.bwd_w[conv].as_ref().ok_or_else(|| {
                    TrainError::Invalid(format!("{}: no transposed weights", c.name))
                })?;
                record_conv(
                    cmds,
                    self.conv.get(LINEAR, false, &transposed)?,
                    &transposed,
                    &src,
                    1,
                    &[
                        self.slot(Slot::Da),
                        bw,
                        &self.zero_bias,
                        self.slot(Slot::Dx),
                        &self.unused,
                        &self.unused,
                    ],
                )?;
            }
            Op::AddGrad { dst } => {
                let n = g.tensors[dst].len();
                let p = self.ops_push([n, 0, 0, 0], [0.0; 4]);
                cmds.dispatch(
                    k(Kernel::TrainOpsAdd),
                    &[self.slot(Slot::Dx), self.slot(Slot::Grad(dst))],
                    bytemuck::bytes_of(&p),
                    grid(n),
                )?;
            }
            Op::UpsampleBack { conv, src } => {
                let (d, c) = (&g.tensors[src], &g.convs[conv]);
                let p = self.upsample_push(d, c);
                cmds.dispatch(
                    k(Kernel::TrainOpsUpsampleBack),
                    &[self.slot(Slot::Dx), self.slot(Slot::Grad(src))],
                    bytemuck::bytes_of(&p),
                    grid(d.len()),
                )?;
            }
        }
        Ok(())
    }
}
