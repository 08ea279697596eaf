#![no_main]
//! GMR from arbitrary mixture parameters and queries.
use gdil_core::gmm::Gmm;
use gdil_core::gmr::{CovarianceKind, predict};
use gdil_core_fuzz::{Bytes, all_finite};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let mut b = Bytes::new(data);
    let d = b.upto(5);
    let k = b.upto(4);
    let weights = b.vec(k);
    let means = b.vec(k * d);
    // Mostly valid SPD covariances (A Aᵀ + εI), sometimes raw values.
    let covs = if b.bool() {
        b.vec(k * d * d)
    } else {
        let mut c = vec![0.0; k * d * d];
        for kk in 0..k {
            let a = b.vec(d * d);
            for i in 0..d {
                for j in 0..d {
                    let mut s = if i == j { 1e-3 } else { 0.0 };
                    for l in 0..d {
                        s += a[i * d + l] * a[j * d + l];
                    }
                    c[kk * d * d + i * d + j] = s;
                }
            }
        }
        c
    };
    let Ok(g) = Gmm::new(weights, means, covs, d) else {
        return;
    };
    let n_in = b.upto(d);
    let mut in_dims: Vec<usize> = (0..n_in).map(|_| b.upto(d)).collect();
    if b.bool() {
        in_dims.sort_unstable();
        in_dims.dedup();
    }
    let n = b.upto(10);
    let x = b.vec(n * in_dims.len());
    let cov = match b.upto(2) {
        0 => None,
        1 => Some(CovarianceKind::Total),
        _ => Some(CovarianceKind::Paper),
    };
    if let Ok(p) = predict(&g, &x, n, &in_dims, cov) {
        assert!(all_finite(&p.means));
        if let Some(c) = &p.covariances {
            assert!(all_finite(c));
        }
    }
});
