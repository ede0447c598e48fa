"""Planner registry: names mapped to lazy import strings, so that importing the hub never
imports Pyomo or OR-Tools (CVXPY-style `is_installed`, capability flags from the class).

Two sources of names:

- **built-in planners**, registered below with `register(name, "package.module:Class", ...)`;
- **plugins**: any installed distribution that declares an entry point in the group
  `stsf.planners` (``my-planner = "my_pkg.module:MyPlanner"`` under
  ``[project.entry-points."stsf.planners"]``). Entry points are read once, on the first lookup of
  a name that is not built in (or the first `planner_names()`), and a plugin's module is imported
  only when the planner is used or `is_installed()` is asked. A plugin that fails to import, or
  whose target is not a subclass of `stsf.Planner`, is *not installed*, with its error as the
  reason. A plugin whose name is taken by a built-in planner (or by another plugin) is rejected
  at discovery: the built-in keeps the name and `rejected_plugins()` / `stsf planners` say which
  two targets clash. A plugin's description is the first line of its class docstring.

Everything downstream (the CLI, the harness, the demo, the exact planners' warm start) builds
planners with one call, `build_planner(name, **options)`: it resolves the name, checks that the
back end is installed and that every option is a parameter of the planner's constructor, and
returns the planner, or raises `PlannerUnavailable` / `PlannerOptionError` with a one-line
message about the values. A benchmark job carries the spec's `target` string so that its worker
process builds the planner with `build_target` (the same checks, the subclass check included):
plugins get the same option handling, time limit, verification and result rows as the
built-in planners. What a planner accepts is declared on its class: `stop_rules` (the values
its `stop` parameter takes, empty when it has none), `accepts_hint`, `requires`, `exact`,
`collision_free`.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import inspect
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from .base import Planner

ENTRY_POINT_GROUP = "stsf.planners"

# Names go into comma-separated --planners lists and `--option PLANNER.KEY=VALUE`.
_VALID_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_+-]*")
_VALID_TARGET = re.compile(r"\s*([A-Za-z_][\w.]*)\s*:\s*([A-Za-z_]\w*)\s*")


class PlannerUnavailable(LookupError):
    """An unknown planner, or one whose back end is not installed (one-line message)."""


class PlannerOptionError(ValueError):
    """An option the planner does not take, or a value it refuses (one-line message). `option`
    names the option it does not take (None for a refused value), `accepted` what it takes."""

    def __init__(self, message: str, option: str | None = None, accepted: Sequence[str] = ()):
        super().__init__(message)
        self.option = option
        self.accepted = tuple(accepted)


@dataclass(frozen=True)
class PlannerSpec:
    name: str
    target: str  # "package.module:ClassName"
    description: str
    requires: tuple[str, ...] = ()  # modules the back end needs at run time
    defaults: dict[str, Any] = field(default_factory=dict)  # constructor arguments
    distribution: str | None = None  # "name version" of the plugin's distribution; None: built in

    @property
    def is_plugin(self) -> bool:
        return self.distribution is not None

    def is_installed(self) -> bool:
        return self.unavailable() is None

    def unavailable(self) -> str | None:
        """Why the planner cannot run here (one line), or None if it can.

        Built-in planners are checked without importing them (their modules and `requires` are
        looked up); a plugin is imported, since importing is the only way to know it works.
        """
        if self.is_plugin:
            return _load_plugin(self)[1]
        module = self.target.split(":")[0]
        try:
            found = importlib.util.find_spec(module) is not None
            found = found and all(importlib.util.find_spec(m) is not None for m in self.requires)
        except (ImportError, ValueError):
            found = False
        return None if found else f"needs {', '.join(self.requires) or self.target}"

    def load(self) -> type[Planner]:
        """The planner class (imports its module); `PlannerUnavailable` if it is no Planner."""
        if self.is_plugin:
            cls, error = _load_plugin(self)
            if cls is None:
                raise PlannerUnavailable(f"planner {self.name!r} is not installed: {error}")
            return cls
        module, _, attr = self.target.partition(":")
        obj = getattr(importlib.import_module(module), attr)
        problem = _not_a_planner(obj, self.target)
        if problem is not None:
            raise PlannerUnavailable(f"planner {self.name!r}: {problem}")
        return obj

    def summary(self) -> str:
        """The description; for a plugin, its class docstring's first line (imports it)."""
        if not self.is_plugin:
            return self.description
        cls, error = _load_plugin(self)
        if cls is None:
            return f"plugin {self.distribution}: {error}"
        doc = inspect.cleandoc(cls.__doc__ or "").strip()
        first = doc.splitlines()[0] if doc else "(no docstring)"
        return f"{first} [plugin {self.distribution}]"


