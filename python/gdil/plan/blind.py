"""A judge that knows no more than the robot: :class:`BlindJudge` (issue 24).

The loop's :class:`~gdil.plan.environment.Judge` keeps the books of a task:
which detection is which object, and where an object went after a pick. The
simulation's :class:`gdil.sim.SceneJudge` reads both from the simulator's
truth; a robot has no truth. :class:`BlindJudge` keeps the same books from what
a robot observes, so that the loop runs the same on a robot and in simulation:

* **Every detection is an object until proven otherwise.** The task's objects
  are not known beforehand (``discovers = True``): a detection that no object
  still on the table explains is a new object (``"object 1"``, ``"object 2"``,
  …). Detections are tracked across looks by position: each is matched to the
  nearest object still on the table whose last seen centroid lies within
  ``match_radius`` in the table plane (nearest pairs first, one detection per
  object). An object the loop gave up on (its attempts spent, or ungraspable)
  is still matched, so that it is not picked again under a new name; an object
  judged placed is not, so a detection where it stood is something new (what
  was under or behind it). A false object (a fixture, a shadow of the depth
  camera) is proven otherwise by failing its picks: it costs picks, as on a robot.
  An object a failed pick pushed away keeps its name (and its spent attempts):
  it is the nearest new detection of a like footprint within ``moved_radius``.
* **Where a picked object went** (:meth:`locate`), from the pick's evidence
  (:meth:`record_pick`, which the loop calls after every execution):

  1. the gripper (:class:`~gdil.plan.environment.GripperReading`): jaws that
     closed onto their goal held nothing (the grasp missed: still on the
     ``"table"``); jaws that no longer held anything when the arm reached the
     release lost the object on the way (``"table"``: the next look finds it
     where it fell, or it is gone); an execution that stopped (a collision:
     the jaws never opened at the place) left it on the ``"table"`` too;
  2. a second look at the place spot (``place_look``, the environment's
     :meth:`~gdil.plan.environment.Environment.observe` from where the pick
     ended, above the place): the height map of the square ``place_radius``
     around the release point is compared with the previous looks there;
     something at least ``min_place_area`` large that rose by ``place_rise`` is
     the placed object (``"basket"``); nothing means it bounced off (``"outside"``);
  3. without either (an environment with no jaw readings and no depth), the
     pick is taken to have succeeded; the next look at the pick spot corrects
     it (an object still there is seen again, as a new object).

Nothing here imports a simulator; a ROS driver behind the
:class:`~gdil.plan.environment.Environment` seam gets the same judge.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import GdilError, InvalidInputError
from ..perception.camera import backproject, to_base
from .environment import Environment, ExecutionLog, GripperReading, Location

__all__ = ["BlindJudge", "PickEvidence", "Track"]


@dataclass
class Track:
    """One object as the blind judge knows it.

    Attributes:
        name: its name (``"object N"``, in the order first seen).
        position: centroid (3,) of its last detection, base frame (m).
        first_seen: centroid (3,) of its first detection.
        looks: number of looks it was seen in.
        location: where the judge believes it is (``"table"`` until picked).
        picks: the evidence of every pick of it.
        area: its footprint's area in the table plane at its last look (m²).
    """

    name: str
    position: np.ndarray
    first_seen: np.ndarray
    looks: int = 1
    location: Location = "table"
    picks: list[PickEvidence] = field(default_factory=list)
    area: float = 0.0


@dataclass(frozen=True)
class PickEvidence:
    """What the robot observed of one pick, and the verdict drawn from it.

    Attributes:
        grasp: the planned grasp point (3,) (m).
        release: the planned release point (3,) (m), or None.
        closed_on_object: the jaws stopped short of their goal when closing
            (None: no reading).
        held_at_release: the jaws still held something when the arm reached
            the release (None: no reading).
        place_seen: the look at the place spot found something new there (None:
            no look).
        verdict: the :data:`~gdil.plan.environment.Location` judged.
    """

    grasp: np.ndarray
    release: np.ndarray | None
    closed_on_object: bool | None
    held_at_release: bool | None
    place_seen: bool | None
    verdict: Location


def _area(points: np.ndarray, cell: float) -> float:
    """Footprint area (m²) of a point set in the table plane, on a ``cell`` grid."""
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or not len(p):
        return 0.0
    p = p[np.isfinite(p).all(axis=1)]
    return float(len(np.unique(np.floor(p[:, :2] / cell).astype(np.int64), axis=0)) * cell**2)


def _centroid(points: np.ndarray) -> np.ndarray | None:
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        return None
    p = p[np.isfinite(p).all(axis=1)]
    return p.mean(axis=0) if len(p) else None


class BlindJudge:
    """A :class:`~gdil.plan.environment.Judge` from the robot's own observations (module doc).

    Args:
        env: the environment the loop acts in (for the look at the place spot);
            None: no place look.
        match_radius: a detection is the object whose last centroid lies within
            this planar distance (m); farther, it is a new object, unless:
        moved_radius: an object a failed pick left on the table that is no
            longer where it was is the nearest unmatched detection within this
            distance (m) whose footprint is half to twice its own (it was pushed).
        hold_margin: jaws that stop more than this short of their goal gap (m)
            hold something.
        place_look: look at the place spot after every pick that kept hold.
        place_radius: half the side of the square around the release point searched (m;
            about a basket: a released object may tip over and slide).
        place_rise: how much higher than before a cell must be to count (m).
        min_place_area: smallest new area seen there that is the object (m²).
        cell: the place look's height-map cell (m).
        max_objects: at most this many objects are named in one task (a guard
            against a scene that keeps changing under the robot).
    """

    #: The loop keeps looking while this judge names new objects.
    discovers = True

    def __init__(
        self,
        env: Environment | None = None,
        *,
        match_radius: float = 0.04,
        moved_radius: float = 0.15,
        hold_margin: float = 0.003,
        place_look: bool = True,
        place_radius: float = 0.1,
        place_rise: float = 0.01,
        min_place_area: float = 3e-4,
        cell: float = 0.01,
        max_objects: int = 40,
    ) -> None:
        for name, v in (
            ("match_radius", match_radius),
            ("moved_radius", moved_radius),
            ("hold_margin", hold_margin),
            ("place_radius", place_radius),
            ("place_rise", place_rise),
            ("min_place_area", min_place_area),
            ("cell", cell),
        ):
            if not (math.isfinite(v) and v > 0):
                raise InvalidInputError(f"{name}: must be a positive number, got {v!r}")
        if int(max_objects) < 1:
            raise InvalidInputError(f"max_objects: must be ≥ 1, got {max_objects!r}")
        self.env = env
        self.match_radius = float(match_radius)
        self.moved_radius = float(moved_radius)
        self.hold_margin = float(hold_margin)
        self.place_look = bool(place_look) and env is not None
        self.place_radius = float(place_radius)
        self.place_rise = float(place_rise)
        self.min_place_area = float(min_place_area)
        self.cell = float(cell)
        self.max_objects = int(max_objects)
        self.tracks: dict[str, Track] = {}
        self._pending: dict[str, tuple[np.ndarray, np.ndarray | None, ExecutionLog]] = {}
        self._heights: dict[tuple[int, int], float] = {}  # the place spot as last seen

    # ------------------------------------------------------------ the judge
    def objects(self) -> Mapping[str, str]:
        """``{name: "object"}`` of every object seen so far, in the order first seen."""
        return {n: "object" for n in self.tracks}

    def attribute(
        self, points: Sequence[np.ndarray], candidates: Sequence[str]
    ) -> list[str | None]:
        """Match each detection to an object still on the table, or name a new one.

        Returns the candidate's name, None for a detection of an object the loop
        no longer picks (not a candidate, still on the table) or of nothing, or
        the name of a new object.
        """
        cand = set(candidates)
        live = [t for t in self.tracks.values() if t.name in cand or t.location == "table"]
        cents = [_centroid(p) for p in points]
        pairs = []
        for i, c in enumerate(cents):
            if c is None:
                continue
            for t in live:
                d = float(np.hypot(*(c[:2] - t.position[:2])))
                if d <= self.match_radius:
                    pairs.append((d, i, t.name))
        out: list[str | None] = [None] * len(cents)
        used_det: set[int] = set()
        used_track: set[str] = set()
        for _, i, name in sorted(pairs):
            if i in used_det or name in used_track:
                continue
            used_det.add(i)
            used_track.add(name)
            t = self.tracks[name]
            t.position = np.asarray(cents[i], dtype=float)
            t.looks += 1
            if name in cand:
                out[i] = name
        # an object a failed pick pushed away: the nearest unmatched detection of a
        # like footprint within moved_radius is it (its attempts carry on)
        areas = [_area(p, self.cell) for p in points]
        pushed = [t for t in live if t.name not in used_track and t.picks and t.location == "table"]
        pairs = []
        for i, c in enumerate(cents):
            if c is None or i in used_det:
                continue
            for t in pushed:
                d = float(np.hypot(*(c[:2] - t.position[:2])))
                like = t.area > 0 and 0.5 <= areas[i] / t.area <= 2.0
                if d <= self.moved_radius and like:
                    pairs.append((d, i, t.name))
        for _, i, name in sorted(pairs):
            if i in used_det or name in used_track:
                continue
            used_det.add(i)
            used_track.add(name)
            t = self.tracks[name]
            t.position, t.looks = np.asarray(cents[i], dtype=float), t.looks + 1
            if name in cand:
                out[i] = name
        for i, c in enumerate(cents):
            if c is None or i in used_det or len(self.tracks) >= self.max_objects:
                continue
            name = f"object {len(self.tracks) + 1}"
            self.tracks[name] = Track(name, np.asarray(c, float), np.asarray(c, float).copy())
            out[i] = name
        for i, name in enumerate(out):
            if name is not None:
                self.tracks[name].area = areas[i]
        return out

    def record_pick(
        self, name: str, detection: Any, trajectory: Any, execution: ExecutionLog
    ) -> None:
        """The loop executed a pick of ``name``: keep what was planned and measured."""
        g = getattr(detection, "grasp", None)
        grasp = (
            np.array([g.x, g.y, g.z], dtype=float)
            if g is not None
            else (_centroid(detection.points) if detection is not None else None)
        )
        release = None
        events = getattr(trajectory, "gripper_events", None) or []
        path = getattr(trajectory, "ee_path", None)
        opens = [e for e in events if e.action == "open"]
        if opens and path is not None and 0 <= opens[0].index < len(path):
            release = np.asarray(path[opens[0].index], dtype=float)
        if grasp is None:
            grasp = np.full(3, np.nan)
        self._pending[name] = (grasp, release, execution)

    def locate(self, name: str) -> Location:
        """Where ``name`` went after the pick the loop just told of (module doc)."""
        track = self.tracks.get(name)
        if track is None:
            raise InvalidInputError(f"name: {name!r} is no object this judge has seen")
        grasp, release, ex = self._pending.pop(name, (track.position, None, None))
        readings = () if ex is None else tuple(getattr(ex, "gripper", ()))
        close = next((r for r in readings if r.action == "close"), None)
        opened = next((r for r in readings if r.action == "open"), None)
        closed_on = None if close is None else self._blocked(close.after, close)
        held = None if (close is None or opened is None) else self._blocked(opened.before, close)
        seen = None
        stopped = ex is not None and getattr(ex, "failure", None) is not None
        unreleased = bool(readings) and opened is None  # the jaws never opened at the place
        if stopped or unreleased or closed_on is False or held is False:
            # the arm stopped (a collision), the grasp missed, or the object was lost on
            # the way: it is still on the table (the next look finds it where it lies)
            verdict: Location = "table"
        else:
            seen = self._look_at_place(release) if self.place_look else None
            verdict = "outside" if seen is False else "basket"
        track.location = verdict
        track.picks.append(PickEvidence(grasp, release, closed_on, held, seen, verdict))
        return verdict

    # -------------------------------------------------------------- evidence
    def _blocked(self, width: float, close: GripperReading) -> bool:
        """The jaws at ``width`` are held open by something (short of the close's goal)."""
        return bool(width > close.target + self.hold_margin)

    def _look_at_place(self, release: np.ndarray | None) -> bool | None:
        """Look from where the pick ended: did the place spot rise (True), not (False)?

        None when there is no release point, no depth in the look, or the look fails.
        """
        if release is None or self.env is None:
            return None
        try:
            frame = self.env.observe()
        except (GdilError, ValueError, RuntimeError):
            return None
        depth, K, T = frame.depth, frame.intrinsics, frame.T_base_cam
        if depth is None or K is None or T is None:
            return None
        d = np.asarray(depth, dtype=float)
        robot = getattr(frame, "robot_pixels", None)
        if robot is not None and np.shape(robot) == d.shape:
            d = np.where(robot, 0.0, d)
        pts = to_base(backproject(d, K, min_depth=0.1), T)
        near = np.all(np.abs(pts[:, :2] - release[:2]) <= self.place_radius, axis=1)
        pts = pts[near]
        if len(pts) < 10:
            return None
        cells = np.floor(pts[:, :2] / self.cell).astype(np.int64)
        keys, inv = np.unique(cells, axis=0, return_inverse=True)
        top = np.full(len(keys), -np.inf)
        np.maximum.at(top, inv.ravel(), pts[:, 2])
        # Before the first place look, the place surface (most of the window) is the
        # baseline; after it, only cells seen before count (a cell first seen now, e.g.
        # a wall of the basket, is no news).
        first = not self._heights
        floor = float(np.median(top))
        rise = 0
        for k, z in zip(map(tuple, keys), top, strict=True):
            before = self._heights.get(k, floor if first else None)
            if before is not None and z > before + self.place_rise:
                rise += 1
            self._heights[k] = float(z)
        return bool(rise * self.cell**2 >= self.min_place_area)

    # ---------------------------------------------------------------- report
    @property
    def placed(self) -> list[str]:
        """The objects judged to be in the basket."""
        return [t.name for t in self.tracks.values() if t.location == "basket"]
