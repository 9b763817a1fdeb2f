//! Which output channels of the network's last convolutions are dead: a ReLU whose input is at
//! most 0 at every pixel of every input seen passes no gradient, so training can no longer move
//! that channel (and the view colour it feeds is left to the tiled skip alone). Computed on the
//! reference path: the last convolutions' pre-activations from a full forward pass.

use super::graph::Graph;
use super::reference::{conv, conv_input, forward_tensors, Storage};
use super::weights::Weights;
use super::winograd::Algo;
use super::NetError;

/// Per last convolution (`render.dec1.conv3`, and `volume.dec1.conv3` with a volume branch),
/// whether each output channel was active (pre-activation above 0) anywhere so far.
#[derive(Debug, Clone)]
pub struct OutputActivity {
    convs: Vec<(usize, Vec<bool>)>,
    inputs: usize,
}

impl OutputActivity {
    pub fn new(graph: &Graph) -> Self {
        let convs = graph
            .convs
            .iter()
            .enumerate()
            .filter(|(_, c)| c.name.ends_with(".dec1.conv3"))
            .map(|(i, c)| (i, vec![false; c.cout]))
            .collect();
        OutputActivity { convs, inputs: 0 }
    }

    /// Adds one input (prepared as for `reference_forward`).
    pub fn add(
        &mut self,
        graph: &Graph,
        weights: &Weights,
        corners: &[f32],
        rvi: Option<&[f32]>,
    ) -> Result<(), NetError> {
        let direct = vec![Algo::Direct; graph.convs.len()];
        let values = forward_tensors(graph, weights, corners, rvi, Storage::F32, &direct)?;
        for (k, active) in &mut self.convs {
            let c = &graph.convs[*k];
            let input = conv_input(graph, c, &values)?;
            let (w, b) = weights.conv(&c.name)?;
            let (pre, _) = conv(c, &input, w, b, None, false);
            let px = c.height * c.width;
            for (o, a) in active.iter_mut().enumerate() {
                *a |= pre[o * px..(o + 1) * px].iter().any(|&v| v > 0.0);
            }
        }
        self.inputs += 1;
        Ok(())
    }

    /// Inputs added so far.
    pub fn inputs(&self) -> usize {
        self.inputs
    }

    /// Per last convolution, its name and the channels never active so far.
    pub fn dead(&self, graph: &Graph) -> Vec<(String, Vec<usize>)> {
        self.convs
            .iter()
            .map(|(k, active)| {
                let dead = (0..active.len()).filter(|&o| !active[o]).collect();
                (graph.convs[*k].name.clone(), dead)
            })
            .collect()
    }
}
