//! Per-pixel passes of the organised-image segmentation (`gdil.perception.organized`):
//! box smoothing, surface normals, depth jumps, creases and colour edges.
//!
//! Each kernel reproduces, bit for bit, the numpy/scipy code of
//! `gdil.perception.normals` and `gdil.perception.organized` it replaces: the same
//! float32 operations in the same order (no fused multiply-adds), and scipy's
//! `uniform_filter` (mode `"nearest"`) with its float64 running sums per line.
//! The segmentation's decisions compare these values against thresholds, so a
//! last-bit difference could move a label.
//!
//! Images are row-major `h × w`; vector images channel-first `(3, h, w)`.

use crate::error::{GdilError, Result};

/// A float sample type of the box filter (its lines are summed in f64, as scipy does).
pub trait Sample: Copy {
    fn to_f64(self) -> f64;
    fn from_f64(v: f64) -> Self;
}

impl Sample for f32 {
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    fn from_f64(v: f64) -> Self {
        v as f32
    }
}

impl Sample for f64 {
    fn to_f64(self) -> f64 {
        self
    }
    fn from_f64(v: f64) -> Self {
        v
    }
}

fn check_len(arg: &'static str, len: usize, expected: usize, shape: &str) -> Result<()> {
    if len != expected {
        return Err(GdilError::Shape {
            arg,
            expected: format!("{shape} ({expected} values)"),
            got: format!("{len} values"),
        });
    }
    Ok(())
}

fn check_size(arg: &'static str, v: usize) -> Result<()> {
    if v == 0 {
        return Err(GdilError::invalid(arg, "must be at least 1"));
    }
    Ok(())
}

/// scipy's `ndimage.uniform_filter(src, size, mode="nearest")` of an `h × w` image:
/// along the columns (axis 0) first, the result stored as `T`, then along the rows.
/// Each line as scipy's `NI_UniformFilter1D` (origin 0): extended by its end values,
/// a running f64 sum updated by `(in - out)`, divided by `size` at every output.
pub fn box_filter<T: Sample>(src: &[T], h: usize, w: usize, size: usize) -> Result<Vec<T>> {
    check_len("src", src.len(), h * w, "(h, w)")?;
    check_size("size", size)?;
    if h == 0 || w == 0 || size == 1 {
        return Ok(src.to_vec());
    }
    // the lines of either axis run side by side (SIMD across lines, the same
    // operations per line): along axis 0 directly, along axis 1 on the transpose
    let mid = box_columns(src, h, w, size);
    let t = box_columns(&transpose(&mid, h, w), w, h, size);
    Ok(transpose(&t, w, h))
}

/// scipy's line filter along axis 0 of an `h × w` image, every column at once.
fn box_columns<T: Sample>(src: &[T], h: usize, w: usize, size: usize) -> Vec<T> {
    let s1 = size / 2;
    let row = |k: usize| {
        let r = k.saturating_sub(s1).min(h - 1);
        &src[r * w..(r + 1) * w]
    };
    let inv = size as f64;
    let mut acc = vec![0.0f64; w];
    for k in 0..size {
        for (a, &x) in acc.iter_mut().zip(row(k)) {
            *a += x.to_f64();
        }
    }
    let mut out: Vec<T> = vec![src[0]; h * w];
    for (m, &a) in out[..w].iter_mut().zip(&acc) {
        *m = T::from_f64(a / inv);
    }
    for l in 1..h {
        let (add, sub) = (row(l + size - 1), row(l - 1));
        let dst = &mut out[l * w..(l + 1) * w];
        for (((a, &x), &y), m) in acc.iter_mut().zip(add).zip(sub).zip(dst) {
            *a += x.to_f64() - y.to_f64();
            *m = T::from_f64(*a / inv);
        }
    }
    out
}

/// The transpose (`w × h`) of an `h × w` image, in cache-sized tiles.
fn transpose<T: Copy>(src: &[T], h: usize, w: usize) -> Vec<T> {
    const B: usize = 32;
    let mut out = src.to_vec();
    for i0 in (0..h).step_by(B) {
        for j0 in (0..w).step_by(B) {
            for i in i0..(i0 + B).min(h) {
                for j in j0..(j0 + B).min(w) {
                    out[j * h + i] = src[i * w + j];
                }
            }
        }
    }
    out
}

/// The ROI's pinhole camera (pixels): the ray of pixel (u, v) is ((u - cx)/fx, (v - cy)/fy, 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

