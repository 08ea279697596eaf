//! Golden outputs of the self-motion stage 2: `self_motion::solve_path` and
//! `self_motion::grid` on a battery of paths, pinned bit for bit (a 64-bit
//! FNV-1a hash of every output value's bits per case). Refactors for speed
//! must change no plan (issue 23): when a hash moves, the outputs moved.
//!
//! The battery: synthetic top-down lines (one and three segments, the default
//! and a small swarm, the three manipulability kinds), the 6-segment
//! pick-and-place path of `benches/bench_self_motion.rs`, and four paths
//! recorded from real gdil plans (`tests/data/self_motion_paths.txt`, seed 300,
//! written by `benches/capture_self_motion.py`).
//!
//! `GDIL_GOLDEN_PRINT=1 cargo test --test self_motion_golden -- --nocapture`
//! prints the hashes instead of checking them (only to re-pin after an
//! intended change of the plans).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use gdil_core::interrupt::Never;
use gdil_core::kinematics::write_pose;
use gdil_core::manipulability::Kind;
use gdil_core::panda;
use gdil_core::pso::PsoConfig;
use gdil_core::self_motion::{self, PathSolution, SelfMotionConfig};
use nalgebra::{Rotation3, Vector3};

#[allow(dead_code)]
#[path = "../../../benches/bench_self_motion.rs"]
mod bench_self_motion;

struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    fn u64(&mut self, v: u64) {
        for b in v.to_le_bytes() {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
    fn floats(&mut self, v: &[f64]) {
        self.u64(v.len() as u64);
        for x in v {
            self.u64(x.to_bits());
        }
    }
    fn bools(&mut self, v: &[bool]) {
        self.u64(v.len() as u64);
        for x in v {
            self.u64(u64::from(*x));
        }
    }
}

fn hash_solution(s: &PathSolution) -> u64 {
    let mut h = Fnv::new();
    h.floats(&s.q);
    h.floats(&s.manipulability);
    h.floats(&s.position_error);
    h.floats(&s.orientation_error);
    h.bools(&s.converged);
    h.floats(&s.nominal);
    h.floats(&s.coefficients);
    h.floats(&s.cost);
    h.floats(&s.nominal_cost);
    h.0
}

struct Path {
    t: Vec<f64>,
    d: Vec<f64>,
    u: Vec<f64>,
    starts: Vec<usize>,
    q0: Vec<f64>,
}

/// A top-down line of `n` waypoints (as the unit tests' `line`), split into
/// segments at `starts` with the phase running 0..1 in each.
fn line(n: usize, starts: &[usize]) -> Path {
    let r = *Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI).matrix();
    let mut t = vec![0.0; 16 * n];
    let mut d = Vec::new();
    for i in 0..n {
        let s = i as f64 / (n - 1).max(1) as f64;
        let p = Vector3::new(0.45 + 0.1 * s, -0.15 + 0.3 * s, 0.3 + 0.05 * s);
        write_pose(&r, &p, &mut t[16 * i..16 * (i + 1)]);
        d.extend_from_slice(&[0.0, 1.0, 0.0]);
    }
    let mut u = vec![0.0; n];
    for (j, &s) in starts.iter().enumerate() {
        let e = starts.get(j + 1).copied().unwrap_or(n);
        for (i, ui) in u.iter_mut().enumerate().take(e).skip(s) {
            *ui = (i - s) as f64 / (e - s - 1).max(1) as f64;
        }
    }
    Path {
        t,
        d,
        u,
        starts: starts.to_vec(),
        q0: vec![0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785],
    }
}

/// `benches/bench_self_motion.rs::pick_place_path` from the home configuration.
fn pick_place() -> Path {
    let (t, d, u, starts) = bench_self_motion::pick_place_path();
    Path {
        t,
        d,
        u,
        starts,
        q0: panda::Q_HOME.to_vec(),
    }
}

