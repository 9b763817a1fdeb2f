//! The paper's graphs (LFSN-Direct, LFSN-ORVI, LFSN-ERVI; docs/paper.md) as a list of fused 3x3
//! convolutions over named tensors. Every convolution is conv3x3 (stride 1, zero padding 1) +
//! bias + ReLU; around it the graph fuses what the paper puts next to it:
//! - `Input::Upsampled`: the input is the bilinear x2 upsampling (align_corners) of a tensor of
//!   half the size, sampled while loading (the decoders' third conv);
//! - `pool`: the output is also written 2x2-average-pooled (the encoders' second conv);
//! - `residual`: a tensor is added after the ReLU, its channels tiled to the output's (the skip
//!   adds and the volume branch's final add).

use serde::Serialize;

/// Which network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Model {
    /// The render branch only: the 4 corners in, 32 views out.
    Direct,
    /// Render branch plus a volume branch on ordered ranked volume images.
    Orvi,
    /// Render branch plus a volume branch on entropy-ranked volume images.
    Ervi,
}

impl Model {
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "direct" => Some(Model::Direct),
            "orvi" => Some(Model::Orvi),
            "ervi" => Some(Model::Ervi),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Model::Direct => "direct",
            Model::Orvi => "orvi",
            Model::Ervi => "ervi",
        }
    }

    /// The ranked-volume-image settings this model's volume branch takes: the scene's axis,
    /// `count` images of `size` x `size`, ordered by entropy for ERVI and by axis otherwise.
    pub fn rvi_settings(
        self,
        base: crate::rank::RviSettings,
        count: usize,
        size: usize,
    ) -> crate::rank::RviSettings {
        crate::rank::RviSettings {
            count,
            size,
            order: self.rvi_order().unwrap_or(crate::rank::Order::Axis),
            ..base
        }
    }

    /// The order of the ranked volume images the volume branch takes (None: no branch).
    pub fn rvi_order(self) -> Option<crate::rank::Order> {
        match self {
            Model::Direct => None,
            Model::Orvi => Some(crate::rank::Order::Axis),
            Model::Ervi => Some(crate::rank::Order::Entropy),
        }
    }

    /// Whether the model has a volume branch (and so needs ranked volume images).
    pub fn has_volume_branch(self) -> bool {
        self != Model::Direct
    }
}

/// Channels of the network's first input: the 4 corner RGBA images.
pub const CORNER_CHANNELS: usize = 16;
/// Channels of the output: the 32 synthesised RGBA views.
pub const OUTPUT_CHANNELS: usize = 128;
/// Encoder output channels, levels 1..4.
pub const ENCODER_CHANNELS: [usize; 4] = [32, 64, 128, 256];
/// Decoder output channels, levels 1..4.
pub const DECODER_CHANNELS: [usize; 4] = [128, 128, 128, 256];

/// A tensor of the graph: channels x height x width, f32 or f16 by the precision.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct TensorDesc {
    pub name: String,
    pub channels: usize,
    pub height: usize,
    pub width: usize,
}

impl TensorDesc {
    pub fn len(&self) -> usize {
        self.channels * self.height * self.width
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Tensor ids index `Graph::tensors`.
pub type TensorId = usize;

/// How a convolution reads its input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Input {
    /// The tensor at the convolution's own size.
    Plain(TensorId),
    /// The bilinear x2 upsampling (align_corners) of a tensor of half the size.
    Upsampled(TensorId),
}

impl Input {
    pub fn tensor(self) -> TensorId {
        match self {
            Input::Plain(t) | Input::Upsampled(t) => t,
        }
    }
}

/// One fused convolution.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Conv {
    /// Weight-name prefix, e.g. `render.enc1.conv2` (tensors `.weight` [out, in, 3, 3] and
    /// `.bias` [out]).
    pub name: String,
    pub cin: usize,
    pub cout: usize,
    /// Output size (the convolution runs at it).
    pub height: usize,
    pub width: usize,
    pub input: Input,
    /// The full-size output; None where nothing reads it (the volume branch's E_k).
    pub output: Option<TensorId>,
    /// The 2x2-average-pooled output.
    pub pool: Option<TensorId>,
    /// Added after the ReLU, channel c taking the residual's channel c mod its channels.
    pub residual: Option<TensorId>,
}

