//! `gdil._core.dmp_imitate` and the fitted `DmpModel` (spec §4.3–4.7).
//! Thin glue: argument conversion and checks; the work is `gdil_core::dmp`.

use gdil_core::dmp::{
    Dmp, DmpConfig, ForcingModel, GmmInit, Integrator, RolloutOptions, WeightFit,
};
use numpy::PyArrayDyn;
use pyo3::prelude::*;

use crate::convert::{extract, run_detached_watched, to_numpy};
use crate::errors::{invalid, shape_err, to_py};

/// A fitted DMP (one segment): weights, τ, demonstrated start and goal.
#[pyclass(frozen, module = "gdil._core")]
pub struct DmpModel {
    inner: Dmp,
}

fn parse_forcing(s: &str) -> PyResult<ForcingModel> {
    match s {
        "gmr" => Ok(ForcingModel::Gmr),
        "lwr" => Ok(ForcingModel::Lwr),
        _ => Err(invalid(
            "forcing",
            format!("must be 'gmr' or 'lwr', got {s:?}"),
        )),
    }
}

fn parse_weight_fit(s: &str) -> PyResult<WeightFit> {
    match s {
        "lwr" => Ok(WeightFit::Lwr),
        "lstsq" => Ok(WeightFit::LeastSquares),
        _ => Err(invalid(
            "weight_fit",
            format!("must be 'lwr' or 'lstsq', got {s:?}"),
        )),
    }
}

fn parse_gmm_init(s: &str) -> PyResult<GmmInit> {
    match s {
        "time" => Ok(GmmInit::TimeSlices),
        "phase" => Ok(GmmInit::PhaseSlices),
        "kmeans++" => Ok(GmmInit::KMeansPlusPlus),
        _ => Err(invalid(
            "gmm_init",
            format!("must be 'time', 'phase' or 'kmeans++', got {s:?}"),
        )),
    }
}

fn parse_integrator(s: &str) -> PyResult<Integrator> {
    match s {
        "euler" => Ok(Integrator::Euler),
        "rk4" => Ok(Integrator::Rk4),
        _ => Err(invalid(
            "integrator",
            format!("must be 'euler' or 'rk4', got {s:?}"),
        )),
    }
}

/// Fit a DMP to aligned demonstrations `Y` (n_demos, T, d) on the grid `t` (T,).
#[pyfunction]
#[pyo3(signature = (
    t, y, *, n_basis = 30, alpha_z = 25.0, beta_z = 6.25, alpha_s = 4.605170185988092,
    forcing = "gmr", n_gmm_components = 8, gmm_reg_covar = 1e-6, gmm_tol = 1e-4,
    gmm_max_iter = 200, weight_fit = "lwr", lstsq_ridge = 1e-10, normalize_amplitude = false,
    eps_amp = 1e-3, smoothing = None, spatial_scaling = true, gmm_init = "time",
    gmm_max_samples = 200, amp_ratio_min = 0.5
))]
#[allow(clippy::too_many_arguments)]
fn dmp_imitate(
    py: Python<'_>,
    t: &Bound<'_, PyAny>,
    y: &Bound<'_, PyAny>,
    n_basis: usize,
    alpha_z: f64,
    beta_z: f64,
    alpha_s: f64,
    forcing: &str,
    n_gmm_components: usize,
    gmm_reg_covar: f64,
    gmm_tol: f64,
    gmm_max_iter: usize,
    weight_fit: &str,
    lstsq_ridge: f64,
    normalize_amplitude: bool,
    eps_amp: f64,
    smoothing: Option<(usize, usize)>,
    spatial_scaling: bool,
    gmm_init: &str,
    gmm_max_samples: usize,
    amp_ratio_min: f64,
) -> PyResult<DmpModel> {
    let t = extract("t", t)?;
    t.require_ndim("t", 1, "(T,)")?;
    let y = extract("Y", y)?;
    let shape = y.require_ndim("Y", 3, "(n_demos, T, d)")?.to_vec();
    if shape[1] != t.data.len() {
        return Err(shape_err(
            "Y",
            &format!("(n_demos, {}, d) to match t", t.data.len()),
            &shape,
        ));
    }
    let config = DmpConfig {
        n_basis,
        alpha_z,
        beta_z,
        alpha_s,
        forcing: parse_forcing(forcing)?,
        n_gmm_components,
        gmm_reg_covar,
        gmm_tol,
        gmm_max_iter,
        weight_fit: parse_weight_fit(weight_fit)?,
        lstsq_ridge,
        normalize_amplitude,
        eps_amp,
        smoothing,
        spatial_scaling,
        gmm_init: parse_gmm_init(gmm_init)?,
        gmm_max_samples,
        amp_ratio_min,
    };
    let (n_demos, dim) = (shape[0], shape[2]);
    // The per-dimension forcing GMMs run on rayon workers: watch for Ctrl-C
    // from the calling thread.
    let inner = run_detached_watched(py, |hook| {
        Dmp::imitate(&t.data, &y.data, n_demos, dim, &config, hook)
    })?;
    Ok(DmpModel { inner })
}

