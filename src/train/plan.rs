//! One training step of a graph as a list of ops over named buffers: the forward pass as
//! training needs it (the ReLU outputs kept, upsampled inputs materialised for the weight
//! gradients), the L1 loss, and the backward pass in reverse graph order. Both backends walk
//! the same list, so gradients are accumulated in the same order on both.

use std::collections::BTreeMap;

use crate::net::{Conv, Graph, Input, NetError, TensorId, WeightType, Weights};

/// A buffer of the step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Slot {
    /// A graph tensor's values.
    Tensor(TensorId),
    /// Convolution k's ReLU output, where it differs from its output tensor (a residual is
    /// added after it, or only the pooled output is a tensor).
    Relu(usize),
    /// Convolution k's upsampled input.
    Up(usize),
    /// The gradient of a graph tensor.
    Grad(TensorId),
    /// Scratch: the gradient of the current convolution's output (before the ReLU's backward),
    /// after it (`Da`), and of its input (`Dx`).
    Dv,
    Da,
    Dx,
}

/// One op of the step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Op {
    /// `Up(conv)` = the align_corners x2 upsampling of `Tensor(src)`.
    Upsample { conv: usize, src: TensorId },
    /// Convolution + bias + ReLU into `relu_slot(conv)` (and its pooled tensor).
    Conv { conv: usize, input: Slot },
    /// `Tensor(output)` = `Relu(conv)` + the tiled residual.
    ResidualAdd { conv: usize },
    /// L1 loss of the de-normalised output against the target; writes `Grad(output)`.
    Loss,
    /// `Dv` (when the conv has a residual) and `Da` from the output's gradients.
    ReluBack { conv: usize },
    /// `Grad(residual)` += the tiles of `Dv`.
    TileSum { conv: usize },
    /// The bias gradient from `Da`.
    BiasGrad { conv: usize },
    /// The weight gradient from `Da` and the conv's input.
    WeightGrad { conv: usize, input: Slot },
    /// `Dx` = the transposed convolution of `Da`.
    InputGrad { conv: usize },
    /// `Grad(dst)` += `Dx`.
    AddGrad { dst: TensorId },
    /// `Grad(src)` += the upsampling's backward of `Dx`.
    UpsampleBack { conv: usize, src: TensorId },
}

impl Op {
    /// The op's kind, for timings.
    pub fn kind(&self) -> &'static str {
        match self {
            Op::Upsample { .. } => "upsample",
            Op::Conv { .. } => "conv",
            Op::ResidualAdd { .. } => "residual_add",
            Op::Loss => "l1_loss",
            Op::ReluBack { .. } => "relu_back",
            Op::TileSum { .. } => "tile_sum",
            Op::BiasGrad { .. } => "bias_grad",
            Op::WeightGrad { .. } => "weight_grad",
            Op::InputGrad { .. } => "input_grad",
            Op::AddGrad { .. } => "add_grad",
            Op::UpsampleBack { .. } => "upsample_back",
        }
    }

    /// The convolution the op belongs to (None for the loss).
    pub fn conv(&self) -> Option<usize> {
        match *self {
            Op::Loss | Op::AddGrad { .. } => None,
            Op::Upsample { conv, .. }
            | Op::Conv { conv, .. }
            | Op::ResidualAdd { conv }
            | Op::ReluBack { conv }
            | Op::TileSum { conv }
            | Op::BiasGrad { conv }
            | Op::WeightGrad { conv, .. }
            | Op::InputGrad { conv }
            | Op::UpsampleBack { conv, .. } => Some(conv),
        }
    }
}

/// Where convolution `k` leaves its ReLU output.
pub fn relu_slot(k: usize, c: &Conv) -> Slot {
    match (c.output, c.residual) {
        (Some(t), None) => Slot::Tensor(t),
        _ => Slot::Relu(k),
    }
}

/// The convolution whose output is `c`'s input gradient: `c`'s transposed, flipped kernel
/// (`cout` channels in, `cin` out) at `c`'s size, with nothing fused.
pub fn transposed_conv(c: &Conv) -> Conv {
    Conv {
        name: format!("{}.input_grad", c.name),
        cin: c.cout,
        cout: c.cin,
        input: Input::Plain(0),
        output: Some(0),
        pool: None,
        residual: None,
        ..c.clone()
    }
}

/// Checks a training target against the network's output ([128, H, W]).
pub fn check_target(g: &Graph, len: usize) -> Result<(), String> {
    let want = g.tensors[g.output].len();
    if len != want {
        return Err(format!(
            "a target of {len} values, the network puts out {want}"
        ));
    }
    Ok(())
}

/// Whether a tensor is one of the network's inputs (no gradient flows into it).
pub fn is_input(g: &Graph, t: TensorId) -> bool {
    t == g.corners || Some(t) == g.rvi
}

/// The ops of one training step of `g`.
pub fn plan(g: &Graph) -> Vec<Op> {
    let mut ops = Vec::new();
    let input_slot = |k: usize, c: &Conv| match c.input {
        Input::Plain(t) => Slot::Tensor(t),
        Input::Upsampled(_) => Slot::Up(k),
    };
    for (k, c) in g.convs.iter().enumerate() {
        if let Input::Upsampled(src) = c.input {
            ops.push(Op::Upsample { conv: k, src });
        }
        ops.push(Op::Conv {
            conv: k,
            input: input_slot(k, c),
        });
        if c.residual.is_some() {
            ops.push(Op::ResidualAdd { conv: k });
        }
    }
    ops.push(Op::Loss);
    for (k, c) in g.convs.iter().enumerate().rev() {
        ops.push(Op::ReluBack { conv: k });
        if c.residual.is_some() {
            ops.push(Op::TileSum { conv: k });
        }
        ops.push(Op::BiasGrad { conv: k });
        ops.push(Op::WeightGrad {
            conv: k,
            input: input_slot(k, c),
        });
        if !is_input(g, c.input.tensor()) {
            ops.push(Op::InputGrad { conv: k });
            ops.push(match c.input {
                Input::Plain(t) => Op::AddGrad { dst: t },
                Input::Upsampled(src) => Op::UpsampleBack { conv: k, src },
            });
        }
    }
    ops
}

