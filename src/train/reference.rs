//! The reference training step: every op of the plan (src/train/plan.rs) in Rust, in the
//! arithmetic order the Vulkan kernels fix (kernels/train_ops.comp, wgrad.comp, optim.comp and
//! the transposed convolution through conv3x3.comp), so gradients agree bit for bit; Adamax
//! agrees within the 2.5 ULP Vulkan allows its division.

use std::collections::HashMap;

use super::plan::{
    check_target, relu_slot, transposed_conv, wgrad_tiling, Op, ParamLayout, Slot, WgradTiling,
    WGRAD_GROUP_LANES,
};
use super::{Adamax, TrainError};
use crate::net::{reference_conv, upsample, upsample_scale, upsample_source, Conv, Graph};

/// Elements per workgroup of the element-wise kernels.
pub const GROUP: usize = 64;

/// The weight with which output position p reads source sample q.
fn up_weight(p: usize, q: usize, n_in: usize, step: f32) -> f32 {
    let (lo, hi, f) = upsample_source(p, n_in, step);
    if lo == hi {
        return if q == lo { 1.0 } else { 0.0 };
    }
    if q == lo {
        1.0 - f
    } else if q == hi {
        f
    } else {
        0.0
    }
}

/// The output positions (ascending) that read source sample `q` of `n_in` when upsampling x2,
/// with their non-zero weights: positions 2q - 2 .. 2q + 3 hold every candidate.
fn up_taps(q: usize, n_in: usize, step: f32) -> Vec<(usize, f32)> {
    (2 * q as isize - 2..=2 * q as isize + 3)
        .filter(|&p| p >= 0 && p < 2 * n_in as isize)
        .map(|p| (p as usize, up_weight(p as usize, q, n_in, step)))
        .filter(|&(_, w)| w != 0.0)
        .collect()
}

/// `g_src` [c, h, w] += the backward of the x2 upsampling of the gradient `g` [c, 2h, 2w].
pub fn upsample_back(g: &[f32], c: usize, h: usize, w: usize, g_src: &mut [f32]) {
    let (oh, ow) = (2 * h, 2 * w);
    let (sy, sx) = (upsample_scale(h, oh), upsample_scale(w, ow));
    let rows: Vec<Vec<(usize, f32)>> = (0..h).map(|q| up_taps(q, h, sy)).collect();
    let cols: Vec<Vec<(usize, f32)>> = (0..w).map(|q| up_taps(q, w, sx)).collect();
    for ch in 0..c {
        for (qy, row_taps) in rows.iter().enumerate() {
            for (qx, col_taps) in cols.iter().enumerate() {
                let mut acc = 0.0f32;
                for &(py, wy) in row_taps {
                    for &(px, wx) in col_taps {
                        acc += (g[(ch * oh + py) * ow + px] * wy) * wx;
                    }
                }
                g_src[(ch * h + qy) * w + qx] += acc;
            }
        }
    }
}

/// `r` + the residual tiled over the channels (`rc` channels of `px` pixels).
pub fn residual_add(r: &[f32], res: &[f32], rc: usize, px: usize) -> Vec<f32> {
    r.iter()
        .enumerate()
        .map(|(i, v)| v + res[((i / px) % rc) * px + i % px])
        .collect()
}

/// The gradient before (`dv`) and after (`da`) the ReLU of a convolution's [c, h, w] output,
/// from its output's gradient and its pooled output's gradient.
pub fn relu_back(
    g_out: Option<&[f32]>,
    g_pool: Option<&[f32]>,
    r: &[f32],
    c: usize,
    h: usize,
    w: usize,
) -> (Vec<f32>, Vec<f32>) {
    let n = c * h * w;
    let mut dv = vec![0.0f32; n];
    for (i, d) in dv.iter_mut().enumerate() {
        let pooled = g_pool.map(|gp| {
            let (ch, y, x) = (i / (h * w), (i / w) % h, i % w);
            gp[(ch * (h / 2) + y / 2) * (w / 2) + x / 2] * 0.25
        });
        *d = match (g_out, pooled) {
            (Some(go), Some(p)) => go[i] + p,
            (Some(go), None) => go[i],
            (None, Some(p)) => p,
            (None, None) => 0.0,
        };
    }
    let da = dv
        .iter()
        .zip(r)
        .map(|(d, x)| if *x > 0.0 { *d } else { 0.0 })
        .collect();
    (dv, da)
}

