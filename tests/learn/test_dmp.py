"""gdil.DMP: reproduction, generalisation, temporal scaling, guards, bad input (spec §4.3–4.7)."""

from __future__ import annotations

import gdil
import numpy as np
import pytest
from gdil import DMP
from gdil.errors import InvalidInputError, NonFiniteError, NotFittedError, ShapeError

FORCINGS = ["lwr", "gmr"]


def minjerk(x: np.ndarray) -> np.ndarray:
    return 10 * x**3 - 15 * x**4 + 6 * x**5


def aligned_demos(n_demos=6, n_steps=400, duration=1.5, seed=0, noise=2e-4):
    """Aligned human-like demonstrations on one grid: a minimum-jerk reach
    from A to B with a lateral arc, small amplitude variations and noise."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, duration, n_steps)
    x = t / duration
    a = np.array([0.40, -0.20, 0.35])
    b = np.array([0.55, 0.15, 0.12])
    demos = []
    for _ in range(n_demos):
        aa = a + rng.normal(0, 0.005, 3)
        bb = b + rng.normal(0, 0.005, 3)
        arc = (0.04 + rng.normal(0, 0.004)) * np.sin(np.pi * x) ** 2
        y = aa + (bb - aa) * minjerk(x)[:, None]
        y[:, 2] += arc
        y[:, 0] -= 0.5 * arc
        y += rng.normal(0, noise, y.shape)
        demos.append(y)
    return t, np.stack(demos)


def path_length(y: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(y, axis=0), axis=1).sum())


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    """Eq. 55: root mean squared Euclidean error over the samples."""
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


def resample(t_src, y_src, t_dst):
    return np.stack([np.interp(t_dst, t_src, y_src[:, j]) for j in range(y_src.shape[1])], 1)


@pytest.fixture(scope="module")
def demos():
    return aligned_demos()


def _fit(demos, forcing, **kw):
    t, Y = demos
    try:
        return DMP(n_dims=3, forcing=forcing, **kw).imitate(t, Y)
    except InvalidInputError as exc:  # GMR forcing needs the GMM kernels (branch stats)
        if forcing == "gmr" and "not available" in str(exc):
            pytest.skip("GMR forcing not built in")
        raise


@pytest.mark.parametrize("forcing", FORCINGS)
@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_reproduces_mean_demonstration(demos, forcing, integrator):
    t, Y = demos
    dmp = _fit(demos, forcing, integrator=integrator)
    mean = Y.mean(0)
    tt, yy, yd, ydd = dmp.rollout(mean[0], mean[-1])
    # The default rollout lasts (1 + settle)·τ = 1.5 τ (settling tail).
    assert tt[0] == 0.0 and tt[-1] == pytest.approx(1.5 * (t[-1] - t[0]))
    assert yy.shape == yd.shape == ydd.shape == (tt.shape[0], 3)
    err = rmse(resample(tt, yy, t - t[0]), mean)
    print(f"reproduction RMSE {forcing}/{integrator}: {err * 1e3:.3f} mm")
    assert err < 0.02 * path_length(mean), (err, path_length(mean))
    assert np.all(np.isfinite(ydd))
    t1, _, _, _ = dmp.rollout(mean[0], mean[-1], settle=0.0)
    assert t1[-1] == pytest.approx(t[-1] - t[0])


def _goals(g0, n=8, seed=3):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        offset = rng.normal(size=3)
        offset *= rng.uniform(0.05, 0.30) / np.linalg.norm(offset)
        yield g0 + offset
    for dist in (0.05, 0.30):  # both ends of the range, along the worst axis (x)
        yield g0 + np.array([dist, 0.0, 0.0])


@pytest.mark.parametrize("forcing", FORCINGS)
@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_new_goals_reached_without_overshoot(demos, forcing, integrator):
    """Issue 4: a new goal 5–30 cm away is reached within 1 mm by the default
    rollout (1.5 τ, settling tail included), with no overshoot beyond 5 %."""
    _, Y = demos
    dmp = _fit(demos, forcing, integrator=integrator)
    start = Y.mean(0)[0]
    worst = 0.0
    for goal in _goals(Y.mean(0)[-1]):
        _, yy, yd, _ = dmp.rollout(start, goal)
        err = np.linalg.norm(yy[-1] - goal)
        worst = max(worst, err)
        assert err < 1e-3, err
        assert np.linalg.norm(yd[-1]) < 5e-3
        disp = goal - start
        dist = np.linalg.norm(disp)
        overshoot = float(np.max((yy - goal) @ (disp / dist)))
        assert overshoot < 0.05 * dist, (overshoot, dist)
        # Without the tail the state at t = τ is close but not yet within 1 mm.
        _, y_tau, _, _ = dmp.rollout(start, goal, settle=0.0)
        assert np.linalg.norm(y_tau[-1] - goal) < 3e-3
    print(f"worst goal error {forcing}/{integrator}: {worst * 1e3:.4f} mm")


def test_goal_error_after_new_start(demos):
    dmp = _fit(demos, "lwr")
    start = np.array([0.3, 0.0, 0.5])
    goal = np.array([0.6, 0.25, 0.2])
    _, yy, _, _ = dmp.rollout(start, goal)
    np.testing.assert_allclose(yy[0], start)
    assert np.linalg.norm(yy[-1] - goal) < 1e-3


@pytest.mark.parametrize("factor", [0.5, 2.0])
def test_temporal_scaling(demos, factor):
    dmp = _fit(demos, "lwr")
    t0, y0, yd0, _ = dmp.rollout()
    t1, y1, yd1, _ = dmp.rollout(tau=factor * dmp.tau_)
    assert t1[-1] == pytest.approx(factor * t0[-1])
    # Same path, traversed 1/factor times as fast.
    y1_on_t0 = resample(t1 / factor, y1, t0)
    assert rmse(y1_on_t0, y0) < 1e-3
    assert np.max(np.linalg.norm(yd1, axis=1)) == pytest.approx(
        np.max(np.linalg.norm(yd0, axis=1)) / factor, rel=0.02
    )


def test_goal_equal_start_is_sensible(demos):
    dmp = _fit(demos, "lwr")
    p = np.array([0.5, 0.0, 0.3])
    _, yy, yd, ydd = dmp.rollout(p, p)
    assert np.all(np.isfinite(yy)) and np.all(np.isfinite(ydd))
    np.testing.assert_allclose(yy, np.broadcast_to(p, yy.shape), atol=1e-12)
    # Within a millimetre: a tiny motion that ends at the goal.
    g = p + np.array([5e-4, -3e-4, 2e-4])
    _, yy, _, _ = dmp.rollout(p, g)
    assert np.all(np.isfinite(yy))
    assert np.max(np.linalg.norm(yy - p, axis=1)) < 2e-3
    assert np.linalg.norm(yy[-1] - g) < 1e-4


def test_degenerate_dimension_keeps_demonstrated_shape():
    # z goes up and back down (no net displacement): the guard keeps the arc.
    t = np.linspace(0, 1, 300)
    x = t
    y = np.stack([0.3 * minjerk(x), 0.0 * x, 0.05 * np.sin(np.pi * x) ** 2], 1)
    dmp = DMP(n_dims=3, forcing="lwr").imitate(t, y)
    assert dmp.degenerate_.tolist() == [False, True, True]
    _, yy, _, _ = dmp.rollout(np.zeros(3), np.array([0.3, 0.1, 0.0]))
    assert np.max(yy[:, 2]) == pytest.approx(0.05, abs=0.005)
    assert np.all(np.isfinite(yy))


def _lift_demo(n=500, duration=2.0):
    """A transport-like reach whose z rises only 2 mm net under a 3 cm lift arc."""
    t = np.linspace(0.0, duration, n)
    x = t / duration
    a = np.array([0.40, -0.10, 0.20])
    b = np.array([0.60, 0.10, 0.202])  # z: +2 mm, just above eps_amp = 1 mm
    y = a + (b - a) * minjerk(x)[:, None]
    y[:, 2] += 0.03 * np.sin(np.pi * x) ** 2
    return t, y


@pytest.mark.parametrize("forcing", FORCINGS)
def test_tiny_demonstrated_amplitude_does_not_blow_up(forcing):
    """Issue 4: a dimension demonstrated with a 2 mm displacement (and a 3 cm
    arc) generalised to a 20 cm displacement. Plain Eq. 34 scaling multiplies
    the arc by 100; the widened guard (amp_ratio_min) keeps the path bounded."""
    t, y = _lift_demo()
    start = y[0]
    goal = y[-1] + np.array([0.0, 0.0, 0.198])  # new z displacement: 20 cm
    # Plain spec guard (eps_amp only): the z shape is scaled by 0.2 / 0.002 = 100.
    plain = DMP(forcing=forcing, amp_ratio_min=0.0).imitate(t, y)
    assert not plain.degenerate_[2]
    _, yp, _, _ = plain.rollout(start, goal)
    assert np.max(np.abs(yp[:, 2] - start[2])) > 1.0  # metres of excursion
    # Default: z is under the guard (ratio ≈ 0.06 < 0.5), x and y stay scaled.
    dmp = DMP(forcing=forcing).imitate(t, y)
    assert dmp.degenerate_.tolist() == [False, False, True]
    assert dmp.amplitude_ratio_[2] < 0.1
    _, yy, _, ydd = dmp.rollout(start, goal)
    assert np.all(np.isfinite(yy)) and np.all(np.isfinite(ydd))
    assert np.linalg.norm(yy[-1] - goal) < 1e-3
    # Bounded and sensible: z stays within [start, goal] widened by the
    # demonstrated 3 cm arc (plus 5 mm), x and y never leave their new range.
    lo, hi = min(start[2], goal[2]), max(start[2], goal[2])
    assert yy[:, 2].min() > lo - 0.005 and yy[:, 2].max() < hi + 0.035
    for j in (0, 1):
        a, b = sorted((start[j], goal[j]))
        assert a - 1e-3 < yy[:, j].min() and yy[:, j].max() < b + 1e-3
    # The demonstrated start/goal are still reproduced.
    tt, yr, _, _ = dmp.rollout(y[0], y[-1])
    assert rmse(resample(tt, yr, t), y) < 0.02 * path_length(y)


def test_scaled_dimensions_extent_is_bounded(demos):
    """A spatially scaled dimension's path extent stays below |g − y₀| / amp_ratio_min."""
    _, Y = demos
    dmp = _fit(demos, "lwr")
    start = Y.mean(0)[0]
    rng = np.random.default_rng(11)
    for _ in range(20):
        goal = start + rng.uniform(-0.5, 0.5, 3)
        _, yy, _, _ = dmp.rollout(start, goal)
        extent = yy.max(0) - yy.min(0)
        bound = np.abs(goal - start) / dmp.amp_ratio_min + 2e-3
        scaled = ~dmp.degenerate_
        assert np.all(extent[scaled] <= bound[scaled]), (extent, bound)


