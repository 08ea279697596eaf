"""Experiments: variants, seeded trials, schedulers, sweeps, metrics and reports (spec §6).

The top of the import direction: experiments build the loop (:mod:`.factory`,
from :mod:`.variants` and dotted :mod:`.settings`), run it on the MuJoCo scene
(:mod:`.trial`), schedule many trials (:mod:`.trials`, :mod:`.sweep`) and
report them (:mod:`.metrics`, :mod:`.plots`, :mod:`.demo`).
"""

from __future__ import annotations

from .demo import demo
from .factory import assemble, build_gdil, make_gdil
from .metrics import TrialResult, summarize, table_markdown, trial_result
from .settings import Configs, SweepConfigError, apply_settings, valid_keys
from .trial import run_on_scene, run_trial, trial_scene
from .trials import TrialSpec, bench, run_spec, run_trials
from .variants import DEFINITIONS, VARIANTS, Variant, variant

__all__ = [
    "DEFINITIONS",
    "VARIANTS",
    "Configs",
    "SweepConfigError",
    "TrialResult",
    "TrialSpec",
    "Variant",
    "apply_settings",
    "assemble",
    "bench",
    "build_gdil",
    "demo",
    "make_gdil",
    "run_on_scene",
    "run_spec",
    "run_trial",
    "run_trials",
    "summarize",
    "table_markdown",
    "trial_result",
    "trial_scene",
    "valid_keys",
    "variant",
]