/// `g_res` [rc, px] += the sum of `dv`'s `tiles` channel tiles, in tile order.
pub fn tile_sum(dv: &[f32], rc: usize, px: usize, tiles: usize, g_res: &mut [f32]) {
    for (i, g) in g_res.iter_mut().enumerate().take(rc * px) {
        let mut s = dv[i];
        for t in 1..tiles {
            s += dv[t * rc * px + i];
        }
        *g += s;
    }
}

/// Sums 64 lane values in lane order, as the kernels' final reductions do.
fn lanes_sum(lanes: &[f32]) -> f32 {
    lanes[1..].iter().fold(lanes[0], |s, v| s + v)
}

/// Entry k of 8 lanes summed as kernels/wgrad.comp's subgroup butterfly does:
/// ((l0 + l1) + (l2 + l3)) + ((l4 + l5) + (l6 + l7)).
fn group_tree_sum(lanes: &[[f32; 9]], k: usize) -> f32 {
    let pair = |i: usize| lanes[i][k] + lanes[i + 1][k];
    (pair(0) + pair(2)) + (pair(4) + pair(6))
}

/// `grad[o]` += the sum of `da`'s channel o (`px` pixels): lane l sums pixels l, l + 64, ...
pub fn bias_grad(da: &[f32], cout: usize, px: usize, grad: &mut [f32]) {
    for (o, g) in grad.iter_mut().enumerate().take(cout) {
        let plane = &da[o * px..(o + 1) * px];
        let lanes: Vec<f32> = (0..GROUP)
            .map(|l| {
                plane
                    .iter()
                    .skip(l)
                    .step_by(GROUP)
                    .fold(0.0f32, |s, v| s + v)
            })
            .collect();
        *g += lanes_sum(&lanes);
    }
}

/// `grad` [cout, cin, 3, 3] += the weight gradient of a 3x3 convolution with output gradient
/// `da` [cout, h, w] and input `x` [cin, h, w], split and summed as kernels/wgrad.comp does.
pub fn weight_grad(
    da: &[f32],
    x: &[f32],
    cin: usize,
    cout: usize,
    h: usize,
    w: usize,
    grad: &mut [f32],
) {
    let tiling = wgrad_tiling(h, w);
    let at = |ci: usize, y: usize, xx: usize, k: usize| -> f32 {
        let (yy, xs) = ((y + k / 3) as isize - 1, (xx + k % 3) as isize - 1);
        if yy < 0 || yy >= h as isize || xs < 0 || xs >= w as isize {
            0.0
        } else {
            x[(ci * h + yy as usize) * w + xs as usize]
        }
    };
    crate::parallel::for_each_chunk(&mut grad[..cout * cin * 9], cin * 9, |o, out| {
        let plane = &da[o * h * w..(o + 1) * h * w];
        for ci in 0..cin {
            let sums: [f32; 9] = match tiling {
                WgradTiling::ByChannel => {
                    let mut acc = [0.0f32; 9];
                    for (p, d) in plane.iter().enumerate() {
                        for (k, a) in acc.iter_mut().enumerate() {
                            *a += d * at(ci, p / w, p % w, k);
                        }
                    }
                    acc
                }
                WgradTiling::Tiles {
                    band,
                    xtiles,
                    ytiles,
                    rows_per_pass,
                } => {
                    let row_lanes = w.min(GROUP);
                    let partials: Vec<[f32; 9]> = (0..xtiles * ytiles)
                        .map(|tile| {
                            let y0 = (tile / xtiles) * band;
                            let y1 = (y0 + band).min(h);
                            let lanes: Vec<[f32; 9]> = (0..GROUP)
                                .map(|lane| {
                                    let xx = (tile % xtiles) * GROUP + lane % row_lanes;
                                    let r = lane / row_lanes;
                                    let mut acc = [0.0f32; 9];
                                    if xx < w && r < rows_per_pass {
                                        for y in (y0 + r..y1).step_by(rows_per_pass) {
                                            let d = plane[y * w + xx];
                                            for (k, a) in acc.iter_mut().enumerate() {
                                                *a += d * at(ci, y, xx, k);
                                            }
                                        }
                                    }
                                    acc
                                })
                                .collect();
                            lanes
                                .chunks(WGRAD_GROUP_LANES)
                                .map(|g| std::array::from_fn(|k| group_tree_sum(g, k)))
                                .collect::<Vec<[f32; 9]>>()
                        })
                        .collect::<Vec<_>>()
                        .concat();
                    std::array::from_fn(|k| {
                        partials[1..].iter().fold(partials[0][k], |s, p| s + p[k])
                    })
                }
            };
            for (g, s) in out[ci * 9..ci * 9 + 9].iter_mut().zip(sums) {
                *g += s;
            }
        }
    });
}

