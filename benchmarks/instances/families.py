"""The instances of a benchmark sweep, prepared before anything runs (DESIGN §12).

Three sources: generated families (`generate`, one instance per family, robot count and seed),
the `movingai` map family (a MovingAI map imported per robot count and seed, see
`movingai_instance` for what a seed means), and a directory of instance files. Each comes out as
a `PreparedInstance`: its name, what the result rows record of it, and the source a worker
rebuilds it from (generator parameters, or the instance document itself, so that remote workers
need no files). Generated instances with parameters get them appended to their names
(`paper-n40-s1+field=30`) so that sweeps over generator parameters never share a resume key.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...paths.planning import MODES
from ...planners.instance import InputError
from ..argtypes import parse_boolean
from ..errors import ParameterError, one_line
from .mapimport import parse_range


@dataclass(frozen=True)
class PreparedInstance:
    name: str
    family: str
    n_robots: int
    seed: int | None
    static_bound: float
    source: dict[str, Any]
    map: str | None = None
    paths: str | None = None
    scenario: str | None = None
    import_time: float | None = None


def _params_tag(params: Mapping[str, Any]) -> str:
    parts = [f"{key}={value}" for key, value in sorted(params.items())]
    return "".join("+" + re.sub(r"[^A-Za-z0-9._=-]", "_", part) for part in parts)


def generated_instances(
    families: Sequence[str],
    robots: Sequence[int],
    seeds: Sequence[int],
    params: Mapping[str, Any],
    allow_deadlocks: bool = False,
) -> list[PreparedInstance]:
    """The instances of a sweep over generated families (or the `movingai` map family): one per
    (family, robot count, seed), generated here so that bad parameters fail before any run."""
    from .generate import FAMILIES, GenerationError, generate

    if not families:
        raise ParameterError("no family given", "families")
    for family in families:
        if family not in FAMILIES and family != MAP_FAMILY:
            known = ", ".join([*FAMILIES, MAP_FAMILY])
            raise ParameterError(f"unknown family {family!r} (known: {known})", "families")
    if not robots or any(int(n) < 1 for n in robots):
        raise ParameterError(f"robot counts must be integers >= 1, got {list(robots)}", "robots")
    if not seeds:
        raise ParameterError("no seed given (seeds must be >= 1)", "seeds")
    if MAP_FAMILY in families:
        if len(families) > 1:
            raise ParameterError(
                f"the family {MAP_FAMILY} takes map parameters (map=FILE ...) that the other "
                "families do not: sweep it on its own (into the same results file if you like)",
                "families",
            )
        return map_instances(params, robots, seeds)
    if "map" in params or "scen" in params:
        raise ParameterError(f"map and scen are parameters of the family {MAP_FAMILY}", "families")
    params = {str(k): v for k, v in params.items()}
    tag = _params_tag(params)
    prepared = []
    for family in families:
        for n in robots:
            for seed in seeds:
                # Generated here too, outside every job: bad parameters fail before any run.
                try:
                    instance = generate(family, int(n), seed, allow_deadlocks, **params)
                except GenerationError as exc:
                    raise ParameterError(f"generate {family} n={n} seed={seed}: {exc}") from None
                name = instance.name + tag
                source = {
                    "generate": {
                        "family": family,
                        "n": int(n),
                        "seed": int(seed),
                        "params": params,
                        "allow_deadlocks": bool(allow_deadlocks),
                        "name": name,
                    }
                }
                prepared.append(
                    PreparedInstance(
                        name, family, int(n), int(seed), instance.static_bound(), source
                    )
                )
    return prepared


# ----------------------------------------------------------------------------- map instances

MAP_FAMILY = "movingai"
# --param keys of the movingai family: import_movingai's parameters (scen = scen_path).
MAP_PARAMS = (
    "map",
    "scen",
    "paths",
    "radius",
    "vmax",
    "amax",
    "cell",
    "repair_rounds",
    "path_rounds",
    "fixed_paths",
)
SEED_FIELD = "{seed}"  # in a scen path: the seed picks the scenario file


def _map_file(text: Any, key: str) -> Path:
    """A map or scenario file: the path as given, else a file vendored with the benchmarks
    (`warehouse-10-20-10-2-1`, `warehouse-10-20-10-2-1-random-1.scen`)."""
    from .movingai import vendored_map

    path = Path(str(text))
    if path.is_file():
        return path
    try:
        return vendored_map(str(text))
    except FileNotFoundError as exc:
        raise ParameterError(f"{text}: no such file, nor a vendored one ({exc})", key) from None


def _map_params(params: Mapping[str, Any]) -> dict[str, Any]:
    """Typed keyword arguments of import_movingai from parameter values (strings or values)."""
    unknown = [k for k in params if k not in MAP_PARAMS]
    if unknown:
        raise ParameterError(
            f"unknown parameter {unknown[0]!r} for family {MAP_FAMILY} "
            f"(known: {', '.join(MAP_PARAMS)})",
            "params",
        )
    if "map" not in params:
        raise ParameterError(f"the family {MAP_FAMILY} needs a map file (map=FILE)", "map")
    kwargs: dict[str, Any] = {}
    for key, value in params.items():
        try:
            if key in ("radius", "vmax", "amax"):
                if isinstance(value, str):
                    value = parse_range(value)
                elif isinstance(value, list | tuple):
                    value = tuple(float(v) for v in value)
                else:
                    value = float(value)
            elif key == "cell":
                value = float(value)
            elif key in ("repair_rounds", "path_rounds"):
                value = int(value)
            elif key == "fixed_paths":
                value = parse_boolean(value)
            elif key == "paths":
                value = str(value)
                if value not in MODES:
                    raise ValueError(f"must be one of {', '.join(MODES)}")
            else:
                value = str(value)
        except ParameterError as exc:
            raise ParameterError(exc.detail, key) from None
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"{value!r}: {one_line(exc)}", key) from None
        kwargs[key] = value
    return kwargs


def movingai_instance(params: Mapping[str, Any], n: int, seed: int) -> Any:
    """The `MapImport` of one (robots, seed) cell of a `movingai` sweep.

    Seeds: with a scenario, seed s takes the first N agents after a seeded shuffle of all of the
    scenario's agents (`shuffle=True, seed=s`), except when the scen path contains `{seed}`:
    then the seed picks the file (`...-random-{seed}.scen`) and its first N agents are taken,
    the scenario's own instance. Without a scenario: N random start/goal pairs with seed s.
    A precedence cycle the import could not repair is no error here: planners that keep the
    paths answer no plan (stsf-lns routes the robots anew).
    """
    kwargs = _map_params(params)
    map_path = _map_file(kwargs.pop("map"), "map")
    scen = kwargs.pop("scen", None)
    shuffle = False
    if scen is not None:
        templated = SEED_FIELD in scen
        scen_path = _map_file(scen.replace(SEED_FIELD, str(int(seed))), "scen")
        shuffle = not templated
    else:
        scen_path = None
    from .mapimport import import_movingai

    return import_movingai(
        map_path, scen_path, agents=int(n), seed=int(seed), shuffle=shuffle, **kwargs
    )


def map_instances(
    params: Mapping[str, Any], robots: Sequence[int], seeds: Sequence[int]
) -> list[PreparedInstance]:
    """Map instances, imported here in the parent; each job embeds its instance document, so
    workers (Dask ones too) need no map files."""
    params = {str(k): v for k, v in params.items()}
    tag = _params_tag({k: v for k, v in params.items() if k not in ("map", "scen", "paths")})
    _map_params(params)  # bad parameters fail before any import
    prepared = []
    for n in robots:
        for seed in seeds:
            imported = movingai_instance(params, int(n), int(seed))
            instance = imported.instance
            name = instance.name + tag
            if imported.cycle_robots:
                shown = ", ".join(imported.cycle_robots[:8])
                more = len(imported.cycle_robots) - 8
                print(
                    f"stsf: bench: warning: {name}: the import left a precedence cycle through "
                    f"{shown}" + (f" (+{more} more)" if more > 0 else "") + "; planners that "
                    "keep the paths will answer no plan",
                    file=sys.stderr,
                )
            document = instance.to_dict()
            document["name"] = name
            source = {
                MAP_FAMILY: {
                    "params": {k: str(v) for k, v in params.items()},
                    "n": int(n),
                    "seed": int(seed),
                    "name": name,
                },
                "document": document,
            }
            prepared.append(
                PreparedInstance(
                    name,
                    MAP_FAMILY,
                    int(n),
                    int(seed),
                    instance.static_bound(),
                    source,
                    map=_meta_text(instance.meta, "map"),
                    paths=_meta_text(instance.meta, "paths"),
                    scenario=_meta_text(instance.meta, "scenario"),
                    import_time=float(imported.seconds),
                )
            )
    return prepared


def _meta_text(meta: Mapping[str, Any], key: str) -> str | None:
    value = meta.get(key)
    return value if isinstance(value, str) and value else None


def file_instances(directory: str | Path) -> list[PreparedInstance]:
    """The instance files (*.json) of a directory, each loaded and checked."""
    from ...planners.instance import Instance

    root = Path(directory)
    if not root.is_dir():
        raise ParameterError(f"{root}: not a directory of instances", "instances")
    files = sorted(root.glob("*.json"))
    if not files:
        raise ParameterError(f"{root}: no *.json instance files", "instances")
    prepared: list[PreparedInstance] = []
    seen: dict[str, Path] = {}
    for path in files:
        instance = Instance.load(path)  # InputError names the file and the field
        if instance.name in seen:
            raise InputError(
                f"{path}: field 'name' {instance.name!r} is also the name of {seen[instance.name]}"
            )
        seen[instance.name] = path
        seed = instance.meta.get("seed")
        prepared.append(
            PreparedInstance(
                name=instance.name,
                family=str(instance.meta.get("family") or ""),
                n_robots=instance.n,
                seed=int(seed) if isinstance(seed, int) and not isinstance(seed, bool) else None,
                static_bound=instance.static_bound(),
                source={"file": str(path), "document": instance.to_dict()},
                map=_meta_text(instance.meta, "map"),
                paths=_meta_text(instance.meta, "paths"),
                scenario=_meta_text(instance.meta, "scenario"),
            )
        )
    return prepared
