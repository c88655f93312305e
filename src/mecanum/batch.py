"""Many scenarios through the same compiled loop on a laptop's cores.

:func:`simulate_many` prepares each scenario (Python: trajectory sampling, servo design,
fix plans), then runs the compiled loops on a pool of threads; the loop releases the GIL, so
``workers`` threads use ``workers`` cores. Every run is exactly what :func:`mecanum.sim.simulate`
would compute (same kernels, same seeds), whatever the number of workers or the order. On a
cluster, :mod:`mecanum.sweep` runs a grid on ``dask.distributed``.

:func:`variants` builds the scenario list of a sweep: the cartesian product of replacements
of named parameters, e.g. slip profiles x seeds x gains.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from typing import TYPE_CHECKING

from . import _checks
from .errors import MecanumError

if TYPE_CHECKING:  # imported where used: parse_axis runs before the heavy modules load
    from .scenario import Scenario
    from .sim import SimResult


def simulate_many(
    scenarios: Iterable[Scenario],
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[SimResult]:
    """Run every scenario; results in the input order.

    ``workers`` threads (default: the machine's cores). Scenarios whose estimator runs in
    Python (not ``compiled`` in the registry) run in the calling thread.
    ``progress(done, total)`` is called after each run.
    """
    from .estimation import registry
    from .scenario import Scenario
    from .sim import prepare, run_prepared, simulate

    if isinstance(scenarios, Scenario) or not isinstance(scenarios, Iterable):
        raise MecanumError(
            f"scenarios: expected a list of Scenario (one: [s]), got {_checks.show(scenarios, 60)}"
        )
    if progress is not None and not callable(progress):
        raise MecanumError(f"progress: expected a callable(done, total), got {progress!r:.60}")
    scenarios = list(scenarios)  # any iterable (a generator too)
    n = len(scenarios)
    w = (os.cpu_count() or 1) if workers is None else _checks.integer("workers", workers, 1, 4096)
    for i, s in enumerate(scenarios):
        if not isinstance(s, Scenario):
            raise MecanumError(f"scenarios[{i}]: expected a Scenario, got {_checks.show(s, 60)}")
    results: list[SimResult | None] = [None] * n
    compiled = [i for i, s in enumerate(scenarios) if registry.spec(s.estimator).compiled]
    done = 0

    def one(i: int) -> tuple[int, SimResult]:
        p = prepare(scenarios[i])
        run_prepared(p)
        return i, p.result()

    with ThreadPoolExecutor(max_workers=w) as pool:
        for i, res in pool.map(one, compiled):
            results[i] = res
            done += 1
            if progress is not None:
                progress(done, n)
    for i, s in enumerate(scenarios):
        if results[i] is None:
            results[i] = simulate(s)
            done += 1
            if progress is not None:
                progress(done, n)
    return [r for r in results if r is not None]


def variants(base: Scenario, **axes: Iterable[object]) -> list[Scenario]:
    """Every combination of the given field replacements of ``base``.

    Keys are :class:`~mecanum.scenario.Scenario` field names (``slip``, ``vision``,
    ``position``, ...) or ``section__field`` for one field of a parameter section
    (``vision__seed=range(10)``, ``rectification__lowpass_time_constant=[2, 4, 8]``).
    Names are suffixed with the index of the variant. Each value is a list (one value:
    ``[v]``); a section and one of its fields are not both axes (the section would replace
    the field's values, or the field the section's).
    """
    from .scenario import Scenario

    if not isinstance(base, Scenario):
        raise MecanumError(f"variants: base: expected a Scenario, got {_checks.show(base, 60)}")
    names = list(axes)
    for n in names:
        section = n.split("__", 1)[0]
        if "__" in n and section in axes:
            raise MecanumError(f"variants: {n} and {section} are both axes; give one of them")
    lists = [_checks.axis_values(f"variants: {n}", axes[n]) for n in names]
    out: list[Scenario] = []
    for k, combo in enumerate(itertools.product(*lists)):
        sc = base
        for name, value in zip(names, combo, strict=True):
            sc = _replace(sc, name, value)
        out.append(replace(sc, name=f"{base.name}-{k}"))
    return out


def _replace(sc: Scenario, name: str, value: object) -> Scenario:
    if "__" in name:
        section, key = name.split("__", 1)
        if not hasattr(sc, section):
            raise MecanumError(f"variants: unknown section {section!r} in {name!r}")
        params = getattr(sc, section)
        if not hasattr(params, key):
            raise MecanumError(f"variants: {section} has no field {key!r}")
        return replace(sc, **{section: replace(params, **{key: value})})
    if not hasattr(sc, name):
        raise MecanumError(f"variants: unknown scenario field {name!r}")
    return replace(sc, **{name: value})


def metrics_table(results: Iterable[SimResult]) -> list[Mapping[str, object]]:
    """One flat row per result: name, estimator, and every metric."""
    return [
        {"scenario": r.scenario.name, "estimator": r.scenario.estimator, **r.metrics}
        for r in results
    ]


def parse_axis(spec: str, option: str = "--set") -> tuple[str, list[object]]:
    """``"section.key=v1,v2,..."`` or ``"section.key=a:b"`` (integers a..b-1) as a sweep axis.

    Values are TOML literals (``2.5``, ``true``, ``"paper"``, ``[0.05, 0.05, 0.05, 0.05]``);
    a comma inside brackets does not split. An empty range (``5:5``, ``5:3``) is refused, and
    so is a range or list of more than :data:`mecanum._checks.MAX_RUNS` values: sized from
    its bounds before it is built. ``option`` names the command-line option in messages.
    """
    import tomllib

    shown = _checks.show(spec, 60)
    key, sep, values = spec.partition("=")
    key = key.strip()
    if not sep or "." not in key or not values.strip():
        raise MecanumError(f"{option} {shown}: expected section.key=v1,v2,... or section.key=a:b")
    where = f"{option} {_checks.show(key, 40)[1:-1]}"
    text = values.strip()
    if ":" in text and not text.startswith(("[", '"')):
        lo_text, _, hi_text = text.partition(":")
        try:
            lo, hi = int(lo_text), int(hi_text)
        except ValueError as exc:  # also beyond int's 4300 digits
            raise MecanumError(f"{where}: expected integers a:b, got {shown}") from exc
        if hi <= lo:
            raise MecanumError(f"{where}: an empty range (a:b is the integers a..b-1, so b > a)")
        if hi - lo > _checks.MAX_RUNS:
            raise MecanumError(
                f"{where}: the range {_checks.short_int(lo)}:{_checks.short_int(hi)} has "
                f"{_checks.short_int(hi - lo)} values (at most {_checks.MAX_RUNS:,})"
            )
        return key, list(range(lo, hi))
    try:
        parsed = tomllib.loads(f"v = [{text}]")["v"]
    except (tomllib.TOMLDecodeError, ValueError) as exc:  # ValueError: an integer of 4300+ digits
        why = _checks.show(str(exc), 80)[1:-1]
        raise MecanumError(f"{where}: values are not TOML literals ({why})") from exc
    if len(parsed) > _checks.MAX_RUNS:
        raise MecanumError(f"{where}: {len(parsed):,} values (at most {_checks.MAX_RUNS:,})")
    return key, list(parsed)


def sweep_data(
    data: Mapping[str, object], axes: Sequence[tuple[str, Sequence[object]]]
) -> list[tuple[dict[str, object], dict[str, object]]]:
    """Every combination of the axes applied to scenario data (as read from TOML): a list of
    (values by key, scenario data), each named ``<name>-<index>``."""
    import copy

    keys = [k for k, _ in axes]
    out = []
    base_name = str(data.get("name", "scenario"))
    for k, combo in enumerate(itertools.product(*(list(v) for _, v in axes))):
        d = copy.deepcopy(dict(data))
        for key, value in zip(keys, combo, strict=True):
            section, field = key.split(".", 1)
            table = d.setdefault(section, {})
            if not isinstance(table, dict):
                raise MecanumError(f"--set {key}: {section} is not a section")
            table[field] = value
        d["name"] = f"{base_name}-{k}"
        out.append((dict(zip(keys, combo, strict=True)), d))
    return out
