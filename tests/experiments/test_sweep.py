"""Setting sweeps on serial / process / Ray backends (issue 8).

One local Ray instance (2 CPUs) is shared by the module; it is started only
when a Ray test runs. The Ray and process backends must give the serial
backend's rows (CT, wall time and host aside); a worker killed mid-trial is
retried, and when it keeps dying its trial is recorded as failed exactly once.
"""

from __future__ import annotations

import functools
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from gdil import cli
from gdil.experiments.metrics import ObjectOutcome, TrialResult, without_wall_clock
from gdil.experiments.sweep import (
    SweepConfigError,
    apply_settings,
    load_sweep,
    parse_sweep,
    run_sweep,
    valid_keys,
    write_summary,
)
from gdil.experiments.trials import (
    VARIANTS,
    BackendUnavailableError,
    ProcessBackend,
    RayBackend,
    TrialSpec,
    load_results,
    make_backend,
    run_trials,
)

ROOT = Path(__file__).resolve().parents[2]

# The smallest real sweep: one object per scene, two PSO swarm sizes, three seeds.
TINY = {
    "name": "tiny",
    "seeds": 3,
    "objects": 1,
    "grid": {"pso.n_particles": [16, 24]},
    "settings": [{"pso.max_iter": 30}],
}


# ------------------------------------------------------------------ helpers
def _fake_row(spec: TrialSpec) -> dict:
    objs = [ObjectOutcome("o0", "box", spec.seed % 2 == 0, "" if spec.seed % 2 == 0 else "slipped")]
    r = TrialResult(spec.seed, spec.variant, 1, objs, 0.1, 2.0, 0.5, 0.001)
    r.setting, r.settings, r.host = spec.setting, dict(spec.settings), "test"
    return r.to_dict()


def fake_runner(spec: TrialSpec) -> dict:
    return _fake_row(spec)


def dying_runner(marker_dir: str, victim: int, always: bool, spec: TrialSpec) -> dict:
    """Kill the worker process on the victim's first attempt (or on every attempt)."""
    if spec.seed == victim:
        marker = Path(marker_dir) / f"attempt-{spec.setting}-{spec.seed}-{os.getpid()}"
        first = not any(Path(marker_dir).glob(f"attempt-{spec.setting}-{spec.seed}-*"))
        marker.touch()
        if always or first:
            os._exit(3)
    return _fake_row(spec)


def _specs(n: int = 6) -> list[TrialSpec]:
    return [TrialSpec(s, "gdil", 1, 1, "a", {"pso.n_particles": 8}) for s in range(n)]


def _rows(path: Path) -> dict[str, dict]:
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:  # a torn line of a crash mid-write
            continue
    keys = [f"{r['setting']}/{r['variant']}/{r['seed']}" for r in rows]
    assert len(keys) == len(set(keys)), "a trial was recorded twice"
    return dict(zip(keys, rows, strict=True))


@pytest.fixture(scope="module")
def ray_session():
    if importlib.util.find_spec("ray") is None:  # not importorskip: init_ray imports it
        pytest.skip("ray is not installed (pip install 'gdil[ray]')")
    from gdil.experiments.trials import init_ray

    ray = init_ray(num_cpus=2)
    # The test module's runners are not importable in Ray's workers: ship them by value.
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def serial_rows(tmp_path_factory):
    """The tiny sweep on the serial backend (real pipeline), once per module."""
    out = tmp_path_factory.mktemp("serial")
    run_sweep(parse_sweep(TINY), out, backend="serial", progress=False, summary=False)
    return _rows(out / "results.jsonl")


# ---------------------------------------------------------------- config keys
def test_setting_keys_map_onto_the_real_config_fields():
    keys = valid_keys()
    assert {"f_s", "k_max", "l_max"} <= set(keys["grasp"])
    assert {"n_particles", "omega_max", "w_manipulability", "w_pose"} <= set(keys["pso"])
    assert "n_basis" in keys["dmp"] and "use_dtw" in keys["tsril"]
    gcfg, gc, tc = apply_settings(
        "no-dtw",
        {
            "grasp.f_s": 1.5,
            "grasp.workspace": [0.1, 0.9, -0.3, 0.3],
            "pso.n_particles": 40,
            "dmp.n_basis": 15,
            "tsril.n_wp": 12,
            "gdil.max_attempts": 1,
        },
    )
    assert gc.f_s == 1.5 and gc.workspace == (0.1, 0.9, -0.3, 0.3)
    assert tc.optimizer.swarm.n_particles == 40 and tc.dmp.n_basis == 15 and tc.n_wp == 12
    assert tc.use_dtw is False  # the variant's own change survives the overrides
    assert gcfg.max_attempts == 1