/// Where each convolution's weight and bias sit in the flat parameter vector (graph order,
/// weight [out, in, 3, 3] then bias). Every offset and the length are multiples of 4, as
/// every convolution's output channels are (the optimiser kernels move vec4s).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParamLayout {
    /// Per convolution: (weight offset, bias offset).
    pub offsets: Vec<(usize, usize)>,
    pub len: usize,
}

impl ParamLayout {
    pub fn of(g: &Graph) -> Self {
        let mut offsets = Vec::with_capacity(g.convs.len());
        let mut at = 0;
        for c in &g.convs {
            let w = at;
            at += c.cout * c.cin * 9;
            offsets.push((w, at));
            at += c.cout;
        }
        ParamLayout { offsets, len: at }
    }

    /// The flat parameters of `weights` for graph `g`.
    pub fn flatten(&self, g: &Graph, weights: &Weights) -> Result<Vec<f32>, NetError> {
        let mut flat = vec![0.0f32; self.len];
        for (c, &(wo, bo)) in g.convs.iter().zip(&self.offsets) {
            let (w, b) = weights.conv(&c.name)?;
            flat[wo..wo + w.len()].copy_from_slice(w);
            flat[bo..bo + b.len()].copy_from_slice(b);
        }
        Ok(flat)
    }

    /// Weights of graph `g` from flat parameters, with the normalisation `norm` (mean, std).
    pub fn weights(&self, g: &Graph, params: &[f32], norm: ([f32; 4], [f32; 4])) -> Weights {
        let mut tensors = BTreeMap::new();
        for (c, &(wo, bo)) in g.convs.iter().zip(&self.offsets) {
            let n = c.cout * c.cin * 9;
            tensors.insert(
                format!("{}.weight", c.name),
                (vec![c.cout, c.cin, 3, 3], params[wo..wo + n].to_vec()),
            );
            tensors.insert(
                format!("{}.bias", c.name),
                (vec![c.cout], params[bo..bo + c.cout].to_vec()),
            );
        }
        Weights {
            model: g.model,
            rvi_count: g.rvi_channels,
            norm_mean: norm.0,
            norm_std: norm.1,
            tensors,
            stored_as: WeightType::F32,
        }
    }
}

/// How kernels/wgrad.comp splits a layer's weight gradient.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WgradTiling {
    /// Few pixels: an invocation per channel pair sums them all.
    ByChannel,
    /// Tiles of 64 columns x `band` rows, a lane per column and row of a pass (`rows_per_pass`
    /// rows of a narrow layer share the 64 lanes).
    Tiles {
        band: usize,
        xtiles: usize,
        ytiles: usize,
        rows_per_pass: usize,
    },
}

/// Layers of at most this many pixels take the by-channel kernel.
pub const WGRAD_BY_CHANNEL_PIXELS: usize = 256;

pub fn wgrad_tiling(height: usize, width: usize) -> WgradTiling {
    if height * width <= WGRAD_BY_CHANNEL_PIXELS {
        return WgradTiling::ByChannel;
    }
    let rows_per_pass = (64 / width).max(1);
    // Tall bands keep the parts (8 per tile) of a 256 x 256 layer with 128 x 128 channels
    // inside one storage binding.
    let band = height.min(128 * rows_per_pass);
    WgradTiling::Tiles {
        band,
        xtiles: width.div_ceil(64),
        ytiles: height.div_ceil(band),
        rows_per_pass,
    }
}

/// Output channels a weight-gradient workgroup (or by-channel invocation) covers; every
/// convolution's output channels come in multiples of it (the graph's are multiples of 32).
pub const WGRAD_CHANNEL_BLOCK: usize = 8;

/// Lanes of a tile whose column sums are added in one fixed tree before they are written.
pub const WGRAD_GROUP_LANES: usize = 8;

impl WgradTiling {
    /// Partial sums the tiled kernel writes per weight (0 by channel): one per group of
    /// WGRAD_GROUP_LANES lanes of each tile.
    pub fn parts(&self) -> usize {
        match self {
            WgradTiling::ByChannel => 0,
            WgradTiling::Tiles { xtiles, ytiles, .. } => {
                xtiles * ytiles * (super::reference::GROUP / WGRAD_GROUP_LANES)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_layers_go_by_channel_and_tiles_cover_the_rest() {
        assert_eq!(wgrad_tiling(16, 16), WgradTiling::ByChannel);
        assert_eq!(WgradTiling::ByChannel.parts(), 0);
        for (h, w) in [
            (16, 17),
            (32, 32),
            (64, 64),
            (144, 64),
            (256, 256),
            (16, 272),
        ] {
            let WgradTiling::Tiles {
                band,
                xtiles,
                ytiles,
                rows_per_pass,
            } = wgrad_tiling(h, w)
            else {
                panic!("{h} x {w} should be tiled");
            };
            assert!(xtiles * 64 >= w && (xtiles - 1) * 64 < w, "{h} x {w}");
            assert!(ytiles * band >= h && (ytiles - 1) * band < h, "{h} x {w}");
            // A pass's rows share the 64 lanes.
            assert!(rows_per_pass * w.min(64) <= 64 && rows_per_pass >= 1);
            assert!(band <= 128 * rows_per_pass);
        }
    }
}