impl Conv {
    /// Multiply-adds x 2.
    pub fn flops(&self) -> u64 {
        2 * 9 * (self.cin * self.cout * self.height * self.width) as u64
    }
}

/// A whole network at one size.
#[derive(Debug, Clone, Serialize)]
pub struct Graph {
    pub model: Model,
    pub height: usize,
    pub width: usize,
    /// Channels of the ranked-volume-image input (0 for LFSN-Direct).
    pub rvi_channels: usize,
    pub tensors: Vec<TensorDesc>,
    pub convs: Vec<Conv>,
    /// The corner input (16 channels, normalised).
    pub corners: TensorId,
    /// The ranked-volume-image input, for models with a volume branch.
    pub rvi: Option<TensorId>,
    /// The 128-channel output (before de-normalisation).
    pub output: TensorId,
}

impl Graph {
    /// The graph of `model` for images of height x width (multiples of 16) and `rvi_channels`
    /// ranked volume images (ignored for LFSN-Direct).
    pub fn new(
        model: Model,
        height: usize,
        width: usize,
        rvi_channels: usize,
    ) -> Result<Self, String> {
        if height == 0 || width == 0 || height % 16 != 0 || width % 16 != 0 {
            return Err(format!(
                "image size {width}x{height}: width and height must be positive multiples of 16"
            ));
        }
        if model.has_volume_branch() && !(1..=256).contains(&rvi_channels) {
            return Err(format!(
                "{} needs 1..256 ranked volume images, got {rvi_channels}",
                model.name()
            ));
        }
        let mut g = Graph {
            model,
            height,
            width,
            rvi_channels: if model.has_volume_branch() {
                rvi_channels
            } else {
                0
            },
            tensors: Vec::new(),
            convs: Vec::new(),
            corners: 0,
            rvi: None,
            output: 0,
        };
        g.corners = g.tensor("corners", CORNER_CHANNELS, 0);
        let (skips, out) = g.branch("render", g.corners, CORNER_CHANNELS, None);
        g.output = out;
        if model.has_volume_branch() {
            let rvi = g.tensor("rvi", rvi_channels, 0);
            g.rvi = Some(rvi);
            let (_, total) = g.branch("volume", rvi, rvi_channels, Some((skips, out)));
            g.output = total;
        }
        Ok(g)
    }

    /// A tensor at level `level` (size / 2^level).
    fn tensor(&mut self, name: &str, channels: usize, level: u32) -> TensorId {
        self.tensors.push(TensorDesc {
            name: name.to_string(),
            channels,
            height: self.height >> level,
            width: self.width >> level,
        });
        self.tensors.len() - 1
    }

    #[allow(clippy::too_many_arguments)]
    fn conv(
        &mut self,
        name: String,
        cin: usize,
        cout: usize,
        level: u32,
        input: Input,
        output: Option<TensorId>,
        pool: Option<TensorId>,
        residual: Option<TensorId>,
    ) {
        self.convs.push(Conv {
            name,
            cin,
            cout,
            height: self.height >> level,
            width: self.width >> level,
            input,
            output,
            pool,
            residual,
        });
    }

