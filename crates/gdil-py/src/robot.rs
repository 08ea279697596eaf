//! `gdil._core.Chain`: the serial revolute chain of `gdil-core` (FK,
//! Jacobian, CRBA mass matrix, manipulability, DLS IK). Every method takes one
//! configuration `q` of shape (dof,) or a batch `Q` of shape (n, dof) and
//! returns the stacked results; batches run with the GIL released (and in
//! parallel in the core above its size threshold).

use gdil_core::ik::{IkOptions, ik_batch_with};
use gdil_core::kinematics::{Chain, JointSpec};
use gdil_core::manipulability::Kind;
use nalgebra::{Matrix3, Vector3};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use crate::convert::{Owned, extract, run_detached, run_detached_watched, to_numpy};
use crate::errors::{shape_err, to_py};

/// A serial revolute chain built from per-joint arrays (see `gdil.Robot`).
#[pyclass(frozen, name = "Chain", module = "gdil._core")]
pub struct PyChain {
    inner: Chain,
}

impl PyChain {
    /// The core chain, for other bindings (e.g. the pose optimiser takes a
    /// `gdil._core.Chain` argument: `obj.cast::<PyChain>()?.get().chain()`).
    pub fn chain(&self) -> &Chain {
        &self.inner
    }

    /// Wrap a core chain.
    pub fn from_chain(inner: Chain) -> Self {
        PyChain { inner }
    }
}

/// The DLS options of `Robot.ik` and `score_starts` from their keyword arguments, the
/// optional `rest` configuration checked to be `(dof,)`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn ik_options(
    dof: usize,
    damping: f64,
    max_iter: usize,
    pos_tol: f64,
    rot_tol: f64,
    max_step: f64,
    rotation_weight: f64,
    rest: Option<&Bound<'_, PyAny>>,
    null_gain: f64,
) -> PyResult<IkOptions> {
    let rest = match rest {
        None => None,
        Some(r) => {
            let o = extract("rest", r)?;
            need("rest", &o, &[dof], &format!("({dof},)"))?;
            Some(o.data)
        }
    };
    Ok(IkOptions {
        damping,
        max_iter,
        pos_tol,
        rot_tol,
        max_step,
        rotation_weight,
        rest,
        null_gain,
    })
}

fn need(arg: &str, o: &Owned, shape: &[usize], expected: &str) -> PyResult<()> {
    if o.shape != shape {
        return Err(shape_err(arg, expected, &o.shape));
    }
    Ok(())
}

fn m3(d: &[f64]) -> Matrix3<f64> {
    Matrix3::new(d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7], d[8])
}

fn v3(d: &[f64]) -> Vector3<f64> {
    Vector3::new(d[0], d[1], d[2])
}

impl PyChain {
    /// `q` as (dof,) → (data, None) or (n, dof) → (data, Some(n)).
    fn configs(&self, arg: &str, obj: &Bound<'_, PyAny>) -> PyResult<(Vec<f64>, Option<usize>)> {
        let d = self.inner.dof();
        let o = extract(arg, obj)?;
        let expected = format!("({d},) or (n, {d})");
        match o.shape.as_slice() {
            [k] if *k == d => Ok((o.data, None)),
            [n, k] if *k == d => Ok((o.data, Some(*n))),
            _ => Err(shape_err(arg, &expected, &o.shape)),
        }
    }

    fn directions(
        &self,
        obj: Option<&Bound<'_, PyAny>>,
        batch: Option<usize>,
    ) -> PyResult<Option<Vec<f64>>> {
        let Some(obj) = obj else { return Ok(None) };
        let o = extract("direction", obj)?;
        let ok = match (o.shape.as_slice(), batch) {
            ([3], _) => true,
            ([n, 3], Some(b)) => *n == b,
            _ => false,
        };
        if !ok {
            let exp = match batch {
                Some(b) => format!("(3,) or ({b}, 3)"),
                None => "(3,)".to_string(),
            };
            return Err(shape_err("direction", &exp, &o.shape));
        }
        Ok(Some(o.data))
    }
}

