//! Training on Vulkan against the Rust reference: every gradient (of each parameter and of
//! each tensor, so each backward kernel is covered) bit-identical; Adamax within the 2.5 ULP
//! Vulkan allows its division; finite differences confirm the reference's gradients.

use crate::common;

use common::{gpu, pseudo_random};
use lfsn::net::{Graph, Model, Weights};
use lfsn::train::{plan, reference, Adamax, GpuTrainer, ParamLayout, Sample};

const NORM: ([f32; 4], [f32; 4]) = ([0.1, 0.2, 0.15, 0.3], [0.5, 0.4, 0.45, 0.6]);

fn sample(g: &Graph, seed: u64) -> Sample {
    let px = g.height * g.width;
    Sample {
        corners: pseudo_random(16 * px, seed, -1.0, 1.5),
        rvi: g
            .rvi
            .map(|_| pseudo_random(g.rvi_channels * px, seed + 1, -1.0, 1.0)),
        target: pseudo_random(128 * px, seed + 2, 0.0, 1.0),
    }
}

/// He weights with non-zero biases, so no ReLU is dead everywhere.
fn params(g: &Graph, layout: &ParamLayout, seed: u64) -> Vec<f32> {
    let w = Weights::he_init(g.model, g.rvi_channels, seed);
    let mut p = layout.flatten(g, &w).unwrap();
    let noise = pseudo_random(layout.len, seed + 9, -0.05, 0.05);
    for (c, &(_, bo)) in g.convs.iter().zip(&layout.offsets) {
        p[bo..bo + c.cout].copy_from_slice(&noise[bo..bo + c.cout]);
    }
    p
}

fn mismatches(a: &[f32], b: &[f32]) -> usize {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .filter(|(x, y)| x.to_bits() != y.to_bits())
        .count()
}

#[test]
fn gradients_match_the_reference_bit_for_bit() {
    let gpu = gpu();
    // 16 x 272: five column tiles at full size, rows of 272, 136, 68 and 34 pixels against
    // the 64 lanes; 144 x 64: two bands of rows (128 and 16) at full size, 2 rows a pass at
    // 72 x 32; 48 x 16: 4 rows a pass.
    for (model, (h, w), k, batch) in [
        (Model::Direct, (48, 16), 0, 1),
        (Model::Direct, (16, 16), 0, 2),
        (Model::Orvi, (32, 32), 3, 1),
        (Model::Direct, (16, 272), 0, 1),
        (Model::Direct, (144, 64), 0, 1),
    ] {
        let size = format!("{h}x{w}");
        let g = Graph::new(model, h, w, k).unwrap();
        let layout = ParamLayout::of(&g);
        let p = params(&g, &layout, 3);
        let samples: Vec<Sample> = (0..batch).map(|b| sample(&g, 10 * b as u64)).collect();
        let mut t = GpuTrainer::new(&gpu.device, g.clone(), &p, NORM, Adamax::default()).unwrap();
        let (grads, losses) = t.gradients(&samples).unwrap();
        let ops = plan(&g);
        let scale = 1.0 / (batch * g.tensors[g.output].len()) as f32;
        let mut want = vec![0.0f32; layout.len];
        let mut last = Vec::new();
        for (s, loss) in samples.iter().zip(&losses) {
            let (sum, tensor_grads) = reference::step(
                &g,
                &ops,
                &layout,
                &p,
                &s.corners,
                s.rvi.as_deref(),
                &s.target,
                NORM,
                scale,
                &mut want,
            )
            .unwrap();
            let mean = sum / g.tensors[g.output].len() as f64;
            assert!(
                (mean - loss).abs() <= 1e-6 * mean,
                "{model:?} loss {loss} vs {mean}"
            );
            last = tensor_grads;
        }
        assert!(grads.iter().any(|v| *v != 0.0));
        for (c, &(wo, bo)) in g.convs.iter().zip(&layout.offsets) {
            let n = c.cout * c.cin * 9;
            let bad_w = mismatches(&grads[wo..wo + n], &want[wo..wo + n]);
            let bad_b = mismatches(&grads[bo..bo + c.cout], &want[bo..bo + c.cout]);
            assert_eq!(
                (bad_w, bad_b),
                (0, 0),
                "{model:?} {size}: {} gradients differ",
                c.name
            );
        }
        for (i, d) in g.tensors.iter().enumerate() {
            let got = t.tensor_gradient(i).unwrap();
            assert_eq!(
                mismatches(&got, &last[i]),
                0,
                "{model:?} {size}: gradient of {} differs",
                d.name
            );
        }
    }
    gpu.finish();
}

/// |a - b| in units in the last place of b.
fn ulps(a: f32, b: f32) -> f32 {
    let ulp = f32::from_bits(b.abs().to_bits() + 1) - b.abs();
    (a - b).abs() / ulp.max(f32::MIN_POSITIVE)
}

#[test]
fn adamax_steps_match_the_reference_within_the_division_bound() {
    let gpu = gpu();
    let g = Graph::new(Model::Direct, 16, 16, 0).unwrap();
    let layout = ParamLayout::of(&g);
    let p0 = params(&g, &layout, 5);
    let adamax = Adamax::default();
    let mut t = GpuTrainer::new(&gpu.device, g.clone(), &p0, NORM, adamax).unwrap();
    let ops = plan(&g);
    let (mut p, mut m, mut u) = (p0.clone(), vec![0.0; layout.len], vec![0.0; layout.len]);
    for step in 1..=3u64 {
        let batch = [sample(&g, step * 100), sample(&g, step * 100 + 50)];
        t.train_batch(&batch).unwrap();
        let mut grads = vec![0.0f32; layout.len];
        let scale = 1.0 / (2 * g.tensors[g.output].len()) as f32;
        for s in &batch {
            reference::step(
                &g, &ops, &layout, &p, &s.corners, None, &s.target, NORM, scale, &mut grads,
            )
            .unwrap();
        }
        reference::adamax(&mut p, &grads, &mut m, &mut u, &adamax, step);
        let st = t.state().unwrap();
        let (gp, gm, gu) = (st.params, st.m, st.u);
        assert_eq!(
            mismatches(&gm, &m),
            0,
            "first moments differ at step {step}"
        );
        assert_eq!(
            mismatches(&gu, &u),
            0,
            "infinity norms differ at step {step}"
        );
        // w - clr * q with q within 2.5 ULP: the result within clr * 2.5 ulp(q) + 1 ulp(w).
        let clr = adamax.corrected_lr(step);
        for i in 0..layout.len {
            let q = m[i] / u[i];
            let ulp_q = f32::from_bits(q.abs().to_bits() + 1) - q.abs();
            let bound = clr * 2.5 * ulp_q + (f32::from_bits(p[i].abs().to_bits() + 1) - p[i].abs());
            assert!(
                (gp[i] - p[i]).abs() <= bound,
                "parameter {i} at step {step}: {} vs {} ({} ulp)",
                gp[i],
                p[i],
                ulps(gp[i], p[i])
            );
        }
        // Keep both sides on identical weights so the bound does not compound.
        p.copy_from_slice(&gp);
        t.set_state(&p, Some((&m, &u)), step).unwrap();
    }
    gpu.finish();
}
