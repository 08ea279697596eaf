"""Determinism, concurrency and Ctrl-C across the Rust–Python boundary (issue 7).

* Every stochastic routine (k-means++/k-means/random EM initialisation, EM,
  A-PSO, the pose optimiser, synthetic demonstrations, random scenes) gives
  bit-identical results for the same seed: run after run, with
  ``RAYON_NUM_THREADS`` = 1 or 2 (fresh subprocesses), and inside a thread pool.
* Every kernel called from 8 Python threads at once returns exactly the serial
  answers (the kernels release the GIL and share no mutable state).
* A long fit/solve interrupted by SIGINT raises ``KeyboardInterrupt`` promptly
  and leaves the estimator usable (subprocesses that signal themselves).
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import textwrap
from concurrent.futures import ThreadPoolExecutor

import gdil
import numpy as np
import pytest

# --------------------------------------------------------------------------- fingerprints


def _digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(np.asarray(a))
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _data(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate(
        [rng.normal(loc=c, scale=0.4, size=(300, 3)) for c in ((0, 0, 0), (3, 0, 1), (0, 3, -1))]
    )


def routines(panda) -> dict:
    """Name → zero-argument callable returning a digest of a seeded stochastic result."""
    X = _data()

    def gmm(init):
        def run():
            g = gdil.GaussianMixture(3, init_params=init, n_init=2, random_state=7).fit(X)
            return _digest(g.weights_, g.means_, g.covariances_, g.lower_bound_, g.n_iter_)

        return run

    def gmr():
        g = gdil.GMR(n_components=3, random_state=3).fit(X)
        return _digest(*g.predict(X[:50, :1], [0], return_covariance=True))

    def pso():
        r = gdil.pso.minimize(
            lambda Z: ((Z - 0.3) ** 2).sum(axis=1), [(-1, 1)] * 4, n_particles=30, seed=5
        )
        return _digest(r.x, r.fun, r.nit, r.nfev)

    def pose_path():
        qs = panda.random_configurations(3, seed=1)
        T = np.stack([panda.fk(q) for q in qs])
        dirs = np.tile([0.0, 0.0, 1.0], (3, 1))
        cfg = gdil.PoseOptimizerConfig(swarm=gdil.SwarmConfig(n_particles=24, max_iter=15, seed=11))
        s = gdil.PoseOptimizer(panda, cfg).solve_path(T, dirs, qs[0])
        return _digest(s.q, s.manipulability)

    def demos():
        ds = gdil.demos.synthetic([0.3, 0.0, 0.2], [0.5, 0.2, 0.1], 5, seed=9)
        return _digest(*[d.positions for d in ds], *[d.times for d in ds])

    def align():
        ds = gdil.demos.synthetic([0.3, 0.0, 0.2], [0.5, 0.2, 0.1], 5, seed=2)
        return _digest(gdil.align([d.positions for d in ds]))

    def dmp():
        ds = gdil.demos.synthetic([0.3, 0.0, 0.2], [0.5, 0.2, 0.1], 4, seed=4)
        Y = gdil.align([d.positions for d in ds])
        t = np.linspace(0, 2.0, Y.shape[1])
        m = gdil.DMP(n_dims=3).imitate(t, Y)
        return _digest(*m.rollout())

    def scene():
        from gdil.sim import random_objects

        return hashlib.sha256(repr(random_objects(4, seed=13)).encode()).hexdigest()

    def robot():
        qs = panda.random_configurations(16, seed=3)
        ik = panda.ik(panda.fk(qs[1]), qs[0])
        return _digest(qs, panda.manipulability(qs, direction=[1.0, 0, 0]), ik.q)

    return {
        "gmm_kmeans++": gmm("k-means++"),
        "gmm_kmeans": gmm("kmeans"),
        "gmm_random": gmm("random"),
        "gmm_random_from_data": gmm("random_from_data"),
        "gmr": gmr,
        "pso": pso,
        "pose_path": pose_path,
        "demos": demos,
        "align": align,
        "dmp": dmp,
        "scene": scene,
        "robot": robot,
    }


@pytest.fixture(scope="module")
def panda():
    return gdil.robots.panda()


@pytest.fixture(scope="module")
def serial(panda):
    return {k: f() for k, f in routines(panda).items()}


def test_same_seed_same_bits_run_after_run(panda, serial):
    again = {k: f() for k, f in routines(panda).items()}
    assert again == serial


_CHILD = textwrap.dedent(
    """
    import json, sys
    sys.path.insert(0, {tests!r})
    import gdil
    from test_determinism import routines
    print(json.dumps({{k: f() for k, f in routines(gdil.robots.panda()).items()}}))
    """
)


def _in_subprocess(threads: int) -> dict:
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
    code = _CHILD.format(tests=os.path.dirname(os.path.abspath(__file__)))
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_thread_count_does_not_change_results(serial):
    one = _in_subprocess(1)
    two = _in_subprocess(2)
    assert one == two
    assert one == serial


def test_thread_pool_gives_serial_results(panda, serial):
    fns = routines(panda)
    names = list(fns) * 2
    with ThreadPoolExecutor(max_workers=8) as ex:
        got = list(ex.map(lambda k: (k, fns[k]()), names))
    for k, v in got:
        assert v == serial[k], k


# --------------------------------------------------------------------------- concurrency


def kernels(panda) -> dict:
    """Deterministic kernel calls (name → callable returning arrays)."""
    rng = np.random.default_rng(0)
    X = _data(1)
    gm = gdil.GaussianMixture(3, random_state=0).fit(X)
    gmr = gdil.GMR.from_mixture(gm)
    a, b = rng.normal(size=(300, 3)), rng.normal(size=(280, 3))
    qs = panda.random_configurations(64, seed=0)
    T = panda.fk(qs[5])
    ds = [rng.normal(size=(n, 3)).cumsum(0) for n in (80, 90, 100)]
    t = np.linspace(0, 1, 100)
    Y = np.cumsum(rng.normal(size=(2, 100, 3)), axis=1) * 0.01
    dmp = gdil.DMP(n_dims=3, n_gmm_components=4).imitate(t, Y)
    opt = gdil.PoseOptimizer(
        panda, gdil.PoseOptimizerConfig(swarm=gdil.SwarmConfig(n_particles=16, max_iter=8))
    )
    return {
        "gmm_fit": lambda: gdil.GaussianMixture(3, random_state=1).fit(X).means_,
        "gmm_score": lambda: gm.score_samples(X),
        "gmm_proba": lambda: gm.predict_proba(X),
        "gmr": lambda: gmr.predict(X[:, :2], [0, 1], return_covariance=True),
        "dtw": lambda: gdil.dtw(a, b),
        "dtw_distance": lambda: gdil.dtw_distance(a, b, window=40),
        "align": lambda: gdil.align(ds),
        "dmp_imitate": lambda: gdil.DMP(n_dims=3, n_gmm_components=4).imitate(t, Y).rollout(),
        "dmp_rollout": lambda: dmp.rollout(goal=[0.1, 0.2, 0.3], integrator="rk4"),
        "fk": lambda: panda.fk(qs),
        "jacobian": lambda: panda.jacobian(qs),
        "mass": lambda: panda.mass_matrix(qs),
        "manip": lambda: panda.manipulability(qs, direction=[0, 0, 1.0]),
        "ik": lambda: panda.ik(T, qs[0]).q,
        "pose": lambda: opt.solve(T, [0, 0, 1.0], qs[0]).q,
    }


def _flat(v):
    if isinstance(v, tuple):
        return tuple(_flat(x) for x in v)
    return np.asarray(v).tobytes() if not np.isscalar(v) else v


def test_eight_threads_match_serial(panda):
    ks = kernels(panda)
    ref = {k: _flat(f()) for k, f in ks.items()}
    jobs = [k for k in ks for _ in range(8)]
    with ThreadPoolExecutor(max_workers=8) as ex:
        got = list(ex.map(lambda k: (k, _flat(ks[k]())), jobs))
    for k, v in got:
        assert v == ref[k], k


def test_kernels_release_the_gil():
    """A Python thread keeps running while a long DTW runs in another."""
    import threading
    import time

    a = np.random.default_rng(0).normal(size=(3000, 3))
    ticks = []
    done = threading.Event()

    def ticker():
        while not done.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    th = threading.Thread(target=ticker)
    th.start()
    t0 = time.perf_counter()
    for _ in range(3):
        gdil.dtw_distance(a, a[::-1].copy())
    elapsed = time.perf_counter() - t0
    done.set()
    th.join()
    # With the GIL held the ticker could not run at all during the calls.
    during = [t for t in ticks if t0 < t < t0 + elapsed]
    assert len(during) > 5


# --------------------------------------------------------------------------- Ctrl-C

_SIGINT = textwrap.dedent(
    """
    import os, signal, sys, threading, time
    import numpy as np
    import gdil

    def fire(delay):
        threading.Timer(delay, lambda: os.kill(os.getpid(), signal.SIGINT)).start()

    def interrupted(fn, delay=0.3):
        fire(delay)
        t0 = time.perf_counter()
        try:
            fn()
        except KeyboardInterrupt:
            return time.perf_counter() - t0
        raise SystemExit("not interrupted: " + repr(fn))

    which = sys.argv[1]
    rng = np.random.default_rng(0)
    if which == "gmm":
        X = rng.normal(size=(200_000, 4))
        small = rng.normal(size=(200, 4))
        gm = gdil.GaussianMixture(3, random_state=0).fit(small)
        before = (gm.means_.copy(), gm.covariances_.copy())
        big = gdil.GaussianMixture(16, max_iter=100_000, tol=0.0, n_init=50, random_state=0)
        dt = interrupted(lambda: big.fit(X))
        assert not hasattr(big, "means_"), "interrupted fit left partial attributes"
        assert (gm.means_ == before[0]).all() and (gm.covariances_ == before[1]).all()
        # the same object fits normally afterwards
        big.max_iter, big.n_init = 5, 1
        big.fit(small)
        assert np.isfinite(big.means_).all()
    elif which == "dtw":
        a = rng.normal(size=(8_000, 3))
        b = a[::-1].copy()
        dt = interrupted(lambda: [gdil.dtw(a, b) for _ in range(1000)])
        assert gdil.dtw_distance(a[:50], a[:60]) >= 0
    elif which == "dtw_distance":
        a = rng.normal(size=(20_000, 3))
        b = a[::-1].copy()
        dt = interrupted(lambda: [gdil.dtw_distance(a, b) for _ in range(1000)])
    elif which == "align":
        ds = [rng.normal(size=(8000 + 10 * i, 3)) for i in range(12)]
        dt = interrupted(lambda: gdil.align(ds))
    elif which == "pose_path":
        panda = gdil.robots.panda()
        qs = panda.random_configurations(400, seed=0)
        T = np.stack([panda.fk(q) for q in qs])
        dirs = np.tile([0.0, 0.0, 1.0], (400, 1))
        swarm = gdil.SwarmConfig(n_particles=200, max_iter=400)
        opt = gdil.PoseOptimizer(panda, gdil.PoseOptimizerConfig(swarm=swarm))
        dt = interrupted(lambda: opt.solve_path(T, dirs, qs[0]), delay=0.5)
        s = opt.solve(T[0], dirs[0], qs[0])
        assert np.isfinite(s.q).all()
    elif which == "pso":
        f = lambda X: (X ** 2).sum(axis=1)
        dt = interrupted(lambda: gdil.pso.minimize(f, [(-1, 1)] * 10, n_particles=500,
                                                   max_iter=10**7, n_stall=10**7, delta=0.0))
    elif which == "dmp":
        t = np.linspace(0, 1, 20_000)
        Y = np.cumsum(rng.normal(size=(10, 20_000, 3)), axis=1) * 1e-3
        d = gdil.DMP(n_dims=3, n_gmm_components=30, gmm_tol=0.0, gmm_max_iter=100_000)
        dt = interrupted(lambda: d.imitate(t, Y))
        d.gmm_max_iter = 5
        d.imitate(t[:200], Y[:, :200])
        assert np.isfinite(d.rollout()[1]).all()
    elif which == "ik":
        panda = gdil.robots.panda()
        qs = panda.random_configurations(2000, seed=0)
        T = panda.fk(qs)
        q0 = np.zeros(7)
        dt = interrupted(lambda: [panda.ik(T, q0, max_iter=500) for _ in range(1000)])
        assert np.isfinite(panda.ik(T[0], q0).q).all()
    print("latency", dt)
    """
)


@pytest.mark.parametrize(
    "which", ["gmm", "dtw", "dtw_distance", "align", "pose_path", "pso", "dmp", "ik"]
)
def test_ctrl_c_interrupts_long_kernels(which):
    out = subprocess.run(
        [sys.executable, "-c", _SIGINT, which], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stdout + out.stderr
    latency = float(out.stdout.split("latency")[-1])
    # the signal fires at 0.3–0.5 s; the kernels poll every 50 ms
    assert latency < 3.0, latency