def test_em_sample_cap_keeps_the_reproduction(demos):
    """gmm_max_samples (EM on 200 bin means per demonstration) against EM on
    every sample: same reproduction RMSE on a 1,000-step reach (the benchmark's)."""
    n = 1000
    t = np.linspace(0.0, 2.0, n)
    x = t / 2.0
    a, b = np.array([0.40, -0.20, 0.35]), np.array([0.55, 0.15, 0.12])
    y = a + (b - a) * minjerk(x)[:, None]
    y[:, 2] += 0.04 * np.sin(np.pi * x) ** 2
    errs = {}
    for cap in (0, 200):
        dmp = DMP(forcing="gmr", n_basis=50, gmm_max_samples=cap).imitate(t, y)
        tt, yy, _, _ = dmp.rollout(y[0], y[-1])
        errs[cap] = rmse(resample(tt, yy, t), y)
    print(f"RMSE: all samples {errs[0] * 1e3:.3f} mm, cap 200 {errs[200] * 1e3:.3f} mm")
    assert errs[200] <= errs[0] + 5e-5
    # The noisy multi-demonstration case stays well inside the 2 % tolerance.
    tn, Yn = demos
    err = rmse(
        resample(*_fit(demos, "gmr").rollout(Yn.mean(0)[0], Yn.mean(0)[-1])[:2], tn), Yn.mean(0)
    )
    assert err < 0.005 * path_length(Yn.mean(0))


