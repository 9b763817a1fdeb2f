//! The reference network: every fused convolution of the graph in Rust, in the accumulation
//! order the Vulkan kernel (kernels/conv3x3.comp) fixes, so the f32 and f16-storage variants
//! match it bit for bit. Per output value:
//!
//! ```text
//! acc = bias[o]
//! for ci in 0..cin { for ky in 0..3 { for kx in 0..3 { acc = acc + w[o][ci][ky][kx] * x[ci][y+ky-1][x+kx-1] } } }
//! v = acc > 0 ? acc : 0            (ReLU; -0 and NaN become +0)
//! v = v + residual[o mod rc][y][x] (when the graph adds one)
//! pooled = ((v00 + v01) + (v10 + v11)) * 0.25
//! ```
//!
//! Each product and sum is rounded separately (no FMA), zero padding takes part as x = 0, and an
//! upsampled input is the align_corners bilinear sample `top + fy * (bottom - top)` with
//! `top = a + fx * (b - a)`, source position `dst * ((n_in - 1) / (n_out - 1))`. With f16
//! storage every stored tensor (and the input and the weights) passes through the device's
//! f32 -> f16 -> f32 conversions (`F16Model`); arithmetic stays f32.

use super::f16::F16Model;
use super::graph::{Conv, Graph, Input};
use super::weights::Weights;
use super::winograd::{self, Algo};
use super::NetError;

/// How tensors are stored between convolutions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Storage {
    F32,
    F16(F16Model),
}

impl Storage {
    /// How the reference backend stores tensors for `precision` (IEEE f16 conversions, as no
    /// device is there to probe). f16 arithmetic has no reference of its own: an error.
    pub fn for_reference(precision: super::Precision) -> Result<Self, NetError> {
        match precision {
            super::Precision::F32 => Ok(Storage::F32),
            super::Precision::F16 => Ok(Storage::F16(F16Model::IEEE)),
            super::Precision::F16Arith => Err(NetError::Invalid(
                "precision f16-arith runs only on Vulkan".into(),
            )),
        }
    }

    fn round(&self, v: &mut [f32]) {
        if let Storage::F16(m) = self {
            for x in v {
                *x = m.round_trip(*x);
            }
        }
    }
}

/// The upsampling scale of align_corners for `n_in` -> `n_out` samples.
pub fn upsample_scale(n_in: usize, n_out: usize) -> f32 {
    if n_out <= 1 {
        0.0
    } else {
        (n_in - 1) as f32 / (n_out - 1) as f32
    }
}

/// The align_corners source of output position `p` at source step `step`: the lower sample,
/// the upper one (clamped to `n_in - 1`) and the fraction between them.
pub fn upsample_source(p: usize, n_in: usize, step: f32) -> (usize, usize, f32) {
    let s = p as f32 * step;
    let lo = s as usize;
    (lo, (lo + 1).min(n_in - 1), s - lo as f32)
}

/// Bilinear x2 upsampling (align_corners) of a [c, h, w] tensor to [c, 2h, 2w].
pub fn upsample(src: &[f32], c: usize, h: usize, w: usize) -> Vec<f32> {
    let (oh, ow) = (2 * h, 2 * w);
    let (sy, sx) = (upsample_scale(h, oh), upsample_scale(w, ow));
    let mut out = vec![0.0f32; c * oh * ow];
    for ch in 0..c {
        let plane = &src[ch * h * w..(ch + 1) * h * w];
        for y in 0..oh {
            let (y0, y1, fy) = upsample_source(y, h, sy);
            for x in 0..ow {
                let (x0, x1, fx) = upsample_source(x, w, sx);
                let (a, b) = (plane[y0 * w + x0], plane[y0 * w + x1]);
                let (cc, d) = (plane[y1 * w + x0], plane[y1 * w + x1]);
                let top = a + fx * (b - a);
                let bottom = cc + fx * (d - cc);
                out[(ch * oh + y) * ow + x] = top + fy * (bottom - top);
            }
        }
    }
    out
}