@pytest.mark.parametrize(
    ("doc", "match"),
    [
        ({"seeds": 2, "grid": {"grasp.fs": [1.0]}}, r"grasp has no field 'fs'.*f_s, k_max"),
        ({"seeds": 2, "grid": {"planner.x": [1]}}, r"NAMESPACE one of \['dmp', 'gdil'"),
        ({"seeds": 2, "grid": {"f_s": [1]}}, "expected NAMESPACE.FIELD"),
        ({"seeds": 2, "settings": [{"pso.particles": 3}]}, "valid pso.* fields: n_particles"),
        ({"seeds": 2, "seed": 4}, r"unknown top-level key\(s\) \['seed'\]; valid keys: name"),
        ({"grid": {"grasp.f_s": [1.0]}}, "seeds: missing"),
        ({"seeds": 0}, "count must be ≥ 1"),
        ({"seeds": [1, 1]}, "duplicated seeds"),
        ({"seeds": 2, "objects": 9}, "1 <= LO <= HI <= 6"),
        ({"seeds": 2, "variants": ["gdil", "nope"]}, "unknown variant 'nope'"),
        ({"seeds": 2, "grid": {"grasp.f_s": [-1.0]}}, "f_s: must be > 0"),
        ({"seeds": 2, "settings": [{"id": "a"}, {"id": "a"}]}, "duplicate setting id 'a'"),
        ({"seeds": 2, "grid": {"grasp.f_s": [1]}, "settings": [{"grasp.f_s": 2}]}, "also on"),
        ([1, 2], "must be a mapping"),
    ],
)
def test_bad_configs_are_rejected_before_anything_runs(doc, match):
    with pytest.raises(SweepConfigError, match=match):
        parse_sweep(doc)


def test_grid_times_list_times_seeds():
    cfg = parse_sweep(
        {
            "seeds": {"first": 10, "count": 2},
            "objects": "2-3",
            "variants": ["gdil", "no-dtw"],
            "grid": {"grasp.f_s": [1.0, 1.5], "grasp.k_max": 6},
            "settings": [{"id": "big", "pso.n_particles": 60}, {"dmp.n_basis": 10}],
        }
    )
    assert cfg.seeds == (10, 11) and (cfg.min_objects, cfg.max_objects) == (2, 3)
    assert len(cfg.settings) == 2 * 2 * 2  # settings × grid points × variants
    ids = {s.id for s in cfg.settings}
    assert "big,grasp.f_s=1.0,grasp.k_max=6" in ids
    assert "dmp.n_basis=10,grasp.f_s=1.5,grasp.k_max=6" in ids
    specs = cfg.specs()
    assert len(specs) == 16 and len({s.key for s in specs}) == 16
    assert [s.seed for s in specs[:8]] == [10] * 8  # seed-major: partial sweeps stay balanced


def test_example_config_and_cli_errors(tmp_path, capsys):
    pytest.importorskip("yaml")
    cfg = load_sweep(ROOT / "examples" / "sweep_fs.yaml")
    assert len(cfg.settings) == 6 and len(cfg.seeds) == 20
    bad = tmp_path / "bad.yaml"
    bad.write_text("seeds: 2\ngrid:\n  grasp.k_maxx: [4]\n")
    assert cli.main(["sweep", str(bad), "--backend", "serial"]) == 2
    err = capsys.readouterr().err
    assert "grasp has no field 'k_maxx'" in err and "k_max" in err


# -------------------------------------------------------- resume and summary
def test_interrupted_sweep_resumes_without_loss_or_duplicates(tmp_path):
    path = tmp_path / "results.jsonl"
    specs = _specs(6)
    calls: list[str] = []

    def interrupted(spec):
        if len(calls) == 3:
            raise KeyboardInterrupt
        calls.append(spec.key)
        return _fake_row(spec)

    with pytest.raises(KeyboardInterrupt):
        run_trials(specs, path, backend="serial", progress=False, runner=interrupted)
    assert len(load_results(path)) == 3
    with path.open("a") as fh:  # a torn line of a crash mid-write
        fh.write('{"seed": 4, "setti')
    calls.clear()
    res = run_trials(specs + specs[:2], path, backend="serial", progress=False, runner=fake_runner)
    assert len(res) == 6 and sorted(r.seed for r in res) == list(range(6))
    res = run_trials(specs, path, backend="serial", progress=False, runner=interrupted)
    assert calls == []  # nothing left to run
    assert len(_rows(path)) == 6


