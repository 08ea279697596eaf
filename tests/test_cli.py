"""The ``gdil`` command refuses bad input cleanly and loses nothing on Ctrl-C (issue 16).

Every bad-input case runs twice: in process through ``gdil.cli.main([...])``
and as a user runs it, ``python -m gdil ...`` in a subprocess (this checkout's
package first on ``PYTHONPATH``). Either way: exit status 2, one line on
stderr naming the argument or the file (and line), no traceback. Trials are
faked (``run_trial`` and ``build_gdil`` patched, or a ``sitecustomize`` in the
subprocess and its spawn workers), so nothing here runs the simulator.
"""

from __future__ import annotations

import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from importlib.metadata import entry_points
from pathlib import Path

import gdil
import pytest
from gdil import cli
from gdil.errors import InputFileError
from gdil.experiments import trials
from gdil.experiments.metrics import ObjectOutcome, TrialResult
from gdil.inputs import SEED_MAX, load_document, output_dir, read_text

PACKAGE_ROOT = Path(gdil.__file__).resolve().parents[1]  # the folder holding gdil/
GOOD_ROW = {"seed": 0, "variant": "gdil", "n_objects": 1}


def _env(**extra: str) -> dict[str, str]:
    path = os.pathsep.join([str(PACKAGE_ROOT), *extra.pop("PYTHONPATH", "").split(os.pathsep)])
    return {**os.environ, "PYTHONPATH": path.rstrip(os.pathsep), **extra}


def _files(tmp: Path) -> None:
    """The bad input files of CASES, in ``tmp``."""
    (tmp / "empty.yaml").write_text("")
    (tmp / "blank.jsonl").write_text("\n  \n")
    (tmp / "garbled.yaml").write_text("seeds: 2\ngrid: {grasp.f_s: [1.0, 1.5}\n")
    (tmp / "garbled.json").write_text('{\n  "seeds": 2,\n}\n')
    (tmp / "latin1.yaml").write_bytes(b"seeds: 2\nname: caf\xe9\n")
    (tmp / "unknown-key.yaml").write_text("seeds: 2\nseed_count: 3\n")
    (tmp / "unknown-field.json").write_text('{"seeds": 2, "grid": {"grasp.fs": [1.0]}}')
    (tmp / "bad-seeds.yaml").write_text("seeds: [0, -5]\n")
    (tmp / "bad-variant.yaml").write_text("seeds: 2\nvariants: [gdil, nope]\n")
    (tmp / "garbled.jsonl").write_text('not json\n{"foo": 1}\n')
    (tmp / "a-file").write_text("x")
    (tmp / "folder.yaml").mkdir()


# (argv, text the one-line error must contain); paths are relative to tmp_path.
CASES = {
    "trials-negative": (["bench", "--trials", "-1"], "argument --trials: must be ≥ 1, got -1"),
    "trials-zero": (["bench", "--trials", "0"], "argument --trials: must be ≥ 1, got 0"),
    "trials-not-int": (["bench", "--trials", "many"], "argument --trials: expected an integer"),
    "processes-zero": (["bench", "--processes", "0"], "argument --processes: must be ≥ 1"),
    "retries-negative": (["sweep", "x.yaml", "--max-retries", "-1"], "--max-retries: must be ≥ 0"),
    "objects-zero": (["demo", "--objects", "0"], "argument --objects"),
    "seed-negative": (["demo", "--seed", "-1"], "argument --seed: must be in [0, 4294967295]"),
    "seed-too-big": (["demo", "--seed", str(2**32)], "argument --seed: must be in"),
    "first-seed-negative": (["bench", "--first-seed", "-3"], "argument --first-seed"),
    "seeds-run-past-max": (
        ["bench", "--first-seed", str(SEED_MAX), "--trials", "2"],
        "--first-seed/--trials: seeds 4294967295..4294967296 leave",
    ),
    "seeds-in-config": (["sweep", "bad-seeds.yaml"], "bad-seeds.yaml: seeds: [-5] outside"),
    "unknown-variant": (["bench", "--variants", "gdil,nope"], "unknown variant nope; choose"),
    "no-variant": (["bench", "--variants", ","], "argument --variants: no variant given"),
    "unknown-variant-in-config": (["sweep", "bad-variant.yaml"], "unknown variant 'nope'"),
    "missing-file": (["sweep", "missing.yaml"], "missing.yaml: no such file"),
    "missing-results": (["summary", "missing.jsonl"], "missing.jsonl: no such file"),
    "folder-not-file": (["sweep", "folder.yaml"], "folder.yaml: is a folder, not a file"),
    "unreadable-bytes": (["sweep", "latin1.yaml"], "latin1.yaml:2: not UTF-8 text"),
    "empty-file": (["sweep", "empty.yaml"], "empty.yaml: is empty"),
    "empty-results": (["summary", "blank.jsonl"], "blank.jsonl: is empty"),
    "garbled-yaml": (["sweep", "garbled.yaml"], "garbled.yaml:2: not valid YAML"),
    "garbled-json": (["sweep", "garbled.json"], "garbled.json:3: not valid JSON"),
    "garbled-jsonl": (
        ["summary", "garbled.jsonl"],
        "garbled.jsonl: no valid result rows; skipped 2 bad rows: line 1 not valid JSON",
    ),
    "unknown-key": (["sweep", "unknown-key.yaml"], "unknown top-level key(s) ['seed_count']"),
    "unknown-setting-key": (["sweep", "unknown-field.json"], "grasp has no field 'fs'"),
    "out-is-a-file": (["bench", "--out", "a-file"], "--out a-file: is a file, not a folder"),
    "out-under-a-file": (["demo", "--out", "a-file/plots"], "--out a-file/plots: cannot write"),
    "object-negative": (
        ["plan", "--bag", "b", "--out", "o", "--object", "-1"],
        "--object: must be ≥ 0",
    ),
    "at-nan": (["detect", "--bag", "b", "--out", "o", "--at", "nan"], "--at: must be a finite"),
    "at-negative": (["detect", "--bag", "b", "--out", "o", "--at", "-5"], "--at: must be ≥ 0"),
    "depth-scale-zero": (
        ["detect", "--bag", "b", "--out", "o", "--depth-scale", "0"],
        "argument --depth-scale: must be > 0, got 0",
    ),
    "missing-bag": (["detect", "--bag", "missing.bag", "--out", "o"], "missing.bag does not exist"),
    "summary-out-unwritable": (
        ["summary", "../results.jsonl", "--out", "a-file"],
        "--out a-file: is a file, not a folder",
    ),
}


