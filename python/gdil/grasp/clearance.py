"""Hand clearance: does a top-down grasp's hand come down on a fixture? (issue 24).

The finger check of :class:`~gdil.grasp.detector.GraspDetector` looks at the
planar points of the objects under the two finger pads. In clutter the arm is
also stopped by what the segmentation removed as fixtures (a bin's walls, a
wall along the table, a raised mount): the Panda hand is 0.21 m long along the
jaw axis, so a hand closing across a bin wall or toward a wall lands on its rim
1.6-16 cm above the grasp and the fingers close on air (measured on
``gdil.sim.clutter_scene`` seeds 0-2: about 17 of 32 picks, every one "slipped").

With the check (:meth:`~gdil.grasp.detector.GraspDetector.detect`'s ``fixtures``,
handed over by the task loop from ``Observation.fixture_points``), ``gdil bench
--scenes clutter --trials 4`` (seeds 0-3, 27 objects): SR truth 40.7 -> 51.9 %,
blind 37.0 -> 40.7 %, picks per object (blind) 1.70 -> 1.07; objects the hand
cannot reach top-down (deep in a bin, against a wall) are reported
``ungraspable`` instead of being picked at twice.

The hand is a few boxes in the TCP frame (x = the tool x axis, along the box's
long side; y = the jaw axis; heights above the TCP, toward the wrist), each
swept upward by the straight descent from the pre-grasp pose: a point blocks
the grasp when it lies in a box's footprint and above the box's bottom.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PANDA_HAND", "HandBox", "HandShape", "hand_clearance"]


@dataclass(frozen=True)
class HandBox:
    """One rigid part of the hand in the TCP frame (m).

    Attributes:
        x, y: (low, high) extents along the tool x axis and the jaw (tool y) axis.
        bottom: height of its lowest point above the TCP (negative: below it).
        finger: a finger: ``y`` is measured outward from the inner pad face at
            half the opening (on both sides of the jaw axis), not from the TCP.
    """

    x: tuple[float, float]
    y: tuple[float, float]
    bottom: float
    finger: bool = False


@dataclass(frozen=True)
class HandShape:
    """The parts of a parallel gripper that come down with a top-down grasp."""

    boxes: tuple[HandBox, ...]


#: The Panda hand of ``gdil.sim`` (example-robot-data's collision geoms, measured in
#: the TCP frame): the fingers (the pad to 9.5 mm below the TCP, the finger 26 mm
#: outward from the pad face), the hand (±31.6 mm x ±104 mm, from 37 mm above the TCP)
#: and link 7 (rigid with the hand; from 104 mm above). Link 6 turns with joint 7
#: and is left out.
PANDA_HAND = HandShape(
    (
        HandBox((-0.011, 0.011), (0.0, 0.026), -0.0095, finger=True),
        HandBox((-0.0316, 0.0316), (-0.104, 0.1004), 0.0374),
        HandBox((-0.0439, 0.0439), (-0.0539, 0.0879), 0.1036),
    )
)


def _in_the_way(pose, opening, points, hand: HandShape, margin: float):
    """Per part of ``hand``: (height above the TCP of the points in its way, its bottom)."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    T = np.asarray(pose, dtype=float)
    local = (p - T[:3, 3]) @ T[:3, :3]  # TCP frame: z along the approach (down)
    x, y, up = local[:, 0], local[:, 1], -local[:, 2]
    for b in hand.boxes:
        in_x = (x >= b.x[0] - margin) & (x <= b.x[1] + margin)
        if b.finger:  # both fingers: outward from the pad faces at ±opening/2
            out = np.abs(y) - 0.5 * float(opening)
            in_y = (out >= b.y[0] - margin) & (out <= b.y[1] + margin)
        else:
            in_y = (y >= b.y[0] - margin) & (y <= b.y[1] + margin)
        yield up[in_x & in_y & (up >= b.bottom - margin)], b.bottom


def hand_clearance(
    pose: np.ndarray,
    opening: float,
    points: np.ndarray,
    *,
    hand: HandShape = PANDA_HAND,
    margin: float = 0.005,
) -> tuple[int, float]:
    """(hits, lift) of ``hand`` coming straight down (along the tool z axis) to the TCP
    ``pose`` (4, 4) with the jaws ``opening`` (m) apart, among ``points`` (n, 3), base
    frame.

    hits: the points in the way, inside a part's footprint grown by ``margin`` and above
    its bottom less ``margin`` (a point in the way of two parts counts twice). lift: how
    far above ``pose`` (m) the descent stops on them: the largest height of a hit above
    its part's bottom, plus ``margin``; 0 when nothing is in the way.
    """
    hits, lift = 0, 0.0
    for h, bottom in _in_the_way(pose, opening, points, hand, margin):
        if len(h):
            hits += len(h)
            lift = max(lift, float(h.max()) - bottom + margin)
    return hits, lift