def test_retry_failed_reruns_only_the_crashed_trials(tmp_path):
    path = tmp_path / "results.jsonl"
    specs = _specs(4)

    def crashing(spec):
        if spec.seed == 2:
            row = TrialResult(spec.seed, spec.variant, 0, error="worker died", setting="a")
            return row.to_dict()
        return _fake_row(spec)

    run_trials(specs, path, backend="serial", progress=False, runner=crashing)
    assert path.read_text().count("\n") == 4 and "\n\n" not in path.read_text()
    res = run_trials(specs, path, backend="serial", progress=False, runner=fake_runner)
    assert [r.seed for r in res if r.error] == [2]  # a plain rerun keeps the recorded failure
    calls = []

    def counting(spec):
        calls.append(spec.seed)
        return _fake_row(spec)

    res = run_trials(
        specs, path, backend="serial", progress=False, runner=counting, retry_failed=True
    )
    assert calls == [2] and not any(r.error for r in res)
    assert len(_rows(path)) == 4


def test_resume_refuses_a_setting_id_with_other_overrides(tmp_path):
    doc = {"seeds": 1, "objects": 1, "settings": [{"id": "s", "pso.n_particles": 8}]}
    (tmp_path / "results.jsonl").write_text(
        json.dumps(_fake_row(TrialSpec(0, "gdil", 1, 1, "s", {"pso.n_particles": 9}))) + "\n"
    )
    with pytest.raises(SweepConfigError, match="recorded with"):
        run_sweep(parse_sweep(doc), tmp_path, backend="serial", progress=False)


def test_summary_report_and_plots(tmp_path, capsys):
    path = tmp_path / "results.jsonl"
    specs = [
        TrialSpec(s, "gdil", 1, 1, sid, {"grasp.f_s": f})
        for s in range(4)
        for sid, f in (("low", 1.0), ("high", 1.5))
    ]
    run_trials(specs, path, backend="serial", progress=False, runner=fake_runner)
    assert cli.main(["summary", str(path), "--out", str(tmp_path / "sum")]) == 0
    text = (tmp_path / "sum" / "summary.md").read_text()
    assert "| low | 4 |" in text and "| high | 4 |" in text
    assert "`grasp.f_s=1.5`" in text and "SR object (%) [95% CI]" in text
    for name in ("sr.png", "ct.png", "manipulability.png", "rmse.png"):
        assert (tmp_path / "sum" / name).stat().st_size > 1000
    assert "Best object SR" in capsys.readouterr().out
    assert write_summary([], tmp_path / "empty").startswith("# Sweep summary (0 trials")


def test_report_rows_name_the_variant_only_when_variants_mix():
    from gdil.experiments.trials import report

    rows = [TrialResult.from_dict(_fake_row(TrialSpec(0, v, 1, 1, "s"))) for v in VARIANTS[:2]]
    table = report(rows)
    assert "| s · gdil | 1 |" in table and f"| s · {VARIANTS[1]} | 1 |" in table
    assert "| s | 1 |" in report(rows[:1])