@pytest.fixture
def bad_inputs(tmp_path, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    _files(work)
    (tmp_path / "results.jsonl").write_text(json.dumps(GOOD_ROW) + "\n")
    monkeypatch.chdir(work)
    return work


def _one_line_error(err: str, expected: str, command: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"gdil {command}: error: "), err
    assert expected in lines[0], err
    assert "Traceback" not in err


def _main(argv: list[str]) -> int:
    try:
        return cli.main(argv)
    except SystemExit as exc:  # argparse's own errors
        return int(exc.code)


@pytest.mark.parametrize("case", CASES)
def test_bad_input_main(case, bad_inputs, capsys):
    argv, expected = CASES[case]
    assert _main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    _one_line_error(captured.err, expected, argv[0])


@pytest.mark.parametrize("case", CASES)
def test_bad_input_script(case, bad_inputs):
    argv, expected = CASES[case]
    run = subprocess.run(
        [sys.executable, "-m", "gdil", *argv], env=_env(), capture_output=True, text=True
    )
    assert run.returncode == 2, run.stderr
    _one_line_error(run.stderr, expected, argv[0])


def test_debug_shows_the_traceback(bad_inputs, capsys):
    for argv in (["--debug", "sweep", "garbled.json"], ["sweep", "garbled.json", "--debug"]):
        assert _main(argv) == 2
        err = capsys.readouterr().err
        assert "Traceback" in err and "InputFileError" in err
        assert err.strip().splitlines()[-1].startswith("gdil sweep: error: garbled.json:3:")


def test_console_script_entry_point(bad_inputs):
    """The installed ``gdil`` script is ``gdil.cli:main`` and refuses bad input the same way."""
    pyproject = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text()
    assert '[project.scripts]\ngdil = "gdil.cli:main"\n' in pyproject
    (ep,) = entry_points(group="console_scripts", name="gdil")
    assert ep.value == "gdil.cli:main" and ep.load() is cli.main
    script = shutil.which("gdil")
    if script is None:
        pytest.skip("no gdil script on PATH (gdil not installed)")
    run = subprocess.run(
        [script, "bench", "--trials", "0"], env=_env(), capture_output=True, text=True
    )
    assert run.returncode == 2
    _one_line_error(run.stderr, "argument --trials: must be ≥ 1, got 0", "bench")


# ------------------------------------------------------------------ readers
def test_input_file_errors_pickle_and_name_the_line(tmp_path):
    p = tmp_path / "c.json"
    p.write_text('{"a": 1,\n "b": }\n')
    with pytest.raises(InputFileError) as info:
        load_document(p)
    err = pickle.loads(pickle.dumps(info.value))
    assert (err.path, err.line) == (str(p), 2) and str(err) == str(info.value)
    (tmp_path / "e.yaml").write_text("   \n")
    with pytest.raises(InputFileError, match="is empty"):
        read_text(tmp_path / "e.yaml")
    assert output_dir(tmp_path / "new" / "deep").is_dir()


# ------------------------------------------------------- tolerant summaries
def _row(seed: int, variant: str = "gdil", ok: bool = True) -> dict:
    objs = [ObjectOutcome("o0", "box", ok, "" if ok else "slipped")]
    return TrialResult(seed, variant, 1, objs, 0.1, 2.0, 0.5, 0.001).to_dict()


def test_summary_skips_bad_rows_and_says_so(tmp_path, capsys):
    rows = [json.dumps(_row(0)), "{torn", json.dumps({**_row(1), "colour": "red"}), ""]
    rows.append(json.dumps(_row(2, ok=False)))
    path = tmp_path / "results.jsonl"
    path.write_text("\n".join(rows) + "\n")
    assert _main(["summary", str(path)]) == 0
    note = "skipped 2 bad rows: line 2 not valid JSON"
    out = capsys.readouterr().out
    assert "Sweep summary (2 trials" in out and note in out
    assert "line 3 unknown fields colour" in out
    assert note in (tmp_path / "summary.md").read_text()


def _fake_trials(monkeypatch, interrupt_at: int | None = None) -> list[int]:
    """Patch ``run_trial`` to a fast fake; ``interrupt_at``: Ctrl-C on that call (1-based)."""
    calls: list[int] = []

    def fake(seed, *, variant="gdil", n_objects=(3, 5), gdil=None, **_):
        calls.append(seed)
        if len(calls) == interrupt_at:
            raise KeyboardInterrupt
        return TrialResult.from_dict(_row(seed, variant))

    monkeypatch.setattr(trials, "run_trial", fake)
    monkeypatch.setattr(trials, "build_gdil", lambda *a, **k: None)
    return calls


def test_resumed_bench_reports_skipped_rows(tmp_path, monkeypatch, capsys):
    out = tmp_path / "bench"
    out.mkdir()
    (out / "results.jsonl").write_text(json.dumps(_row(0)) + "\n" + '{"seed": 1, "varia\n')
    calls = _fake_trials(monkeypatch)
    argv = ["bench", "--trials", "2", "--variants", "gdil", "--backend", "serial"]
    argv += ["--judge", "truth"]  # one trial per seed (the default also runs the blind judge)
    assert _main([*argv, "--out", str(out), "--no-progress"]) == 0
    assert calls == [1]
    err = capsys.readouterr().err
    assert "results.jsonl: skipped 1 bad row: line 2 not valid JSON" in err
    assert "(their trials run again)" in err


# --------------------------------------------------------------- interrupts
def test_interrupted_bench_keeps_trials_and_resumes(tmp_path, monkeypatch, capsys):
    argv = ["bench", "--trials", "4", "--variants", "gdil", "--backend", "serial"]
    argv += ["--judge", "truth", "--out", str(tmp_path / "b"), "--no-progress"]
    _fake_trials(monkeypatch, interrupt_at=3)
    assert _main(argv) == 130
    err = capsys.readouterr().err.strip().splitlines()[-1]
    results = tmp_path / "b" / "results.jsonl"
    assert f"gdil bench: interrupted; 2 finished trials are kept in {results};" in err
    assert "to resume, run the same command again: gdil bench --trials 4" in err
    assert len(trials.load_results(results)) == 2

    calls = _fake_trials(monkeypatch)
    assert _main(argv) == 0
    assert calls == [2, 3]  # only the two that had not finished
    assert sorted(r.seed for r in trials.load_results(results)) == [0, 1, 2, 3]


SITECUSTOMIZE = """
# Test hook (tests/test_cli.py): fake, slow trials in gdil bench and in its spawn workers.
import os, time
if os.environ.get("GDIL_TEST_FAKE_TRIAL"):
    import gdil.experiments.trials as _t
    from gdil.experiments.metrics import ObjectOutcome, TrialResult

    def _fake(seed, *, variant="gdil", n_objects=(3, 5), gdil=None, **_):
        time.sleep(float(os.environ["GDIL_TEST_FAKE_TRIAL"]))
        return TrialResult(seed, variant, 1, [ObjectOutcome("o0", "box", True, "")])

    _t.run_trial = _fake
    _t.build_gdil = lambda *a, **k: None
"""


@pytest.mark.parametrize("backend", ["serial", "processes"])
def test_ctrl_c_during_bench_script(backend, tmp_path):
    """SIGINT to the whole process group (a terminal's Ctrl-C) of ``python -m gdil bench``."""
    hook = tmp_path / "hook"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(textwrap.dedent(SITECUSTOMIZE))
    out = tmp_path / "b"
    results = out / "results.jsonl"
    argv = ["bench", "--trials", "40", "--variants", "gdil", "--backend", backend]
    argv += ["--processes", "2", "--out", str(out), "--no-progress"]
    env = _env(PYTHONPATH=str(hook), GDIL_TEST_FAKE_TRIAL="0.3")
    proc = subprocess.Popen(
        [sys.executable, "-m", "gdil", *argv],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if results.exists() and len(results.read_text().splitlines()) >= 2:
            break
        time.sleep(0.1)
    assert proc.poll() is None, proc.communicate()
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    kept = trials.load_results(results)
    assert 2 <= len(kept) < 40
    assert err.strip().splitlines()[-1] == (
        f"gdil bench: interrupted; {len(kept)} finished trials are kept in {results}; "
        f"to resume, run the same command again: gdil {' '.join(argv)}"
    )
    assert "Traceback" not in err