/// The transposed, flipped kernel of a [cout, cin, 3, 3] weight: [cin, cout, 3, 3] with
/// w'[ci][o][8 - tap] = w[o][ci][tap], whose convolution is the input gradient.
pub fn transpose_flip(w: &[f32], cout: usize, cin: usize) -> Vec<f32> {
    let mut t = vec![0.0f32; w.len()];
    for o in 0..cout {
        for ci in 0..cin {
            for k in 0..9 {
                t[(ci * cout + o) * 9 + 8 - k] = w[(o * cin + ci) * 9 + k];
            }
        }
    }
    t
}

/// The input gradient [cin, h, w] of convolution `c` from `da` [cout, h, w].
pub fn input_grad(c: &Conv, weight: &[f32], da: &[f32]) -> Vec<f32> {
    let wt = transpose_flip(weight, c.cout, c.cin);
    reference_conv(&transposed_conv(c), da, &wt, &vec![0.0; c.cin], None, false).0
}

/// The L1 loss of the raw output [128, px] de-normalised (y * std + mean per RGBA channel)
/// against `target`: its gradient (sign * scale * std) and the per-workgroup sums of
/// |difference| (64 values each, in order).
pub fn l1_loss(
    out: &[f32],
    target: &[f32],
    px: usize,
    norm: ([f32; 4], [f32; 4]),
    scale: f32,
) -> (Vec<f32>, Vec<f32>) {
    let (mean, std) = norm;
    let mut grad = vec![0.0f32; out.len()];
    let mut abs = vec![0.0f32; out.len()];
    for (i, (g, a)) in grad.iter_mut().zip(abs.iter_mut()).enumerate() {
        let c = (i / px) % 4;
        let d = (out[i] * std[c] + mean[c]) - target[i];
        let step = scale * std[c];
        *g = if d > 0.0 {
            step
        } else if d < 0.0 {
            -step
        } else {
            0.0
        };
        *a = d.abs();
    }
    let partials = abs
        .chunks(GROUP)
        .map(|c| {
            let mut lanes = [0.0f32; GROUP];
            lanes[..c.len()].copy_from_slice(c);
            lanes_sum(&lanes)
        })
        .collect();
    (grad, partials)
}

/// One Adamax update of every parameter (step `t`, from 1).
pub fn adamax(params: &mut [f32], grads: &[f32], m: &mut [f32], u: &mut [f32], a: &Adamax, t: u64) {
    let clr = a.corrected_lr(t);
    let one_minus_b1 = 1.0 - a.beta1;
    for i in 0..params.len() {
        m[i] = a.beta1 * m[i] + one_minus_b1 * grads[i];
        u[i] = (a.beta2 * u[i]).max(grads[i].abs() + a.eps);
        params[i] -= clr * (m[i] / u[i]);
    }
}

