//! The limit check of a time-parameterised joint curve (`gdil.plan.timing`,
//! issue 23): velocity, acceleration and jerk of a piecewise B-spline joint
//! curve at many sample times, as ratios to the joint limits.
//!
//! A curve is a sequence of rest-to-rest pieces, each a B-spline of degree k
//! with its own knot vector t and coefficients c (n × dof), as scipy's
//! `make_interp_spline` builds them. At a sample time x inside the curve the
//! piece is the last one starting at or before x; outside, the arm is at
//! rest (every derivative 0). A derivative of order ν is evaluated exactly as
//! scipy's `BSpline.__call__(x, ν)` does (scipy 1.17, `__fitpack.cc`: the
//! interval with t_ℓ ≤ x < t_ℓ₊₁ clamped to [k, n − 1], extrapolating beyond
//! the end knots; de Boor's recursion with ν derivative steps; the sum
//! `Σ_a c[ℓ − k + a] B_a` from 0), the same operations in the same order, so
//! the values are bit for bit scipy's. Per sample the result is
//! `max_j |q⁽ᵛ⁾_j| / limit_j` for ν = 1, 2, 3 (NaN if any term is NaN, as
//! numpy's `max`).

use rayon::prelude::*;

use crate::check;
use crate::error::{GdilError, Result};

/// Largest accepted spline degree.
pub const MAX_DEGREE: usize = 15;

/// One rest-to-rest piece: a B-spline of degree `degree`.
#[derive(Debug, Clone, Copy)]
pub struct Piece<'a> {
    /// Knot vector t, non-decreasing, `n + degree + 1` values.
    pub knots: &'a [f64],
    /// Coefficients, n × dof row-major.
    pub coefs: &'a [f64],
    /// Degree k.
    pub degree: usize,
}

/// A joint curve: its pieces, when each starts, and its time span.
#[derive(Debug, Clone)]
pub struct Curve<'a> {
    pub pieces: Vec<Piece<'a>>,
    /// Start time of each piece (ascending).
    pub starts: Vec<f64>,
    /// First and last waypoint times: outside, the arm is at rest.
    pub span: (f64, f64),
    /// Joints.
    pub dof: usize,
}

/// Per-sample peak ratios to the limits: `max_j |q̇_j|/v_j`, `max_j |q̈_j|/a_j`,
/// `max_j |q⃛_j|/j_j`.
#[derive(Debug, Clone, PartialEq)]
pub struct LimitRatios {
    pub velocity: Vec<f64>,
    pub acceleration: Vec<f64>,
    pub jerk: Vec<f64>,
}

/// One step j of de Boor's recursion for the B-splines at x on the interval ℓ
/// (`hh`: scratch): a plain step raises the degree, a derivative step turns
/// the values into a derivative. scipy's `_deBoor_D` is k − m plain steps then
/// m derivative steps, for the m-th derivative; [`derivatives`] shares the
/// plain steps between m = 3, 2, 1 (the same operations on the same values).
fn de_boor_step(
    t: &[f64],
    x: f64,
    ell: usize,
    j: usize,
    derivative: bool,
    h: &mut [f64],
    hh: &mut [f64],
) {
    hh[..j].copy_from_slice(&h[..j]);
    h[0] = 0.0;
    for n in 1..=j {
        let (xb, xa) = (t[ell + n], t[ell + n - j]);
        if xb == xa {
            h[n] = 0.0;
            continue;
        }
        if derivative {
            let w = j as f64 * hh[n - 1] / (xb - xa);
            h[n - 1] -= w;
            h[n] = w;
        } else {
            let w = hh[n - 1] / (xb - xa);
            h[n - 1] += w * (xb - x);
            h[n] = w * (x - xa);
        }
    }
}

/// Scratch of one de Boor evaluation.
type Basis = [f64; MAX_DEGREE + 1];

