"""Demonstrations: container validation, file I/O, synthetic data (spec §4.1)."""

from __future__ import annotations

import hashlib
import os

import gdil
import numpy as np
import pytest
from gdil import errors
from gdil.learn import demos as D

START = np.array([0.3, 0.0, 0.5])
GOAL = np.array([0.5, 0.2, 0.2])


def _demo(n=20, quat=False):
    t = np.linspace(0.0, 1.0, n)
    p = np.stack([t, t**2, np.sin(t)], axis=1)
    q = None
    if quat:
        q = np.zeros((n, 4))
        q[:, 0] = np.cos(t / 2)
        q[:, 3] = np.sin(t / 2)
    return D.Demonstration(t, p, q, name="x")


# ------------------------------------------------------------------ container


def test_demonstration_basics():
    d = _demo(quat=True)
    assert len(d) == 20 and d.duration == 1.0
    np.testing.assert_array_equal(d.start, [0, 0, 0])
    assert d.positions.flags.c_contiguous and not d.positions.flags.writeable
    with pytest.raises(ValueError):
        d.positions[0, 0] = 1.0
    assert "20 samples" in repr(d)
    # Input is copied: changing the caller's array does not change the demo.
    t = np.linspace(0, 1, 5)
    p = np.zeros((5, 3))
    dm = D.Demonstration(t, p)
    p[0, 0] = 9.0
    assert dm.positions[0, 0] == 0.0
    assert p.flags.writeable
    # int and Fortran input are accepted.
    D.Demonstration(np.arange(4), np.asfortranarray(np.ones((4, 3), dtype=np.int32)))


@pytest.mark.parametrize(
    "t,p,q,exc,match",
    [
        ([0, 1, 1, 2], np.zeros((4, 3)), None, errors.InvalidInputError, "times: must be strictly"),
        ([0, 2, 1, 3], np.zeros((4, 3)), None, errors.InvalidInputError, r"times\[2\]"),
        ([0, np.nan, 2], np.zeros((3, 3)), None, errors.NonFiniteError, "^times"),
        (
            [0, 1, 2],
            [[0, 0, 0], [np.nan, 0, 0], [0, 0, 0]],
            None,
            errors.NonFiniteError,
            "^positions",
        ),
        ([0, 1, 2], np.zeros((4, 3)), None, errors.ShapeError, "positions has 4 samples"),
        (
            [0, 1, 2],
            np.zeros((3, 2)),
            None,
            errors.ShapeError,
            r"positions must have shape \(n, 3\)",
        ),
        ([0, 1, 2], np.zeros(3), None, errors.ShapeError, "^positions must be 2-D"),
        ([[0, 1, 2]], np.zeros((3, 3)), None, errors.ShapeError, "^times must be 1-D"),
        ([0], np.zeros((1, 3)), None, errors.InvalidInputError, "^times: needs at least 2"),
        ([0, 1], np.zeros((2, 3)), np.ones((2, 3)), errors.ShapeError, "^quat_wxyz must have"),
        ([0, 1], np.zeros((2, 3)), np.ones((2, 4)), errors.InvalidInputError, "unit quaternions"),
        (
            [0, 1],
            np.zeros((2, 3)),
            [[1, 0, 0, 0], [np.inf, 0, 0, 0]],
            errors.NonFiniteError,
            "^quat",
        ),
        (["a", "b"], np.zeros((2, 3)), None, errors.InvalidInputError, "^times: must hold real"),
    ],
)
def test_demonstration_rejects(t, p, q, exc, match):
    with pytest.raises(exc, match=match):
        D.Demonstration(np.asarray(t), p, q)
    assert issubclass(exc, ValueError)


# ---------------------------------------------------------------------- files


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest(), os.stat(path).st_mtime_ns


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
@pytest.mark.parametrize("quat", [False, True])
def test_save_load_round_trip(tmp_path, suffix, quat):
    d = _demo(quat=quat)
    path = D.save(d, tmp_path / f"demo{suffix}")
    before = _digest(path)
    os.chmod(path, 0o444)  # a read-only file still loads (nothing is written)
    e = D.load(path)
    assert _digest(path) == before
    np.testing.assert_array_equal(e.times, d.times)
    np.testing.assert_array_equal(e.positions, d.positions)
    if quat:
        np.testing.assert_array_equal(e.quat_wxyz, d.quat_wxyz)
    else:
        assert e.quat_wxyz is None
    assert e.name == "demo"
    with pytest.raises(FileExistsError, match="overwrite=True"):
        D.save(d, path)
    os.chmod(path, 0o644)
    D.save(d, path, overwrite=True)


