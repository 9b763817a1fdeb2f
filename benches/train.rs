//! Training on this device: GPU ms per training sample (forward, L1 loss, backward,
//! and the optimiser step per minibatch) for LFSN-Direct and LFSN-ORVI at 32, 64 and 128,
//! broken down by op kind with the convolutions' GFLOP/s, next to one forward synthesis.
//! `cargo bench --bench train` (LFSN_BENCH_RUNS minibatches of 4, default 2; LFSN_BENCH_SIZES,
//! default 32,64,128).

use std::collections::BTreeMap;

use lfsn::net::{GpuNet, Graph, Model, Precision, Weights};
use lfsn::train::{Adamax, GpuTrainer, ParamLayout, Sample};

#[allow(dead_code)]
#[path = "common.rs"]
mod common;
use common::median;

/// Each op of one step with its convolution's shape (LFSN_BENCH_OPS set): where the time goes.
fn print_ops(g: &Graph, ops: &[(lfsn::train::Op, f64)]) {
    for (op, ms) in ops {
        let conv = match *op {
            lfsn::train::Op::Conv { conv, .. }
            | lfsn::train::Op::WeightGrad { conv, .. }
            | lfsn::train::Op::InputGrad { conv }
            | lfsn::train::Op::ReluBack { conv }
            | lfsn::train::Op::BiasGrad { conv } => Some(&g.convs[conv]),
            _ => None,
        };
        let shape = conv
            .map(|c| {
                format!(
                    "{} {}->{} at {}x{}",
                    c.name, c.cin, c.cout, c.height, c.width
                )
            })
            .unwrap_or_default();
        eprintln!("      {:14} {ms:8.2} ms  {shape}", op.kind());
    }
}

fn main() {
    let runs = common::runs(2);
    let device = lfsn::cli::open_device().expect("a Vulkan device");
    let sizes: Vec<usize> = std::env::var("LFSN_BENCH_SIZES")
        .ok()
        .map(|s| s.split(',').filter_map(|t| t.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![32, 64, 128]);
    let mut rows = Vec::new();
    for (model, k) in [(Model::Direct, 0), (Model::Orvi, 8)] {
        for &size in &sizes {
            let g = Graph::new(model, size, size, k).unwrap();
            let layout = ParamLayout::of(&g);
            let weights = Weights::he_init(model, k, 0);
            let params = layout.flatten(&g, &weights).unwrap();
            let px = size * size;
            let sample = Sample {
                corners: vec![0.5; 16 * px],
                rvi: (k > 0).then(|| vec![0.25; k * px]),
                target: vec![0.3; 128 * px],
            };
            let batch = vec![sample.clone(); 4];
            let norm = ([0.0; 4], [0.3; 4]);
            let mut t = GpuTrainer::new(&device, g.clone(), &params, norm, Adamax::default())
                .expect("trainer");
            t.train_batch(&batch).expect("warm-up");
            let mut per_kind: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
            let mut sample_ms = Vec::new();
            let mut optimiser = Vec::new();
            for _ in 0..runs {
                t.train_batch(&batch).expect("step");
                let times = t.last_times().expect("timestamps");
                if std::env::var_os("LFSN_BENCH_OPS").is_some() {
                    print_ops(&g, &times.ops);
                }
                let mut kinds: BTreeMap<&str, f64> = BTreeMap::new();
                for (op, ms) in &times.ops {
                    *kinds.entry(op.kind()).or_default() += ms;
                }
                for (kind, ms) in kinds {
                    per_kind.entry(kind).or_default().push(ms);
                }
                sample_ms.push(times.ops.iter().map(|(_, ms)| ms).sum::<f64>());
                optimiser.push(times.optimiser_ms);
            }
            let mut net = GpuNet::new(&device, g.clone(), &weights, Precision::F32).unwrap();
            net.run(&sample.corners, sample.rvi.as_deref()).unwrap();
            let fwd: f64 = net
                .run(&sample.corners, sample.rvi.as_deref())
                .unwrap()
                .1
                .iter()
                .map(|k| k.ms)
                .sum();
            let conv_flops = g.flops() as f64;
            let kinds: BTreeMap<&str, f64> =
                per_kind.into_iter().map(|(k, v)| (k, median(v))).collect();
            let gflops = |kind: &str| conv_flops / (kinds.get(kind).copied().unwrap_or(0.0) * 1e6);
            // Input gradients skip the first convolution of each branch.
            let first: u64 = g
                .convs
                .iter()
                .filter(|c| c.name.ends_with("enc1.conv1"))
                .map(|c| c.flops())
                .sum();
            let input_gflops = (conv_flops - first as f64)
                / (kinds.get("input_grad").copied().unwrap_or(0.0) * 1e6);
            let per_sample = median(sample_ms);
            let opt = median(optimiser);
            eprintln!(
                "{model:?} {size}: {per_sample:.1} ms per sample + {opt:.1} ms optimiser per minibatch; forward synthesis {fwd:.1} ms; conv {:.1}, weight grad {:.1}, input grad {input_gflops:.1} GFLOP/s",
                gflops("conv"),
                gflops("weight_grad"),
            );
            for (kind, ms) in &kinds {
                eprintln!("    {kind:14} {ms:9.2} ms");
            }
            rows.push(serde_json::json!({
                "model": model, "size": size, "ms_per_sample": per_sample,
                "optimiser_ms_per_minibatch": opt, "forward_synthesis_ms": fwd,
                "ms_by_op": kinds, "conv_gflops": gflops("conv"),
                "weight_grad_gflops": gflops("weight_grad"), "input_grad_gflops": input_gflops,
                "ops_per_sample": lfsn::train::plan(&g).len(),
            }));
        }
    }
    println!(
        "{}",
        serde_json::to_string_pretty(
            &serde_json::json!({ "device": device.caps().name, "rows": rows })
        )
        .unwrap()
    );
}
