//! Dynamic time warping and multi-demonstration alignment (spec §4.2, Eqs. 28–30).
//!
//! * [`dtw`]: accumulated cost (Eq. 30) and the backtracked warping path
//!   (Eq. 28) between two series.
//! * [`dtw_distance`]: the cost only, with a rolling row over the shorter
//!   series (O(min(n, m)) memory).
//! * [`align`]: warp several demonstrations onto one reference's time grid,
//!   averaging the samples mapped to one reference step (spec §4.2 steps 1–4).
//!
//! Conventions (shared with tslearn and dtaidistance):
//!
//! * Series are row-major `n × d` slices; indices are 0-based.
//! * [`Metric::Euclidean`] accumulates the point-wise Euclidean distance
//!   `d(i, j) = ‖a_i − b_j‖₂` (the paper's Eq. 29) and returns the accumulated
//!   cost itself. [`Metric::SqEuclidean`] accumulates `‖a_i − b_j‖₂²` and
//!   returns the square root of the total (the convention of
//!   `dtaidistance.dtw_ndim.distance` and `tslearn.metrics.dtw_path`).
//! * `window = Some(r)` is a Sakoe–Chiba band of radius `r`: only cells with
//!   `|i − j| ≤ r` are allowed (tslearn's `sakoe_chiba_radius = r`;
//!   dtaidistance's `window = r + 1`). The end cell `(n − 1, m − 1)` must be
//!   in the band, so `r < |n − m|` is an error. For unequal lengths both peers
//!   widen their band by `|n − m|` on one side; gdil keeps the symmetric band.
//! * Backtracking from `(n − 1, m − 1)` takes the predecessor with the
//!   smallest accumulated cost, preferring the diagonal `(i − 1, j − 1)`, then
//!   `(i − 1, j)`, then `(i, j − 1)` on ties; on the first row/column it moves
//!   along the border. This is exactly tslearn's `_compute_path` (first
//!   `argmin` of `[diag, up, left]`) and dtaidistance's `best_path`.
//! * Kernels: without a window, rows are processed in strips of [`STRIP`]
//!   rows whose recurrences advance together (skewed by one column), over
//!   one rolling row, with the local costs of a strip computed first from a
//!   dimension-major copy of `b` (vectorised loops, no allocation per cell).
//!   With a window, a banded rolling-row kernel specialised for d = 1, 2, 3.
//!   The path kernels store one direction byte per (band) cell.
//! * The per-cell arithmetic (`Σ_k (a_ik − b_jk)²` summed in dimension order,
//!   then `d(i, j) + min(…)`) is the same as the peers', so costs agree to the
//!   last bit in practice and ties are broken identically.

use rayon::prelude::*;

use crate::check;
use crate::error::{GdilError, Result};
use crate::interrupt::{Interrupt, Never};

/// Local distance accumulated by DTW.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Metric {
    /// `‖a_i − b_j‖₂`, accumulated as is (paper Eq. 29).
    #[default]
    Euclidean,
    /// `‖a_i − b_j‖₂²`, accumulated, square root of the total returned.
    SqEuclidean,
}

impl Metric {
    /// Parse `"euclidean"` or `"sqeuclidean"` (also `"squared euclidean"`).
    pub fn parse(s: &str) -> Result<Metric> {
        match s.to_ascii_lowercase().as_str() {
            "euclidean" => Ok(Metric::Euclidean),
            "sqeuclidean" | "squared euclidean" | "squared_euclidean" => Ok(Metric::SqEuclidean),
            other => Err(GdilError::invalid(
                "metric",
                format!("must be 'euclidean' or 'sqeuclidean', got {other:?}"),
            )),
        }
    }

    /// Turn the accumulated total into the reported distance.
    #[inline]
    fn finish(self, total: f64) -> f64 {
        match self {
            Metric::Euclidean => total,
            Metric::SqEuclidean => total.sqrt(),
        }
    }
}

/// Validate two series and the window; returns the effective band radius
/// (`None` = unconstrained).
#[allow(clippy::too_many_arguments)]
fn validate(
    a: &[f64],
    n: usize,
    b: &[f64],
    m: usize,
    d: usize,
    window: Option<usize>,
) -> Result<Option<usize>> {
    if d == 0 {
        return Err(GdilError::invalid(
            "d",
            "series need at least one dimension",
        ));
    }
    check::min_rows("a", n, 1)?;
    check::min_rows("b", m, 1)?;
    check::finite_matrix("a", a, n, d)?;
    check::finite_matrix("b", b, m, d)?;
    match window {
        None => Ok(None),
        Some(w) => {
            let diff = n.abs_diff(m);
            if w < diff {
                return Err(GdilError::invalid(
                    "window",
                    format!(
                        "Sakoe-Chiba radius {w} is smaller than the length difference \
                         |n - m| = {diff}: no warping path can reach the end; use window >= {diff} \
                         or None"
                    ),
                ));
            }
            // A radius covering the whole matrix is no constraint at all.
            if w >= n.max(m) { Ok(None) } else { Ok(Some(w)) }
        }
    }
}