# ------------------------------------------------------------ optional Ray
def test_gdil_imports_and_explains_without_ray(monkeypatch, capsys):
    code = (
        "import sys; sys.modules['ray'] = None; import gdil, gdil.evaluation, gdil.sweep, gdil.cli"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(BackendUnavailableError, match=r"pip install 'gdil\[ray\]'"):
        make_backend("ray")
    assert cli.main(["bench", "--backend", "ray", "--trials", "1", "--no-progress"]) == 2
    assert "gdil[ray]" in capsys.readouterr().err


def test_loopback_addresses_keep_ray_on_loopback():
    from gdil.experiments.trials import _is_loopback

    assert _is_loopback(None) and _is_loopback("127.0.0.1:6379")
    assert _is_loopback("ray://localhost:10001") and _is_loopback("[::1]:6379")
    assert not _is_loopback("10.0.0.5:6379") and not _is_loopback("auto")


def test_unknown_backend():
    with pytest.raises(ValueError, match="choose from"):
        make_backend("dask")


# ---------------------------------------------------- determinism, real trials
@pytest.mark.parametrize("backend", ["ray", "processes"])
def test_backends_give_the_serial_rows(backend, serial_rows, tmp_path, request):
    if backend == "ray":
        request.getfixturevalue("ray_session")
    run_sweep(
        parse_sweep(TINY), tmp_path, backend=backend, processes=2, progress=False, summary=False
    )
    rows = _rows(tmp_path / "results.jsonl")
    assert len(rows) == 6 and rows.keys() == serial_rows.keys()
    for key, row in rows.items():
        assert not row["error"], row["error"]
        assert without_wall_clock(row) == without_wall_clock(serial_rows[key]), key
    assert {r["settings"]["pso.n_particles"] for r in rows.values()} == {16, 24}


def test_local_ray_instance_is_loopback_only(ray_session):
    ray = ray_session
    assert [n["NodeManagerAddress"] for n in ray.nodes()] == ["127.0.0.1"]
    assert ray.cluster_resources()["CPU"] == 2
    assert os.environ["RAY_USAGE_STATS_ENABLED"] == "0"


def test_cli_sweep_runs_resumes_and_summarises(tmp_path, capsys):
    cfg = tmp_path / "one.json"  # JSON configs need no PyYAML
    cfg.write_text(json.dumps({**TINY, "seeds": [1], "grid": {"pso.n_particles": [16]}}))
    out = tmp_path / "out"
    argv = ["sweep", str(cfg), "--backend", "serial", "--out", str(out), "--no-progress"]
    assert cli.main(argv) == 0
    assert "| pso.max_iter=30,pso.n_particles=16 | 1 |" in capsys.readouterr().out
    assert cli.main(argv) == 0  # nothing left to run: same single row
    rows = _rows(out / "results.jsonl")
    assert list(rows) == ["pso.max_iter=30,pso.n_particles=16/gdil/1"]
    assert (out / "summary.md").exists() and (out / "sr.png").exists()
    assert json.loads((out / "sweep.json").read_text())["seeds"] == [1]


# --------------------------------------------------------- worker deaths
def test_ray_retries_a_killed_worker_and_records_every_trial_once(ray_session, tmp_path):
    runner = functools.partial(dying_runner, str(tmp_path), 2, False)
    res = run_trials(
        _specs(),
        tmp_path / "r.jsonl",
        backend=RayBackend(max_retries=2),
        progress=False,
        runner=runner,
    )
    rows = _rows(tmp_path / "r.jsonl")
    assert len(res) == 6 and len(rows) == 6
    assert not any(r["error"] for r in rows.values())  # the retry of seed 2 succeeded
    assert len(list(tmp_path.glob("attempt-a-2-*"))) == 2


def test_ray_records_a_trial_that_keeps_killing_its_worker(ray_session, tmp_path):
    runner = functools.partial(dying_runner, str(tmp_path), 3, True)
    run_trials(
        _specs(),
        tmp_path / "r.jsonl",
        backend=RayBackend(max_retries=1),
        progress=False,
        runner=runner,
    )
    rows = _rows(tmp_path / "r.jsonl")
    assert len(rows) == 6
    failed = {k: r for k, r in rows.items() if r["error"]}
    assert list(failed) == ["a/gdil/3"]
    assert "worker died (after 1 retries)" in failed["a/gdil/3"]["failure"]
    assert len(list(tmp_path.glob("attempt-a-3-*"))) == 2


def raising_runner(spec: TrialSpec) -> dict:
    if spec.seed == 1:
        raise RuntimeError("boom")
    return _fake_row(spec)


def test_ray_records_a_runner_exception_without_retrying(ray_session, tmp_path):
    run_trials(
        _specs(3), tmp_path / "r.jsonl", backend=RayBackend(), progress=False, runner=raising_runner
    )
    rows = _rows(tmp_path / "r.jsonl")
    assert len(rows) == 3 and rows["a/gdil/1"]["failure"].startswith("ray task failed")
    assert "boom" in rows["a/gdil/1"]["error"]


def test_process_pool_survives_a_dying_worker(tmp_path):
    runner = functools.partial(dying_runner, str(tmp_path), 1, True)
    run_trials(
        _specs(4),
        tmp_path / "r.jsonl",
        backend=ProcessBackend(2, max_retries=1),
        progress=False,
        runner=runner,
    )
    rows = _rows(tmp_path / "r.jsonl")
    assert len(rows) == 4
    assert [k for k, r in rows.items() if r["error"]] == ["a/gdil/1"]  # neighbours finished
    assert "terminated abruptly" in rows["a/gdil/1"]["error"]