/// Per-column and per-row ray factors, computed in f64 and stored as f32 (as
/// `_rays(K)` then `.astype(np.float32)`; Eq. 27).
fn rays(cam: &Camera, h: usize, w: usize) -> (Vec<f32>, Vec<f32>) {
    let rx = (0..w)
        .map(|u| ((u as f64 - cam.cx) / cam.fx) as f32)
        .collect();
    let ry = (0..h)
        .map(|v| ((v as f64 - cam.cy) / cam.fy) as f32)
        .collect();
    (rx, ry)
}

/// Depth averaged over the valid pixels of a `window × window` box, NaN where a
/// fifth of the box or less is valid (`normals.smooth_depth` on float32).
pub fn smooth_depth(
    depth: &[f32],
    valid: &[bool],
    h: usize,
    w: usize,
    window: usize,
) -> Result<Vec<f32>> {
    check_len("depth", depth.len(), h * w, "(h, w)")?;
    check_len("valid", valid.len(), h * w, "(h, w)")?;
    check_size("window", window)?;
    let masked: Vec<f32> = depth
        .iter()
        .zip(valid)
        .map(|(&d, &v)| if v { d } else { 0.0 })
        .collect();
    let ones: Vec<f32> = valid.iter().map(|&v| f32::from(u8::from(v))).collect();
    let num = box_filter(&masked, h, w, window)?;
    let den = box_filter(&ones, h, w, window)?;
    Ok(num
        .iter()
        .zip(&den)
        .map(|(&n, &d)| if d > 0.2f32 { n / d } else { f32::NAN })
        .collect())
}

/// Unit normals and smoothed points, both `(3, h, w)`, of `normals.surface_normals`
/// on float32 depth: the depth smoothed over `window` ([`smooth_depth`]), its
/// central differences `step` pixels apart scaled by `scale_u` (fx / 2 step) and
/// `scale_v` (fy / 2 step), the normal (z_u, z_v, -(z + z_u x + z_v y)) normalised,
/// NaN where a difference lacks depth. The differences are scaled in f64 and
/// rounded to f32: pass the scales as f32 values when numpy multiplies in float32.
#[allow(clippy::too_many_arguments)]
pub fn surface_normals(
    depth: &[f32],
    valid: &[bool],
    h: usize,
    w: usize,
    cam: &Camera,
    window: usize,
    step: usize,
    scale: (f64, f64),
) -> Result<(Vec<f32>, Vec<f32>)> {
    check_size("step", step)?;
    let z = smooth_depth(depth, valid, h, w, window)?;
    let (rx, ry) = rays(cam, h, w);
    let n = h * w;
    let mut normals = vec![0.0f32; 3 * n];
    let mut points = vec![0.0f32; 3 * n];
    let (nx, rest) = normals.split_at_mut(n);
    let (ny, nz) = rest.split_at_mut(n);
    let (px, rest) = points.split_at_mut(n);
    let (py, pz) = rest.split_at_mut(n);
    pz.copy_from_slice(&z);
    let s = step;
    let mut zu = vec![f32::NAN; w];
    let mut zv = vec![f32::NAN; w];
    for i in 0..h {
        let row = i * w..(i + 1) * w;
        let zr = &z[row.clone()];
        if w > 2 * s {
            for j in s..w - s {
                zu[j] = (f64::from(zr[j + s] - zr[j - s]) * scale.0) as f32;
            }
        }
        if i >= s && i + s < h {
            let (a, b) = (
                &z[(i - s) * w..(i - s + 1) * w],
                &z[(i + s) * w..(i + s + 1) * w],
            );
            for ((v, &x), &y) in zv.iter_mut().zip(b).zip(a) {
                *v = (f64::from(x - y) * scale.1) as f32;
            }
        } else {
            zv.fill(f32::NAN);
        }
        let ryi = ry[i];
        let out = nx[row.clone()]
            .iter_mut()
            .zip(&mut ny[row.clone()])
            .zip(&mut nz[row.clone()])
            .zip(px[row.clone()].iter_mut().zip(&mut py[row.clone()]));
        for (j, (((ox, oy), oz), (qx, qy))) in out.enumerate() {
            let (u, v, zk, rxj) = (zu[j], zv[j], zr[j], rx[j]);
            let c = -((zk + u * rxj) + v * ryi);
            let inv = 1.0f32 / ((u * u + v * v) + c * c).sqrt();
            *ox = u * inv;
            *oy = v * inv;
            *oz = c * inv;
            *qx = rxj * zk;
            *qy = ryi * zk;
        }
    }
    Ok((normals, points))
}