/// The paths recorded from real plans.
fn recorded() -> Vec<Path> {
    let text = include_str!("data/self_motion_paths.txt");
    let mut lines = text.lines();
    let floats =
        |s: &str| -> Vec<f64> { s.split_whitespace().map(|v| v.parse().unwrap()).collect() };
    let mut out = Vec::new();
    while let Some(head) = lines.next() {
        let h: Vec<&str> = head.split_whitespace().collect();
        assert_eq!(h[0], "path");
        let n: usize = h[1].parse().unwrap();
        let starts: Vec<usize> = lines
            .next()
            .unwrap()
            .split_whitespace()
            .map(|v| v.parse().unwrap())
            .collect();
        assert_eq!(starts.len(), h[2].parse::<usize>().unwrap());
        let q0 = floats(lines.next().unwrap());
        let (mut t, mut d, mut u) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..n {
            let row = floats(lines.next().unwrap());
            assert_eq!(row.len(), 20);
            t.extend_from_slice(&row[..16]);
            d.extend_from_slice(&row[16..19]);
            u.push(row[19]);
        }
        out.push(Path {
            t,
            d,
            u,
            starts,
            q0,
        });
    }
    out
}

fn small() -> SelfMotionConfig {
    SelfMotionConfig {
        pso: PsoConfig {
            n_particles: 30,
            max_iter: 40,
            ..PsoConfig::default()
        },
        ..SelfMotionConfig::default()
    }
}

fn check(name: &str, got: u64, want: u64, bad: &mut Vec<String>) {
    if std::env::var_os("GDIL_GOLDEN_PRINT").is_some() {
        println!("{name}: 0x{got:016x}");
    } else if got != want {
        bad.push(format!("{name}: got 0x{got:016x}, pinned 0x{want:016x}"));
    }
}

fn solve(p: &Path, cfg: &SelfMotionConfig) -> PathSolution {
    let ch = panda::chain().unwrap();
    self_motion::solve_path(&ch, &p.t, &p.d, &p.q0, &p.u, &p.starts, cfg, &Never).unwrap()
}

#[test]
fn solve_path_outputs_are_pinned() {
    let mut bad = Vec::new();
    let def = SelfMotionConfig::default();
    let kind = |k: Kind| SelfMotionConfig {
        manipulability: k,
        ..small()
    };
    let cases: Vec<(&str, Path, SelfMotionConfig, u64)> = vec![
        ("line5_small", line(5, &[0]), small(), 0x536aa4877fd68d9d),
        (
            "line20_default",
            line(20, &[0]),
            def.clone(),
            0x7010e767a6ecef9c,
        ),
        (
            "line24_3seg_small",
            line(24, &[0, 8, 16]),
            small(),
            0x88542ceb767f78e1,
        ),
        (
            "line20_yoshikawa",
            line(20, &[0]),
            kind(Kind::Yoshikawa),
            0xff250c6bc5e2e61a,
        ),
        (
            "line20_chiacchio",
            line(20, &[0]),
            kind(Kind::Chiacchio),
            0xcd6237b8c09fc3e0,
        ),
        (
            "line20_steps5_step03",
            line(20, &[0]),
            SelfMotionConfig {
                steps: 5,
                step: 0.3,
                basis: 2,
                ..small()
            },
            0x574afde37f8ec2fc,
        ),
        (
            "pick_place_default",
            pick_place(),
            def.clone(),
            0x0ca5edb72890c1a6,
        ),
    ];
    for (name, p, cfg, want) in &cases {
        check(name, hash_solution(&solve(p, cfg)), *want, &mut bad);
    }
    let pinned_real: [u64; 4] = [
        0xc46adfaef1d980e0,
        0x652ede46ad1054b3,
        0x03d74c705d40060a,
        0xb842791ecc900b68,
    ];
    for (i, p) in recorded().iter().enumerate() {
        let name = format!("recorded_{i}_default");
        check(
            &name,
            hash_solution(&solve(p, &def)),
            pinned_real[i],
            &mut bad,
        );
    }
    assert!(bad.is_empty(), "outputs moved:\n{}", bad.join("\n"));
}

#[test]
fn grid_outputs_are_pinned() {
    let mut bad = Vec::new();
    let ch = panda::chain().unwrap();
    let def = SelfMotionConfig::default();
    for (name, p, want) in [
        ("pick_place", pick_place(), 0x611f14376e8d81c1_u64),
        ("line20", line(20, &[0]), 0x59e01d04ec71e342),
    ] {
        let sol = solve(&p, &small());
        let g = self_motion::grid(&ch, &p.t, &p.d, &sol.nominal, &def, &Never).unwrap();
        let mut h = Fnv::new();
        h.u64(g.steps as u64);
        h.floats(&g.q);
        h.floats(&g.d);
        h.bools(&g.valid);
        check(name, h.0, want, &mut bad);
    }
    assert!(bad.is_empty(), "grid moved:\n{}", bad.join("\n"));
}