/// One sample's training step on the reference backend: `grads` += the gradient of the L1
/// loss (scaled by `scale`) for prepared inputs and the target [128, H, W]; returns the sum of
/// |difference| over the output and every tensor's gradient.
#[allow(clippy::too_many_arguments)]
pub fn step(
    g: &Graph,
    ops: &[Op],
    layout: &ParamLayout,
    params: &[f32],
    corners: &[f32],
    rvi: Option<&[f32]>,
    target: &[f32],
    norm: ([f32; 4], [f32; 4]),
    scale: f32,
    grads: &mut [f32],
) -> Result<(f64, Vec<Vec<f32>>), TrainError> {
    let mut bufs: HashMap<Slot, Vec<f32>> = HashMap::new();
    for (id, data) in g.inputs(corners, rvi).map_err(TrainError::Invalid)? {
        bufs.insert(Slot::Tensor(id), data.to_vec());
    }
    check_target(g, target.len()).map_err(TrainError::Invalid)?;
    let get = |bufs: &HashMap<Slot, Vec<f32>>, s: Slot| -> Result<Vec<f32>, TrainError> {
        bufs.get(&s)
            .cloned()
            .ok_or_else(|| TrainError::Invalid(format!("step reads {s:?} before it is written")))
    };
    let weight = |k: usize| {
        let c = &g.convs[k];
        let (wo, bo) = layout.offsets[k];
        (
            &params[wo..wo + c.cout * c.cin * 9],
            &params[bo..bo + c.cout],
        )
    };
    // Gradients of every tensor start at zero.
    for (t, d) in g.tensors.iter().enumerate() {
        bufs.insert(Slot::Grad(t), vec![0.0; d.len()]);
    }
    let mut loss = 0.0f64;
    for op in ops {
        match *op {
            Op::Upsample { conv, src } => {
                let d = &g.tensors[src];
                let up = upsample(
                    &get(&bufs, Slot::Tensor(src))?,
                    d.channels,
                    d.height,
                    d.width,
                );
                bufs.insert(Slot::Up(conv), up);
            }
            Op::Conv { conv, input } => {
                let c = &g.convs[conv];
                let (w, b) = weight(conv);
                let x = get(&bufs, input)?;
                let (out, pooled) = reference_conv(c, &x, w, b, None, true);
                if let (Some(p), Some(v)) = (c.pool, pooled) {
                    bufs.insert(Slot::Tensor(p), v);
                }
                bufs.insert(relu_slot(conv, c), out);
            }
            Op::ResidualAdd { conv } => {
                let c = &g.convs[conv];
                let res_t = c.residual.expect("planned for a residual");
                let v = residual_add(
                    &get(&bufs, Slot::Relu(conv))?,
                    &get(&bufs, Slot::Tensor(res_t))?,
                    g.tensors[res_t].channels,
                    c.height * c.width,
                );
                bufs.insert(
                    Slot::Tensor(c.output.expect("a residual conv has an output")),
                    v,
                );
            }
            Op::Loss => {
                let out = get(&bufs, Slot::Tensor(g.output))?;
                let (grad, partials) = l1_loss(&out, target, g.height * g.width, norm, scale);
                loss += partials.iter().map(|&p| f64::from(p)).sum::<f64>();
                bufs.insert(Slot::Grad(g.output), grad);
            }
            Op::ReluBack { conv } => {
                let c = &g.convs[conv];
                let g_out = c.output.map(|t| get(&bufs, Slot::Grad(t))).transpose()?;
                let g_pool = c.pool.map(|t| get(&bufs, Slot::Grad(t))).transpose()?;
                let r = get(&bufs, relu_slot(conv, c))?;
                let (dv, da) = relu_back(
                    g_out.as_deref(),
                    g_pool.as_deref(),
                    &r,
                    c.cout,
                    c.height,
                    c.width,
                );
                bufs.insert(Slot::Dv, dv);
                bufs.insert(Slot::Da, da);
            }
            Op::TileSum { conv } => {
                let c = &g.convs[conv];
                let res_t = c.residual.expect("planned for a residual");
                let rc = g.tensors[res_t].channels;
                let dv = get(&bufs, Slot::Dv)?;
                let gr = bufs
                    .get_mut(&Slot::Grad(res_t))
                    .expect("every tensor has a gradient");
                tile_sum(&dv, rc, c.height * c.width, c.cout / rc, gr);
            }
            Op::BiasGrad { conv } => {
                let c = &g.convs[conv];
                let bo = layout.offsets[conv].1;
                bias_grad(
                    &get(&bufs, Slot::Da)?,
                    c.cout,
                    c.height * c.width,
                    &mut grads[bo..],
                );
            }
            Op::WeightGrad { conv, input } => {
                let c = &g.convs[conv];
                let wo = layout.offsets[conv].0;
                let (da, x) = (get(&bufs, Slot::Da)?, get(&bufs, input)?);
                weight_grad(&da, &x, c.cin, c.cout, c.height, c.width, &mut grads[wo..]);
            }
            Op::InputGrad { conv } => {
                let dx = input_grad(&g.convs[conv], weight(conv).0, &get(&bufs, Slot::Da)?);
                bufs.insert(Slot::Dx, dx);
            }
            Op::AddGrad { dst } => {
                let dx = get(&bufs, Slot::Dx)?;
                let gd = bufs
                    .get_mut(&Slot::Grad(dst))
                    .expect("every tensor has a gradient");
                for (a, b) in gd.iter_mut().zip(&dx) {
                    *a += b;
                }
            }
            Op::UpsampleBack { conv: _, src } => {
                let d = &g.tensors[src];
                let dx = get(&bufs, Slot::Dx)?;
                let gs = bufs
                    .get_mut(&Slot::Grad(src))
                    .expect("every tensor has a gradient");
                upsample_back(&dx, d.channels, d.height, d.width, gs);
            }
        }
    }
    let tensor_grads = (0..g.tensors.len())
        .map(|t| bufs.remove(&Slot::Grad(t)).unwrap_or_default())
        .collect();
    Ok((loss, tensor_grads))
}
