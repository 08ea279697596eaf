"""The blind judge in the evaluation (issue 24): it drives the loop, the truth scores it."""

from __future__ import annotations

from collections import Counter
from types import SimpleNamespace

import numpy as np
import pytest
from gdil.experiments.judging import Witness, false_picks, truth_outcomes
from gdil.experiments.metrics import ObjectOutcome, TrialResult
from gdil.experiments.trials import TrialSpec, report, run_trials, trial_key
from gdil.plan import TaskLog


class _Truth:
    """The scene's truth of three objects: where each is at the end."""

    def __init__(self, where):
        self.where = where

    def objects(self):
        return {n: "box" for n in self.where}

    def attribute(self, points, candidates):
        return [("a" if p[0, 0] < 0.5 else "b") if p[0, 0] < 0.9 else None for p in points]

    def locate(self, name):
        return self.where[name]


def _outcome(name, ok, reason="", ct=0.1, path=np.nan):
    return ObjectOutcome(name, "object", ok, reason, 0.3, ct, path_length=path)


def test_the_truth_scores_every_real_object():
    truth = _Truth({"a": "basket", "b": "table", "c": "outside"})
    w = Witness(SimpleNamespace(), truth)
    w.seen = {
        "object 1": Counter({"a": 2}),
        "object 2": Counter({"b": 1}),
        "object 3": Counter({None: 3}),
    }
    log = TaskLog(
        outcomes=[
            _outcome("object 1", True, ct=0.2, path=5.0),
            _outcome("object 2", False, "slipped", ct=0.3),
            _outcome("object 3", False, "slipped", ct=0.4),  # a fixture: no real object
        ],
        picks=[SimpleNamespace(object=n) for n in ("object 1", "object 2", "object 3", "object 3")],
    )
    got = {o.name: (o.success, o.reason, o.ct_s) for o in truth_outcomes(log, w)}
    assert got == {
        "a": (True, "", 0.2),
        "b": (False, "slipped", 0.3),
        "c": (False, "dropped outside", 0.0),  # never seen, and gone
    }
    assert truth_outcomes(log, w)[0].path_length == 5.0  # the planned pick's measures
    assert false_picks(log, w) == 2
    assert w.real("object 3") is None and w.real("object 9") is None


def test_keys_and_the_side_by_side_report(tmp_path):
    assert trial_key("", "gdil", 3) == "gdil/3"
    assert trial_key("", "gdil", 3, "blind") == "gdil@blind/3"
    assert trial_key("", "gdil", 3, "blind", "clutter") == "gdil@blind/clutter:3"

    def runner(spec):
        ok = spec.judge == "truth" or spec.seed == 0
        objs = [_outcome("a", True), _outcome("b", ok, "" if ok else "slipped")]
        r = TrialResult(spec.seed, spec.variant, 2, objs, 0.2, 30.0, 0.3, 0.001)
        r.judge, r.picks = spec.judge, 3
        r.false_picks = 1 if spec.judge == "blind" else 0
        r.blind_placed = 2 if spec.judge == "blind" else 0
        return r.to_dict()

    specs = [TrialSpec(s, judge=j) for s in range(2) for j in ("truth", "blind")]
    res = run_trials(specs, tmp_path / "r.jsonl", processes=1, progress=False, runner=runner)
    assert len(res) == 4 and {r.judge for r in res} == {"truth", "blind"}
    text = report(res)
    assert "| gdil | 2 |" in text  # the truth-judged table
    row = next(ln for ln in text.splitlines() if ln.startswith("| gdil | 2 | 100.0"))
    assert "| 75.0 [" in row and "| 100.0 / 50.0 |" in row and "| 1.50 | 2 | 4 / 3 |" in row
    # a rerun skips all four: the judge is part of the key
    again = run_trials(specs, tmp_path / "r.jsonl", processes=1, progress=False, runner=None)
    assert len(again) == 4


@pytest.mark.parametrize("bad", [["oracle"], []])
def test_bench_refuses_unknown_judges(bad):
    from gdil.errors import InvalidInputError
    from gdil.experiments.trials import bench

    with pytest.raises(InvalidInputError, match="judges"):
        bench(1, judges=bad)