/// Column range `[lo, hi]` of row `i` in an `n × m` matrix with band radius `w`.
#[inline]
fn band(i: usize, m: usize, w: Option<usize>) -> (usize, usize) {
    match w {
        None => (0, m - 1),
        Some(w) => (i.saturating_sub(w), (i + w).min(m - 1)),
    }
}

/// Squared Euclidean distance, summed in dimension order (as the peers do).
#[inline(always)]
fn sq_dyn(x: &[f64], y: &[f64]) -> f64 {
    let mut s = 0.0;
    for (p, q) in x.iter().zip(y) {
        let t = p - q;
        s += t * t;
    }
    s
}

/// Same as [`sq_dyn`] with the dimension known at compile time.
#[inline(always)]
fn sq_fixed<const D: usize>(x: &[f64], y: &[f64]) -> f64 {
    let x: &[f64; D] = match x.try_into() {
        Ok(v) => v,
        Err(_) => return f64::NAN,
    };
    let y: &[f64; D] = match y.try_into() {
        Ok(v) => v,
        Err(_) => return f64::NAN,
    };
    let mut s = 0.0;
    for k in 0..D {
        let t = x[k] - y[k];
        s += t * t;
    }
    s
}

/// Point distance with metric and dimension resolved at compile time.
trait Cost: Copy + Send + Sync {
    fn cost(self, x: &[f64], y: &[f64]) -> f64;
}

#[derive(Clone, Copy)]
struct Fixed<const D: usize, const SQRT: bool>;

impl<const D: usize, const SQRT: bool> Cost for Fixed<D, SQRT> {
    #[inline(always)]
    fn cost(self, x: &[f64], y: &[f64]) -> f64 {
        let s = sq_fixed::<D>(x, y);
        if SQRT { s.sqrt() } else { s }
    }
}

#[derive(Clone, Copy)]
struct Dyn<const SQRT: bool>;

impl<const SQRT: bool> Cost for Dyn<SQRT> {
    #[inline(always)]
    fn cost(self, x: &[f64], y: &[f64]) -> f64 {
        let s = sq_dyn(x, y);
        if SQRT { s.sqrt() } else { s }
    }
}

/// Call `$body` with `$c` bound to the specialised [`Cost`] for `(d, metric)`.
macro_rules! with_cost {
    ($d:expr, $metric:expr, |$c:ident| $body:expr) => {{
        match ($d, $metric) {
            (1, Metric::Euclidean) => {
                let $c = Fixed::<1, true>;
                $body
            }
            (1, Metric::SqEuclidean) => {
                let $c = Fixed::<1, false>;
                $body
            }
            (2, Metric::Euclidean) => {
                let $c = Fixed::<2, true>;
                $body
            }
            (2, Metric::SqEuclidean) => {
                let $c = Fixed::<2, false>;
                $body
            }
            (3, Metric::Euclidean) => {
                let $c = Fixed::<3, true>;
                $body
            }
            (3, Metric::SqEuclidean) => {
                let $c = Fixed::<3, false>;
                $body
            }
            (_, Metric::Euclidean) => {
                let $c = Dyn::<true>;
                $body
            }
            (_, Metric::SqEuclidean) => {
                let $c = Dyn::<false>;
                $body
            }
        }
    }};
}

/// `min` without NaN handling (inputs are finite or +inf): one `minsd`.
#[inline(always)]
fn min2(x: f64, y: f64) -> f64 {
    if y < x { y } else { x }
}

/// Rows processed together by the full-window kernels: their recurrences
/// are independent within a step, which hides the add/min latency.
const STRIP: usize = 8;

/// The local costs of rows `i0..i0 + rows` against all of `b`, row-major
/// `rows × m`, computed from `b` transposed to dimension-major (`bt`, `d × m`)
/// so the loops vectorise. The arithmetic per cell is the peers'
/// `Σ_k (a_ik − b_jk)²` in dimension order, then `sqrt` for Euclidean.
#[allow(clippy::too_many_arguments)]
fn cost_rows(
    a: &[f64],
    i0: usize,
    rows: usize,
    bt: &[f64],
    m: usize,
    d: usize,
    sqrt: bool,
    out: &mut [f64],
) {
    for r in 0..rows {
        let ai = &a[(i0 + r) * d..(i0 + r + 1) * d];
        let o = &mut out[r * m..(r + 1) * m];
        let a0 = ai[0];
        for (v, &b0) in o.iter_mut().zip(&bt[..m]) {
            let t = a0 - b0;
            *v = t * t;
        }
        for (k, &ak) in ai.iter().enumerate().skip(1) {
            for (v, &bk) in o.iter_mut().zip(&bt[k * m..(k + 1) * m]) {
                let t = ak - bk;
                *v += t * t;
            }
        }
        if sqrt {
            for v in o.iter_mut() {
                *v = v.sqrt();
            }
        }
    }
}