/// Depth jumps between 4-neighbours (`normals.depth_jumps` on float32): both valid
/// and `|a - b| > relative · min(a, b)`. Returns `(far, both)`: the farther pixel of
/// every jump, and both pixels of every jump or of a valid/invalid pair.
pub fn depth_jumps(
    depth: &[f32],
    valid: &[bool],
    h: usize,
    w: usize,
    relative: f32,
) -> Result<(Vec<bool>, Vec<bool>)> {
    check_len("depth", depth.len(), h * w, "(h, w)")?;
    check_len("valid", valid.len(), h * w, "(h, w)")?;
    let d: Vec<f32> = depth
        .iter()
        .zip(valid)
        .map(|(&d, &v)| if v { d } else { 0.0 })
        .collect();
    let n = h * w;
    let mut far = vec![false; n];
    let mut both = vec![false; n];
    // per pair of pixels `off` apart (flat index): the flags of its first and its
    // second pixel, computed in one branch-free loop, then or-ed into both pixels
    let mut fa = vec![false; n];
    let mut fb = vec![false; n];
    let mut e = vec![false; n];
    for (off, along_rows) in [(1, true), (w, false)] {
        if off >= n {
            continue;
        }
        let m = n - off;
        let pairs = d[..m]
            .iter()
            .zip(&d[off..])
            .zip(valid[..m].iter().zip(&valid[off..]));
        for ((((&a, &b), (&va, &vb)), x), (y, z)) in pairs
            .zip(fa.iter_mut())
            .zip(fb.iter_mut().zip(e.iter_mut()))
        {
            let jump = va & vb & ((a - b).abs() > relative * a.min(b));
            *x = jump & (a > b);
            *y = jump & (b > a);
            *z = jump | (va != vb);
        }
        if along_rows {
            // a row's last pixel has no right neighbour
            for k in (w - 1..m).step_by(w) {
                fa[k] = false;
                fb[k] = false;
                e[k] = false;
            }
        }
        for (o, &x) in far[..m].iter_mut().zip(&fa[..m]) {
            *o |= x;
        }
        for (o, &x) in far[off..].iter_mut().zip(&fb[..m]) {
            *o |= x;
        }
        for (o, &x) in both[..m].iter_mut().zip(&e[..m]) {
            *o |= x;
        }
        for (o, &x) in both[off..].iter_mut().zip(&e[..m]) {
            *o |= x;
        }
    }
    Ok((far, both))
}

/// Convexity across each pixel along one axis (`normals.concavity`): pixel pairs
/// `off` apart in the flat index, for the pixels of `rows` × `cols`; NaN elsewhere.
fn convexity(
    points: &[f32],
    normals: &[f32],
    (h, w): (usize, usize),
    off: usize,
    rows: std::ops::Range<usize>,
    cols: std::ops::Range<usize>,
) -> Vec<f32> {
    let n = h * w;
    let mut c = vec![f32::NAN; n];
    let len = cols.len();
    if len == 0 {
        return c;
    }
    fn sl(a: &[f32], from: usize, len: usize) -> &[f32] {
        &a[from..from + len]
    }
    for i in rows {
        let k0 = i * w + cols.start;
        let (lo, hi) = (k0 - off, k0 + off);
        // equal-length slices: the loop below has no bounds checks and vectorises
        let (plo, phi) = (
            [
                sl(points, lo, len),
                sl(points, n + lo, len),
                sl(points, 2 * n + lo, len),
            ],
            [
                sl(points, hi, len),
                sl(points, n + hi, len),
                sl(points, 2 * n + hi, len),
            ],
        );
        let (nlo, nhi) = (
            [
                sl(normals, lo, len),
                sl(normals, n + lo, len),
                sl(normals, 2 * n + lo, len),
            ],
            [
                sl(normals, hi, len),
                sl(normals, n + hi, len),
                sl(normals, 2 * n + hi, len),
            ],
        );
        let out = &mut c[k0..k0 + len];
        for j in 0..len {
            let dx0 = phi[0][j] - plo[0][j];
            let dx1 = phi[1][j] - plo[1][j];
            let dx2 = phi[2][j] - plo[2][j];
            let dn0 = nhi[0][j] - nlo[0][j];
            let dn1 = nhi[1][j] - nlo[1][j];
            let dn2 = nhi[2][j] - nlo[2][j];
            // numpy starts each sum with its first term
            let dot = (dn0 * dx0 + dn1 * dx1) + dn2 * dx2;
            let sq = (dx0 * dx0 + dx1 * dx1) + dx2 * dx2;
            out[j] = dot / sq.sqrt();
        }
    }
    c
}

