"""`stsf planners`: every planner, whether its back end is installed, plugins."""

from __future__ import annotations

import argparse

from .common import EXIT_OK, parser_for


def cmd_planners(args: argparse.Namespace) -> int:
    """Built-in planners, then plugins (entry points `stsf.planners`), then rejected plugins.

    A plugin is imported here to tell whether it works: one that does not is listed as not
    installed with its error. Exit code 0 whatever the plugins do."""
    from ...planners.registry import get_spec, planner_names, rejected_plugins

    lines = []
    for name in planner_names():
        spec = get_spec(name)
        reason = spec.unavailable()
        if reason is None:
            rules = spec.load().stop_rules
            stop = f" [stop: {', '.join(rules)}]" if rules else ""
            lines.append((name, "installed", spec.summary() + stop))
        elif spec.is_plugin:
            lines.append((name, "not installed", f"plugin {spec.distribution}: {reason}"))
        else:
            lines.append((name, "not installed", f"{spec.description} ({reason})"))
    lines += [(r.name, "rejected", r.reason) for r in rejected_plugins()]
    width = max([12, *(len(name) for name, _, _ in lines)])
    for name, state, text in lines:
        print(f"{name:<{width}} {state:<14} {text}")
    return EXIT_OK


def add_command(sub) -> None:
    pl = parser_for(sub, "planners")
    pl.set_defaults(func=cmd_planners)