/// Dimension-major copy of a row-major `m × d` series.
fn transpose(b: &[f64], m: usize, d: usize) -> Vec<f64> {
    let mut bt = vec![0.0; m * d];
    for (j, row) in b.chunks_exact(d).enumerate() {
        for (k, &v) in row.iter().enumerate() {
            bt[k * m + j] = v;
        }
    }
    bt
}

/// First argmin of `[diag, up, left]` (np.argmin semantics) and its value.
#[inline(always)]
fn argmin3(diag: f64, up: f64, left: f64) -> (f64, u8) {
    let up_lt = up < diag;
    let best = if up_lt { up } else { diag };
    let dir = if up_lt { UP } else { DIAG };
    let left_lt = left < best;
    (
        if left_lt { left } else { best },
        if left_lt { LEFT } else { dir },
    )
}

/// Per-chain registers of a strip: the previous `up` (= this step's
/// diagonal), the own previous output (`left`) and the latest output.
struct Chains<const R: usize> {
    diag: [f64; R],
    left: [f64; R],
    last: [f64; R],
}

/// Advance the DP by `R` rows (`rows` of them valid) in place over `row`
/// (which holds the row above the strip and receives the strip's last row).
/// `cost` is `rows × m`; `first` marks the strip that contains row 0 (its
/// virtual predecessor is `acc[-1][-1] = 0`). With `dirs = Some(..)`, the
/// step direction of every cell is written to `dirs[r * m + c]`.
#[inline(always)]
fn strip_pass<const R: usize, const PATH: bool>(
    row: &mut [f64],
    cost: &[f64],
    rows: usize,
    m: usize,
    first: bool,
    dirs: &mut [u8],
) {
    let inf = f64::INFINITY;
    let mut ch = Chains::<R> {
        diag: [inf; R],
        left: [inf; R],
        last: [inf; R],
    };
    if first {
        ch.diag[0] = 0.0;
    }
    // One cell of chain r at column c (caller guarantees 0 <= c < m).
    macro_rules! cell {
        ($r:expr, $c:expr, $rows:expr) => {{
            let r = $r;
            let c = $c;
            let up = if r == 0 { row[c] } else { ch.last[r - 1] };
            let v;
            if PATH {
                let (best, dir) = argmin3(ch.diag[r], up, ch.left[r]);
                v = cost[r * m + c] + best;
                dirs[r * m + c] = dir;
            } else {
                v = cost[r * m + c] + min2(min2(ch.diag[r], up), ch.left[r]);
            }
            ch.diag[r] = up;
            ch.left[r] = v;
            ch.last[r] = v;
            if r + 1 == $rows {
                row[c] = v;
            }
        }};
    }
    if rows == R && m >= R {
        // Prologue: chains start one column apart.
        for j in 0..R - 1 {
            for r in (0..=j).rev() {
                cell!(r, j - r, R);
            }
        }
        // Main loop: every chain active; chains in reverse order so that
        // chain r reads chain r - 1's previous-step output.
        for j in R - 1..m {
            for r in (0..R).rev() {
                cell!(r, j - r, R);
            }
        }
        // Epilogue.
        for j in m..m + R - 1 {
            for r in (j + 1 - m..R).rev() {
                cell!(r, j - r, R);
            }
        }
    } else {
        for j in 0..m + rows - 1 {
            for r in (0..rows).rev() {
                if j >= r && j - r < m {
                    cell!(r, j - r, rows);
                }
            }
        }
    }
}

/// Full-window DP over `a` (`n` rows) against `b` (`m` columns) in strips;
/// returns the accumulated cost of the end cell. With `PATH`, `dirs`
/// (`n × m`) receives every cell's step direction.
#[allow(clippy::too_many_arguments)]
fn full_kernel<const PATH: bool>(
    a: &[f64],
    n: usize,
    b: &[f64],
    m: usize,
    d: usize,
    sqrt: bool,
    dirs: &mut [u8],
    intr: &dyn Interrupt,
) -> Result<f64> {
    let bt = transpose(b, m, d);
    let mut row = vec![f64::INFINITY; m];
    let mut cost = vec![0.0; STRIP * m];
    let mut i0 = 0;
    while i0 < n {
        if i0 % POLL_ROWS < STRIP && i0 > 0 {
            intr.check()?;
        }
        let rows = STRIP.min(n - i0);
        cost_rows(a, i0, rows, &bt, m, d, sqrt, &mut cost);
        let dr: &mut [u8] = if PATH {
            &mut dirs[i0 * m..(i0 + rows) * m]
        } else {
            &mut []
        };
        strip_pass::<STRIP, PATH>(&mut row, &cost, rows, m, i0 == 0, dr);
        i0 += rows;
    }
    Ok(row[m - 1])
}

