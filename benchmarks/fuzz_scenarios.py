"""Scenario fuzzer: mutated scenario files through ``mecanum simulate``, outcomes counted.

    python benchmarks/fuzz_scenarios.py --n 10000 [--seed 0] [--workers 2] [--timeout 60]

Each case is a short base scenario (one of a few trajectories, slips, estimators, plants,
faults) with 1-3 seeded mutations: a known key set to an absurd value (0, negative, 1e-300,
1e308, inf, nan, 2^63 - 1, a 1,000,000-character string, a list, a table, a boolean), a
number scaled by 10^k, a key or section removed, emptied or replaced by a scalar, an unknown
key or section added. The case runs in-process (``mecanum.cli.main``) in a worker process;
the parent kills a worker whose case exceeds ``--timeout`` s (a hang). A case that loads and
would run longer than a fuzzing budget (2e6 servo ticks, 2e4 on the MuJoCo plant or a
Python-level estimator) is shortened to that budget first: the size limits themselves are
checked when the file loads, which happens before that (the refusal is what is counted).

Outcome classes (printed as counts, then one example of every class but ``ok``):

- ``ok``: exit 0, ``metrics.json`` strict JSON with every number finite, ``log.csv`` finite;
- ``refused-with-field``: exit 2, every line short (<= 300 characters) and naming a real
  field (``section`` or ``section.key`` of the schema), nothing written;
- ``refused-without-field``: exit 2 otherwise (a line naming no field, a long line, or an
  output written);
- ``diverged``: exit 3 with ``diverged at t = ... s`` (or ``t <= ...``), nothing written;
- ``traceback``: an exception out of ``main``, a traceback on stderr, another exit code, or a
  crashed worker;
- ``hang``: the per-case timeout;
- ``non-finite``: exit 0 but a NaN/inf (or invalid JSON) in the outputs.

Target: 0 tracebacks, 0 hangs, 0 non-finite, 0 refusals without a field.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import io
import json
import math
import os
import random
import re
import shutil
import sys
import tempfile
import time
import traceback
import warnings
from collections import Counter
from dataclasses import fields
from pathlib import Path
from typing import Any

OUTCOMES = (
    "ok",
    "refused-with-field",
    "refused-without-field",
    "diverged",
    "traceback",
    "hang",
    "non-finite",
)
MAX_LINE = 300
TICK_BUDGET = 2_000_000
SLOW_TICK_BUDGET = 20_000

HUGE = "x" * 1_000_000
NASTY: list[Any] = [
    0,
    0.0,
    -1,
    -1e-300,
    1e-300,
    1e-12,
    1e12,
    1e300,
    1e308,
    -1e308,
    math.inf,
    -math.inf,
    math.nan,
    2**31,
    2**63 - 1,
    -(2**63),
    True,
    "x",
    HUGE,
    [],
    [1.0, 2.0],
    [0.1, 0.1, 0.1, 0.1],
    [1e308] * 4,
    {},
    {"a": 1},
    0.5,
    1,
    3,
]


# --------------------------------------------------------------------------- the schema


def schema() -> dict[str, set[str]]:
    """section -> every key it can have (over all its kinds), for the field check."""
    from mecanum import scenario as S
    from mecanum import trajectory as T

    out: dict[str, set[str]] = {name: set() for name in S.SECTIONS}
    for section, cls in S._PARAM_SECTIONS.items():
        out[section] = {f.name for f in fields(cls)}
    out["trajectory"] = {"kind"} | {k for keys in S.TRAJECTORY_KINDS.values() for k in keys}
    out["trajectory.moves"] = set().union(*T._MOVE_KEYS.values(), *T._PIECE_KEYS.values())
    out["trajectory.moves"] |= {"pieces"}
    out["slip"] = {"kind"} | set(S.SLIP_FIELD_KEYS)
    out["slip"] |= {k for keys in S.SLIP_KINDS.values() for k in keys}
    out["slip.patch"] = set(S.PATCH_KEYS)
    out["estimator"] = set(S.ESTIMATOR_KEYS)
    out["output"] = set(S.OUTPUT_KEYS)
    return out


_SCHEMA: dict[str, set[str]] | None = None


def names_field(head: str) -> bool:
    """Whether a message head (``section``, ``section.key[i]``, ``section.a/b``,
    ``trajectory.moves[0].pieces[1].to[0]``, or several of them joined by ``", "``: ``slip.
    offset, slip.amplitude``) names a real field of the schema."""
    global _SCHEMA
    if _SCHEMA is None:
        _SCHEMA = schema()
    if ", " in head:
        return all(names_field(h) for h in head.split(", "))
    for alt in head.split("/"):
        if "." not in alt and alt in _SCHEMA:
            return True
    section, _, rest = head.partition(".")
    section = re.sub(r"\[.*$", "", section)
    if section not in _SCHEMA:
        return False
    if not rest:
        return True
    parts = [re.sub(r"\[[^\]]*\]", "", p) for p in re.split(r"\.", rest)]
    first = parts[0].split("/")
    if not all(k in _SCHEMA[section] for k in first):
        return False
    if section == "trajectory" and parts[0] == "moves" and len(parts) > 1:
        return all(p in _SCHEMA["trajectory.moves"] for p in parts[1:])
    if section == "slip" and parts[0] == "patch" and len(parts) > 1:
        return all(p in _SCHEMA["slip.patch"] for p in parts[1:])
    return True


# --------------------------------------------------------------------------- cases


def _bases() -> list[dict[str, Any]]:
    step = {"kind": "step", "target": [0.2, 0.0, 0.0]}
    moves = {
        "kind": "moves",
        "moves": [
            {"kind": "line", "to": [0.3, 0.0], "heading": "tangent"},
            {"kind": "arc", "center": [0.3, 1.0], "sweep": 0.3, "heading": "tangent"},
            {"kind": "rotate", "to": 0.3},
        ],
    }
    return [
        {"timing": {"duration": 1.0}, "trajectory": step, "vision": {"period": 0.5}},
        {
            "timing": {"duration": 1.0},
            "trajectory": {"kind": "benchmark"},
            "slip": {"kind": "constant"},
            "estimator": {"kind": "both"},
        },
        {
            "timing": {"duration": 1.5},
            "trajectory": moves,
            "slip": {
                "kind": "sine",
                "offset": [0.02] * 4,
                "amplitude": [0.01] * 4,
                "period": [2.0] * 4,
            },
            "vision": {"period": 0.5, "noise_xy": 0.01, "latency": 0.1},
            "estimator": {"kind": "kalman"},
        },
        {
            "timing": {"duration": 1.0},
            "trajectory": step,
            "slip": {
                "kind": "random",
                "mean": [0.02] * 4,
                "sigma": [0.01] * 4,
                "time_constant": 1.0,
                "patch": [{"box": [0.0, -1.0, 0.1, 1.0], "slip": 0.2, "wheels": [1, 3]}],
            },
            "vision": {"period": 0.5, "dropout": 0.2, "outliers": 0.1},
            "estimator": {"kind": "preventive-per-wheel"},
            "rectification": {"lowpass_time_constant": 1.0},
            "output": {"log_period": 0.05},
        },
        {
            "timing": {"duration": 1.0},
            "trajectory": step,
            "plant": {"kind": "traction", "friction": 0.5},
            "faults": {
                "dead_wheel": 2,
                "dead_start": 0.5,
                "glitch_rate": 1.0,
                "counts_per_rev": [4096, 4096, 2048, 0],
                "fix_latency_jitter": 0.2,
            },
            "vision": {"period": 0.5},
            "estimator": {"kind": "symptomatic"},
        },
        {
            "timing": {
                "duration": 0.5,
                "servo_period": 0.002,
                "position_period": 0.01,
                "encoder_period": 0.002,
            },
            "trajectory": {"kind": "step", "target": [0.1, 0.1, 0.2]},
            "servo": {"design": "poles", "poles": [0.9, 0.95]},
            "encoder": {"counts_per_rev": 1024, "noise_rad": 0.001},
            "table_slip": None,
            "slip": {"kind": "table", "table": [[0, 0, 0, 0, 0], [1, 0.1, 0.1, 0.1, 0.1]]},
            "estimator": {"kind": "odometry"},
            "output": {"log_period": 0.0},
        },
    ]


def _keys_of(section: str, data: dict[str, Any]) -> list[str]:
    keys = sorted(schema().get(section, set()))
    present = data.get(section)
    if isinstance(present, dict):
        keys += [k for k in present if k not in keys]
    return keys or ["kind"]


def _scaled(rng: random.Random, value: Any) -> Any:
    k = rng.choice([-300, -30, -12, -6, -3, -1, 1, 2, 3, 6, 12, 30, 300])
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return int(min(max(value * 10 ** min(k, 18), -(2**63)), 2**63 - 1)) if k > 0 else 0
    if isinstance(value, float):
        try:
            return value * 10.0**k
        except OverflowError:
            return math.inf
    if isinstance(value, list) and value:
        out = list(value)
        i = rng.randrange(len(out))
        out[i] = _scaled(rng, out[i])
        return out
    return rng.choice(NASTY)


def mutate(rng: random.Random, data: dict[str, Any]) -> dict[str, Any]:
    """One mutation of scenario data (a new dict)."""
    d = copy.deepcopy(data)
    sections = [s for s in schema() if "." not in s and s != "name"]
    op = rng.choices(
        ["set", "scale", "remove_key", "unknown_key", "section", "move", "slip_key", "edge"],
        weights=[30, 20, 5, 5, 5, 8, 7, 40],
    )[0]
    section = rng.choice(sections)
    if op == "edge":  # a value inside the documented range: its ends, or log-uniform
        from mecanum.params import RANGES

        name = rng.choice(sorted(RANGES))
        section, key = name.split(".")
        lo, hi, _ = RANGES[name]
        r = rng.random()
        if r < 0.35:
            v = lo
        elif r < 0.7:
            v = hi
        elif lo > 0:
            v = math.exp(rng.uniform(math.log(lo), math.log(hi)))
        else:
            v = rng.uniform(lo, hi)
        if name in ("encoder.counts_per_rev", "faults.glitch_counts"):
            v = int(v)
        if name in ("position.kp", "wpilib.state_std", "wpilib.vision_std"):
            v = [v] * 3
        elif name in ("faults.torque_limits", "faults.counts_per_rev"):
            v = [v] * 4
        elif name.startswith("slip.") and name != "slip.time":
            v = [v] * 4 if name == "slip.period" else v
        if section == "slip":
            slip = d.get("slip") if isinstance(d.get("slip"), dict) else {}
            kind = {
                "period": "sine",
                "time": "step",
                "time_constant": "random",
                "sample_period": "random",
            }[key]
            base = {
                "sine": {"offset": [0.02] * 4, "amplitude": [0.01] * 4, "period": [2.0] * 4},
                "step": {"time": 0.5, "before": [0.0] * 4, "after": [0.1] * 4},
                "random": {"mean": [0.02] * 4, "sigma": [0.01] * 4, "time_constant": 1.0},
            }[kind]
            slip = {"kind": kind, **base, **{k: slip[k] for k in ("patch",) if k in slip}}
            slip[key] = v
            d["slip"] = slip
        elif section == "trajectory":
            traj = d.get("trajectory") if isinstance(d.get("trajectory"), dict) else {}
            traj = traj or {"kind": "benchmark"}
            traj[key] = v
            d["trajectory"] = traj
        else:
            if not isinstance(d.get(section), dict):
                d[section] = {}
            d[section][key] = v
    elif op in ("set", "scale", "remove_key", "unknown_key"):
        table = d.get(section)
        if not isinstance(table, dict):
            table = {} if section != "trajectory" else {"kind": "benchmark"}
            d[section] = table
        key = rng.choice(_keys_of(section, d))
        if op == "set":
            table[key] = rng.choice(NASTY)
        elif op == "scale":
            if key in table:
                table[key] = _scaled(rng, table[key])
            else:
                table[key] = rng.choice(NASTY)
        elif op == "remove_key":
            table.pop(key, None)
        else:
            table[rng.choice(["colour", "mas", HUGE[: rng.choice([5, 200, 100_000])]])] = 1
    elif op == "section":
        what = rng.choice(["remove", "empty", "scalar", "unknown"])
        if what == "remove":
            d.pop(section, None)
        elif what == "empty":
            d[section] = {}
        elif what == "scalar":
            d[section] = rng.choice(NASTY[:20])
        else:
            d[rng.choice(["sim", "vehicles", HUGE[:1000]])] = {"a": 1}
    elif op == "move":
        traj = d.get("trajectory")
        if not isinstance(traj, dict) or traj.get("kind") != "moves":
            traj = copy.deepcopy(_bases()[2]["trajectory"])
            d["trajectory"] = traj
        if not isinstance(traj.get("moves"), list) or not traj["moves"]:
            traj["moves"] = copy.deepcopy(_bases()[2]["trajectory"]["moves"])
        i = rng.randrange(len(traj["moves"]))
        if not isinstance(traj["moves"][i], dict):
            traj["moves"][i] = {"kind": "rotate", "to": 0.1}
        mv = traj["moves"][i]
        key = rng.choice(sorted(schema()["trajectory.moves"]))
        mv[key] = rng.choice([*NASTY, 1e6, -1e6, 1e5, "tangent", [1e6, 1e6]])
    else:  # slip keys, any kind
        slip = d.get("slip")
        if not isinstance(slip, dict):
            slip = {"kind": "constant"}
            d["slip"] = slip
        if rng.random() < 0.3:
            slip["kind"] = rng.choice(
                ["none", "constant", "uneven", "varying", "table", "sine", "step", "random"]
            )
        key = rng.choice(sorted(schema()["slip"] - {"kind"}))
        slip[key] = rng.choice([*NASTY, [0.1, 0.2, -0.1, 0.0], [[0, 0, 0, 0, 0]]])
    return d


def case(seed: int, index: int) -> dict[str, Any]:
    """Case ``index`` of run ``seed``: a base scenario with 1-3 mutations."""
    rng = random.Random(seed * 1_000_003 + index)
    d = copy.deepcopy(rng.choice(_bases()))
    d.pop("table_slip", None)
    for _ in range(rng.choice([1, 1, 2, 3])):
        d = mutate(rng, d)
    return d


# --------------------------------------------------------------------------- one run


def _strict_json(text: str) -> Any:
    def refuse(name: str) -> Any:
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


def _finite_numbers(value: Any) -> bool:
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return True
    if isinstance(value, (int, float)):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(_finite_numbers(v) for v in value.values())
    if isinstance(value, list):
        return all(_finite_numbers(v) for v in value)
    return False


def _budget(data: dict[str, Any]) -> dict[str, Any]:
    """Shorten a case that loads and would run longer than the fuzzing budget."""
    from mecanum import scenario as S
    from mecanum.estimation import registry

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sc = S.from_dict(data)
    except Exception:  # refused (or broken): run it as it is, the CLI reports it
        return data
    slow = sc.plant.kind == "mujoco" or not registry.spec(sc.estimator).compiled
    budget = SLOW_TICK_BUDGET if slow else TICK_BUDGET
    ts = sc.timing.servo_period
    if sc.duration / ts <= budget:
        return data
    d = copy.deepcopy(data)
    d.setdefault("timing", {})["duration"] = budget * ts
    return d


def classify(rc: int | None, err: str, out_dir: Path, raised: str | None) -> tuple[str, str]:
    """(outcome, detail) of one run."""
    if raised is not None:
        return "traceback", raised
    lines = [ln for ln in err.splitlines() if not ln.startswith("mecanum: warning: ")]
    if "Traceback" in err:
        return "traceback", err[-2000:]
    if rc == 0:
        try:
            metrics = _strict_json((out_dir / "metrics.json").read_text())
        except (OSError, ValueError) as exc:
            return "non-finite", f"metrics.json: {exc}"
        if not _finite_numbers(metrics):
            return "non-finite", "metrics.json has a non-finite number"
        log = (out_dir / "log.csv").read_text()
        if re.search(r"(?i)\b(nan|inf)\b", log):
            return "non-finite", "log.csv has nan/inf"
        return "ok", ""
    if rc == 3:
        if out_dir.exists():
            return "traceback", "diverged but wrote an output"
        if any("diverged at t" in ln for ln in lines):
            return "diverged", lines[0][:200]
        return "traceback", "exit 3 without 'diverged at t'"
    if rc == 2:
        if out_dir.exists():
            return "refused-without-field", "refused but wrote an output"
        if not lines:
            return "refused-without-field", "no message"
        for ln in lines:
            if len(ln) > MAX_LINE:
                return "refused-without-field", f"line of {len(ln)} characters: {ln[:200]}"
            body = ln.removeprefix("mecanum: error: ")
            body = re.sub(r"^\S+\.toml: ", "", body)
            head, _, rest = body.partition(": ")
            if rest.startswith("unknown section ("):
                continue  # names the section as written and lists the real ones
            if rest.startswith("unknown key") and names_field(head.partition(".")[0]):
                continue  # a real section, the key as written, the real keys listed
            if not names_field(head):
                return "refused-without-field", ln[:300]
        return "refused-with-field", lines[0][:200]
    return "traceback", f"exit {rc}: {err[-1000:]}"


def run_one(data: dict[str, Any], workdir: Path) -> tuple[str, str]:
    """Write ``data`` as a scenario file, run ``mecanum simulate`` in-process, classify."""
    from mecanum import cli
    from mecanum.scenario import dumps

    data = _budget(data)
    path = workdir / "case.toml"
    out_dir = workdir / "out"
    shutil.rmtree(out_dir, ignore_errors=True)
    try:
        path.write_text(dumps(data), encoding="utf-8")
    except (TypeError, ValueError) as exc:  # not writable as TOML: not a case
        return "refused-with-field", f"unwritable case: {exc}"
    err, raised, rc = io.StringIO(), None, None
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            with warnings.catch_warnings():
                warnings.simplefilter("default")
                rc = cli.main(["simulate", str(path), "--out", str(out_dir)])
    except BaseException as exc:  # everything that escapes main counts
        raised = "".join(traceback.format_exception(exc))[-2000:]
    return classify(rc, err.getvalue(), out_dir, raised)


# --------------------------------------------------------------------------- the driver


def warm_up(work: Path) -> None:
    """Run every base once (compiles the kernels: not timed as a case)."""
    for base in _bases():
        base.pop("table_slip", None)
        run_one(base, work)


def _worker(conn, seed: int) -> None:
    work = Path(tempfile.mkdtemp(prefix="mecanum-fuzz-"))
    try:
        warm_up(work)
        conn.send("ready")
        while True:
            index = conn.recv()
            if index is None:
                return
            conn.send(run_one(case(seed, index), work))
    finally:
        shutil.rmtree(work, ignore_errors=True)


def run(n: int, seed: int, workers: int, timeout: float, progress: bool = True, start: int = 0):
    """Run cases start..start + n - 1; returns (Counter of outcomes, {outcome: (index,
    detail)})."""
    here = str(Path(__file__).resolve().parent)
    if here not in sys.path:  # the spawned workers import this module by name
        sys.path.insert(0, here)
    import _pool  # beside this file

    counts: Counter[str] = Counter()
    examples: dict[str, list[tuple[int, str]]] = {}
    slots = [_pool.Slot(_worker, (seed,)) for _ in range(max(1, workers))]
    done = 0
    t_start = time.monotonic()

    def record(index: int, outcome: str, detail: str) -> None:
        nonlocal done
        counts[outcome] += 1
        if len(examples.setdefault(outcome, [])) < 12:
            examples[outcome].append((index, detail))
        done += 1
        if progress and done % 500 == 0:
            rate = done / (time.monotonic() - t_start)
            print(f"[{done}/{n}] {dict(counts)} ({rate:.1f} cases/s)", file=sys.stderr)

    try:
        _pool.run_cases(slots, range(start, start + n), timeout, record)
    finally:
        for s in slots:
            s.close()
    return counts, examples


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=10000, help="number of cases")
    parser.add_argument("--seed", type=int, default=0, help="seed of the cases")
    parser.add_argument("--start", type=int, default=0, help="index of the first case")
    parser.add_argument("--workers", type=int, default=2, help="worker processes")
    parser.add_argument("--timeout", type=float, default=60.0, help="per-case timeout, s")
    parser.add_argument("--json", action="store_true", help="print the counts as JSON")
    args = parser.parse_args(argv)
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    t0 = time.monotonic()
    counts, examples = run(args.n, args.seed, args.workers, args.timeout, start=args.start)
    elapsed = time.monotonic() - t0
    if args.json:
        print(json.dumps({k: counts.get(k, 0) for k in OUTCOMES}))
    else:
        print(f"{args.n} cases, seed {args.seed}, {elapsed:.0f} s")
        for k in OUTCOMES:
            print(f"  {k:24s} {counts.get(k, 0)}")
        for k in OUTCOMES:
            if k != "ok" and k in examples:
                for index, detail in examples[k][: 1 if k == "refused-with-field" else 12]:
                    print(f"example {k} (case {index}): {detail[:600]}")
    bad = sum(counts.get(k, 0) for k in ("traceback", "hang", "non-finite"))
    bad += counts.get("refused-without-field", 0)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
