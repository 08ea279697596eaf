"""Planning: TS-RIL (spec §4) and the GD-IL task loop (spec §5)."""

from __future__ import annotations

from .loop import GDIL, GDILConfig, PickLog, TrialLog
from .trajectory import GripperEvent, JointTrajectory
from .tsril import DEFAULT_SEGMENTS, TSRIL, GraspTarget, Segment, TSRILConfig, default_segments

__all__ = [
    "DEFAULT_SEGMENTS",
    "GDIL",
    "GDILConfig",
    "GraspTarget",
    "GripperEvent",
    "JointTrajectory",
    "PickLog",
    "Segment",
    "TSRIL",
    "TSRILConfig",
    "TrialLog",
    "default_segments",
]