type Arr<'py> = Bound<'py, PyArrayDyn<f64>>;

#[pymethods]
impl DmpModel {
    /// Integrate Eq. 33 from `start` to `goal` over [0, (1 + settle) tau] (or
    /// [0, duration]): returns (t, Y, Yd, Ydd).
    #[pyo3(signature = (
        start, goal, tau = None, dt = 0.002, integrator = "euler", duration = None, settle = 0.5
    ))]
    #[allow(clippy::type_complexity, clippy::too_many_arguments)]
    fn rollout<'py>(
        &self,
        py: Python<'py>,
        start: &Bound<'py, PyAny>,
        goal: &Bound<'py, PyAny>,
        tau: Option<f64>,
        dt: f64,
        integrator: &str,
        duration: Option<f64>,
        settle: f64,
    ) -> PyResult<(Arr<'py>, Arr<'py>, Arr<'py>, Arr<'py>)> {
        let d = self.inner.dim;
        let start = extract("start", start)?;
        let goal = extract("goal", goal)?;
        for (name, a) in [("start", &start), ("goal", &goal)] {
            if a.shape != [d] {
                return Err(shape_err(name, &format!("({d},)"), &a.shape));
            }
        }
        let opts = RolloutOptions {
            tau,
            dt,
            integrator: parse_integrator(integrator)?,
            duration,
            settle,
        };
        let r = to_py(self.inner.rollout(&start.data, &goal.data, &opts))?;
        let (n, d) = (r.n, r.dim);
        Ok((
            to_numpy(py, r.t, &[n])?,
            to_numpy(py, r.y, &[n, d])?,
            to_numpy(py, r.yd, &[n, d])?,
            to_numpy(py, r.ydd, &[n, d])?,
        ))
    }

    /// Forcing term f(s) (Eq. 34) for a rollout from `start` to `goal`, shape (d,).
    fn forcing<'py>(
        &self,
        py: Python<'py>,
        s: f64,
        start: &Bound<'py, PyAny>,
        goal: &Bound<'py, PyAny>,
    ) -> PyResult<Arr<'py>> {
        let start = extract("start", start)?;
        let goal = extract("goal", goal)?;
        let f = to_py(self.inner.forcing(s, &start.data, &goal.data))?;
        to_numpy(py, f, &[self.inner.dim])
    }

    /// Kernel weights, shape (d, n_basis).
    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> PyResult<Arr<'py>> {
        to_numpy(
            py,
            self.inner.weights.clone(),
            &[self.inner.dim, self.inner.basis.len()],
        )
    }
    #[getter]
    fn centers<'py>(&self, py: Python<'py>) -> PyResult<Arr<'py>> {
        let c = self.inner.basis.centers.clone();
        let n = c.len();
        to_numpy(py, c, &[n])
    }
    #[getter]
    fn widths<'py>(&self, py: Python<'py>) -> PyResult<Arr<'py>> {
        let c = self.inner.basis.widths.clone();
        let n = c.len();
        to_numpy(py, c, &[n])
    }
    #[getter]
    fn tau(&self) -> f64 {
        self.inner.tau
    }
    #[getter]
    fn dim(&self) -> usize {
        self.inner.dim
    }
    #[getter]
    fn start<'py>(&self, py: Python<'py>) -> PyResult<Arr<'py>> {
        to_numpy(py, self.inner.start.clone(), &[self.inner.dim])
    }
    #[getter]
    fn goal<'py>(&self, py: Python<'py>) -> PyResult<Arr<'py>> {
        to_numpy(py, self.inner.goal.clone(), &[self.inner.dim])
    }
    #[getter]
    fn degenerate(&self) -> Vec<bool> {
        self.inner.degenerate.clone()
    }
    #[getter]
    fn amplitude_ratio<'py>(&self, py: Python<'py>) -> PyResult<Arr<'py>> {
        to_numpy(py, self.inner.amplitude_ratio.clone(), &[self.inner.dim])
    }
    #[getter]
    fn gmm_n_iter(&self) -> Vec<usize> {
        self.inner.gmm_n_iter.clone()
    }
    #[getter]
    fn times<'py>(&self, py: Python<'py>) -> PyResult<Arr<'py>> {
        let n = self.inner.times.len();
        to_numpy(py, self.inner.times.clone(), &[n])
    }
    #[getter]
    fn phase<'py>(&self, py: Python<'py>) -> PyResult<Arr<'py>> {
        let n = self.inner.phase.len();
        to_numpy(py, self.inner.phase.clone(), &[n])
    }
    #[getter]
    fn forcing_target<'py>(&self, py: Python<'py>) -> PyResult<Arr<'py>> {
        let n = self.inner.times.len();
        to_numpy(py, self.inner.forcing_target.clone(), &[n, self.inner.dim])
    }
    #[getter]
    fn mean_demo<'py>(&self, py: Python<'py>) -> PyResult<Arr<'py>> {
        let n = self.inner.times.len();
        to_numpy(py, self.inner.mean_demo.clone(), &[n, self.inner.dim])
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<DmpModel>()?;
    m.add_function(wrap_pyfunction!(dmp_imitate, m)?)?;
    Ok(())
}
