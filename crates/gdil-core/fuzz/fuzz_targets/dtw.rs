#![no_main]
//! DTW (path and distance) and multi-series alignment.
use gdil_core::dtw::{Metric, align, dtw, dtw_distance};
use gdil_core::interrupt::Never;
use gdil_core_fuzz::Bytes;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let mut b = Bytes::new(data);
    let d = b.upto(4);
    let n = b.upto(40);
    let m = b.upto(40);
    let window = if b.bool() { Some(b.upto(50)) } else { None };
    let metric = if b.bool() {
        Metric::Euclidean
    } else {
        Metric::SqEuclidean
    };
    // Lengths that are sometimes not a multiple of d.
    let extra = usize::from(b.upto(3) == 0);
    let a = b.vec(n * d + extra);
    let c = b.vec(m * d);
    let r = dtw(&a, n, &c, m, d, window, metric);
    let r2 = dtw_distance(&a, n, &c, m, d, window, metric);
    assert_eq!(r.is_ok(), r2.is_ok());
    if let (Ok((dist, path)), Ok(dist2)) = (r, r2) {
        assert!(dist.is_finite() && dist >= 0.0);
        assert!((dist - dist2).abs() <= 1e-9 * dist.max(1.0));
        assert_eq!(path.first(), Some(&(0, 0)));
        assert_eq!(path.last(), Some(&(n - 1, m - 1)));
        for w in path.windows(2) {
            let (di, dj) = (w[1].0 - w[0].0, w[1].1 - w[0].1);
            assert!(di <= 1 && dj <= 1 && di + dj >= 1);
        }
    }
    // Alignment of a few series.
    let k = b.upto(4);
    let series: Vec<Vec<f64>> = (0..k)
        .map(|_| {
            let len = b.upto(12);
            b.vec(len * d)
        })
        .collect();
    let views: Vec<&[f64]> = series.iter().map(Vec::as_slice).collect();
    let reference = if b.bool() { Some(b.upto(4)) } else { None };
    if let Ok((out, t)) = align(&views, d, reference, window, metric, &Never) {
        assert_eq!(out.len(), k * t * d);
        assert!(out.iter().all(|v| v.is_finite()));
    }
});
