#![no_main]
//! EM fit on arbitrary data/options, then scoring; Ok results must be finite.
use gdil_core::gmm::{FitOptions, Init, fit};
use gdil_core::interrupt::Never;
use gdil_core_fuzz::{Bytes, all_finite};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let mut b = Bytes::new(data);
    let n = b.upto(48);
    let d = b.upto(4);
    let k = b.upto(5);
    let init = match b.upto(3) {
        0 => Init::KMeansPlusPlus,
        1 => Init::KMeans,
        2 => Init::Random,
        _ => Init::RandomFromData,
    };
    let mut opts = FitOptions {
        n_components: k,
        tol: if b.bool() { b.f64() } else { 1e-3 },
        max_iter: b.upto(25),
        reg_covar: if b.bool() { b.f64() } else { 1e-6 },
        n_init: b.upto(2),
        init,
        seed: u64::from(b.u16()),
        ..FitOptions::default()
    };
    if b.upto(7) == 0 {
        opts.means_init = Some(b.vec(k * d));
    }
    if b.upto(7) == 0 {
        opts.weights_init = Some(b.vec(k));
    }
    if b.upto(7) == 0 {
        opts.precisions_init = Some(b.vec(k * d * d));
    }
    let x = b.vec(n * d);
    if let Ok(r) = fit(&x, n, d, &opts, &Never) {
        let g = &r.model;
        assert!(all_finite(&g.weights) && all_finite(&g.means) && all_finite(&g.covariances));
        // max_iter = 0 runs no E-step: lower_bound is -inf by (sklearn's) convention.
        assert!(
            r.lower_bound.is_finite() || (opts.max_iter == 0 && r.lower_bound == f64::NEG_INFINITY),
            "n={n} d={d} {opts:?} lb={}",
            r.lower_bound
        );
        let q = b.upto(8);
        let xq = b.vec(q * d);
        if let Ok(p) = g.predict_proba(&xq, q) {
            assert!(all_finite(&p) && p.len() == q * k);
        }
        if let Ok(s) = g.score_samples(&xq, q) {
            assert!(all_finite(&s) && s.len() == q);
        }
        let _ = g.predict(&xq, q);
    }
});
