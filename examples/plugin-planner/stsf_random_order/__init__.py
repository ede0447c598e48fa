"""An example planner plugin for the STSF toolkit (entry point group `stsf.planners`)."""

from .planner import RandomOrderPlanner

__all__ = ["RandomOrderPlanner"]
