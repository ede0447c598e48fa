"""The hub: problem model, conflict model, timing model, trajectories, verifier, Planner
interface and registry. Imports nothing from `heuristics`, `milp` or `benchmarks`."""

from .base import Clock, Planner, PlanResult, Solution, Status, Termination, cycle_result
from .conflicts import ConflictModel, build_conflict_model
from .instance import InputError, Instance, Robot, load_instance
from .precedence import PrecedenceGraph
from .problem import Problem
from .registry import get_spec, make_planner, planner_names, register
from .timing import TimingModel, box_windows, realize, violated_boxes
from .trajectory import Trajectory
from .verify import VerificationReport, verify

__all__ = [
    "Clock",
    "ConflictModel",
    "Instance",
    "InputError",
    "Planner",
    "PlanResult",
    "PrecedenceGraph",
    "Problem",
    "Robot",
    "Solution",
    "Status",
    "Termination",
    "TimingModel",
    "Trajectory",
    "VerificationReport",
    "box_windows",
    "build_conflict_model",
    "cycle_result",
    "get_spec",
    "load_instance",
    "make_planner",
    "planner_names",
    "realize",
    "register",
    "verify",
    "violated_boxes",
]
