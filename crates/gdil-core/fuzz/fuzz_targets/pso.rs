#![no_main]
//! A-PSO on a shifted sphere (sometimes NaN/inf costs) with arbitrary box,
//! warm start and configuration.
use gdil_core::interrupt::Never;
use gdil_core::pso::{Coefficients, Inertia, PsoConfig, minimize};
use gdil_core_fuzz::{Bytes, all_finite};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let mut b = Bytes::new(data);
    let d = b.upto(6);
    let lower = b.vec(d);
    let upper: Vec<f64> = if b.bool() {
        lower.iter().map(|l| l + 1.0).collect()
    } else {
        b.vec(d)
    };
    let n_warm = b.upto(3) * d + usize::from(b.upto(5) == 0);
    let warm = b.vec(n_warm);
    let mut cfg = PsoConfig {
        n_particles: b.upto(16),
        max_iter: b.upto(20),
        n_stall: b.upto(12),
        seed: u64::from(b.u16()),
        inertia: if b.bool() {
            Inertia::Linear
        } else {
            Inertia::FitnessAdaptive
        },
        parallel_threshold: if b.bool() { 1 } else { usize::MAX },
        ..PsoConfig::default()
    };
    if b.upto(3) == 0 {
        cfg.omega_max = b.f64();
        cfg.omega_min = b.f64();
        cfg.c1 = b.f64();
        cfg.c2 = b.f64();
        cfg.v_max_frac = b.f64();
        cfg.v_init_frac = b.f64();
        cfg.delta = b.f64();
    }
    if b.bool() {
        cfg.coefficients = Coefficients::TimeVarying {
            c1_final: b.f64(),
            c2_final: b.f64(),
        };
    }
    let centre = b.vec(d);
    let mode = b.upto(3);
    let f = move |x: &[f64]| -> f64 {
        let s: f64 = x.iter().zip(&centre).map(|(a, c)| (a - c) * (a - c)).sum();
        match mode {
            0 => s,
            1 if s > 1.0 => f64::NAN,
            2 if s > 1.0 => f64::INFINITY,
            _ => s,
        }
    };
    if let Ok(r) = minimize(f, &lower, &upper, &warm, &cfg, &Never) {
        assert_eq!(r.x.len(), d);
        assert!(all_finite(&r.x));
        for ((x, lo), hi) in r.x.iter().zip(&lower).zip(&upper) {
            assert!(*x >= *lo && *x <= *hi, "{x} outside [{lo}, {hi}]");
        }
    }
});