/// How often (in rows) the long loops poll the interrupt hook.
const POLL_ROWS: usize = 256;

/// Accumulated cost of the end cell with a rolling row over `b` (`m` columns).
fn distance_kernel<C: Cost>(
    c: C,
    a: &[f64],
    b: &[f64],
    m: usize,
    d: usize,
    w: Option<usize>,
    intr: &dyn Interrupt,
) -> Result<f64> {
    let inf = f64::INFINITY;
    let mut prev = vec![inf; m];
    let mut cur = vec![inf; m];
    // Row 0.
    let a0 = &a[..d];
    let (_, hi0) = band(0, m, w);
    let mut acc = 0.0;
    for (j, bj) in b.chunks_exact(d).take(hi0 + 1).enumerate() {
        acc += c.cost(a0, bj);
        prev[j] = acc;
    }
    for (i, ai) in a.chunks_exact(d).enumerate().skip(1) {
        if i % POLL_ROWS == 0 {
            intr.check()?;
        }
        let (lo, hi) = band(i, m, w);
        // First cell of the band: no left neighbour.
        let mut left = c.cost(ai, &b[lo * d..lo * d + d])
            + if lo == 0 {
                prev[0]
            } else {
                min2(prev[lo - 1], prev[lo])
            };
        cur[lo] = left;
        let bs = &b[(lo + 1) * d..(hi + 1) * d];
        let pd = &prev[lo..hi];
        let pu = &prev[lo + 1..hi + 1];
        let out = &mut cur[lo + 1..hi + 1];
        for (((bj, &diag), &up), o) in bs.chunks_exact(d).zip(pd).zip(pu).zip(out) {
            left = c.cost(ai, bj) + min2(min2(diag, up), left);
            *o = left;
        }
        // The next row reads one cell past this band: it must be infinite.
        if hi + 1 < m {
            cur[hi + 1] = inf;
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    Ok(prev[m - 1])
}

/// DTW cost between `a` (`n × d`) and `b` (`m × d`) without the path, in
/// O(min(n, m)) memory (spec Eqs. 29–30).
///
/// # Errors
/// Shape/finiteness of `a` and `b`, empty series, `d == 0`,
/// `window < |n − m|`.
pub fn dtw_distance(
    a: &[f64],
    n: usize,
    b: &[f64],
    m: usize,
    d: usize,
    window: Option<usize>,
    metric: Metric,
) -> Result<f64> {
    dtw_distance_with(a, n, b, m, d, window, metric, &Never)
}

/// [`dtw_distance`] polling `intr` every few hundred rows.
#[allow(clippy::too_many_arguments)]
pub fn dtw_distance_with(
    a: &[f64],
    n: usize,
    b: &[f64],
    m: usize,
    d: usize,
    window: Option<usize>,
    metric: Metric,
    intr: &dyn Interrupt,
) -> Result<f64> {
    let w = validate(a, n, b, m, d, window)?;
    // Roll over the shorter series (DTW and the band are symmetric, and the
    // per-cell arithmetic is exactly symmetric, so the result is identical).
    let (a, n, b, m) = if m <= n { (a, n, b, m) } else { (b, m, a, n) };
    let total = match w {
        None => full_kernel::<false>(a, n, b, m, d, metric == Metric::Euclidean, &mut [], intr)?,
        Some(_) => with_cost!(d, metric, |c| distance_kernel(c, a, b, m, d, w, intr))?,
    };
    let dist = metric.finish(total);
    check::finite_output("DTW distance", &[dist])?;
    Ok(dist)
}

/// Step directions stored per cell for backtracking.
const DIAG: u8 = 0;
const UP: u8 = 1; // (i - 1, j)
const LEFT: u8 = 2; // (i, j - 1)

/// Forward pass storing one direction byte per band cell; returns the total
/// cost and the path.
#[allow(clippy::too_many_arguments)]
fn path_kernel<C: Cost>(
    c: C,
    a: &[f64],
    n: usize,
    b: &[f64],
    m: usize,
    d: usize,
    w: Option<usize>,
    intr: &dyn Interrupt,
) -> Result<(f64, Vec<(usize, usize)>)> {
    // Row offsets of the banded direction matrix.
    let mut offsets = Vec::with_capacity(n + 1);
    let mut total_cells = 0usize;
    for i in 0..n {
        offsets.push(total_cells);
        let (lo, hi) = band(i, m, w);
        total_cells = total_cells
            .checked_add(hi - lo + 1)
            .ok_or_else(|| GdilError::invalid("a", "series too long for a warping path"))?;
    }
    offsets.push(total_cells);
    let mut dirs = alloc_dirs(total_cells)?;

    let inf = f64::INFINITY;
    let mut prev = vec![inf; m];
    let mut cur = vec![inf; m];
    let a0 = &a[..d];
    let (_, hi0) = band(0, m, w);
    let mut acc = 0.0;
    for (j, bj) in b.chunks_exact(d).take(hi0 + 1).enumerate() {
        acc += c.cost(a0, bj);
        prev[j] = acc;
    }
    // dirs of row 0 stay LEFT (the (0, 0) entry is never read).
    for (i, ai) in a.chunks_exact(d).enumerate().skip(1) {
        if i % POLL_ROWS == 0 {
            intr.check()?;
        }
        let (lo, hi) = band(i, m, w);
        let row = &mut dirs[offsets[i]..offsets[i + 1]];
        // First band cell: diagonal and up only (column 0: up only).
        let (best, dir) = if lo == 0 {
            (prev[0], UP)
        } else {
            let (diag, up) = (prev[lo - 1], prev[lo]);
            if up < diag { (up, UP) } else { (diag, DIAG) }
        };
        let mut left = c.cost(ai, &b[lo * d..lo * d + d]) + best;
        cur[lo] = left;
        row[0] = dir;
        let bs = &b[(lo + 1) * d..(hi + 1) * d];
        let pd = &prev[lo..hi];
        let pu = &prev[lo + 1..hi + 1];
        let out = &mut cur[lo + 1..hi + 1];
        let rd = &mut row[1..];
        for ((((bj, &diag), &up), o), r) in bs.chunks_exact(d).zip(pd).zip(pu).zip(out).zip(rd) {
            // First argmin of [diag, up, left] (np.argmin semantics).
            let up_lt = up < diag;
            let mut best = if up_lt { up } else { diag };
            let mut dir = if up_lt { UP } else { DIAG };
            let left_lt = left < best;
            best = if left_lt { left } else { best };
            dir = if left_lt { LEFT } else { dir };
            left = c.cost(ai, bj) + best;
            *o = left;
            *r = dir;
        }
        if hi + 1 < m {
            cur[hi + 1] = inf;
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    let total = prev[m - 1];

    let path = backtrack(n, m, |i, j| {
        let (lo, _) = band(i, m, w);
        dirs[offsets[i] + (j - lo)]
    });
    Ok((total, path))
}

/// Follow the stored directions from `(n - 1, m - 1)` back to `(0, 0)`
/// (along the border once on the first row or column).
fn backtrack(n: usize, m: usize, dir_at: impl Fn(usize, usize) -> u8) -> Vec<(usize, usize)> {
    let mut path = Vec::with_capacity(n + m - 1);
    let (mut i, mut j) = (n - 1, m - 1);
    path.push((i, j));
    while i > 0 || j > 0 {
        if i == 0 {
            j -= 1;
        } else if j == 0 {
            i -= 1;
        } else {
            match dir_at(i, j) {
                DIAG => {
                    i -= 1;
                    j -= 1;
                }
                UP => i -= 1,
                _ => j -= 1,
            }
        }
        path.push((i, j));
    }
    path.reverse();
    path
}

/// Allocate a direction matrix of `cells` bytes without aborting on failure.
fn alloc_dirs(cells: usize) -> Result<Vec<u8>> {
    let mut dirs: Vec<u8> = Vec::new();
    dirs.try_reserve_exact(cells).map_err(|_| {
        GdilError::invalid(
            "a",
            format!(
                "the warping-path matrix needs {cells} bytes, more than can be allocated; \
                 use a window or dtw_distance"
            ),
        )
    })?;
    dirs.resize(cells, LEFT);
    Ok(dirs)
}

/// Full-window path: strip DP storing `n × m` directions, then backtrack.
fn path_full(
    a: &[f64],
    n: usize,
    b: &[f64],
    m: usize,
    d: usize,
    metric: Metric,
    intr: &dyn Interrupt,
) -> Result<(f64, Vec<(usize, usize)>)> {
    let cells = n
        .checked_mul(m)
        .ok_or_else(|| GdilError::invalid("a", "series too long for a warping path"))?;
    let mut dirs = alloc_dirs(cells)?;
    let sqrt = metric == Metric::Euclidean;
    let total = full_kernel::<true>(a, n, b, m, d, sqrt, &mut dirs, intr)?;
    let path = backtrack(n, m, |i, j| dirs[i * m + j]);
    Ok((total, path))
}

/// DTW between `a` (`n × d`) and `b` (`m × d`): the distance and the
/// warping path `[(i_k, j_k)]` from `(0, 0)` to `(n − 1, m − 1)` (spec
/// Eqs. 28–30). See the module docs for the metric, window and tie rules.
///
/// # Errors
/// Shape/finiteness of `a` and `b`, empty series, `d == 0`,
/// `window < |n − m|`, a path matrix too large to allocate.
pub fn dtw(
    a: &[f64],
    n: usize,
    b: &[f64],
    m: usize,
    d: usize,
    window: Option<usize>,
    metric: Metric,
) -> Result<(f64, Vec<(usize, usize)>)> {
    dtw_with(a, n, b, m, d, window, metric, &Never)
}

/// [`dtw`] polling `intr` every few hundred rows.
#[allow(clippy::too_many_arguments)]
pub fn dtw_with(
    a: &[f64],
    n: usize,
    b: &[f64],
    m: usize,
    d: usize,
    window: Option<usize>,
    metric: Metric,
    intr: &dyn Interrupt,
) -> Result<(f64, Vec<(usize, usize)>)> {
    let w = validate(a, n, b, m, d, window)?;
    let (total, path) = match w {
        None => path_full(a, n, b, m, d, metric, intr)?,
        Some(_) => with_cost!(d, metric, |c| path_kernel(c, a, n, b, m, d, w, intr))?,
    };
    let dist = metric.finish(total);
    // Inputs near ±1e300 overflow the local cost: report it, never return inf.
    check::finite_output("DTW distance", &[dist])?;
    Ok((dist, path))
}

/// Index of the default reference: the demonstration of median length.
///
/// Demonstrations are ordered by `(length, index)` and the one at position
/// `(k − 1) / 2` is taken, i.e. the lower median for an even count, and the
/// earliest demonstration among equally long ones.
///
/// # Errors
/// An empty list.
pub fn median_reference(lengths: &[usize]) -> Result<usize> {
    if lengths.is_empty() {
        return Err(GdilError::invalid(
            "demos",
            "needs at least one demonstration",
        ));
    }
    let mut order: Vec<usize> = (0..lengths.len()).collect();
    order.sort_by_key(|&k| (lengths[k], k));
    Ok(order[(order.len() - 1) / 2])
}

/// Warp one demonstration onto the reference grid: the mean of the samples
/// mapped to each reference step (spec §4.2 step 3). Output `t_ref × d`.
fn warp_onto(path: &[(usize, usize)], demo: &[f64], t_ref: usize, d: usize) -> Vec<f64> {
    let mut out = vec![0.0; t_ref * d];
    let mut count = vec![0usize; t_ref];
    for &(i, j) in path {
        let src = &demo[j * d..j * d + d];
        for (o, s) in out[i * d..i * d + d].iter_mut().zip(src) {
            *o += s;
        }
        count[i] += 1;
    }
    for (row, &c) in out.chunks_exact_mut(d).zip(&count) {
        if c > 1 {
            let inv = c as f64;
            for v in row {
                *v /= inv;
            }
        }
    }
    out
}

/// Align demonstrations onto one reference's time grid (spec §4.2 steps 1–4).
///
/// `demos[k]` is a row-major `n_k × d` series. Each demonstration is
/// DTW-aligned against the reference (`reference`, or by default
/// [`median_reference`] of the lengths) and resampled onto its `T` steps by
/// averaging every sample the path maps to one step. The reference itself is
/// copied unchanged (its own path is the diagonal). Demonstrations are
/// processed in parallel; the result does not depend on the thread count.
///
/// Returns the aligned series, row-major `n_demos × T × d`, and `T`.
///
/// # Errors
/// An empty list, `d == 0`, a demonstration whose length is not a multiple of
/// `d` or that is empty or non-finite, `reference` out of range, a window
/// smaller than some length difference to the reference.
pub fn align(
    demos: &[&[f64]],
    d: usize,
    reference: Option<usize>,
    window: Option<usize>,
    metric: Metric,
    intr: &dyn Interrupt,
) -> Result<(Vec<f64>, usize)> {
    if demos.is_empty() {
        return Err(GdilError::invalid(
            "demos",
            "needs at least one demonstration",
        ));
    }
    if d == 0 {
        return Err(GdilError::invalid(
            "d",
            "series need at least one dimension",
        ));
    }
    let mut lengths = Vec::with_capacity(demos.len());
    for (k, s) in demos.iter().enumerate() {
        if s.is_empty() || s.len() % d != 0 {
            return Err(GdilError::invalid(
                "demos",
                format!(
                    "demonstration {k} has {} values, not a non-empty multiple of d = {d}",
                    s.len()
                ),
            ));
        }
        if let Some(idx) = s.iter().position(|v| !v.is_finite()) {
            return Err(GdilError::invalid(
                "demos",
                format!(
                    "demonstration {k} contains a non-finite value (NaN or inf) at flat index \
                     {idx}; clean or drop those samples"
                ),
            ));
        }
        lengths.push(s.len() / d);
    }
    let r = match reference {
        None => median_reference(&lengths)?,
        Some(r) if r < demos.len() => r,
        Some(r) => {
            return Err(GdilError::invalid(
                "reference",
                format!("index {r} out of range for {} demonstrations", demos.len()),
            ));
        }
    };
    let t_ref = lengths[r];
    let rs = demos[r];
    if let Some(w) = window
        && let Some((k, &len)) = lengths
            .iter()
            .enumerate()
            .find(|(_, l)| l.abs_diff(t_ref) > w)
    {
        return Err(GdilError::invalid(
            "window",
            format!(
                "Sakoe-Chiba radius {w} is smaller than the length difference between \
                 demonstration {k} ({len} samples) and the reference ({t_ref} samples)"
            ),
        ));
    }
    intr.check()?;
    let parts: Vec<Vec<f64>> = demos
        .par_iter()
        .enumerate()
        .map(|(k, s)| {
            if k == r {
                return Ok(s.to_vec());
            }
            let (_, path) = dtw_with(rs, t_ref, s, lengths[k], d, window, metric, intr)?;
            Ok(warp_onto(&path, s, t_ref, d))
        })
        .collect::<Result<_>>()?;
    Ok((parts.concat(), t_ref))
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;

    /// Full-matrix reference implementation, written like tslearn.
    fn naive(
        a: &[f64],
        n: usize,
        b: &[f64],
        m: usize,
        d: usize,
        w: Option<usize>,
        metric: Metric,
    ) -> (f64, Vec<(usize, usize)>) {
        let inf = f64::INFINITY;
        let mut acc = vec![vec![inf; m + 1]; n + 1];
        acc[0][0] = 0.0;
        for i in 0..n {
            for j in 0..m {
                if w.is_some_and(|w| i.abs_diff(j) > w) {
                    continue;
                }
                let mut s = 0.0;
                for k in 0..d {
                    let t = a[i * d + k] - b[j * d + k];
                    s += t * t;
                }
                if metric == Metric::Euclidean {
                    s = s.sqrt();
                }
                acc[i + 1][j + 1] = s + acc[i][j + 1].min(acc[i + 1][j]).min(acc[i][j]);
            }
        }
        let c = |i: usize, j: usize| acc[i + 1][j + 1];
        let mut path = vec![(n - 1, m - 1)];
        let (mut i, mut j) = (n - 1, m - 1);
        while (i, j) != (0, 0) {
            if i == 0 {
                j -= 1;
            } else if j == 0 {
                i -= 1;
            } else {
                let v = [c(i - 1, j - 1), c(i - 1, j), c(i, j - 1)];
                let mut am = 0;
                for k in 1..3 {
                    if v[k] < v[am] {
                        am = k;
                    }
                }
                match am {
                    0 => {
                        i -= 1;
                        j -= 1
                    }
                    1 => i -= 1,
                    _ => j -= 1,
                }
            }
            path.push((i, j));
        }
        path.reverse();
        (metric.finish(acc[n][m]), path)
    }

    fn series(len: usize, d: usize, seed: u64) -> Vec<f64> {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..len * d).map(|_| rng.random::<f64>()).collect()
    }

    #[test]
    fn matches_naive_full_and_banded() {
        let mut seed = 0;
        for d in 1..=5 {
            for &(n, m) in &[
                (1, 1),
                (1, 5),
                (5, 1),
                (2, 3),
                (7, 7),
                (13, 9),
                (30, 41),
                (70, 53),
                (9, 100),
            ] {
                for metric in [Metric::Euclidean, Metric::SqEuclidean] {
                    seed += 1;
                    let a = series(n, d, seed);
                    let b = series(m, d, seed + 1000);
                    let diff = n.abs_diff(m);
                    for w in [None, Some(diff), Some(diff + 1), Some(diff + 3), Some(100)] {
                        let (dn, pn) = naive(&a, n, &b, m, d, w, metric);
                        let (dist, path) = dtw(&a, n, &b, m, d, w, metric).unwrap();
                        let dd = dtw_distance(&a, n, &b, m, d, w, metric).unwrap();
                        assert_eq!(dist.to_bits(), dn.to_bits(), "d={d} n={n} m={m} w={w:?}");
                        assert_eq!(dd.to_bits(), dn.to_bits(), "d={d} n={n} m={m} w={w:?}");
                        assert_eq!(path, pn, "d={d} n={n} m={m} w={w:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn ties_prefer_diagonal() {
        // Constant series: every path has cost 0; the diagonal must win.
        let a = vec![1.0; 5];
        let b = vec![1.0; 5];
        let (dist, path) = dtw(&a, 5, &b, 5, 1, None, Metric::Euclidean).unwrap();
        assert_eq!(dist, 0.0);
        assert_eq!(path, (0..5).map(|i| (i, i)).collect::<Vec<_>>());
        // Integer data with ties against the naive argmin.
        let a = [0.0, 1.0, 1.0, 2.0, 1.0, 0.0];
        let b = [0.0, 1.0, 2.0, 2.0, 1.0, 1.0, 0.0];
        let (_, pn) = naive(&a, 6, &b, 7, 1, None, Metric::SqEuclidean);
        let (_, p) = dtw(&a, 6, &b, 7, 1, None, Metric::SqEuclidean).unwrap();
        assert_eq!(p, pn);
    }

    #[test]
    fn bad_input() {
        let a = [0.0, 1.0, 2.0];
        assert!(matches!(
            dtw(&a, 3, &a[..1], 1, 1, Some(1), Metric::Euclidean),
            Err(GdilError::InvalidInput { arg: "window", .. })
        ));
        assert!(dtw(&a, 3, &a[..1], 1, 1, Some(2), Metric::Euclidean).is_ok());
        assert!(matches!(
            dtw_distance(&[], 0, &a, 3, 1, None, Metric::Euclidean),
            Err(GdilError::InvalidInput { arg: "a", .. })
        ));
        assert!(matches!(
            dtw_distance(&a, 3, &[f64::NAN], 1, 1, None, Metric::Euclidean),
            Err(GdilError::NonFinite { arg: "b", .. })
        ));
        assert!(matches!(
            dtw_distance(&a, 2, &a, 3, 1, None, Metric::Euclidean),
            Err(GdilError::Shape { arg: "a", .. })
        ));
        assert!(Metric::parse("manhattan").is_err());
        assert_eq!(Metric::parse("SqEuclidean").unwrap(), Metric::SqEuclidean);
    }

    #[test]
    fn interrupt_stops_long_kernels() {
        let (n, d) = (600, 2);
        let a = series(n, d, 7);
        let stop = || true;
        for w in [None, Some(50)] {
            assert_eq!(
                dtw_with(&a, n, &a, n, d, w, Metric::Euclidean, &stop),
                Err(GdilError::Interrupted)
            );
            assert_eq!(
                dtw_distance_with(&a, n, &a, n, d, w, Metric::Euclidean, &stop),
                Err(GdilError::Interrupted)
            );
        }
        assert_eq!(
            align(&[&a, &a], d, None, None, Metric::Euclidean, &stop),
            Err(GdilError::Interrupted)
        );
    }

    #[test]
    fn median_reference_rule() {
        assert_eq!(median_reference(&[5, 3, 9]).unwrap(), 0);
        assert_eq!(median_reference(&[4, 1, 2, 3]).unwrap(), 2); // lower median (2)
        assert_eq!(median_reference(&[7, 7, 7]).unwrap(), 1);
        assert_eq!(median_reference(&[7]).unwrap(), 0);
        assert!(median_reference(&[]).is_err());
    }

    #[test]
    fn align_shapes_and_identity() {
        let d = 3;
        let base = series(20, d, 1);
        // A slowed-down copy: every sample repeated twice.
        let slow: Vec<f64> = base
            .chunks(d)
            .flat_map(|r| [r, r])
            .flatten()
            .copied()
            .collect();
        let demos: Vec<&[f64]> = vec![&base, &slow, &base];
        let (out, t) = align(&demos, d, Some(0), None, Metric::Euclidean, &Never).unwrap();
        assert_eq!(t, 20);
        assert_eq!(out.len(), 3 * 20 * d);
        for k in 0..3 {
            assert_eq!(&out[k * 20 * d..(k + 1) * 20 * d], &base[..]);
        }
        // Default reference = median length = demos[0] (lengths 20, 40, 20 → (20,0),(20,2),(40,1)).
        let (out2, t2) = align(&demos, d, None, Some(20), Metric::Euclidean, &Never).unwrap();
        assert_eq!((t2, out2), (t, out));
        assert!(align(&demos, d, Some(3), None, Metric::Euclidean, &Never).is_err());
        assert!(align(&demos, d, Some(0), Some(5), Metric::Euclidean, &Never).is_err());
        let one = [1.0, 2.0, 3.0];
        let (o, t) = align(&[&one, &base], d, Some(0), None, Metric::Euclidean, &Never).unwrap();
        assert_eq!(t, 1);
        let mean: Vec<f64> = (0..d)
            .map(|k| base.chunks(d).map(|r| r[k]).sum::<f64>() / 20.0)
            .collect();
        for k in 0..d {
            assert!((o[d + k] - mean[k]).abs() < 1e-12);
        }
    }
}
