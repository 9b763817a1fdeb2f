//! Dead output channels (src/net/activity.rs): a channel of a last convolution whose bias keeps
//! it below zero everywhere is reported, one lifted above zero everywhere is not, and the others
//! are unchanged; both branches' last convolutions are covered.

use crate::common;

use common::pseudo_random;
use lfsn::net::{Graph, Model, OutputActivity, Weights};

fn dead_of(
    g: &Graph,
    w: &Weights,
    inputs: &[(Vec<f32>, Option<Vec<f32>>)],
) -> Vec<(String, Vec<usize>)> {
    let mut a = OutputActivity::new(g);
    for (c, r) in inputs {
        a.add(g, w, c, r.as_deref()).unwrap();
    }
    assert_eq!(a.inputs(), inputs.len());
    a.dead(g)
}

#[test]
fn a_channel_held_below_zero_is_dead_and_one_lifted_is_not() {
    for (model, k) in [(Model::Direct, 0), (Model::Orvi, 4)] {
        let g = Graph::new(model, 16, 16, k).unwrap();
        let w = Weights::he_init(model, k, 3);
        let inputs: Vec<_> = (0..2)
            .map(|s| {
                let c = pseudo_random(16 * 256, 10 + s, -1.0, 3.0);
                let r = (k > 0).then(|| pseudo_random(k * 256, 20 + s, -1.0, 1.0));
                (c, r)
            })
            .collect();
        let before = dead_of(&g, &w, &inputs);
        let names: Vec<&str> = before.iter().map(|(n, _)| n.as_str()).collect();
        let expect: &[&str] = if k > 0 {
            &["render.dec1.conv3", "volume.dec1.conv3"]
        } else {
            &["render.dec1.conv3"]
        };
        assert_eq!(names, expect);
        for (branch, (name, dead)) in before.iter().enumerate() {
            for (o, shift) in [(7usize, -1e4f32), (dead.first().copied().unwrap_or(9), 1e4)] {
                let mut w2 = w.clone();
                w2.tensors.get_mut(&format!("{name}.bias")).unwrap().1[o] += shift;
                let after = dead_of(&g, &w2, &inputs);
                let mut expect = dead.clone();
                expect.retain(|&c| c != o);
                if shift < 0.0 {
                    expect.push(o);
                    expect.sort_unstable();
                }
                assert_eq!(
                    after[branch].1, expect,
                    "{model:?} {name} channel {o} {shift}"
                );
                // The other branch's channels do not depend on this bias.
                if let Some(other) = before.get(1 - branch) {
                    assert_eq!(&after[1 - branch], other);
                }
            }
        }
    }
}