/// The k + 1 non-zero B-spline values of the 3rd, 2nd and 1st derivatives at
/// x on the interval ℓ, into `out[2]`, `out[1]`, `out[0]` (derivatives of order
/// above k are left at 0: they vanish).
fn derivatives(t: &[f64], x: f64, k: usize, ell: usize, out: &mut [Basis; 3]) {
    let (mut h, mut hh, mut g) = (
        [0.0; MAX_DEGREE + 1],
        [0.0; MAX_DEGREE + 1],
        [0.0; MAX_DEGREE + 1],
    );
    h[0] = 1.0;
    let mut plain = 0; // plain steps done
    for m in (1..=3usize.min(k)).rev() {
        while plain < k - m {
            plain += 1;
            de_boor_step(t, x, ell, plain, false, &mut h, &mut hh);
        }
        g[..=k].copy_from_slice(&h[..=k]);
        for j in k - m + 1..=k {
            de_boor_step(t, x, ell, j, true, &mut g, &mut hh);
        }
        out[m - 1][..=k].copy_from_slice(&g[..=k]);
    }
}

/// The interval ℓ ∈ [k, n − 1] with t_ℓ ≤ x < t_ℓ₊₁ (the last one at or
/// before x; k before the first): scipy's `_find_interval` with extrapolation.
fn interval(t: &[f64], k: usize, x: f64) -> usize {
    let n = t.len() - k - 1;
    // The number of knots in t[k+1..n] that are ≤ x, added to k.
    k + t[k + 1..n].partition_point(|&v| v <= x)
}

/// numpy's `max` over a row: NaN as soon as one value is NaN.
fn nan_max(acc: f64, v: f64) -> f64 {
    if acc.is_nan() || v.is_nan() {
        f64::NAN
    } else if v > acc {
        v
    } else {
        acc
    }
}

impl Curve<'_> {
    fn validate(&self) -> Result<()> {
        if self.pieces.is_empty() || self.starts.len() != self.pieces.len() {
            return Err(GdilError::invalid(
                "pieces",
                format!(
                    "need at least one piece and one start time each, got {} pieces and {} starts",
                    self.pieces.len(),
                    self.starts.len()
                ),
            ));
        }
        if self.dof == 0 {
            return Err(GdilError::invalid("coefs", "the curve has no joint"));
        }
        check::finite("starts", &self.starts)?;
        if !self.starts.windows(2).all(|w| w[0] <= w[1]) {
            return Err(GdilError::invalid("starts", "must be ascending"));
        }
        for (i, p) in self.pieces.iter().enumerate() {
            let k = p.degree;
            if k > MAX_DEGREE {
                return Err(GdilError::invalid(
                    "degree",
                    format!("piece {i}: must be ≤ {MAX_DEGREE}, got {k}"),
                ));
            }
            if !p.coefs.len().is_multiple_of(self.dof) {
                return Err(GdilError::Shape {
                    arg: "coefs",
                    expected: format!("(n, {}) in piece {i}", self.dof),
                    got: format!("{} values", p.coefs.len()),
                });
            }
            let n = p.coefs.len() / self.dof;
            if n < k + 1 || p.knots.len() != n + k + 1 {
                return Err(GdilError::invalid(
                    "knots",
                    format!(
                        "piece {i}: {} coefficients of degree {k} need ≥ {} of them and {} knots, got {} knots",
                        n,
                        k + 1,
                        n + k + 1,
                        p.knots.len()
                    ),
                ));
            }
            check::finite("knots", p.knots)?;
            check::finite("coefs", p.coefs)?;
            if !p.knots.windows(2).all(|w| w[0] <= w[1]) {
                return Err(GdilError::invalid(
                    "knots",
                    format!("piece {i}: must be non-decreasing"),
                ));
            }
        }
        Ok(())
    }
}

fn check_limit(arg: &'static str, lim: &[f64], dof: usize) -> Result<()> {
    if lim.len() != dof {
        return Err(GdilError::Shape {
            arg,
            expected: format!("({dof},)"),
            got: format!("{} values", lim.len()),
        });
    }
    if !lim.iter().all(|&v| v > 0.0) {
        return Err(GdilError::invalid(
            arg,
            "every limit must be > 0 (inf allowed)",
        ));
    }
    Ok(())
}