fn out_shape(batch: Option<usize>, tail: &[usize]) -> Vec<usize> {
    let mut s = Vec::with_capacity(tail.len() + 1);
    if let Some(n) = batch {
        s.push(n);
    }
    s.extend_from_slice(tail);
    s
}

#[pymethods]
impl PyChain {
    /// Build from per-joint arrays (n joints): `rotations` (n, 3, 3) and
    /// `translations` (n, 3) joint placements in the parent joint frame,
    /// `axes` (n, 3) unit axes in the joint frame, limits (n,) each,
    /// `masses` (n,), `coms` (n, 3) in the joint frame, `inertias` (n, 3, 3)
    /// about the com, and the end-effector offset `ee_rotation` (3, 3),
    /// `ee_translation` (3,) in the last joint frame.
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (rotations, translations, axes, lower, upper, velocity_limits, effort_limits, masses, coms, inertias, ee_rotation, ee_translation))]
    fn new(
        rotations: &Bound<'_, PyAny>,
        translations: &Bound<'_, PyAny>,
        axes: &Bound<'_, PyAny>,
        lower: &Bound<'_, PyAny>,
        upper: &Bound<'_, PyAny>,
        velocity_limits: &Bound<'_, PyAny>,
        effort_limits: &Bound<'_, PyAny>,
        masses: &Bound<'_, PyAny>,
        coms: &Bound<'_, PyAny>,
        inertias: &Bound<'_, PyAny>,
        ee_rotation: &Bound<'_, PyAny>,
        ee_translation: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        let rot = extract("rotations", rotations)?;
        let n = match rot.shape.as_slice() {
            [n, 3, 3] => *n,
            _ => return Err(shape_err("rotations", "(n, 3, 3)", &rot.shape)),
        };
        let tr = extract("translations", translations)?;
        need("translations", &tr, &[n, 3], &format!("({n}, 3)"))?;
        let ax = extract("axes", axes)?;
        need("axes", &ax, &[n, 3], &format!("({n}, 3)"))?;
        let mut vecs = Vec::new();
        for (name, obj) in [
            ("lower", lower),
            ("upper", upper),
            ("velocity_limits", velocity_limits),
            ("effort_limits", effort_limits),
            ("masses", masses),
        ] {
            let o = extract(name, obj)?;
            need(name, &o, &[n], &format!("({n},)"))?;
            vecs.push(o.data);
        }
        let cm = extract("coms", coms)?;
        need("coms", &cm, &[n, 3], &format!("({n}, 3)"))?;
        let ine = extract("inertias", inertias)?;
        need("inertias", &ine, &[n, 3, 3], &format!("({n}, 3, 3)"))?;
        let er = extract("ee_rotation", ee_rotation)?;
        need("ee_rotation", &er, &[3, 3], "(3, 3)")?;
        let et = extract("ee_translation", ee_translation)?;
        need("ee_translation", &et, &[3], "(3,)")?;
        let joints = (0..n)
            .map(|i| JointSpec {
                rotation: m3(&rot.data[9 * i..9 * i + 9]),
                translation: v3(&tr.data[3 * i..3 * i + 3]),
                axis: v3(&ax.data[3 * i..3 * i + 3]),
                lower: vecs[0][i],
                upper: vecs[1][i],
                velocity_limit: vecs[2][i],
                effort_limit: vecs[3][i],
                mass: vecs[4][i],
                com: v3(&cm.data[3 * i..3 * i + 3]),
                inertia: m3(&ine.data[9 * i..9 * i + 9]),
            })
            .collect();
        let inner = to_py(Chain::new(joints, m3(&er.data), v3(&et.data)))?;
        Ok(PyChain { inner })
    }

    /// Number of joints.
    #[getter]
    fn dof(&self) -> usize {
        self.inner.dof()
    }

    /// Lower position limits, shape (dof,).
    #[getter]
    fn lower<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.lower())
    }

    /// Upper position limits, shape (dof,).
    #[getter]
    fn upper<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.upper())
    }

    /// Velocity limits, shape (dof,).
    #[getter]
    fn velocity_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.velocity_limits())
    }

    /// Effort limits, shape (dof,).
    #[getter]
    fn effort_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.effort_limits())
    }

    /// End-effector pose(s): (4, 4) or (n, 4, 4).
    fn fk<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let (qs, b) = self.configs("q", q)?;
        let c = &self.inner;
        let out = run_detached(py, |_| c.fk_batch(&qs))?;
        Ok(to_numpy(py, out, &out_shape(b, &[4, 4]))?.into_any())
    }

    /// Jacobian(s): (6, dof) or (n, 6, dof), rows linear then angular,
    /// world-aligned axes at the end-effector point (pinocchio LOCAL_WORLD_ALIGNED).
    fn jacobian<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let (qs, b) = self.configs("q", q)?;
        let c = &self.inner;
        let out = run_detached(py, |_| c.jacobian_batch(&qs))?;
        Ok(to_numpy(py, out, &out_shape(b, &[6, c.dof()]))?.into_any())
    }

    /// Joint-space mass matrix (CRBA): (dof, dof) or (n, dof, dof).
    fn mass_matrix<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (qs, b) = self.configs("q", q)?;
        let c = &self.inner;
        let out = run_detached(py, |_| c.mass_matrix_batch(&qs))?;
        let d = c.dof();
        Ok(to_numpy(py, out, &out_shape(b, &[d, d]))?.into_any())
    }

    /// Manipulability of `kind` ('dynamic' = D of Eq. 26, 'chiacchio',
    /// 'yoshikawa' = √det(J_v J_vᵀ)); `direction` (3,) or (n, 3) (not needed
    /// for 'yoshikawa'). Returns a float or an (n,) array.
    /// `torque_scaled=True` weights torques by the effort limits
    /// (M → diag(τ_max)⁻¹ M; spec §3.5 option, off by default).
    #[pyo3(signature = (q, direction=None, kind="dynamic", rcond=1e-6, torque_scaled=false))]
    fn manipulability<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        direction: Option<&Bound<'py, PyAny>>,
        kind: &str,
        rcond: f64,
        torque_scaled: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let kind: Kind = to_py(kind.parse())?;
        let (qs, b) = self.configs("q", q)?;
        let dirs = self.directions(direction, b)?;
        let c = &self.inner;
        let out = run_detached(py, |_| {
            c.manipulability_batch_scaled(&qs, dirs.as_deref(), kind, rcond, torque_scaled)
        })?;
        match b {
            None => Ok(out
                .first()
                .copied()
                .unwrap_or(0.0)
                .into_pyobject(py)?
                .into_any()),
            Some(n) => Ok(to_numpy(py, out, &[n])?.into_any()),
        }
    }

    /// `(pose, jacobian, mass, manipulability)` in one pass; the last is None
    /// when `kind` is None.
    #[pyo3(signature = (q, direction=None, kind=None, rcond=1e-6))]
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        direction: Option<&Bound<'py, PyAny>>,
        kind: Option<&str>,
        rcond: f64,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let kind: Option<Kind> = match kind {
            None => None,
            Some(k) => Some(to_py(k.parse())?),
        };
        let (qs, b) = self.configs("q", q)?;
        let dirs = self.directions(direction, b)?;
        let c = &self.inner;
        let d = c.dof();
        let st = run_detached(py, |_| c.evaluate_batch(&qs, dirs.as_deref(), kind, rcond))?;
        let pose = to_numpy(py, st.poses, &out_shape(b, &[4, 4]))?.into_any();
        let jac = to_numpy(py, st.jacobians, &out_shape(b, &[6, d]))?.into_any();
        let mass = to_numpy(py, st.masses, &out_shape(b, &[d, d]))?.into_any();
        let man = match (kind, b) {
            (None, _) => py.None().into_bound(py),
            (Some(_), None) => st
                .manipulability
                .first()
                .copied()
                .unwrap_or(0.0)
                .into_pyobject(py)?
                .into_any(),
            (Some(_), Some(n)) => to_numpy(py, st.manipulability, &[n])?.into_any(),
        };
        PyTuple::new(py, [pose, jac, mass, man])
    }

    /// Damped-least-squares IK to `target` (4, 4) or (n, 4, 4) from `q0`
    /// (dof,) or (n, dof). Returns `(q, converged, position_error,
    /// orientation_error, iterations)` (scalars or stacked arrays).
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (target, q0, damping=0.05, max_iter=300, pos_tol=1e-4, rot_tol=1e-3, max_step=0.2, rotation_weight=1.0, rest=None, null_gain=0.0))]
    fn ik<'py>(
        &self,
        py: Python<'py>,
        target: &Bound<'py, PyAny>,
        q0: &Bound<'py, PyAny>,
        damping: f64,
        max_iter: usize,
        pos_tol: f64,
        rot_tol: f64,
        max_step: f64,
        rotation_weight: f64,
        rest: Option<&Bound<'py, PyAny>>,
        null_gain: f64,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let t = extract("target", target)?;
        let b = match t.shape.as_slice() {
            [4, 4] => None,
            [n, 4, 4] => Some(*n),
            _ => return Err(shape_err("target", "(4, 4) or (n, 4, 4)", &t.shape)),
        };
        let (q0s, qb) = self.configs("q0", q0)?;
        let d = self.inner.dof();
        if let Some(nq) = qb
            && Some(nq) != b
        {
            let exp = format!("({d},) or ({}, {d})", b.unwrap_or(1));
            return Err(shape_err("q0", &exp, &[nq, d]));
        }
        let opts = ik_options(
            d,
            damping,
            max_iter,
            pos_tol,
            rot_tol,
            max_step,
            rotation_weight,
            rest,
            null_gain,
        )?;
        let c = &self.inner;
        // Large batches run on rayon workers: watch for Ctrl-C from this thread.
        let n_targets = t.data.len() / 16;
        let res = if n_targets >= 64 {
            run_detached_watched(py, |hook| ik_batch_with(c, &t.data, &q0s, &opts, hook))?
        } else {
            run_detached(py, |hook| ik_batch_with(c, &t.data, &q0s, &opts, hook))?
        };
        let mut qs = Vec::with_capacity(res.len() * d);
        for r in &res {
            qs.extend_from_slice(&r.q);
        }
        let q_out = to_numpy(py, qs, &out_shape(b, &[d]))?.into_any();
        match b {
            None => {
                let r = res
                    .first()
                    .ok_or_else(|| shape_err("target", "(4, 4)", &[0]))?;
                PyTuple::new(
                    py,
                    [
                        q_out,
                        r.converged.into_pyobject(py)?.to_owned().into_any(),
                        r.position_error.into_pyobject(py)?.into_any(),
                        r.orientation_error.into_pyobject(py)?.into_any(),
                        r.iterations.into_pyobject(py)?.into_any(),
                    ],
                )
            }
            Some(_) => {
                let conv: Vec<bool> = res.iter().map(|r| r.converged).collect();
                let pe: Vec<f64> = res.iter().map(|r| r.position_error).collect();
                let oe: Vec<f64> = res.iter().map(|r| r.orientation_error).collect();
                let it: Vec<i64> = res.iter().map(|r| r.iterations as i64).collect();
                PyTuple::new(
                    py,
                    [
                        q_out,
                        PyArray1::from_vec(py, conv).into_any(),
                        PyArray1::from_vec(py, pe).into_any(),
                        PyArray1::from_vec(py, oe).into_any(),
                        PyArray1::from_vec(py, it).into_any(),
                    ],
                )
            }
        }
    }

    fn __repr__(&self) -> String {
        format!("Chain(dof={})", self.inner.dof())
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyChain>()?;
    Ok(())
}