@pytest.mark.parametrize("init", ["time", "phase", "kmeans++"])
def test_gmm_init_options_reproduce(demos, init):
    t, Y = demos
    dmp = _fit(demos, "gmr", gmm_init=init)
    mean = Y.mean(0)
    tt, yy, _, _ = dmp.rollout(mean[0], mean[-1])
    assert rmse(resample(tt, yy, t), mean) < 0.02 * path_length(mean)
    assert len(dmp.gmm_n_iter_) == 3


def test_single_demonstration_is_valid(demos):
    t, Y = demos
    dmp = DMP(forcing="lwr").imitate(t, Y[0])
    assert dmp.n_demos_ == 1
    tt, yy, _, _ = dmp.rollout()
    assert rmse(resample(tt, yy, t - t[0]), Y[0]) < 0.02 * path_length(Y[0])


def test_attributes_and_options(demos):
    t, Y = demos
    dmp = _fit(demos, "lwr", n_basis=20, smoothing="savgol", weight_fit="lstsq")
    assert dmp.weights_.shape == (3, 20)
    assert dmp.forcing_target_.shape == (t.size, 3)
    assert dmp.phase_[0] == 1.0 and dmp.phase_[-1] == pytest.approx(0.01)
    assert dmp.tau_ == pytest.approx(t[-1] - t[0])
    np.testing.assert_allclose(dmp.start_, Y[:, 0].mean(0), atol=1e-3)  # smoothed
    np.testing.assert_allclose(dmp.goal_, Y[:, -1].mean(0), atol=1e-3)
    np.testing.assert_allclose(dmp.centers_[[0, -1]], [1.0, 0.01])
    # normalize_amplitude gives the same weights when amplitudes are identical.
    y = np.repeat(Y[:1], 3, axis=0)
    a = DMP(forcing="lwr").imitate(t, y)
    b = DMP(forcing="lwr", normalize_amplitude=True).imitate(t, y)
    np.testing.assert_allclose(a.rollout()[1], b.rollout()[1], atol=1e-9)
    assert "DMP(" in repr(dmp)
    assert gdil.DMP is DMP
    assert dmp.gmm_n_iter_ == [0, 0, 0]  # LWR forcing: no GMM
    assert dmp.amplitude_ratio_.shape == (3,)
    assert np.all((dmp.amplitude_ratio_ > 0.5) & (dmp.amplitude_ratio_ <= 1.0))
    g = _fit(demos, "gmr")
    assert all(1 <= n <= g.gmm_max_iter for n in g.gmm_n_iter_)


