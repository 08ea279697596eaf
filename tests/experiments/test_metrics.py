"""Metrics (spec §6) and the crash-safe results file of the evaluation harness."""

from __future__ import annotations

import json

import numpy as np
import pytest
from gdil.errors import ShapeError
from gdil.experiments.metrics import ObjectOutcome, TrialResult, summarize, wilson_interval
from gdil.experiments.trials import TrialSpec, load_results, report, run_trials
from gdil.geometry import rmse


def test_rmse_eq55_against_numpy(rng):
    a, b = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    want = np.sqrt(np.mean(np.linalg.norm(a - b, axis=1) ** 2))
    assert rmse(a, b) == pytest.approx(want, rel=1e-12)
    assert rmse(a, a) == 0.0


def test_rmse_rejects_mismatched_shapes():
    with pytest.raises(ShapeError, match="target"):
        rmse(np.zeros((4, 3)), np.zeros((5, 3)))


def _trial(seed, ok=(True, True), variant="gdil"):
    objs = [
        ObjectOutcome(f"o{i}", "box", s, "" if s else "slipped", 0.5, 0.1) for i, s in enumerate(ok)
    ]
    return TrialResult(seed, variant, len(ok), objs, 0.2, 30.0, 0.6, 0.002)


def test_summary_counts_objects_and_tasks():
    s = summarize("gdil", [_trial(0), _trial(1, (True, False))])
    assert s.sr_object == pytest.approx(3 / 4)
    assert s.sr_task == pytest.approx(1 / 2)
    assert s.failures == {"slipped": 1}
    lo, hi = wilson_interval(3, 4)
    assert lo < 0.75 < hi


def test_results_file_streams_and_resumes(tmp_path):
    calls = []

    def runner(spec):
        calls.append(spec.key)
        if spec.seed == 1:
            return TrialResult(spec.seed, spec.variant, 0, error="boom").to_dict()
        return _trial(spec.seed, variant=spec.variant).to_dict()

    path = tmp_path / "results.jsonl"
    specs = [TrialSpec(s) for s in range(3)]
    res = run_trials(specs, path, processes=1, progress=False, runner=runner)
    assert len(res) == 3 and len(path.read_text().splitlines()) == 3
    # A torn last line (crash mid-write) is ignored and the rerun skips finished trials.
    with path.open("a") as fh:
        fh.write('{"seed": 9, "vari')
    res = run_trials(specs, path, processes=1, progress=False, runner=runner)
    assert len(calls) == 3 and len(res) == 3
    assert {r.seed for r in load_results(path)} == {0, 1, 2}
    table = report(res)
    assert "| gdil | 3 |" in table and "error" in table
    json.loads(path.read_text().splitlines()[0])