/// One fused convolution on an input already at the convolution's size: the f32 outputs
/// (before storage rounding), full size and pooled. `relu` off gives the plain convolution
/// (training's input gradients).
pub fn conv(
    c: &Conv,
    input: &[f32],
    weight: &[f32],
    bias: &[f32],
    residual: Option<(&[f32], usize)>,
    relu: bool,
) -> (Vec<f32>, Option<Vec<f32>>) {
    let (h, w) = (c.height, c.width);
    let (ph, pw) = (h + 2, w + 2);
    // Zero-padded input planes, so padding takes part in the sum as x = 0 like in the kernel.
    let mut padded = vec![0.0f32; c.cin * ph * pw];
    for ci in 0..c.cin {
        for y in 0..h {
            let src = &input[(ci * h + y) * w..(ci * h + y + 1) * w];
            padded[(ci * ph + y + 1) * pw + 1..(ci * ph + y + 1) * pw + 1 + w].copy_from_slice(src);
        }
    }
    let mut out = vec![0.0f32; c.cout * h * w];
    crate::parallel::for_each_chunk(&mut out, h * w, |o, plane| {
        plane.fill(bias[o]);
        for ci in 0..c.cin {
            for ky in 0..3 {
                for kx in 0..3 {
                    let wv = weight[((o * c.cin + ci) * 3 + ky) * 3 + kx];
                    for y in 0..h {
                        let row = &padded[(ci * ph + y + ky) * pw + kx..][..w];
                        let acc = &mut plane[y * w..(y + 1) * w];
                        for (a, x) in acc.iter_mut().zip(row) {
                            *a += wv * *x;
                        }
                    }
                }
            }
        }
        for (i, v) in plane.iter_mut().enumerate() {
            let mut r = if !relu || *v > 0.0 { *v } else { 0.0 };
            if let Some((res, rc)) = residual {
                r += res[(o % rc) * h * w + i];
            }
            *v = r;
        }
    });
    let pooled = c.pool.map(|_| {
        let (qh, qw) = (h / 2, w / 2);
        let mut p = vec![0.0f32; c.cout * qh * qw];
        for o in 0..c.cout {
            for y in 0..qh {
                for x in 0..qw {
                    let at = |dy: usize, dx: usize| out[(o * h + 2 * y + dy) * w + 2 * x + dx];
                    p[(o * qh + y) * qw + x] =
                        ((at(0, 0) + at(0, 1)) + (at(1, 0) + at(1, 1))) * 0.25;
                }
            }
        }
        p
    });
    (out, pooled)
}

/// The network's raw output [128, H, W] for prepared inputs (`corners` [16, H, W] and `rvi`
/// [K, H, W], already normalised), weights rounded through `storage` as the device holds them;
/// every convolution direct.
pub fn forward(
    graph: &Graph,
    weights: &Weights,
    corners: &[f32],
    rvi: Option<&[f32]>,
    storage: Storage,
) -> Result<Vec<f32>, NetError> {
    let direct = vec![Algo::Direct; graph.convs.len()];
    forward_planned(graph, weights, corners, rvi, storage, &direct)
}

/// `forward` with convolution k computed by `algos[k]` (a `GpuNet`'s plan, `GpuNet::algos`).
pub fn forward_planned(
    graph: &Graph,
    weights: &Weights,
    corners: &[f32],
    rvi: Option<&[f32]>,
    storage: Storage,
    algos: &[Algo],
) -> Result<Vec<f32>, NetError> {
    let mut values = forward_tensors(graph, weights, corners, rvi, storage, algos)?;
    values[graph.output]
        .take()
        .ok_or_else(|| NetError::Invalid("the output was not computed".into()))
}

/// Convolution c's input at its own size from the tensors computed so far: the tensor itself, or
/// its bilinear x2 upsampling.
pub(crate) fn conv_input(
    graph: &Graph,
    c: &Conv,
    values: &[Option<Vec<f32>>],
) -> Result<Vec<f32>, NetError> {
    let src = values[c.input.tensor()]
        .as_deref()
        .ok_or_else(|| NetError::Invalid(format!("{}: input not computed", c.name)))?;
    Ok(match c.input {
        Input::Plain(_) => src.to_vec(),
        Input::Upsampled(t) => {
            let d = &graph.tensors[t];
            upsample(src, d.channels, d.height, d.width)
        }
    })
}

/// Every tensor of the graph (by TensorId; None where nothing stores it) after a forward pass.
pub fn forward_tensors(
    graph: &Graph,
    weights: &Weights,
    corners: &[f32],
    rvi: Option<&[f32]>,
    storage: Storage,
    algos: &[Algo],
) -> Result<Vec<Option<Vec<f32>>>, NetError> {
    if algos.len() != graph.convs.len() {
        return Err(NetError::Invalid(format!(
            "a plan of {} convolutions for a graph of {}",
            algos.len(),
            graph.convs.len()
        )));
    }
    let mut values: Vec<Option<Vec<f32>>> = vec![None; graph.tensors.len()];
    for (id, data) in graph.inputs(corners, rvi).map_err(NetError::Invalid)? {
        let mut v = data.to_vec();
        storage.round(&mut v);
        values[id] = Some(v);
    }
    for (c, algo) in graph.convs.iter().zip(algos) {
        let (w, b) = weights.conv(&c.name)?;
        let mut w = w.to_vec();
        storage.round(&mut w);
        let input = conv_input(graph, c, &values)?;
        let residual = c.residual.map(|r| {
            (
                values[r].as_deref().unwrap_or(&[]),
                graph.tensors[r].channels,
            )
        });
        let (mut out, pooled) = match algo.tile() {
            None => conv(c, &input, &w, b, residual, true),
            Some(tile) => {
                let u = winograd::transform_weights(tile, &w, c.cout, c.cin);
                winograd::conv(c, tile, &input, &u, b, residual, true)
            }
        };
        if let (Some(id), Some(mut p)) = (c.pool, pooled) {
            storage.round(&mut p);
            values[id] = Some(p);
        }
        if let Some(id) = c.output {
            storage.round(&mut out);
            values[id] = Some(out);
        }
    }
    Ok(values)
}
