//! Ranked volume images on the reference path: sub-volumes, ORVI/ERVI orders, scaling, the exact
//! RankSVM against an independent solver, and hard cases (constant volumes, ties, K = n, K > n,
//! lambda from 1e-8 to 1e3).

use lfsn::rank::{
    approximate_weights, primal_objective, ranked_images, slice_entropy, solve_gram,
    subvolume_ranges, Axis, Order, RviSettings, SliceStack, SolverSettings,
};
use lfsn::volume::{Volume, Window};

fn all_finite(images: &[Vec<f32>]) -> bool {
    images
        .iter()
        .flatten()
        .all(|v| v.is_finite() && (-1.0..=1.0).contains(v))
}

#[test]
fn subvolumes_and_weights() {
    assert_eq!(
        subvolume_ranges(10, 4),
        vec![(0, 3), (3, 6), (6, 8), (8, 10)]
    );
    assert_eq!(
        subvolume_ranges(189, 16)
            .iter()
            .map(|(a, b)| b - a)
            .sum::<usize>(),
        189
    );
    assert!(subvolume_ranges(189, 16)
        .iter()
        .all(|(a, b)| (11..=12).contains(&(b - a))));
    assert_eq!(
        subvolume_ranges(5, 5),
        vec![(0, 1), (1, 2), (2, 3), (3, 4), (4, 5)]
    );
    assert_eq!(approximate_weights(4), vec![-3.0, -1.0, 1.0, 3.0]);
    assert_eq!(approximate_weights(1), vec![0.0]);
}

#[test]
fn orvi_and_ervi_on_the_phantom() {
    let v = Volume::open("phantom:head:48", Window::Range).unwrap();
    for axis in [Axis::X, Axis::Y, Axis::Z] {
        for order in [Order::Axis, Order::Entropy] {
            let s = RviSettings {
                axis,
                order,
                count: 16,
                size: 32,
                exact: None,
            };
            let r = ranked_images(&v, &s).unwrap();
            assert_eq!(r.images.len(), 16);
            assert!(r.images.iter().all(|i| i.len() == 32 * 32));
            assert!(all_finite(&r.images), "{axis:?} {order:?}");
            assert!(
                r.images.iter().any(|i| i.contains(&1.0)),
                "min-max scaling reaches 1"
            );
            let stack = SliceStack::new(&v, axis);
            for o in &r.orders {
                match order {
                    Order::Axis => assert!(o.windows(2).all(|w| w[0] < w[1])),
                    Order::Entropy => assert!(o.windows(2).all(|w| {
                        let (a, b) = (
                            slice_entropy(stack.slice(w[0])),
                            slice_entropy(stack.slice(w[1])),
                        );
                        a < b || (a == b && w[0] < w[1])
                    })),
                }
            }
        }
    }
}