/// The peak ratios of `curve`'s velocity, acceleration and jerk to
/// `limits = (velocity, acceleration, jerk)` (each dof values, > 0, inf
/// allowed) at every time of `ts` (module docs).
pub fn limit_ratios(curve: &Curve<'_>, ts: &[f64], limits: [&[f64]; 3]) -> Result<LimitRatios> {
    curve.validate()?;
    let dof = curve.dof;
    for (arg, lim) in ["velocity", "acceleration", "jerk"].into_iter().zip(limits) {
        check_limit(arg, lim, dof)?;
    }
    let per_sample = |x: f64| ratios_at(curve, x, limits);
    let r: Vec<[f64; 3]> = if ts.len() >= PAR_SAMPLES {
        ts.par_iter()
            .with_min_len(PAR_SAMPLES / 4)
            .map(|&x| per_sample(x))
            .collect()
    } else {
        ts.iter().map(|&x| per_sample(x)).collect()
    };
    Ok(LimitRatios {
        velocity: r.iter().map(|v| v[0]).collect(),
        acceleration: r.iter().map(|v| v[1]).collect(),
        jerk: r.iter().map(|v| v[2]).collect(),
    })
}

/// Samples above which [`limit_ratios`] runs on rayon (samples are independent).
const PAR_SAMPLES: usize = 4096;

