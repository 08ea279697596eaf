#![no_main]
//! DMP imitation (GMR or LWR forcing) and rollout from arbitrary inputs.
use gdil_core::dmp::{Dmp, DmpConfig, ForcingModel, Integrator, RolloutOptions, WeightFit};
use gdil_core::interrupt::Never;
use gdil_core_fuzz::{Bytes, all_finite};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let mut b = Bytes::new(data);
    let dim = b.upto(3);
    let t_len = b.upto(40);
    let n_demos = b.upto(3);
    let mut cfg = DmpConfig {
        n_basis: b.upto(12),
        forcing: if b.bool() {
            ForcingModel::Gmr
        } else {
            ForcingModel::Lwr
        },
        n_gmm_components: b.upto(5),
        gmm_max_iter: b.upto(30),
        weight_fit: if b.bool() {
            WeightFit::Lwr
        } else {
            WeightFit::LeastSquares
        },
        normalize_amplitude: b.bool(),
        ..DmpConfig::default()
    };
    if b.upto(5) == 0 {
        cfg.alpha_z = b.f64();
        cfg.beta_z = b.f64();
        cfg.alpha_s = b.f64();
    }
    // Times: mostly a sorted grid, sometimes arbitrary.
    let t: Vec<f64> = if b.bool() {
        let step = b.f64();
        (0..t_len).map(|i| i as f64 * step).collect()
    } else {
        b.vec(t_len)
    };
    let y = b.vec(n_demos * t_len * dim);
    let Ok(dmp) = Dmp::imitate(&t, &y, n_demos, dim, &cfg, &Never) else {
        return;
    };
    let start = b.vec(dim);
    let goal = if b.bool() { start.clone() } else { b.vec(dim) };
    // Keep the number of steps bounded so the target stays fast.
    let tau = if b.bool() { None } else { Some(b.f64()) };
    let dt = match b.upto(3) {
        0 => b.f64(),
        _ => 0.01 + b.moderate().abs(),
    };
    let opts = RolloutOptions {
        tau,
        dt,
        integrator: if b.bool() {
            Integrator::Euler
        } else {
            Integrator::Rk4
        },
        duration: if b.bool() { None } else { Some(b.f64()) },
        settle: if b.bool() { 0.5 } else { b.f64() },
    };
    let span = opts
        .duration
        .unwrap_or((1.0 + opts.settle.abs().min(1e6)) * tau.unwrap_or(dmp.tau));
    if !(span / dt <= 20_000.0) {
        return;
    }
    if let Ok(r) = dmp.rollout(&start, &goal, &opts) {
        assert!(all_finite(&r.t) && all_finite(&r.y) && all_finite(&r.yd) && all_finite(&r.ydd));
        assert_eq!(r.y.len(), r.n * dim);
    }
});
