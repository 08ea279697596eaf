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
    assert tt[0] == 0.0 and tt[-1] == pytest.approx(t[-1] - t[0])
    assert yy.shape == yd.shape == ydd.shape == (tt.shape[0], 3)
    err = rmse(resample(tt, yy, t - t[0]), mean)
    assert err < 0.02 * path_length(mean), (err, path_length(mean))
    assert np.all(np.isfinite(ydd))


@pytest.mark.parametrize("forcing", FORCINGS)
def test_new_goals_reached_without_overshoot(demos, forcing):
    _, Y = demos
    dmp = _fit(demos, forcing)
    start = Y.mean(0)[0]
    g0 = Y.mean(0)[-1]
    rng = np.random.default_rng(3)
    for _ in range(8):
        offset = rng.normal(size=3)
        offset *= rng.uniform(0.05, 0.30) / np.linalg.norm(offset)
        goal = g0 + offset
        # At t = τ the phase is s = 0.01 and the motion has nearly stopped ...
        _, yy, _, _ = dmp.rollout(start, goal)
        assert np.linalg.norm(yy[-1] - goal) < 2e-3
        # ... after a settling phase (forcing faded out) it rests on the goal.
        _, yy, yd, _ = dmp.rollout(start, goal, duration=1.5 * dmp.tau_)
        assert np.linalg.norm(yy[-1] - goal) < 1e-3
        assert np.linalg.norm(yd[-1]) < 5e-3
        disp = goal - start
        dist = np.linalg.norm(disp)
        u = disp / dist
        overshoot = float(np.max((yy - goal) @ u))
        assert overshoot < 0.05 * dist, (overshoot, dist)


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
    dmp.imitate(t, Y)
    with pytest.raises(ShapeError):
        dmp.rollout(np.zeros(2), np.zeros(3))
    with pytest.raises(InvalidInputError, match="tau"):
        dmp.rollout(tau=-1.0)
    with pytest.raises(InvalidInputError, match="dt"):
        dmp.rollout(dt=0.0)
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