def test_load_csv_layouts(tmp_path):
    p = tmp_path / "a.csv"
    p.write_text(" X , t,z,y,gripper\n1,0,3,2,0.1\n\n4,0.5,6,5,0.2\n")
    d = D.load(p)
    np.testing.assert_array_equal(d.times, [0.0, 0.5])
    np.testing.assert_array_equal(d.positions, [[1, 2, 3], [4, 5, 6]])
    q = tmp_path / "q.csv"
    q.write_text("t,x,y,z,qx,qy,qz,qw\n0,0,0,0,0,0,0,1\n1,1,1,1,1,0,0,0\n")
    dq = D.load(q)
    np.testing.assert_array_equal(dq.quat_wxyz, [[1, 0, 0, 0], [0, 1, 0, 0]])


@pytest.mark.parametrize(
    "text,match",
    [
        ("", "empty file"),
        ("0,1,2,3\n1,2,3,4\n", "header must name the columns"),
        ("t,x,y\n0,1,2\n1,2,3\n", r"missing \['z'\]"),
        ("t,x,y,z,qw,qx\n0,1,2,3,1,0\n1,2,3,4,1,0\n", "all of qw,qx,qy,qz"),
        ("t,x,y,z\n0,1,2,3\n1,2,oops,4\n", "line 3: non-numeric"),
        ("t,x,y,z\n0,1,2,3\n1,2,3\n", "line 3 has 3 field"),
        ("t,x,y,z\n0,1,2,3\n0,2,3,4\n", "strictly increasing"),
        ("t,x,y,z\n0,1,2,3\n1,nan,3,4\n", "non-finite"),
    ],
)
def test_load_csv_bad(tmp_path, text, match):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    before = _digest(p)
    with pytest.raises(errors.InvalidInputError, match=match) as info:
        D.load(p)
    assert str(p) in str(info.value)
    assert _digest(p) == before


def test_load_npz_bad_and_paths(tmp_path):
    p = tmp_path / "bad.npz"
    np.savez(p, t=np.arange(3.0), pos=np.zeros((3, 3)))
    with pytest.raises(errors.InvalidInputError, match=r"missing key\(s\) \['positions'\]"):
        D.load(p)
    np.savez(p, t=np.arange(3.0), positions=np.zeros((2, 3)))
    with pytest.raises(errors.ShapeError, match="positions has 2 samples"):
        D.load(p)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(errors.InvalidInputError, match="cannot read"):
        D.load(junk)
    with pytest.raises(FileNotFoundError):
        D.load(tmp_path / "missing.npz")
    with pytest.raises(errors.InvalidInputError, match=r"\.npz or \.csv"):
        D.load(tmp_path / "x.txt")
    with pytest.raises(errors.InvalidInputError, match="must be a Demonstration"):
        D.save(np.zeros(3), tmp_path / "y.npz")


def test_load_dir(tmp_path):
    demos = D.synthetic(START, GOAL, 3, seed=1)
    for k, d in enumerate(demos):
        D.save(d, tmp_path / f"d{k}.npz")
    back = D.load_dir(tmp_path)
    assert [b.name for b in back] == ["d0", "d1", "d2"]
    for a, b in zip(demos, back, strict=True):
        np.testing.assert_array_equal(a.positions, b.positions)
    with pytest.raises(errors.InvalidInputError, match="no file matches"):
        D.load_dir(tmp_path, "*.csv")


# -------------------------------------------------------------- synthetic data


