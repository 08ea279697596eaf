//! Glue of the organised-image kernels (`gdil_core::image` and `gdil_core::regions`):
//! the per-pixel passes and the label-image bookkeeping of
//! `gdil.perception.organized`. Arrays keep their numpy dtypes (float32 depth,
//! bool masks, int32 labels, uint8 colour): the kernels reproduce numpy's float32
//! arithmetic, so nothing is converted to float64 here.

use gdil_core::image::{self, Camera};
use gdil_core::regions::{self, Pairs};
use numpy::{
    Element, PyArray1, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods,
};
use pyo3::prelude::*;

use crate::convert::run_detached;
use crate::errors::{invalid, shape_err};

/// A numpy array of dtype `T` copied out (C order) with its shape. A strided view
/// (a region of interest) is first copied by numpy: ndarray's element-wise walk
/// of a dynamic-rank view costs more than the kernels.
fn take<T: Element + Copy>(
    arg: &str,
    obj: &Bound<'_, PyAny>,
    dtype: &str,
) -> PyResult<(Vec<T>, Vec<usize>)> {
    let arr: PyReadonlyArrayDyn<'_, T> = obj
        .extract()
        .map_err(|_| invalid(arg, format!("must be a {dtype} numpy array")))?;
    let shape = arr.shape().to_vec();
    if let (Ok(s), true) = (arr.as_slice(), arr.is_c_contiguous()) {
        return Ok((s.to_vec(), shape));
    }
    let copy = obj.call_method1("copy", ("C",))?;
    let arr: PyReadonlyArrayDyn<'_, T> = copy.extract()?;
    Ok((arr.as_slice().map_err(|e| invalid(arg, e))?.to_vec(), shape))
}

/// A 2-D array `(h, w)` of dtype `T`; with `like`, it must have that shape.
fn plane<T: Element + Copy>(
    arg: &str,
    obj: &Bound<'_, PyAny>,
    dtype: &str,
    like: Option<(usize, usize)>,
) -> PyResult<(Vec<T>, usize, usize)> {
    let (data, shape) = take::<T>(arg, obj, dtype)?;
    let [h, w] = shape[..] else {
        return Err(shape_err(arg, "(h, w)", &shape));
    };
    if let Some((h0, w0)) = like
        && (h, w) != (h0, w0)
    {
        return Err(shape_err(arg, &format!("({h0}, {w0})"), &shape));
    }
    Ok((data, h, w))
}

/// A `(3, h, w)` float32 array of the `(h, w)` image.
fn vector_image(arg: &str, obj: &Bound<'_, PyAny>, h: usize, w: usize) -> PyResult<Vec<f32>> {
    let (data, shape) = take::<f32>(arg, obj, "float32")?;
    if shape != [3, h, w] {
        return Err(shape_err(arg, &format!("(3, {h}, {w})"), &shape));
    }
    Ok(data)
}

fn out<'py, T: Element>(
    py: Python<'py>,
    data: Vec<T>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
    PyArray1::from_vec(py, data)
        .reshape(shape.to_vec())
        .map_err(|e| invalid("output", e))
}

/// `box_filter(image (h, w) float32 or float64, size) -> same`: scipy's
/// `ndimage.uniform_filter(image, size, mode="nearest")`, bit for bit.
#[pyfunction]
fn box_filter<'py>(
    py: Python<'py>,
    image: &Bound<'py, PyAny>,
    size: usize,
) -> PyResult<Bound<'py, PyAny>> {
    if let Ok((v, h, w)) = plane::<f32>("image", image, "float32", None) {
        let r = run_detached(py, move |_| image::box_filter(&v, h, w, size))?;
        return Ok(out(py, r, &[h, w])?.into_any());
    }
    let (v, h, w) = plane::<f64>("image", image, "float32 or float64", None)?;
    let r = run_detached(py, move |_| image::box_filter(&v, h, w, size))?;
    Ok(out(py, r, &[h, w])?.into_any())
}

type Image<'py, T> = Bound<'py, PyArrayDyn<T>>;

/// `surface_normals_f32(depth, valid, fx, fy, cx, cy, window, step, scale_u,
/// scale_v) -> (normals (3, h, w), points (3, h, w))`, float32.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn surface_normals_f32<'py>(
    py: Python<'py>,
    depth: &Bound<'py, PyAny>,
    valid: &Bound<'py, PyAny>,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    window: usize,
    step: usize,
    scale_u: f64,
    scale_v: f64,
) -> PyResult<(Image<'py, f32>, Image<'py, f32>)> {
    let (d, h, w) = plane::<f32>("depth", depth, "float32", None)?;
    let (v, _, _) = plane::<bool>("valid", valid, "bool", Some((h, w)))?;
    let cam = Camera { fx, fy, cx, cy };
    let (n, p) = run_detached(py, move |_| {
        image::surface_normals(&d, &v, h, w, &cam, window, step, (scale_u, scale_v))
    })?;
    Ok((out(py, n, &[3, h, w])?, out(py, p, &[3, h, w])?))
}

/// `depth_jumps_f32(depth float32 (h, w), valid bool (h, w), relative) -> (far, both)`.
#[pyfunction]
fn depth_jumps_f32<'py>(
    py: Python<'py>,
    depth: &Bound<'py, PyAny>,
    valid: &Bound<'py, PyAny>,
    relative: f32,
) -> PyResult<(Image<'py, bool>, Image<'py, bool>)> {
    let (d, h, w) = plane::<f32>("depth", depth, "float32", None)?;
    let (v, _, _) = plane::<bool>("valid", valid, "bool", Some((h, w)))?;
    let (far, both) = run_detached(py, move |_| image::depth_jumps(&d, &v, h, w, relative))?;
    Ok((out(py, far, &[h, w])?, out(py, both, &[h, w])?))
}