@dataclass(frozen=True)
class RejectedPlugin:
    """An entry point of the `stsf.planners` group that is not used, and why."""

    name: str
    target: str
    distribution: str
    reason: str


_REGISTRY: dict[str, PlannerSpec] = {}


def register(
    name: str,
    target: str,
    description: str,
    requires: tuple[str, ...] = (),
    **defaults: Any,
) -> None:
    """Register a built-in planner (third-party planners declare an entry point instead)."""
    _REGISTRY[name] = PlannerSpec(name, target, description, tuple(requires), dict(defaults))


# ----------------------------------------------------------------------------- plugins

# Entry points found (read once): valid ones by name (a list: two distributions may clash),
# and those rejected whatever else is registered (bad name or target).
_found: dict[str, list[PlannerSpec]] | None = None
_malformed: list[RejectedPlugin] = []
# Outcome of importing each plugin, so that a failing import is tried once per process.
_loaded: dict[tuple[str, str, str | None], tuple[type[Planner] | None, str | None]] = {}


def _distribution_label(entry: importlib.metadata.EntryPoint) -> str:
    dist = getattr(entry, "dist", None)
    if dist is None:
        return "(unknown distribution)"
    return f"{dist.name} {dist.version}"


def _discover() -> dict[str, list[PlannerSpec]]:
    global _found
    if _found is not None:
        return _found
    found: dict[str, list[PlannerSpec]] = {}
    malformed: list[RejectedPlugin] = []
    try:
        entries = list(importlib.metadata.entry_points(group=ENTRY_POINT_GROUP))
    except Exception as exc:  # unreadable metadata must not break the toolkit
        entries = []
        malformed.append(
            RejectedPlugin("?", "", "(metadata)", f"reading entry points failed: {_one_line(exc)}")
        )
    for entry in entries:
        dist = _distribution_label(entry)
        match = _VALID_TARGET.fullmatch(entry.value)
        if not _VALID_NAME.fullmatch(entry.name):
            reason = (
                f"plugin {dist} ({entry.value}): {entry.name!r} is not a valid planner name "
                "(letters, digits, '-', '_', '+'; no '.', ',' or spaces)"
            )
            malformed.append(RejectedPlugin(entry.name, entry.value, dist, reason))
        elif match is None:
            reason = (
                f"plugin {dist}: entry point {entry.value!r} must be 'package.module:ClassName'"
            )
            malformed.append(RejectedPlugin(entry.name, entry.value, dist, reason))
        else:
            target = f"{match.group(1)}:{match.group(2)}"
            spec = PlannerSpec(entry.name, target, "", distribution=dist)
            if all(s.distribution != dist or s.target != target for s in found.get(spec.name, [])):
                found.setdefault(spec.name, []).append(spec)
    _found, _malformed[:] = found, malformed
    return found


def reload_plugins() -> None:
    """Forget the entry points read so far (after installing a plugin in a running process)."""
    global _found
    _found = None
    _malformed.clear()
    _loaded.clear()


def _split(
    found: dict[str, list[PlannerSpec]],
) -> tuple[dict[str, PlannerSpec], list[RejectedPlugin]]:
    """Usable plugin specs by name, and the rejected ones (clashes) against the registry now."""
    usable: dict[str, PlannerSpec] = {}
    rejected: list[RejectedPlugin] = []
    for name, specs in sorted(found.items()):
        builtin = _REGISTRY.get(name)
        if builtin is not None:
            for spec in specs:
                reason = (
                    f"plugin {spec.distribution} ({spec.target}) clashes with the built-in "
                    f"planner {name!r} ({builtin.target}); the plugin is ignored"
                )
                rejected.append(RejectedPlugin(name, spec.target, str(spec.distribution), reason))
        elif len(specs) > 1:
            both = " and ".join(f"{s.distribution} ({s.target})" for s in specs)
            for spec in specs:
                reason = f"plugins {both} declare the same planner name {name!r}; both are ignored"
                rejected.append(RejectedPlugin(name, spec.target, str(spec.distribution), reason))
        else:
            usable[name] = specs[0]
    return usable, rejected