    /// One branch: 4 encoders, 4 decoders. The render branch (`render` None) adds its own
    /// skips; the volume branch adds the render branch's skips and ends on the render branch's
    /// output. Returns the branch's skip tensors E1..E4 and its output.
    fn branch(
        &mut self,
        prefix: &str,
        input: TensorId,
        in_channels: usize,
        render: Option<([TensorId; 4], TensorId)>,
    ) -> ([TensorId; 4], TensorId) {
        let mut skips = [0; 4];
        let mut x = input;
        let mut cin = in_channels;
        for k in 0..4 {
            let cout = ENCODER_CHANNELS[k];
            let level = k as u32;
            let t = self.tensor(&format!("{prefix}.enc{}.t", k + 1), cout, level);
            self.conv(
                format!("{prefix}.enc{}.conv1", k + 1),
                cin,
                cout,
                level,
                Input::Plain(x),
                Some(t),
                None,
                None,
            );
            // The volume branch's E_k feed nothing but its own pooling.
            let e = render
                .is_none()
                .then(|| self.tensor(&format!("{prefix}.enc{}.e", k + 1), cout, level));
            let p = self.tensor(&format!("{prefix}.enc{}.pooled", k + 1), cout, level + 1);
            self.conv(
                format!("{prefix}.enc{}.conv2", k + 1),
                cout,
                cout,
                level,
                Input::Plain(t),
                e,
                Some(p),
                None,
            );
            skips[k] = e.unwrap_or(p);
            x = p;
            cin = cout;
        }
        let used_skips = render.map_or(skips, |(s, _)| s);
        for k in (0..4).rev() {
            let cout = DECODER_CHANNELS[k];
            let low = k as u32 + 1;
            let a = self.tensor(&format!("{prefix}.dec{}.a", k + 1), cout, low);
            self.conv(
                format!("{prefix}.dec{}.conv1", k + 1),
                cin,
                cout,
                low,
                Input::Plain(x),
                Some(a),
                None,
                None,
            );
            let b = self.tensor(&format!("{prefix}.dec{}.b", k + 1), cout, low);
            self.conv(
                format!("{prefix}.dec{}.conv2", k + 1),
                cout,
                cout,
                low,
                Input::Plain(a),
                Some(b),
                None,
                None,
            );
            let residual = match (k, render) {
                (0, Some((_, render_out))) => render_out,
                _ => used_skips[k],
            };
            let s = self.tensor(&format!("{prefix}.dec{}.out", k + 1), cout, k as u32);
            self.conv(
                format!("{prefix}.dec{}.conv3", k + 1),
                cout,
                cout,
                k as u32,
                Input::Upsampled(b),
                Some(s),
                None,
                Some(residual),
            );
            x = s;
            cin = cout;
        }
        (skips, x)
    }

    /// Checks that an input tensor holds the values its description calls for.
    pub fn check_input(&self, id: TensorId, len: usize) -> Result<(), String> {
        let t = &self.tensors[id];
        if len != t.len() {
            return Err(format!(
                "input {} has {len} values, expected {} ({} x {} x {})",
                t.name,
                t.len(),
                t.channels,
                t.height,
                t.width
            ));
        }
        Ok(())
    }

    /// The network's inputs checked against the graph: (tensor, values) of the corners and, for
    /// a model with a volume branch, the ranked volume images (which it needs; a model without
    /// one ignores them).
    pub fn inputs<'a>(
        &self,
        corners: &'a [f32],
        rvi: Option<&'a [f32]>,
    ) -> Result<Vec<(TensorId, &'a [f32])>, String> {
        self.check_input(self.corners, corners.len())?;
        let mut inputs = vec![(self.corners, corners)];
        if let Some(id) = self.rvi {
            let r = rvi.ok_or_else(|| {
                format!("the {} model needs ranked volume images", self.model.name())
            })?;
            self.check_input(id, r.len())?;
            inputs.push((id, r));
        }
        Ok(inputs)
    }

    /// Multiply-adds x 2 of the whole network.
    pub fn flops(&self) -> u64 {
        self.convs.iter().map(Conv::flops).sum()
    }

    /// (name, shape) of every weight tensor the graph reads.
    pub fn weight_shapes(&self) -> Vec<(String, Vec<usize>)> {
        self.convs
            .iter()
            .flat_map(|c| {
                [
                    (format!("{}.weight", c.name), vec![c.cout, c.cin, 3, 3]),
                    (format!("{}.bias", c.name), vec![c.cout]),
                ]
            })
            .collect()
    }
}
