"""The loop driven by the blind judge, scored by the scene's truth (issue 24).

On a robot, :class:`gdil.plan.BlindJudge` keeps the task's books from the
robot's own looks and gripper readings; in an evaluation the same judge drives
the loop, and the simulator's truth (:class:`gdil.sim.SceneJudge`) only scores
what came of it. :class:`Witness` stands between them: the loop sees the blind
judge alone, while the witness also asks the truth, at every look, which real
object each of the blind judge's detections was (nothing flows back).
:func:`truth_outcomes` then gives one :class:`~gdil.plan.ObjectOutcome` per
real object: in the basket at the end or not, with the failure reason of the
blind judge's objects that were it. A blind object that was no real object
(a fixture, a sliver of depth noise) costs its picks: :func:`false_picks`.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Mapping, Sequence

import numpy as np

from ..plan.blind import BlindJudge
from ..plan.environment import Location
from ..plan.loop import ObjectOutcome, TaskLog
from ..sim.judge import SceneJudge
from .variants import JUDGES

__all__ = ["JUDGES", "Witness", "false_picks", "truth_outcomes"]


class Witness:
    """The blind judge, with the truth watching (module doc); a :class:`gdil.plan.Judge`.

    Attributes:
        seen: ``{blind name: Counter of the real objects it was attributed to}``.
    """

    discovers = True

    def __init__(self, blind: BlindJudge, truth: SceneJudge) -> None:
        self.blind, self.truth = blind, truth
        self.seen: dict[str, Counter] = {}

    def objects(self) -> Mapping[str, str]:
        return self.blind.objects()

    def attribute(
        self, points: Sequence[np.ndarray], candidates: Sequence[str]
    ) -> list[str | None]:
        names = self.blind.attribute(points, candidates)
        real = self.truth.attribute(points, list(self.truth.objects()))
        for n, r in zip(names, real, strict=True):
            if n is not None:
                self.seen.setdefault(n, Counter())[r] += 1
        return names

    def record_pick(self, name, detection, trajectory, execution) -> None:
        self.blind.record_pick(name, detection, trajectory, execution)

    def locate(self, name: str) -> Location:
        return self.blind.locate(name)

    def real(self, name: str) -> str | None:
        """The real object the blind object ``name`` was most often (None: no real object)."""
        c = self.seen.get(name)
        return c.most_common(1)[0][0] if c else None


def truth_outcomes(log: TaskLog, witness: Witness) -> list[ObjectOutcome]:
    """One outcome per real object of the scene, in its order, scored by the truth.

    Success: the object is in the basket at the end. A failure takes the reason
    of the last blind object that was it (``"not detected"`` when none was;
    ``"dropped outside"`` when it lies outside), and the planning measures of
    its last planned pick; the CT is summed over them.
    """
    truth = witness.truth
    by_real: dict[str, list[ObjectOutcome]] = {}
    for o in log.outcomes:
        r = witness.real(o.name)
        if r is not None:
            by_real.setdefault(r, []).append(o)
    out = []
    for name, kind in truth.objects().items():
        mine = by_real.get(name, [])
        where = truth.locate(name)
        planned = [o for o in mine if np.isfinite(o.path_length)]
        base = (planned or mine or [ObjectOutcome(name, kind, False)])[-1]
        if where == "basket":
            reason = ""
        elif where == "outside":
            reason = "dropped outside"
        else:
            failed = [o.reason for o in mine if o.reason]
            reason = failed[-1] if failed else ("not detected" if not mine else "slipped")
        out.append(
            dataclasses.replace(
                base,
                name=name,
                kind=kind,
                success=where == "basket",
                reason=reason,
                ct_s=float(sum(o.ct_s for o in mine)),
            )
        )
    return out


def false_picks(log: TaskLog, witness: Witness) -> int:
    """Picks of blind objects that were no real object."""
    return sum(witness.real(p.object) is None for p in log.picks)
