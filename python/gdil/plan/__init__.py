"""Planning: TS-RIL (spec §4) and the GD-IL task loop (spec §5)."""

from __future__ import annotations

from .loop import GDIL, GDILConfig, PickLog, TrialLog
from .timing import JointCurve, TimingConfig
from .trajectory import GripperEvent, JointTrajectory, LimitReport
from .tsril import DEFAULT_SEGMENTS, TSRIL, GraspTarget, Segment, TSRILConfig, default_segments

__all__ = [
    "DEFAULT_SEGMENTS",
    "GDIL",
    "GDILConfig",
    "GraspTarget",
    "GripperEvent",
    "JointCurve",
    "JointTrajectory",
    "LimitReport",
    "PickLog",
    "Segment",
    "TSRIL",
    "TSRILConfig",
    "TimingConfig",
    "TrialLog",
    "default_segments",
]