/// Pixels on a concave crease (`organized._below` of `normals.concavity`, either
/// image axis): the convexity `(n_b - n_a)·(x_b - x_a) / |x_b - x_a|` of the pixels
/// `step` either side, averaged over its finite values in a 3 × 3 box, below
/// `threshold`. `points`, `normals`: `(3, h, w)` float32.
pub fn creases(
    points: &[f32],
    normals: &[f32],
    h: usize,
    w: usize,
    step: usize,
    threshold: f32,
) -> Result<Vec<bool>> {
    let n = h * w;
    check_len("points", points.len(), 3 * n, "(3, h, w)")?;
    check_len("normals", normals.len(), 3 * n, "(3, h, w)")?;
    check_size("step", step)?;
    let s = step;
    let inner = |len: usize| if len > 2 * s { s..len - s } else { 0..0 };
    let mut out = vec![false; n];
    for (off, rows, cols) in [(s, 0..h, inner(w)), (s * w, inner(h), 0..w)] {
        let c = convexity(points, normals, (h, w), off, rows, cols);
        let vals: Vec<f32> = c
            .iter()
            .map(|&v| if v.is_finite() { v } else { 0.0 })
            .collect();
        let ones: Vec<f32> = c
            .iter()
            .map(|v| f32::from(u8::from(v.is_finite())))
            .collect();
        let num = box_filter(&vals, h, w, 3)?;
        let den = box_filter(&ones, h, w, 3)?;
        for (k, o) in out.iter_mut().enumerate() {
            *o |= c[k].is_finite() && num[k] < threshold * den[k];
        }
    }
    Ok(out)
}