def test_synthetic_reproducible_and_varied():
    a = D.synthetic(START, GOAL, 6, seed=3)
    b = D.synthetic(START, GOAL, 6, seed=3)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.positions, y.positions)
        np.testing.assert_array_equal(x.times, y.times)
    # Demonstration k does not depend on n_demos.
    c = D.synthetic(START, GOAL, 2, seed=3)
    np.testing.assert_array_equal(c[1].positions, a[1].positions)
    # Another seed gives other data; lengths and speeds differ.
    other = D.synthetic(START, GOAL, 6, seed=4)
    assert not np.array_equal(other[0].positions, a[0].positions)
    lengths = {len(x) for x in a}
    assert len(lengths) >= 4
    for x in a:
        assert np.all(np.diff(x.times) > 0)
        np.testing.assert_allclose(np.diff(x.times), 0.01)
        # Start and goal are kept up to the sensor noise (0.5 mm).
        assert np.linalg.norm(x.start - START) < 5e-3
        assert np.linalg.norm(x.goal - GOAL) < 5e-3
    # Different speed profiles: the time of the peak speed differs.
    peaks = [np.argmax(np.linalg.norm(np.diff(x.positions, axis=0), axis=1)) / len(x) for x in a]
    assert np.ptp(peaks) > 0.05


def test_synthetic_minimum_jerk_without_variation():
    (d,) = D.synthetic(
        START, GOAL, 1, time_warp=0, amplitude=0, duration_jitter=0, noise=0, duration=1.0
    )
    assert len(d) == 101
    s = d.times
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    np.testing.assert_allclose(d.positions, START + mj[:, None] * (GOAL - START), atol=1e-12)
    # With via-points: passes through them, rests at both ends.
    via = np.array([[0.4, 0.3, 0.6], [0.6, 0.3, 0.4]])
    (v,) = D.synthetic(
        START, GOAL, 1, via_points=via, time_warp=0, amplitude=0, duration_jitter=0, noise=0
    )
    for p in via:
        assert np.linalg.norm(v.positions - p, axis=1).min() < 0.01
    vel = np.diff(v.positions, axis=0) / 0.01
    assert np.linalg.norm(vel[0]) < 0.01 and np.linalg.norm(vel[-1]) < 0.01
    # Smooth: no jumps between samples.
    assert np.abs(np.diff(v.positions, 2, axis=0)).max() < 1e-3


def test_synthetic_orientations():
    q0 = [1, 0, 0, 0]
    q1 = [0, 1, 0, 0]
    ds = D.synthetic(START, GOAL, 2, orientations=(q0, q1))
    for d in ds:
        np.testing.assert_allclose(np.linalg.norm(d.quat_wxyz, axis=1), 1.0)
        np.testing.assert_allclose(d.quat_wxyz[0], q0, atol=1e-12)
        np.testing.assert_allclose(d.quat_wxyz[-1], q1, atol=1e-12)


@pytest.mark.parametrize(
    "kw,match",
    [
        ({"n_demos": 0}, "^n_demos"),
        ({"n_demos": 2.0}, "^n_demos"),
        ({"duration": -1}, "^duration"),
        ({"rate_hz": 0}, "rate_hz must be > 0"),
        ({"noise": np.nan}, "^noise"),
        ({"time_warp": -0.1}, "^time_warp"),
        ({"via_points": np.zeros((2, 2))}, r"^via_points must have shape \(k, 3\)"),
        ({"via_points": [[np.nan, 0, 0]]}, "^via_points contains"),
        ({"seed": "a"}, "^seed"),
        ({"orientations": ([1, 0, 0, 0],)}, "^orientations"),
        ({"orientations": ([0, 0, 0, 0], [1, 0, 0, 0])}, "zero quaternion"),
    ],
)
def test_synthetic_bad_arguments(kw, match):
    with pytest.raises(errors.InvalidInputError, match=match):
        D.synthetic(START, GOAL, **{"n_demos": 2, **kw})


def test_synthetic_bad_points():
    with pytest.raises(errors.ShapeError, match=r"^start must have shape \(3\)"):
        D.synthetic([0, 0], GOAL)
    with pytest.raises(errors.NonFiniteError, match="^goal"):
        D.synthetic(START, [0, np.inf, 0])


def test_start_equals_goal_is_fine():
    ds = D.synthetic(START, START, 2)
    for d in ds:
        assert np.abs(d.positions - START).max() < 5e-3


