//! Approximate rank pooling (Bilen et al. 2016, as the authors' code uses it), scaling and
//! resampling. The pooled sum is accumulated in f32 in pooling order, t = 1..T, one rounded
//! product and one rounded add per slice: the order the Vulkan kernel will follow.

/// a_t = 2t - T - 1 for t = 1..T.
pub fn approximate_weights(t: usize) -> Vec<f32> {
    (1..=t).map(|i| (2 * i) as f32 - t as f32 - 1.0).collect()
}

/// u = sum_t w_t v_t, per pixel, in order.
pub fn pool(slices: &[&[f32]], weights: &[f32]) -> Vec<f32> {
    let n = slices.first().map_or(0, |s| s.len());
    let mut out = vec![0.0f32; n];
    for (s, &w) in slices.iter().zip(weights) {
        for (o, &v) in out.iter_mut().zip(s.iter()) {
            *o += w * v;
        }
    }
    out
}

/// Min-max scaling to [-1, 1]; a constant image maps to 0.
pub fn scale_to_unit_range(img: &[f32]) -> Vec<f32> {
    let (lo, hi) = img
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let span = f64::from(hi) - f64::from(lo);
    if span.is_nan() || span <= 0.0 {
        return vec![0.0; img.len()];
    }
    img.iter()
        .map(|&v| ((f64::from(v) - f64::from(lo)) / span * 2.0 - 1.0) as f32)
        .collect()
}

/// Bilinear resampling (pixel centres aligned, edges clamped) from w x h to ow x oh.
pub fn resample_bilinear(img: &[f32], w: usize, h: usize, ow: usize, oh: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; ow * oh];
    let coord = |o: usize, on: usize, n: usize| {
        let x = ((o as f64 + 0.5) * n as f64 / on as f64 - 0.5).clamp(0.0, (n - 1) as f64);
        let x0 = x.floor() as usize;
        (x0, (x0 + 1).min(n - 1), x - x0 as f64)
    };
    for oy in 0..oh {
        let (y0, y1, fy) = coord(oy, oh, h);
        for ox in 0..ow {
            let (x0, x1, fx) = coord(ox, ow, w);
            let p = |x: usize, y: usize| f64::from(img[y * w + x]);
            let top = p(x0, y0) + fx * (p(x1, y0) - p(x0, y0));
            let bottom = p(x0, y1) + fx * (p(x1, y1) - p(x0, y1));
            out[oy * ow + ox] = (top + fy * (bottom - top)) as f32;
        }
    }
    out
}
