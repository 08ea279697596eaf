use gdil_core::gmm::{self, FitOptions};
use gdil_core::interrupt::Never;
use std::io::Read;
fn main() {
    let mut b = Vec::new();
    std::fs::File::open("/tmp/det-speed/calls.bin")
        .unwrap()
        .read_to_end(&mut b)
        .unwrap();
    let rd = |o: &mut usize| {
        let v = u64::from_le_bytes(b[*o..*o + 8].try_into().unwrap());
        *o += 8;
        v
    };
    let mut o = 0;
    let nc = rd(&mut o) as usize;
    let mut calls = vec![];
    for _ in 0..nc {
        let n = rd(&mut o) as usize;
        let k = rd(&mut o) as usize;
        let x: Vec<f64> = (0..2 * n)
            .map(|i| f64::from_le_bytes(b[o + 8 * i..o + 8 * i + 8].try_into().unwrap()))
            .collect();
        o += 16 * n;
        calls.push((n, k, x));
    }
    if std::env::args().nth(2).is_some() {
        let (n, k, x) = &calls[6];
        let opts = FitOptions {
            n_components: *k,
            tol: 0.0,
            max_iter: 200,
            reg_covar: 1e-6,
            n_init: 1,
            seed: 0,
            ..FitOptions::default()
        };
        if std::env::args().nth(2).unwrap() == "ftz" {
            #[allow(deprecated)]
            unsafe {
                std::arch::x86_64::_mm_setcsr(std::arch::x86_64::_mm_getcsr() | 0x8040);
            }
        }
        let t = std::time::Instant::now();
        for _ in 0..20 {
            gmm::fit(x, *n, 2, &opts, &Never).unwrap();
        }
        let dt = t.elapsed().as_secs_f64();
        println!(
            "n {} k {} per pc-iter {:.2} ns",
            n,
            k,
            dt / (20.0 * 200.0 * *n as f64 * *k as f64) * 1e9
        );
        return;
    }
    let reps: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(5);
    let mut times = vec![];
    let mut hash = 0u64;
    let mut first = 0u64;
    for rep in 0..reps {
        hash = 0;
        let t = std::time::Instant::now();
        for (n, k, x) in &calls {
            let opts = FitOptions {
                n_components: *k,
                tol: 1e-4,
                max_iter: 200,
                reg_covar: 1e-6,
                n_init: 3,
                seed: 0,
                ..FitOptions::default()
            };
            let r = gmm::fit(x, *n, 2, &opts, &Never).unwrap();
            for v in r
                .model
                .means
                .iter()
                .chain(&r.model.covariances)
                .chain(&r.model.weights)
            {
                hash = hash.rotate_left(5) ^ v.to_bits();
            }
            hash ^= r.n_iter as u64;
        }
        times.push(t.elapsed().as_secs_f64());
        if rep == 0 {
            first = hash;
        } else {
            assert_eq!(first, hash);
        }
    }
    times.sort_by(|a, b| a.partial_cmp(b).unwrap());
    println!(
        "median {:.4} s min {:.4} hash {:016x}",
        times[times.len() / 2],
        times[0],
        hash
    );
}
#[allow(dead_code)]
fn unused() {}
