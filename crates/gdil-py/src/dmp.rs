//! `gdil._core.dmp_imitate` and the fitted `DmpModel` (spec §4.3–4.7).
//! Thin glue: argument conversion and checks; the work is `gdil_core::dmp`.

use gdil_core::dmp::{
    Dmp, DmpConfig, ForcingModel, GmmInit, Integrator, RolloutOptions, WeightFit,
};
use gdil_core::lwr::Basis;
use numpy::PyArrayDyn;
use pyo3::prelude::*;
use pyo3::types::PyDict;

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

fn forcing_name(f: ForcingModel) -> &'static str {
    match f {
        ForcingModel::Gmr => "gmr",
        ForcingModel::Lwr => "lwr",
    }
}

fn weight_fit_name(w: WeightFit) -> &'static str {
    match w {
        WeightFit::Lwr => "lwr",
        WeightFit::LeastSquares => "lstsq",
    }
}

fn gmm_init_name(g: GmmInit) -> &'static str {
    match g {
        GmmInit::TimeSlices => "time",
        GmmInit::PhaseSlices => "phase",
        GmmInit::KMeansPlusPlus => "kmeans++",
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

/// Everything a fitted model holds, as plain Python values (pickle support).
fn model_state<'py>(py: Python<'py>, m: &Dmp) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let c = &m.config;
    d.set_item("n_basis", c.n_basis)?;
    d.set_item("alpha_z", c.alpha_z)?;
    d.set_item("beta_z", c.beta_z)?;
    d.set_item("alpha_s", c.alpha_s)?;
    d.set_item("forcing", forcing_name(c.forcing))?;
    d.set_item("n_gmm_components", c.n_gmm_components)?;
    d.set_item("gmm_reg_covar", c.gmm_reg_covar)?;
    d.set_item("gmm_tol", c.gmm_tol)?;
    d.set_item("gmm_max_iter", c.gmm_max_iter)?;
    d.set_item("gmm_init", gmm_init_name(c.gmm_init))?;
    d.set_item("gmm_max_samples", c.gmm_max_samples)?;
    d.set_item("weight_fit", weight_fit_name(c.weight_fit))?;
    d.set_item("lstsq_ridge", c.lstsq_ridge)?;
    d.set_item("normalize_amplitude", c.normalize_amplitude)?;
    d.set_item("eps_amp", c.eps_amp)?;
    d.set_item("amp_ratio_min", c.amp_ratio_min)?;
    d.set_item("smoothing", c.smoothing)?;
    d.set_item("spatial_scaling", c.spatial_scaling)?;
    d.set_item("dim", m.dim)?;
    d.set_item("centers", m.basis.centers.clone())?;
    d.set_item("widths", m.basis.widths.clone())?;
    d.set_item("weights", m.weights.clone())?;
    d.set_item("tau", m.tau)?;
    d.set_item("start", m.start.clone())?;
    d.set_item("goal", m.goal.clone())?;
    d.set_item("degenerate", m.degenerate.clone())?;
    d.set_item("amplitude_ratio", m.amplitude_ratio.clone())?;
    d.set_item("times", m.times.clone())?;
    d.set_item("phase", m.phase.clone())?;
    d.set_item("forcing_target", m.forcing_target.clone())?;
    d.set_item("mean_demo", m.mean_demo.clone())?;
    d.set_item("gmm_n_iter", m.gmm_n_iter.clone())?;
    Ok(d)
}

fn item<'py, T>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<T>
where
    T: for<'a> FromPyObject<'a, 'py>,
{
    match d.get_item(key)? {
        Some(v) => v.extract::<T>().map_err(Into::into),
        None => Err(invalid("state", format!("missing key {key:?}"))),
    }
}

/// Rebuild a fitted model from [`model_state`], checking every length.
#[pyfunction]
fn _dmp_from_state(state: &Bound<'_, PyDict>) -> PyResult<DmpModel> {
    let config = DmpConfig {
        n_basis: item(state, "n_basis")?,
        alpha_z: item(state, "alpha_z")?,
        beta_z: item(state, "beta_z")?,
        alpha_s: item(state, "alpha_s")?,
        forcing: parse_forcing(&item::<String>(state, "forcing")?)?,
        n_gmm_components: item(state, "n_gmm_components")?,
        gmm_reg_covar: item(state, "gmm_reg_covar")?,
        gmm_tol: item(state, "gmm_tol")?,
        gmm_max_iter: item(state, "gmm_max_iter")?,
        gmm_init: parse_gmm_init(&item::<String>(state, "gmm_init")?)?,
        gmm_max_samples: item(state, "gmm_max_samples")?,
        weight_fit: parse_weight_fit(&item::<String>(state, "weight_fit")?)?,
        lstsq_ridge: item(state, "lstsq_ridge")?,
        normalize_amplitude: item(state, "normalize_amplitude")?,
        eps_amp: item(state, "eps_amp")?,
        amp_ratio_min: item(state, "amp_ratio_min")?,
        smoothing: item(state, "smoothing")?,
        spatial_scaling: item(state, "spatial_scaling")?,
    };
    let dim: usize = item(state, "dim")?;
    let basis = Basis {
        centers: item(state, "centers")?,
        widths: item(state, "widths")?,
    };
    let m = Dmp {
        config,
        dim,
        weights: item(state, "weights")?,
        tau: item(state, "tau")?,
        start: item(state, "start")?,
        goal: item(state, "goal")?,
        degenerate: item(state, "degenerate")?,
        amplitude_ratio: item(state, "amplitude_ratio")?,
        times: item(state, "times")?,
        phase: item(state, "phase")?,
        forcing_target: item(state, "forcing_target")?,
        mean_demo: item(state, "mean_demo")?,
        gmm_n_iter: item(state, "gmm_n_iter")?,
        basis,
    };
    let nb = m.basis.centers.len();
    let nt = m.times.len();
    let ok = dim > 0
        && nb >= 2
        && m.basis.widths.len() == nb
        && m.weights.len() == dim * nb
        && m.start.len() == dim
        && m.goal.len() == dim
        && m.degenerate.len() == dim
        && m.amplitude_ratio.len() == dim
        && m.phase.len() == nt
        && m.forcing_target.len() == nt * dim
        && m.mean_demo.len() == nt * dim
        && m.tau.is_finite()
        && m.tau > 0.0;
    if !ok {
        return Err(invalid(
            "state",
            "inconsistent array lengths: not the state of a fitted DmpModel",
        ));
    }
    Ok(DmpModel { inner: m })
}

#[pymethods]
impl DmpModel {
    /// Pickle support: the model rebuilt from its state, bit for bit.
    fn __reduce__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyDict>,))> {
        let f = py.import("gdil._core")?.getattr("_dmp_from_state")?;
        Ok((f, (model_state(py, &self.inner)?,)))
    }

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
    m.add_function(wrap_pyfunction!(_dmp_from_state, m)?)?;
    Ok(())
}