/// The three peak ratios at one sample time x.
fn ratios_at(curve: &Curve<'_>, x: f64, limits: [&[f64]; 3]) -> [f64; 3] {
    let (first, last) = curve.span;
    if !(x >= first && x <= last) {
        return [0.0; 3]; // at rest: every derivative 0 (and 0 / limit = 0)
    }
    // As JointCurve.evaluate: the last piece starting at or before x.
    let p = curve.pieces.len();
    let piece = &curve.pieces[curve.starts.partition_point(|&v| v <= x).clamp(1, p) - 1];
    let k = piece.degree;
    let ell = interval(piece.knots, k, x);
    let mut basis = [[0.0; MAX_DEGREE + 1]; 3];
    derivatives(piece.knots, x, k, ell, &mut basis);
    let mut out = [0.0; 3];
    for (m, lim) in (1..=3usize).zip(limits) {
        if m > k {
            continue; // identically 0 (scipy's recursion gives exact zeros too)
        }
        let w = &basis[m - 1];
        let mut peak = 0.0;
        for (jp, &l) in lim.iter().enumerate() {
            let mut v = 0.0;
            for (a, &wa) in w[..=k].iter().enumerate() {
                v += piece.coefs[(ell + a - k) * curve.dof + jp] * wa;
            }
            let r = v.abs() / l;
            peak = if jp == 0 { r } else { nan_max(peak, r) };
        }
        out[m - 1] = peak;
    }
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;

    /// A clamped quintic on [0, 2] with 8 coefficients per joint (2 joints).
    fn quintic() -> (Vec<f64>, Vec<f64>) {
        let mut t = vec![0.0; 6];
        t.extend([0.7, 1.3]);
        t.extend([2.0; 6]);
        let c: Vec<f64> = (0..16).map(|i| ((i * 7) % 11) as f64 * 0.1 - 0.4).collect();
        (t, c)
    }

    fn curve<'a>(t: &'a [f64], c: &'a [f64]) -> Curve<'a> {
        Curve {
            pieces: vec![Piece {
                knots: t,
                coefs: c,
                degree: 5,
            }],
            starts: vec![0.0],
            span: (0.0, 2.0),
            dof: 2,
        }
    }

    /// Σ c_i B_i,k(x) by the Cox–de Boor definition (B_i,0 = 1 on [t_i, t_i+1)).
    fn value(t: &[f64], c: &[f64], k: usize, x: f64, jp: usize) -> f64 {
        fn b(t: &[f64], i: usize, k: usize, x: f64) -> f64 {
            if k == 0 {
                let last = t[i + 1] == t[t.len() - 1] && x == t[t.len() - 1];
                return if (t[i] <= x && x < t[i + 1]) || (last && t[i] < t[i + 1]) {
                    1.0
                } else {
                    0.0
                };
            }
            let mut v = 0.0;
            if t[i + k] > t[i] {
                v += (x - t[i]) / (t[i + k] - t[i]) * b(t, i, k - 1, x);
            }
            if t[i + k + 1] > t[i + 1] {
                v += (t[i + k + 1] - x) / (t[i + k + 1] - t[i + 1]) * b(t, i + 1, k - 1, x);
            }
            v
        }
        let n = c.len() / 2;
        (0..n).map(|i| c[2 * i + jp] * b(t, i, k, x)).sum()
    }

    #[test]
    fn derivatives_match_finite_differences_of_the_definition() {
        let (t, c) = quintic();
        let cv = curve(&t, &c);
        let ones = [1.0, 1.0];
        let xs = [0.1, 0.5, 0.7, 1.0, 1.55, 1.9];
        let r = limit_ratios(&cv, &xs, [&ones, &ones, &ones]).unwrap();
        let h = 1e-3;
        for (s, &x) in xs.iter().enumerate() {
            let f = |y: f64, jp| value(&t, &c, 5, y, jp);
            let d1 = (0..2)
                .map(|jp| ((f(x + h, jp) - f(x - h, jp)) / (2.0 * h)).abs())
                .fold(0.0, f64::max);
            let d2 = (0..2)
                .map(|jp| ((f(x + h, jp) - 2.0 * f(x, jp) + f(x - h, jp)) / (h * h)).abs())
                .fold(0.0, f64::max);
            assert!((r.velocity[s] - d1).abs() < 1e-4 * (1.0 + d1), "{x}");
            assert!((r.acceleration[s] - d2).abs() < 1e-2 * (1.0 + d2), "{x}");
            assert!(r.jerk[s].is_finite() && r.jerk[s] >= 0.0);
        }
        // Limits divide; outside the span the arm rests.
        let two = [2.0, 2.0];
        let half = limit_ratios(&cv, &xs, [&two, &two, &two]).unwrap();
        assert_eq!(half.velocity[2], r.velocity[2] / 2.0);
        let out = limit_ratios(&cv, &[-0.1, 2.1], [&ones, &ones, &ones]).unwrap();
        assert_eq!(out.velocity, vec![0.0, 0.0]);
        let inf = [f64::INFINITY; 2];
        let free = limit_ratios(&cv, &xs, [&inf, &inf, &inf]).unwrap();
        assert!(free.jerk.iter().all(|&v| v == 0.0));
    }

    #[test]
    fn bad_curves_are_errors() {
        let (t, c) = quintic();
        let ones = [1.0, 1.0];
        let lim = [&ones[..], &ones[..], &ones[..]];
        let mut cv = curve(&t, &c);
        cv.pieces[0].knots = &t[..10];
        assert!(limit_ratios(&cv, &[0.5], lim).is_err());
        let mut cv = curve(&t, &c);
        cv.starts.clear();
        assert!(limit_ratios(&cv, &[0.5], lim).is_err());
        let mut cv = curve(&t, &c);
        cv.pieces[0].degree = 99;
        assert!(limit_ratios(&cv, &[0.5], lim).is_err());
        let cv = curve(&t, &c);
        assert!(limit_ratios(&cv, &[0.5], [&ones[..1], &ones, &ones]).is_err());
        assert!(limit_ratios(&cv, &[0.5], [&[0.0, 1.0], &ones, &ones]).is_err());
        let mut rev = t.clone();
        rev.swap(6, 7);
        rev[6] = 1.5;
        let cv = curve(&rev, &c);
        assert!(limit_ratios(&cv, &[0.5], lim).is_err());
        let mut nan = c.clone();
        nan[3] = f64::NAN;
        let cv = curve(&t, &nan);
        assert!(limit_ratios(&cv, &[0.5], lim).is_err());
        // NaN sample times: at rest (0), as the Python reference.
        let cv = curve(&t, &c);
        assert_eq!(
            limit_ratios(&cv, &[f64::NAN], lim).unwrap().velocity,
            vec![0.0]
        );
    }
}