def plugin_specs() -> dict[str, PlannerSpec]:
    """The usable plugins by name (discovers entry points on the first call; imports nothing)."""
    return _split(_discover())[0]


def rejected_plugins() -> list[RejectedPlugin]:
    """Entry points that are not used: malformed, or a name clash (each names both sides)."""
    found = _discover()
    return list(_malformed) + _split(found)[1]


def _not_a_planner(obj: object, target: str) -> str | None:
    if isinstance(obj, type) and issubclass(obj, Planner):
        return None
    what = f"class {obj.__name__}" if isinstance(obj, type) else type(obj).__name__
    return f"{target} is a {what}, not a subclass of stsf.Planner"


def _load_plugin(spec: PlannerSpec) -> tuple[type[Planner] | None, str | None]:
    """(class, None), or (None, one-line reason) for a plugin that cannot be used."""
    key = (spec.name, spec.target, spec.distribution)
    if key not in _loaded:
        module, _, attr = spec.target.partition(":")
        outcome: tuple[type[Planner] | None, str | None]
        try:
            obj = getattr(importlib.import_module(module), attr)
        except (Exception, SystemExit) as exc:  # a broken plugin never breaks the CLI
            outcome = (None, f"importing {spec.target} failed: {_one_line(exc)}")
        else:
            problem = _not_a_planner(obj, spec.target)
            outcome = (obj, None) if problem is None else (None, problem)
        _loaded[key] = outcome
    return _loaded[key]


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    text = f"{type(exc).__name__}: {text}" if text else type(exc).__name__
    return text if len(text) <= 300 else text[:297] + "..."


# ----------------------------------------------------------------------------- lookups


def planner_names() -> list[str]:
    """Built-in planners in registration order, then the usable plugins by name."""
    return list(_REGISTRY) + [name for name in plugin_specs() if name not in _REGISTRY]


def get_spec(name: str) -> PlannerSpec:
    """The spec of a built-in planner or a usable plugin; `KeyError` (one line) otherwise."""
    spec = _REGISTRY.get(name)
    if spec is not None:
        return spec
    found = _discover()
    usable, rejected = _split(found)
    if name in usable:
        return usable[name]
    reasons = [r.reason for r in (*_malformed, *rejected) if r.name == name]
    if reasons:
        raise KeyError(f"unknown planner {name!r}: {reasons[0]}")
    known = ", ".join([*_REGISTRY, *(n for n in usable if n not in _REGISTRY)])
    raise KeyError(f"unknown planner {name!r} (known: {known})")


def installed_spec(name: str) -> PlannerSpec:
    """The spec of a registered planner whose back end is installed."""
    try:
        spec = get_spec(name)
    except KeyError as exc:
        raise PlannerUnavailable(exc.args[0]) from None
    reason = spec.unavailable()
    if reason is not None:
        if spec.is_plugin:
            raise PlannerUnavailable(f"planner {name!r} is not installed: {reason}")
        raise PlannerUnavailable(f"planner {name!r} is not installed ({reason})")
    return spec


def accepted_options(name: str) -> set[str]:
    """Constructor keywords the planner takes (beyond its registry defaults)."""
    spec = get_spec(name)
    return _parameters(spec.load()) - set(spec.defaults)


def _parameters(cls: type[Planner]) -> set[str]:
    return set(list(inspect.signature(cls.__init__).parameters)[1:]) - {"args", "kwargs"}


def stop_rules(name: str) -> tuple[str, ...]:
    """The stopping rules the planner takes (its class's `stop_rules`; empty: no `stop`)."""
    return tuple(get_spec(name).load().stop_rules)


def planners_with_stop() -> list[str]:
    """Built-in and plugin planners that take a stopping rule and can be loaded here."""
    names = []
    for name in planner_names():
        try:
            if stop_rules(name):
                names.append(name)
        except Exception:  # not installed, or a plugin that fails to import
            continue
    return names


def build_planner(name: str, **options: Any) -> Planner:
    """The planner `name` (built-in or plugin) configured with its registry defaults overridden
    by `options`: `PlannerUnavailable` if it is unknown or not installed, `PlannerOptionError`
    if it does not take an option or refuses a value."""
    try:
        spec = installed_spec(name)
        cls = spec.load()
    except KeyError as exc:
        raise PlannerUnavailable(exc.args[0]) from None
    return _configured(cls, name, spec.defaults, options)


