"""evo: the elliptic velocity obstacle (EVO) method, pure (numpy in, numpy out).

No I/O, no asyncio, no clock: the daemon, replay and the offline simulator all call the same
functions. Paper frame throughout: x east-like, y north-like, angles CCW from +x, radians, SI.
"""

from evo.decide import (
    ConeMethod,
    MinkowskiMethod,
    PairConfig,
    PairDecision,
    PairMemory,
    PairSnapshot,
    Phase,
    Vehicle,
    decide_pair,
    relative_cone,
)
# The general entry point is evo.decision.decide: exporting it here as ``decide`` would shadow
# the paper-pair module evo.decide.
from evo.decision import Action, Aircraft, Config, Conflict, Decision, Memory, Snapshot
from evo.domain import Ellipse, size_head_on
from evo.orientation import Orientation
from evo.sizing import Mover, size_encounter
from evo.uncertainty import Emitter
from evo.rules import Rule
from evo.vo_cone import Cone

__all__ = [
    "Action",
    "Aircraft",
    "Config",
    "Conflict",
    "Decision",
    "Emitter",
    "Memory",
    "Mover",
    "Orientation",
    "Snapshot",
    "size_encounter",
    "Cone",
    "ConeMethod",
    "Ellipse",
    "MinkowskiMethod",
    "PairConfig",
    "PairDecision",
    "PairMemory",
    "PairSnapshot",
    "Phase",
    "Rule",
    "Vehicle",
    "decide_pair",
    "relative_cone",
    "size_head_on",
]