/// `creases(points (3, h, w), normals (3, h, w), step, threshold) -> bool (h, w)`.
#[pyfunction]
fn creases<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    normals: &Bound<'py, PyAny>,
    step: usize,
    threshold: f32,
) -> PyResult<Image<'py, bool>> {
    let (p, shape) = take::<f32>("points", points, "float32")?;
    let [3, h, w] = shape[..] else {
        return Err(shape_err("points", "(3, h, w)", &shape));
    };
    let n = vector_image("normals", normals, h, w)?;
    let r = run_detached(py, move |_| image::creases(&p, &n, h, w, step, threshold))?;
    out(py, r, &[h, w])
}

/// `color_edges(rgb uint8 (h, w, 3), threshold, step) -> bool (h, w)`.
#[pyfunction]
fn color_edges<'py>(
    py: Python<'py>,
    rgb: &Bound<'py, PyAny>,
    threshold: f64,
    step: usize,
) -> PyResult<Image<'py, bool>> {
    let (c, shape) = take::<u8>("rgb", rgb, "uint8")?;
    let [h, w, 3] = shape[..] else {
        return Err(shape_err("rgb", "(h, w, 3)", &shape));
    };
    let r = run_detached(py, move |_| image::color_edges(&c, h, w, threshold, step))?;
    out(py, r, &[h, w])
}

/// `label_boxes(labels int32 (h, w)) -> int64 (max, 4)`: (r0, r1, c0, c1) per label
/// 1..max, -1 for a label without pixels.
#[pyfunction]
fn label_boxes<'py>(py: Python<'py>, labels: &Bound<'py, PyAny>) -> PyResult<Image<'py, i64>> {
    let (l, h, w) = plane::<i32>("labels", labels, "int32", None)?;
    let boxes = run_detached(py, move |_| regions::bounding_boxes(&l, h, w))?;
    let n = boxes.len();
    let flat: Vec<i64> = boxes
        .iter()
        .flat_map(|b| match b {
            Some(b) => b.map(|v| v as i64),
            None => [-1; 4],
        })
        .collect();
    out(py, flat, &[n, 4])
}

type Triples<'py> = (Image<'py, i64>, Image<'py, i64>, Image<'py, i64>);

fn triples(py: Python<'_>, p: Pairs) -> PyResult<Triples<'_>> {
    let k = p.a.len();
    Ok((
        out(py, p.a, &[k])?,
        out(py, p.b, &[k])?,
        out(py, p.count, &[k])?,
    ))
}

fn vector_i64(arg: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<i64>> {
    let (v, shape) = take::<i64>(arg, obj, "int64")?;
    if shape.len() != 1 {
        return Err(shape_err(arg, "(n,)", &shape));
    }
    Ok(v)
}

/// `pair_counts(a int64 (n,), b int64 (n,), n1, weights=None) -> (a, b, count)`:
/// the distinct pairs sorted by (a, b), counted or their weights summed.
#[pyfunction]
#[pyo3(signature = (a, b, n1, weights=None))]
fn pair_counts<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    n1: i64,
    weights: Option<&Bound<'py, PyAny>>,
) -> PyResult<Triples<'py>> {
    let av = vector_i64("a", a)?;
    let bv = vector_i64("b", b)?;
    let wv = weights.map(|x| vector_i64("weights", x)).transpose()?;
    let p = run_detached(py, move |_| {
        regions::pair_counts(&av, &bv, n1, wv.as_deref())
    })?;
    triples(py, p)
}

/// `region_contacts(labels int32 (h, w), depth float32 (h, w), jump) -> (a, b, count)`.
#[pyfunction]
fn region_contacts<'py>(
    py: Python<'py>,
    labels: &Bound<'py, PyAny>,
    depth: &Bound<'py, PyAny>,
    jump: f32,
) -> PyResult<Triples<'py>> {
    let (l, h, w) = plane::<i32>("labels", labels, "int32", None)?;
    let (d, _, _) = plane::<f32>("depth", depth, "float32", Some((h, w)))?;
    let p = run_detached(py, move |_| regions::contacts(&l, &d, h, w, jump))?;
    triples(py, p)
}

/// `ring_pairs(labels int32 (h, w), blind bool (h, w) | None) -> (a, b, count)`.
#[pyfunction]
#[pyo3(signature = (labels, blind=None))]
fn ring_pairs<'py>(
    py: Python<'py>,
    labels: &Bound<'py, PyAny>,
    blind: Option<&Bound<'py, PyAny>>,
) -> PyResult<Triples<'py>> {
    let (l, h, w) = plane::<i32>("labels", labels, "int32", None)?;
    let bl = blind
        .map(|b| plane::<bool>("blind", b, "bool", Some((h, w))).map(|t| t.0))
        .transpose()?;
    let p = run_detached(py, move |_| regions::ring_pairs(&l, bl.as_deref(), h, w))?;
    triples(py, p)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(box_filter, m)?)?;
    m.add_function(wrap_pyfunction!(surface_normals_f32, m)?)?;
    m.add_function(wrap_pyfunction!(depth_jumps_f32, m)?)?;
    m.add_function(wrap_pyfunction!(creases, m)?)?;
    m.add_function(wrap_pyfunction!(color_edges, m)?)?;
    m.add_function(wrap_pyfunction!(label_boxes, m)?)?;
    m.add_function(wrap_pyfunction!(pair_counts, m)?)?;
    m.add_function(wrap_pyfunction!(region_contacts, m)?)?;
    m.add_function(wrap_pyfunction!(ring_pairs, m)?)?;
    Ok(())
}