# ------------------------------------------------------------------- segments


def test_segment_demos_shapes_and_arcs():
    above = GOAL + [0, 0, 0.1]
    tr = D.segment_demos("transport", above, [0.2, -0.4, 0.25], noise=0)
    for d in tr:
        assert d.positions[:, 2].max() > 0.25 + 0.05  # arcs upwards
    desc = D.segment_demos("grasp_descent", above, GOAL, amplitude=0, noise=0)
    for d in desc:
        np.testing.assert_allclose(d.positions[:, :2], np.broadcast_to(GOAL[:2], (len(d), 2)))
        assert np.all(np.diff(d.positions[:, 2]) <= 1e-12)  # monotone descent
    assert desc[0].name == "grasp_descent#0"
    assert D.SEGMENT_DURATIONS["grasp_descent"] == 1.0
    # The approach comes down from a high start: it bulges over its chord and
    # never climbs above the start.
    high = np.array([0.49, 0.0, 0.6])
    ap = D.segment_demos("approach", high, [0.65, -0.2, 0.12], amplitude=0, noise=0)
    for d in ap:
        assert d.positions[:, 2].max() <= high[2] + 1e-9
    chord_mid = 0.5 * (high[2] + 0.12)
    mid = ap[0].positions[len(ap[0]) // 2]
    assert mid[2] > chord_mid
    flat = D.segment_demos("approach", START, GOAL, arc_height=0, amplitude=0, noise=0)
    line = np.cross(flat[0].positions - START, GOAL - START)
    assert np.abs(line).max() < 1e-12
    with pytest.raises(errors.InvalidInputError, match="^kind"):
        D.segment_demos("wave", START, GOAL)
    # Different kinds draw different variations for one seed.
    a = D.segment_demos("lift", GOAL, above, seed=0)
    b = D.segment_demos("retreat", GOAL, above, seed=0)
    assert not np.array_equal(a[0].positions, b[0].positions)


def test_pick_and_place_chain():
    grasp = np.array([0.5, 0.1, 0.05])
    place = np.array([0.2, -0.4, 0.1])
    task = D.pick_and_place_demos(START, grasp, place, n_demos=3, noise=0)
    assert tuple(task) == D.SEGMENTS
    ends = []
    for kind in D.SEGMENTS:
        demos = task[kind]
        assert len(demos) == 3
        ends.append((demos[0].start, demos[0].goal))
    for (_, e0), (s1, _) in zip(ends, ends[1:], strict=False):
        np.testing.assert_allclose(e0, s1, atol=1e-12)  # segments chain
    np.testing.assert_allclose(ends[0][1], grasp + [0, 0, 0.1], atol=1e-12)
    np.testing.assert_allclose(ends[1][1], grasp, atol=1e-12)
    np.testing.assert_allclose(ends[5][0], place, atol=1e-12)
    with pytest.raises(errors.InvalidInputError, match="^lift_height"):
        D.pick_and_place_demos(START, grasp, place, lift_height=-1)


# ------------------------------------------------------------------ alignment


def test_align_demonstrations():
    demos = D.synthetic(START, GOAL, 5, seed=2)
    t, y = D.align_demonstrations(demos)
    from gdil.learn.dtw import median_reference

    r = median_reference([len(d) for d in demos])
    assert y.shape == (5, len(demos[r]), 3)
    np.testing.assert_allclose(t, np.linspace(0, demos[r].duration, len(demos[r])))
    np.testing.assert_array_equal(y[r], demos[r].positions)
    np.testing.assert_array_equal(y, gdil.align([d.positions for d in demos]))
    # The aligned demos agree with each other far better than the raw resampled ones.
    spread = np.abs(y - y.mean(axis=0)).max()
    assert spread < 0.05
    t1, y1 = D.align_demonstrations(demos, reference=0, window=200)
    assert y1.shape[1] == len(demos[0])
    with pytest.raises(errors.InvalidInputError, match="^demos"):
        D.align_demonstrations([])
    with pytest.raises(errors.InvalidInputError, match=r"^demos\[1\]"):
        D.align_demonstrations([demos[0], np.zeros((4, 3))])