#[test]
fn hard_cases() {
    // A constant volume: entropy 0, every image 0.
    let c = Volume::from_u16([8, 8, 20], [1.0; 3], vec![1234; 8 * 8 * 20], "constant").unwrap();
    let stack = SliceStack::new(&c, Axis::Z);
    assert_eq!(slice_entropy(stack.slice(3)), 0.0);
    for order in [Order::Axis, Order::Entropy] {
        let r = ranked_images(
            &c,
            &RviSettings {
                order,
                count: 4,
                size: 8,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(r.images.iter().flatten().all(|&x| x == 0.0));
        // Ties in entropy keep axis order.
        assert!(r.orders.iter().all(|o| o.windows(2).all(|w| w[0] < w[1])));
    }
    // One slice with a single value among varying ones: entropy 0 orders it first.
    let mut data: Vec<u16> = (0..8 * 8 * 6).map(|i| (i * 977 % 65536) as u16).collect();
    data[2 * 64..3 * 64].iter_mut().for_each(|v| *v = 5000);
    let one = Volume::from_u16([8, 8, 6], [1.0; 3], data, "one-valued slice").unwrap();
    let r = ranked_images(
        &one,
        &RviSettings {
            order: Order::Entropy,
            count: 1,
            size: 8,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(r.orders[0][0], 2);
    assert!(all_finite(&r.images));
    // K = n: sub-volumes of one slice (weight 0: images 0, no NaN); K > n is an error.
    let v = Volume::open("phantom:torso:16", Window::Range).unwrap();
    let n = v.dims[2];
    let r = ranked_images(
        &v,
        &RviSettings {
            count: n,
            size: 8,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(all_finite(&r.images));
    let e = ranked_images(
        &v,
        &RviSettings {
            count: n + 1,
            size: 8,
            ..Default::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains(&format!("{}", n + 1)) && e.contains("slices"),
        "{e}"
    );
    assert!(ranked_images(
        &v,
        &RviSettings {
            count: 0,
            size: 8,
            ..Default::default()
        }
    )
    .is_err());
    // Exact pooling over lambda 1e-8 .. 1e3 stays finite.
    for lambda in [1e-8, 1e-4, 1e-1, 1.0, 1e3] {
        let exact = Some(SolverSettings {
            lambda,
            ..Default::default()
        });
        let r = ranked_images(
            &v,
            &RviSettings {
                count: 4,
                size: 8,
                exact,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(all_finite(&r.images), "lambda {lambda}");
        assert!(
            r.solver
                .iter()
                .all(|s| s.duality_gap.is_finite() && s.primal.is_finite()),
            "lambda {lambda}: {:?}",
            r.solver
        );
    }
}

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn gram(v: &[Vec<f64>]) -> Vec<Vec<f64>> {
    v.iter()
        .map(|a| {
            v.iter()
                .map(|b| a.iter().zip(b).map(|(x, y)| x * y).sum())
                .collect()
        })
        .collect()
}

/// An independent solver: accelerated projected gradient (FISTA) on the same dual, many steps.
fn fista(g: &[Vec<f64>], lambda: f64) -> Vec<f64> {
    let n = g.len();
    let pairs: Vec<(usize, usize)> = (0..n).flat_map(|q| (0..q).map(move |p| (p, q))).collect();
    let m = pairs.len();
    let c = 2.0 / (n as f64 * (n as f64 - 1.0));
    let q: Vec<Vec<f64>> = (0..m)
        .map(|i| {
            (0..m)
                .map(|j| {
                    let ((pi, qi), (pj, qj)) = (pairs[i], pairs[j]);
                    g[qi][qj] - g[qi][pj] - g[pi][qj] + g[pi][pj]
                })
                .collect()
        })
        .collect();
    let l = q
        .iter()
        .map(|r| r.iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0, f64::max)
        / lambda;
    let (mut a, mut y, mut t) = (vec![0.0; m], vec![0.0; m], 1.0f64);
    for _ in 0..400_000 {
        let grad: Vec<f64> = (0..m)
            .map(|i| 1.0 - q[i].iter().zip(&y).map(|(x, v)| x * v).sum::<f64>() / lambda)
            .collect();
        let next: Vec<f64> = (0..m).map(|i| (y[i] + grad[i] / l).clamp(0.0, c)).collect();
        let tn = (1.0 + (1.0 + 4.0 * t * t).sqrt()) / 2.0;
        y = (0..m)
            .map(|i| next[i] + (t - 1.0) / tn * (next[i] - a[i]))
            .collect();
        a = next;
        t = tn;
    }
    let mut beta = vec![0.0; n];
    for (i, &(p, qv)) in pairs.iter().enumerate() {
        beta[qv] += a[i] / lambda;
        beta[p] -= a[i] / lambda;
    }
    beta
}

#[test]
fn exact_solver_matches_an_independent_optimum() {
    let mut rng = Lcg(42);
    for trial in 0..6 {
        let (n, d) = (4 + trial % 3, 3 + trial);
        let slices: Vec<Vec<f64>> = (0..n)
            .map(|_| (0..d).map(|_| rng.next()).collect())
            .collect();
        let g = gram(&slices);
        for lambda in [1e-2, 1e-1, 1.0] {
            let (beta, report) = solve_gram(
                &g,
                &SolverSettings {
                    lambda,
                    ..Default::default()
                },
            );
            assert!(
                report.converged,
                "trial {trial} lambda {lambda}: {report:?}"
            );
            let ours = primal_objective(&g, &beta, lambda);
            let other = primal_objective(&g, &fista(&g, lambda), lambda);
            assert!(
                (ours - other).abs() / other.abs() <= 1e-6,
                "trial {trial} lambda {lambda}: {ours} vs {other}"
            );
            assert!((ours - report.primal).abs() <= 1e-9 * ours.abs().max(1.0));
        }
    }
}

#[test]
fn separable_slices_rank_in_order() {
    let mut rng = Lcg(7);
    let n = 8;
    let slices: Vec<Vec<f32>> = (0..n)
        .map(|t| {
            (0..50)
                .map(|_| t as f32 * 0.1 + 0.01 * rng.next() as f32)
                .collect()
        })
        .collect();
    let refs: Vec<&[f32]> = slices.iter().map(|s| s.as_slice()).collect();
    for lambda in [1e-8, 1e-3, 1.0] {
        let (beta, report) = lfsn::rank::solve_rank_svm(
            &refs,
            &SolverSettings {
                lambda,
                ..Default::default()
            },
        )
        .unwrap();
        let scores: Vec<f64> = (0..n)
            .map(|t| {
                (0..n)
                    .map(|s| {
                        f64::from(beta[s])
                            * slices[s]
                                .iter()
                                .zip(&slices[t])
                                .map(|(a, b)| f64::from(*a) * f64::from(*b))
                                .sum::<f64>()
                    })
                    .sum()
            })
            .collect();
        assert!(
            scores.windows(2).all(|w| w[0] < w[1]),
            "lambda {lambda}: scores {scores:?} ({report:?})"
        );
    }
}

#[test]
fn inv_u16_max_matches_the_kernel_constant() {
    assert_eq!(lfsn::rank::INV_U16_MAX.to_bits(), 0x3780_0080);
}