def test_input_is_not_modified(demos):
    t, Y = demos
    t0, Y0 = t.copy(), Y.copy()
    DMP(forcing="lwr", smoothing="savgol").imitate(t, Y)
    np.testing.assert_array_equal(t, t0)
    np.testing.assert_array_equal(Y, Y0)


def test_bad_input(demos):
    t, Y = demos
    dmp = DMP(forcing="lwr")
    with pytest.raises(NotFittedError):
        dmp.rollout()
    with pytest.raises(ShapeError, match="dimension"):
        dmp.imitate(t, [Y[0], Y[1][:, :2]])
    with pytest.raises(ShapeError, match="n_dims"):
        dmp.imitate(t, Y[..., :2])
    with pytest.raises(ShapeError, match="samples"):
        dmp.imitate(t[:-1], Y)
    bad = Y.copy()
    bad[1, 5, 2] = np.nan
    with pytest.raises(NonFiniteError):
        dmp.imitate(t, bad)
    tb = t.copy()
    tb[10] = tb[9]
    with pytest.raises(InvalidInputError, match="strictly increasing"):
        dmp.imitate(tb, Y)
    with pytest.raises(InvalidInputError, match="forcing"):
        DMP(forcing="spline").imitate(t, Y)
    with pytest.raises(InvalidInputError, match="smoothing"):
        DMP(forcing="lwr", smoothing=(10, 3)).imitate(t, Y)
    with pytest.raises(InvalidInputError, match="n_basis"):
        DMP(n_basis=1).imitate(t, Y)
    with pytest.raises(InvalidInputError, match="gmm_init"):
        DMP(gmm_init="median").imitate(t, Y)
    with pytest.raises(InvalidInputError, match="gmm_max_samples"):
        DMP(gmm_max_samples=-1).imitate(t, Y)
    with pytest.raises(InvalidInputError, match="amp_ratio_min"):
        DMP(amp_ratio_min=1.5).imitate(t, Y)
    dmp.imitate(t, Y)
    with pytest.raises(ShapeError):
        dmp.rollout(np.zeros(2), np.zeros(3))
    with pytest.raises(InvalidInputError, match="tau"):
        dmp.rollout(tau=-1.0)
    with pytest.raises(InvalidInputError, match="dt"):
        dmp.rollout(dt=0.0)
    with pytest.raises(InvalidInputError, match="settle"):
        dmp.rollout(settle=-0.5)
    with pytest.raises(NonFiniteError):
        dmp.rollout(goal=np.array([np.nan, 0, 0]))


def test_matches_movement_primitives(demos):
    """Same demonstration, both libraries reproduce it (RMSEs printed with -s)."""
    mp = pytest.importorskip("movement_primitives.dmp")
    t, Y = demos
    y = Y.mean(0)
    ours = DMP(forcing="lwr", n_basis=30).imitate(t, y)
    tt, yy, _, _ = ours.rollout()
    ours_err = rmse(resample(tt, yy, t), y)
    ref = mp.DMP(n_dims=3, execution_time=float(t[-1]), dt=float(t[1] - t[0]), n_weights_per_dim=30)
    ref.imitate(t, y)
    ref.configure(start_y=y[0], goal_y=y[-1])
    tr, yr = ref.open_loop()
    ref_err = rmse(resample(tr, yr, t), y)
    msg = f"gdil {ours_err * 1e3:.3f} mm, movement_primitives {ref_err * 1e3:.3f} mm"
    print("reproduction RMSE:", msg)
    assert ours_err < 0.02 * path_length(y)
    assert ref_err < 0.02 * path_length(y)
    # The two reproductions agree with each other to well under the tolerance.
    assert rmse(resample(tt, yy, t), resample(tr, yr, t)) < 0.02 * path_length(y)
