"""Second-order discrete DMP with a GMM/GMR-modelled forcing term (spec §4.3–4.7).

The numerical work (target forcing term, GMM/GMR, LWR weights, integration)
runs in Rust (:func:`gdil._core.dmp_imitate`); this module validates input and
holds the fitted model.

Model (spec equation numbers):

* transformation system ``τż = α_z(β_z(g − y) − z) + f``, ``τẏ = z`` (Eqs. 31, 33);
* canonical system ``s(t) = exp(−α_s t/τ)`` (Eq. 32);
* forcing term ``f(s) = Φ(s)·w · s(g − y₀)`` with Gaussian kernels (Eqs. 34–35);
* imitation: ``f_target = τ²ÿ − α_z(β_z(g − y) − τẏ)`` per aligned
  demonstration (Eq. 36), GMM over (s, f) and GMR (Eqs. 38–48), LWR weights
  with ``ξ = s(ḡ − ȳ₀)`` (Eqs. 49–50).

Policies (spec §4.6 / §4.3 guards):

* **Amplitude guard** (spec §4.6 item 2, widened; A18). In a dimension where
  the demonstrated ``|ḡ − ȳ₀| < eps_amp`` (1 mm by default), *or* where
  ``|ḡ − ȳ₀|`` is less than ``amp_ratio_min`` (0.5) times the demonstrated
  extent of that dimension (max − min of the mean demonstration), the weights
  are fitted with ``ξ = s`` and the rollout uses ``f = Φ(s)·w · s``: the
  demonstrated excursion is reproduced at its demonstrated size and the
  critically damped spring carries the motion to the new goal. Without the
  ratio test a dimension whose demonstrated displacement is just above
  ``eps_amp`` but which carries a shape (a 2 mm net rise under a 3 cm lift
  arc) would have its shape multiplied by ``(g − y₀)/(ḡ − ȳ₀)`` (×100 for a
  new 20 cm displacement: metres of excursion). With it, a spatially scaled
  dimension's extent is at most ``|g − y₀| / amp_ratio_min``.
  ``amp_ratio_min=0`` restores the plain ``eps_amp`` guard.
* **Settling.** :meth:`DMP.rollout` runs for ``(1 + settle)·τ`` by default
  (``settle = 0.5``): at ``t = τ`` the phase is ``s = 0.01`` but the state
  still carries the forcing-term approximation error times the spatial
  scaling (about 1 mm for goals 30 cm away); past ``τ`` the forcing term fades
  out over ``0.1·τ`` and the spring (time constant ``2τ/α_z``) settles on the
  goal. ``settle=0`` stops at ``τ``.
* **Goal at the start.** In a non-degenerate dimension a new goal equal to (or
  within a millimetre of) the start scales the forcing term by the tiny
  ``g − y₀``: the system stays at (or glides critically damped to) the goal.
  Nothing is divided by ``g − y₀``, so there is no blow-up and no NaN.
* **One demonstration** is a valid input of :meth:`DMP.imitate` (the classic
  DMP); TS-RIL segments need at least two (see :mod:`gdil.tsril`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .. import _core
from .._validation import KeywordConfig, as_float_array
from ..errors import InvalidInputError, NotFittedError, ShapeError

__all__ = ["DMP", "DMPConfig", "as_demonstrations"]

_FORCING = ("gmr", "lwr")
_INTEGRATORS = ("euler", "rk4")
_WEIGHT_FITS = ("lwr", "lstsq")
_GMM_INITS = ("time", "phase", "kmeans++")


def _check_times(t: object) -> np.ndarray:
    t = as_float_array("t", t, ndim=1)
    if t.shape[0] < 3:
        raise InvalidInputError(
            f"t: a demonstration needs at least 3 samples to differentiate twice, got {t.shape[0]}"
        )
    dt = np.diff(t)
    if (dt <= 0).any():
        k = int(np.flatnonzero(dt <= 0)[0])
        raise InvalidInputError(
            f"t: time stamps must be strictly increasing; t[{k + 1}] = {t[k + 1]!r} is not "
            f"after t[{k}] = {t[k]!r} (sort the samples or drop duplicates)"
        )
    return t


def as_demonstrations(Y: object, n_steps: int | None = None, n_dims: int | None = None):
    """Stack one (T, d) demonstration or several aligned ones into (n_demos, T, d).

    A list of arrays is accepted; arrays of different shapes get an error that
    names the offending demonstration. The input is never modified (a float64
    copy is made when needed).
    """
    if isinstance(Y, (list, tuple)) and Y and not np.isscalar(Y[0]):
        arrs = [as_float_array(f"Y[{i}]", y, ndim=2) for i, y in enumerate(Y)]
        ref = arrs[0].shape
        for i, a in enumerate(arrs[1:], start=1):
            if a.shape[1] != ref[1]:
                raise ShapeError(
                    f"Y[{i}] has dimension {a.shape[1]} but Y[0] has {ref[1]}: every "
                    "demonstration must record the same coordinates"
                )
            if a.shape[0] != ref[0]:
                raise ShapeError(
                    f"Y[{i}] has {a.shape[0]} samples but Y[0] has {ref[0]}: align the "
                    "demonstrations to a common grid first (gdil.align)"
                )
        Y = np.stack(arrs)
    else:
        Y = as_float_array("Y", Y, ndim=(2, 3))
        if Y.ndim == 2:
            Y = Y[None]
    if n_steps is not None and Y.shape[1] != n_steps:
        raise ShapeError(
            f"Y must have {n_steps} samples per demonstration to match t, got shape {Y.shape}"
        )
    if n_dims is not None and Y.shape[2] != n_dims:
        raise ShapeError(
            f"Y must have {n_dims} dimensions (n_dims) in its last axis, got shape {Y.shape}"
        )
    if Y.shape[0] == 0:
        raise InvalidInputError("Y: needs at least one demonstration")
    return Y


class DMP:
    """Discrete second-order DMP learned from one or several aligned demonstrations.

    Parameters
    ----------
    n_dims : int
        Number of dimensions d (3 for Cartesian positions).
    n_basis : int
        Number of kernels N_b (spec default 30).
    alpha_z : float
        Spring gain α_z (25).
    beta_z : float or None
        Damper gain β_z; ``None`` means α_z/4 (critical damping, Eq. 31).
    alpha_s : float
        Canonical decay α_s (ln 100: s(τ) = 0.01).
    forcing : {"gmr", "lwr"}
        ``"gmr"`` models the pooled target forcing term with a GMM over (s, f)
        per dimension and regresses it with GMR (Eqs. 38–48, the paper);
        ``"lwr"`` fits the kernel weights to the raw pooled target (ablation).
    n_gmm_components : int
        K_g (8).
    gmm_init : {"time", "phase", "kmeans++"}
        Initialisation of the forcing-term GMM: ``"time"`` (default, the
        spec's §4.5 choice) is Calinon's time-based scheme with K_g equal
        slices of the time grid; ``"phase"`` uses K_g equal-width slices of
        the phase range; ``"kmeans++"`` is the §3.2 scheme (best of 3).
    gmm_max_samples : int
        EM runs on at most this many (s, f) samples per demonstration (200;
        0 = all): a longer grid is cut into this many equal bins and EM sees
        the bin means (GMR is still evaluated at every grid phase). Not in the
        paper; it only bounds the EM cost (reproduction RMSE of the 1,000-step
        benchmark reach 0.445 mm against 0.448 mm without the cap; fit + rollout
        1.5 ms against 3.7 ms).
    dt : float
        Default rollout step (2 ms).
    integrator : {"euler", "rk4"}
        Default rollout integrator.
    normalize_amplitude : bool
        Divide each demonstration's target by its own g_n − y₀,n before pooling
        (A18 option; default: pool raw values).
    smoothing : None, "savgol" or (window, order)
        Savitzky–Golay smoothing of the positions before differentiation
        ("savgol" = window 11, order 3). Assumes a uniform time grid.
    weight_fit : {"lwr", "lstsq"}
        Kernel weights by LWR (Eq. 50) or by global least squares over the
        normalised basis.
    eps_amp : float
        Degenerate-amplitude threshold ε_amp (1e-3, units of Y).
    amp_ratio_min : float
        Amplitude-significance threshold in [0, 1] (0.5): a dimension is
        spatially scaled only if its demonstrated |ḡ − ȳ₀| is at least this
        fraction of its demonstrated extent (see "Amplitude guard" above).
    settle : float
        Default settling tail of :meth:`rollout`, as a fraction of τ (0.5).
    spatial_scaling : bool
        Scale the forcing term by the new g − y₀ (Eq. 34). ``False`` keeps the
        demonstrated amplitude (the spec's "refit w online" option, A22).
    gmm_reg_covar, gmm_tol, gmm_max_iter : float, float, int
        EM settings of the forcing-term GMM (in standardised units).
    lstsq_ridge : float
        Relative ridge of the least-squares weight fit.

    Attributes
    ----------
    weights_ : array, shape (d, n_basis)
    tau_ : float
        Demonstrated duration (the default temporal scaling τ).
    start_, goal_ : array, shape (d,)
        Mean demonstrated start ȳ₀ and goal ḡ.
    forcing_target_ : array, shape (T, d)
        The GMR-regressed (or, with ``forcing="lwr"``, pooled) f̂_target.
    phase_ : array, shape (T,)
        s on the demonstration grid.
    t_ : array, shape (T,)
        Demonstration grid, shifted to start at 0.
    mean_demo_ : array, shape (T, d)
        Mean aligned demonstration.
    degenerate_ : array of bool, shape (d,)
        Dimensions under the amplitude guard (not spatially scaled).
    amplitude_ratio_ : array, shape (d,)
        Demonstrated |ḡ − ȳ₀| over the demonstrated extent, per dimension.
    gmm_n_iter_ : list of int
        EM iterations of each dimension's forcing-term GMM (0 for LWR).
    centers_, widths_ : array, shape (n_basis,)
    """

    def __init__(
        self,
        n_dims: int = 3,
        n_basis: int = 30,
        alpha_z: float = 25.0,
        beta_z: float | None = None,
        alpha_s: float = math.log(100.0),
        forcing: str = "gmr",
        n_gmm_components: int = 8,
        dt: float = 0.002,
        integrator: str = "euler",
        normalize_amplitude: bool = False,
        smoothing: str | tuple[int, int] | None = None,
        weight_fit: str = "lwr",
        eps_amp: float = 1e-3,
        spatial_scaling: bool = True,
        gmm_reg_covar: float = 1e-6,
        gmm_tol: float = 1e-4,
        gmm_max_iter: int = 200,
        lstsq_ridge: float = 1e-10,
        gmm_init: str = "time",
        gmm_max_samples: int = 200,
        amp_ratio_min: float = 0.5,
        settle: float = 0.5,
    ) -> None:
        self.n_dims = n_dims
        self.n_basis = n_basis
        self.alpha_z = alpha_z
        self.beta_z = beta_z
        self.alpha_s = alpha_s
        self.forcing = forcing
        self.n_gmm_components = n_gmm_components
        self.dt = dt
        self.integrator = integrator
        self.normalize_amplitude = normalize_amplitude
        self.smoothing = smoothing
        self.weight_fit = weight_fit
        self.eps_amp = eps_amp
        self.spatial_scaling = spatial_scaling
        self.gmm_reg_covar = gmm_reg_covar
        self.gmm_tol = gmm_tol
        self.gmm_max_iter = gmm_max_iter
        self.lstsq_ridge = lstsq_ridge
        self.gmm_init = gmm_init
        self.gmm_max_samples = gmm_max_samples
        self.amp_ratio_min = amp_ratio_min
        self.settle = settle

    # ------------------------------------------------------------------ checks
    def _smoothing(self) -> tuple[int, int] | None:
        sm = self.smoothing
        if sm is None or sm is False:
            return None
        if sm == "savgol" or sm is True:
            return (11, 3)
        if isinstance(sm, Sequence) and len(sm) == 2 and not isinstance(sm, str):
            w, p = (int(v) for v in sm)
            return (w, p)
        raise InvalidInputError(f"smoothing: must be None, 'savgol' or (window, order), got {sm!r}")

    def _check_params(self) -> None:
        if not isinstance(self.n_dims, (int, np.integer)) or self.n_dims < 1:
            raise InvalidInputError(f"n_dims: must be a positive int, got {self.n_dims!r}")
        if not isinstance(self.n_basis, (int, np.integer)) or self.n_basis < 2:
            raise InvalidInputError(f"n_basis: must be an int ≥ 2, got {self.n_basis!r}")
        if self.forcing not in _FORCING:
            raise InvalidInputError(f"forcing: must be one of {_FORCING}, got {self.forcing!r}")
        if self.integrator not in _INTEGRATORS:
            raise InvalidInputError(
                f"integrator: must be one of {_INTEGRATORS}, got {self.integrator!r}"
            )
        if self.weight_fit not in _WEIGHT_FITS:
            raise InvalidInputError(
                f"weight_fit: must be one of {_WEIGHT_FITS}, got {self.weight_fit!r}"
            )
        if not isinstance(self.n_gmm_components, (int, np.integer)) or self.n_gmm_components < 1:
            raise InvalidInputError(
                f"n_gmm_components: must be a positive int, got {self.n_gmm_components!r}"
            )
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise InvalidInputError(f"dt: must be a finite positive step, got {self.dt!r}")
        if self.gmm_init not in _GMM_INITS:
            raise InvalidInputError(f"gmm_init: must be one of {_GMM_INITS}, got {self.gmm_init!r}")
        if not isinstance(self.gmm_max_samples, (int, np.integer)) or self.gmm_max_samples < 0:
            raise InvalidInputError(
                f"gmm_max_samples: must be an int ≥ 0 (0 = no cap), got {self.gmm_max_samples!r}"
            )
        if not (np.isfinite(self.amp_ratio_min) and 0.0 <= self.amp_ratio_min <= 1.0):
            raise InvalidInputError(f"amp_ratio_min: must be in [0, 1], got {self.amp_ratio_min!r}")
        if not (np.isfinite(self.settle) and self.settle >= 0):
            raise InvalidInputError(f"settle: must be finite and ≥ 0, got {self.settle!r}")

    # --------------------------------------------------------------------- API
    def imitate(self, t: object, Y: object) -> DMP:
        """Learn the DMP from demonstrations.

        Parameters
        ----------
        t : array, shape (T,)
            Strictly increasing time stamps of the (common) grid.
        Y : array, shape (T, d) or (n_demos, T, d), or a list of (T, d) arrays
            One demonstration or several aligned ones (see :func:`gdil.align`).

        Returns
        -------
        self
        """
        self._check_params()
        t = _check_times(t)
        Y = as_demonstrations(Y, n_steps=t.shape[0], n_dims=int(self.n_dims))
        if self.forcing == "gmr" and Y.shape[0] * Y.shape[1] < self.n_gmm_components:
            raise InvalidInputError(
                f"n_gmm_components: {self.n_gmm_components} components need at least as many "
                f"samples, got {Y.shape[0] * Y.shape[1]}"
            )
        beta_z = self.alpha_z / 4.0 if self.beta_z is None else self.beta_z
        model = _core.dmp_imitate(
            t,
            Y,
            n_basis=int(self.n_basis),
            alpha_z=float(self.alpha_z),
            beta_z=float(beta_z),
            alpha_s=float(self.alpha_s),
            forcing=self.forcing,
            n_gmm_components=int(self.n_gmm_components),
            gmm_reg_covar=float(self.gmm_reg_covar),
            gmm_tol=float(self.gmm_tol),
            gmm_max_iter=int(self.gmm_max_iter),
            weight_fit=self.weight_fit,
            lstsq_ridge=float(self.lstsq_ridge),
            normalize_amplitude=bool(self.normalize_amplitude),
            eps_amp=float(self.eps_amp),
            smoothing=self._smoothing(),
            spatial_scaling=bool(self.spatial_scaling),
            gmm_init=self.gmm_init,
            gmm_max_samples=int(self.gmm_max_samples),
            amp_ratio_min=float(self.amp_ratio_min),
        )
        self.model_ = model
        self.weights_ = model.weights
        self.tau_ = model.tau
        self.start_ = model.start
        self.goal_ = model.goal
        self.forcing_target_ = model.forcing_target
        self.phase_ = model.phase
        self.t_ = model.times
        self.mean_demo_ = model.mean_demo
        self.degenerate_ = np.asarray(model.degenerate, dtype=bool)
        self.amplitude_ratio_ = model.amplitude_ratio
        self.gmm_n_iter_ = list(model.gmm_n_iter)
        self.centers_ = model.centers
        self.widths_ = model.widths
        self.n_demos_ = int(Y.shape[0])
        return self

    def _model(self):
        model = getattr(self, "model_", None)
        if model is None:
            raise NotFittedError("this DMP is not fitted yet: call imitate(t, Y) first")
        return model

    def rollout(
        self,
        start: object | None = None,
        goal: object | None = None,
        tau: float | None = None,
        dt: float | None = None,
        integrator: str | None = None,
        duration: float | None = None,
        settle: float | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Generate a motion from ``start`` (at rest) to ``goal`` (spec §4.7).

        Parameters
        ----------
        start, goal : array, shape (d,), optional
            New start y₀ and goal g (default: the demonstrated means).
        tau : float, optional
            Temporal scaling (default: the demonstrated duration ``tau_``); the
            motion's shape takes ``tau`` seconds, plus the settling tail.
        dt : float, optional
            Integration step (default ``self.dt``); shrunk slightly so that the
            last sample is exactly at the end of the duration.
        integrator : {"euler", "rk4"}, optional
        duration : float, optional
            Integrate over [0, duration] (default ``(1 + settle)·tau``). Past
            tau the forcing term fades out linearly over 0.1·tau and the
            critically damped spring settles on the goal.
        settle : float, optional
            Settling tail as a fraction of tau (default ``self.settle`` = 0.5;
            ignored when ``duration`` is given; 0 = stop at tau).

        Returns
        -------
        t : array, shape (n,)
        Y, Yd, Ydd : array, shape (n, d)
            Positions, velocities and accelerations.
        """
        model = self._model()
        d = model.dim
        start = self.start_ if start is None else as_float_array("start", start, shape=(d,))
        goal = self.goal_ if goal is None else as_float_array("goal", goal, shape=(d,))
        if tau is not None and not (np.isfinite(tau) and tau > 0):
            raise InvalidInputError(f"tau: must be a finite positive duration, got {tau!r}")
        dt = self.dt if dt is None else dt
        if not (np.isfinite(dt) and dt > 0):
            raise InvalidInputError(f"dt: must be a finite positive step, got {dt!r}")
        integ = self.integrator if integrator is None else integrator
        if integ not in _INTEGRATORS:
            raise InvalidInputError(f"integrator: must be one of {_INTEGRATORS}, got {integ!r}")
        if duration is not None and not (np.isfinite(duration) and duration > 0):
            raise InvalidInputError(f"duration: must be a finite positive time, got {duration!r}")
        settle = self.settle if settle is None else settle
        if not (np.isfinite(settle) and settle >= 0):
            raise InvalidInputError(f"settle: must be finite and ≥ 0, got {settle!r}")
        return model.rollout(
            start,
            goal,
            tau=None if tau is None else float(tau),
            dt=float(dt),
            integrator=integ,
            duration=None if duration is None else float(duration),
            settle=float(settle),
        )

    def forcing_term(self, s: float, start: object | None = None, goal: object | None = None):
        """The forcing term f(s) of Eq. 34 for a rollout from ``start`` to ``goal``, shape (d,)."""
        model = self._model()
        d = model.dim
        start = self.start_ if start is None else as_float_array("start", start, shape=(d,))
        goal = self.goal_ if goal is None else as_float_array("goal", goal, shape=(d,))
        return model.forcing(float(s), start, goal)

    def __repr__(self) -> str:
        return (
            f"DMP(n_dims={self.n_dims}, n_basis={self.n_basis}, forcing={self.forcing!r}, "
            f"alpha_z={self.alpha_z}, integrator={self.integrator!r})"
        )


@dataclass(frozen=True, repr=False)
class DMPConfig(KeywordConfig):
    """:class:`DMP` keyword arguments as a config (e.g. ``TSRILConfig.dmp``).

    Every field is a keyword argument of :class:`DMP` (see its docstring for
    the meaning); ``None`` leaves it at the DMP's own default, so a config
    holds only what it changes. :meth:`kwargs` gives the arguments to pass.
    Checked on construction with the DMP's own rules.
    """

    n_basis: int | None = None
    alpha_z: float | None = None
    beta_z: float | None = None
    alpha_s: float | None = None
    forcing: str | None = None
    n_gmm_components: int | None = None
    dt: float | None = None
    integrator: str | None = None
    normalize_amplitude: bool | None = None
    smoothing: str | tuple[int, int] | None = None
    weight_fit: str | None = None
    eps_amp: float | None = None
    spatial_scaling: bool | None = None
    gmm_reg_covar: float | None = None
    gmm_tol: float | None = None
    gmm_max_iter: int | None = None
    lstsq_ridge: float | None = None
    gmm_init: str | None = None
    gmm_max_samples: int | None = None
    amp_ratio_min: float | None = None
    settle: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.smoothing, list):  # from YAML / JSON
            object.__setattr__(self, "smoothing", tuple(self.smoothing))
        dmp = DMP(**self.kwargs())
        dmp._check_params()
        dmp._smoothing()