/// Pixels beside a colour edge (`organized._color_edges`): the colour (0-1)
/// smoothed over 3 × 3 (f64, scipy's box filter), its chromaticity (r, g) / sum
/// (weighing double) and brightness sum / 3 compared between pixels `step` apart
/// along each axis; both pixels of a pair whose largest difference exceeds
/// `threshold` are marked. `rgb`: `(h, w, 3)` u8.
pub fn color_edges(
    rgb: &[u8],
    h: usize,
    w: usize,
    threshold: f64,
    step: usize,
) -> Result<Vec<bool>> {
    let n = h * w;
    check_len("rgb", rgb.len(), 3 * n, "(h, w, 3)")?;
    check_size("step", step)?;
    let mut c = Vec::with_capacity(3);
    for ch in 0..3 {
        let plane: Vec<f64> = rgb[ch..]
            .iter()
            .step_by(3)
            .map(|&v| f64::from(v) / 255.0)
            .collect();
        c.push(box_filter(&plane, h, w, 3)?);
    }
    let feat: Vec<[f64; 3]> = (0..n)
        .map(|k| {
            let s = (c[0][k] + c[1][k]) + c[2][k];
            let m = s.max(1e-3);
            [c[0][k] / m * 2.0, c[1][k] / m * 2.0, s / 3.0]
        })
        .collect();
    let differs = |a: &[f64; 3], b: &[f64; 3]| {
        let d = (a[0] - b[0])
            .abs()
            .max((a[1] - b[1]).abs())
            .max((a[2] - b[2]).abs());
        d > threshold
    };
    let mut out = vec![false; n];
    for i in 0..h {
        for j in 0..w.saturating_sub(step) {
            let k = i * w + j;
            if differs(&feat[k], &feat[k + step]) {
                out[k] = true;
                out[k + step] = true;
            }
        }
    }
    for k in 0..n.saturating_sub(step * w) {
        if differs(&feat[k], &feat[k + step * w]) {
            out[k] = true;
            out[k + step * w] = true;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_filter_of_a_constant_is_the_constant() {
        let src = vec![0.7f32; 12];
        let out = box_filter(&src, 3, 4, 5).unwrap_or_default();
        assert_eq!(out.len(), 12);
        assert!(out.iter().all(|&v| (v - 0.7).abs() < 1e-6));
    }

    #[test]
    fn box_filter_nearest_edges() {
        // one row [1, 0, 0]: nearest extension [1 | 1 0 0 | 0], windows of 3
        let out = box_filter(&[1.0f64, 0.0, 0.0], 1, 3, 3).unwrap_or_default();
        assert_eq!(out, vec![2.0 / 3.0, 1.0 / 3.0, 0.0]);
    }

    #[test]
    fn shape_mismatch_is_an_error() {
        assert!(matches!(
            box_filter(&[1.0f32; 5], 2, 3, 3),
            Err(GdilError::Shape { arg: "src", .. })
        ));
        assert!(smooth_depth(&[1.0; 6], &[true; 5], 2, 3, 3).is_err());
        assert!(creases(&[0.0; 18], &[0.0; 17], 2, 3, 1, -0.25).is_err());
        assert!(color_edges(&[0; 17], 2, 3, 0.1, 1).is_err());
        assert!(matches!(
            box_filter(&[1.0f32; 6], 2, 3, 0),
            Err(GdilError::InvalidInput { arg: "size", .. })
        ));
    }

    #[test]
    fn plane_facing_the_camera_has_normal_minus_z() {
        let (h, w) = (9, 9);
        let cam = Camera {
            fx: 500.0,
            fy: 500.0,
            cx: 4.0,
            cy: 4.0,
        };
        let (nrm, pts) = surface_normals(
            &vec![0.5; h * w],
            &vec![true; h * w],
            h,
            w,
            &cam,
            3,
            2,
            (125.0, 125.0),
        )
        .unwrap_or_default();
        let k = 4 * w + 4;
        assert_eq!(nrm[k], 0.0);
        assert_eq!(nrm[h * w + k], 0.0);
        assert_eq!(nrm[2 * h * w + k], -1.0);
        assert_eq!(pts[2 * h * w + k], 0.5);
        assert!(nrm[0].is_nan()); // no difference at the corner
    }

    #[test]
    fn jump_marks_the_far_pixel() {
        let (far, both) = depth_jumps(
            &[0.5, 0.6, 0.6, 0.6],
            &[true, true, true, false],
            1,
            4,
            0.012,
        )
        .unwrap_or_default();
        assert_eq!(far, vec![false, true, false, false]);
        assert_eq!(both, vec![true, true, true, true]);
    }
}

#[cfg(test)]
mod timing_probe {
    fn best<F: FnMut()>(mut f: F) -> std::time::Duration {
        (0..15)
            .map(|_| {
                let t = std::time::Instant::now();
                f();
                t.elapsed()
            })
            .min()
            .unwrap_or_default()
    }

    #[test]
    #[ignore = "timing probe"]
    fn probe() {
        let (h, w) = (300, 400);
        let d: Vec<f32> = (0..h * w)
            .map(|k| 0.5 + ((k * 7919) % 101) as f32 / 1000.0)
            .collect();
        let v: Vec<bool> = (0..h * w).map(|k| k % 13 != 0).collect();
        eprintln!("copy {:?}", best(|| assert!(d.to_vec().len() == h * w)));
        eprintln!(
            "jumps {:?}",
            best(|| assert!(super::depth_jumps(&d, &v, h, w, 0.012).is_ok()))
        );
        eprintln!(
            "box {:?}",
            best(|| assert!(super::box_filter(&d, h, w, 5).is_ok()))
        );
        eprintln!(
            "cols {:?}",
            best(|| assert!(super::box_columns(&d, h, w, 5).len() == h * w))
        );
        eprintln!(
            "transpose {:?}",
            best(|| assert!(super::transpose(&d, h, w).len() == h * w))
        );
        let cam = super::Camera {
            fx: 600.0,
            fy: 600.0,
            cx: 200.0,
            cy: 150.0,
        };
        let r =
            super::surface_normals(&d, &v, h, w, &cam, 5, 2, (150.0, 150.0)).unwrap_or_default();
        eprintln!(
            "normals {:?}",
            best(|| assert!(
                super::surface_normals(&d, &v, h, w, &cam, 5, 2, (150.0, 150.0)).is_ok()
            ))
        );
        eprintln!(
            "creases {:?}",
            best(|| assert!(super::creases(&r.1, &r.0, h, w, 2, -0.25).is_ok()))
        );
    }
}