def build_target(
    target: str, name: str, defaults: dict[str, Any], options: dict[str, Any]
) -> Planner:
    """`build_planner` for a worker that has the planner's import target rather than its name
    (a benchmark job: the parent's registry, plugins and test planners included, resolved it)."""
    module, _, attr = target.partition(":")
    obj = getattr(importlib.import_module(module), attr)
    problem = _not_a_planner(obj, target)
    if problem is not None:
        raise PlannerUnavailable(f"planner {name!r}: {problem}")
    return _configured(obj, name, defaults, options)


def _configured(
    cls: type[Planner], name: str, defaults: dict[str, Any], options: dict[str, Any]
) -> Planner:
    accepted = _parameters(cls)
    for key in options:
        if key not in accepted:
            takes = sorted(accepted - set(defaults))
            if key == "stop":
                message = (
                    f"planner {name!r} has no stopping rule (planners with one: "
                    f"{', '.join(planners_with_stop())})"
                )
            else:
                message = f"planner {name!r} does not take {key!r} (takes: {', '.join(takes)})"
            raise PlannerOptionError(message, key, takes)
    stop = options.get("stop", defaults.get("stop"))
    if stop is not None and cls.stop_rules and stop not in cls.stop_rules:
        raise PlannerOptionError(
            f"planner {name!r}: stop must be one of {', '.join(cls.stop_rules)}, got {stop!r}"
        )
    arguments = {**defaults, **options}
    for key in _planner_parameters(cls):  # a planner given by its name: built here
        if isinstance(arguments.get(key), str):
            arguments[key] = _warm_start(name, key, arguments[key])
    try:
        planner = cls(**arguments)
    except (TypeError, ValueError) as exc:
        raise PlannerOptionError(f"planner {name!r}: {_one_line(exc)}") from None
    planner.name = name
    return planner


def _planner_parameters(cls: type[Planner]) -> list[str]:
    """Constructor parameters that take another planner (annotated `Planner | None`)."""
    signature = inspect.signature(cls.__init__)
    return [
        key
        for key, parameter in signature.parameters.items()
        if str(parameter.annotation).split(" | ")[0] == "Planner"
    ]


def _warm_start(name: str, key: str, value: str) -> Planner:
    """The planner named `value` for parameter `key` of planner `name` (an option's name)."""
    try:
        return build_planner(value)
    except PlannerUnavailable as exc:
        raise PlannerOptionError(f"planner {name!r}: {key}: {exc}", key) from None


def make_planner(name: str, **options: Any) -> Planner:
    """`build_planner` (kept as the name of the public API)."""
    return build_planner(name, **options)


register(
    "sequential",
    "stsf.planners.sequential:SequentialPlanner",
    "one robot at a time in a topological order of the precedence graph (upper bound)",
)
register(
    "stsf-1",
    "stsf.heuristics.stsf:STSFSingle",
    "STSF: priority-based trajectory scheduling on the initial ordering only",
)
register(
    "stsf-n",
    "stsf.heuristics.stsf:STSFAdaptive",
    "STSF: ordering evolution with Lemma-1 adaptive stopping (the paper's framework)",
)
register(
    "stsf-k",
    "stsf.heuristics.stsf:STSFFixed",
    "STSF: ordering evolution for a fixed number of iterations (--iterations K)",
)
register(
    "stsf-lns",
    "stsf.heuristics.lns:LNSPlanner",
    "the recommended planner: large-neighbourhood search from stsf-1's plan (ordering evolution, then CP-SAT), stop=rt",
    requires=("ortools",),
)
register(
    "milp",
    "stsf.milp.pyomo_highs:MILPPlanner",
    "disjunctive MILP in Pyomo, solved by HiGHS (exact)",
    requires=("pyomo", "highspy"),
    heuristic="stsf-1",  # its warm start: stsf-1, built by the registry
)
register(
    "cpsat",
    "stsf.milp.cpsat:CPSATPlanner",
    "the same disjunctive model in OR-Tools CP-SAT (exact, integer ticks)",
    requires=("ortools",),
    heuristic="stsf-1",  # its warm start: stsf-1, built by the registry
)
register(
    "synchronized",
    "stsf.heuristics.synchronized:SynchronizedPlanner",
    "baseline, not collision-free: everyone departs at 0 and arrives at the static bound (Skybrush-style synchronised transitions)",
)
