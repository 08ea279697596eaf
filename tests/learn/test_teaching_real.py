"""A pick and a place a person taught a Franka Panda by hand (issue 22), when present.

The data are two skills of platonics-delft/franka_learning_from_demonstrations
(``peg_pick.npz``, ``peg_place.npz``; see ``benches/teach_real.py``), not part of gdil:
set ``GDIL_REAL_TEACHING`` to the folder holding them, or the test is skipped. They are
joined into one take by a synthetic transport; the pick and the place are real human
motion at 20 Hz: an approach blended into a slow, creeping descent, a descent of the
place with a 2 s hesitation half way, the gripper opened before the approach.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest
from gdil.geometry import _matrix_from_quat
from gdil.learn.demos import SEGMENTS
from gdil.learn.recording import Recording
from gdil.learn.segmentation import segment

DATA = os.environ.get("GDIL_REAL_TEACHING")
FILES = [Path(DATA or "") / f for f in ("peg_pick.npz", "peg_place.npz")]
pytestmark = pytest.mark.skipif(
    not DATA or not all(f.exists() for f in FILES),
    reason="set GDIL_REAL_TEACHING to a folder with peg_pick.npz and peg_place.npz",
)


def test_a_real_pick_and_place_is_segmented_as_a_person_would():
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benches"))
    from teach_real import join, load_skill

    t, P, Q, W = join(load_skill(FILES[0]), load_skill(FILES[1]))
    T = np.repeat(np.eye(4)[None], len(t), axis=0)
    T[:, :3, 3] = P
    T[:, :3, :3] = [_matrix_from_quat(q / np.linalg.norm(q)) for q in Q]
    rec = Recording(t, np.zeros((len(t), 7)), W, T, name="peg_pick_place")
    seg = segment(rec)
    assert list(seg.boundaries) == list(SEGMENTS)
    assert [e.action for e in seg.ignored_events] == ["open"]  # readying the gripper
    close, open_ = seg.events
    z = P[:, 2]
    b = seg.boundaries
    k = lambda x: min(int(np.searchsorted(t, x)), len(t) - 1)  # noqa: E731
    # the descent ends at the bottom, before the close; it starts at the turn after
    # the approach's rise, within 2 cm of the top of the hand's path before the close
    assert z[k(b["grasp_descent"][1])] < z[: k(close.t0)].min() + 0.002
    assert b["grasp_descent"][1] <= close.t0
    assert z[k(b["grasp_descent"][0])] > z[: k(close.t0)].max() - 0.02
    # lift and retreat reach (within 3 mm) the height the hand rises to
    lift_top = z[k(close.t1) : k(b["transport"][0]) + 1].max()
    assert z[k(b["lift"][1])] > lift_top - 0.003
    assert z[k(b["retreat"][1])] > z[k(open_.t1) :].max() - 0.003
    # the place descent keeps its hesitation (a 2 s stop half way down)
    a, e = k(b["place"][0]), k(b["place"][1])
    still = np.linalg.norm(np.diff(P[a:e], axis=0), axis=1) < 1e-4
    assert still.sum() / 20.0 > 1.5
