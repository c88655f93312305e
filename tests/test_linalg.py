"""The kernels' small linear algebra (``mecanum._linalg``) against NumPy's own expressions, on
the active backend in-process and on the Python backend in a subprocess (its functions are
NumPy whole-array forms, defined only where numba is not used)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from mecanum import _linalg

RNG = np.random.default_rng(20261224)


def _cases():
    out = []
    for n in (3, 8):
        a = RNG.normal(size=(n, n))
        p = a @ a.T + n * np.eye(n)  # a covariance
        gain = RNG.normal(size=(n, 4)) * 0.3
        out.append(
            {
                "p": p.tolist(),
                "gain": gain.tolist(),
                "r": RNG.uniform(1e-4, 1e-2, size=3).tolist(),
                "nu": RNG.normal(size=3).tolist(),
                "x": RNG.normal(size=n).tolist(),
                "i": int(RNG.integers(0, n)),
                "a": float(RNG.uniform(0.5, 1.0)),
                "b": RNG.normal(size=(3, 4)).tolist(),
                "v": RNG.normal(size=4).tolist(),
            }
        )
    return out


CASES = _cases()


def _run(lin, case) -> dict[str, list]:
    """Every primitive of ``lin`` (a ``_linalg`` module) on one case."""
    n = len(case["x"])
    p = np.array(case["p"])
    gain = np.array(case["gain"])
    rx, ry, rh = case["r"]
    pj = p.copy()
    lin.joseph(pj, gain, rx, ry, rh, np.zeros((8, 8)), np.zeros((8, 8)))
    x = np.array(case["x"])
    lin.add_gain(x, gain, np.array(case["nu"]), n)
    ps = p.copy()
    lin.scale_row_col(ps, case["i"], case["a"])
    out = np.zeros((3, 4))
    lin.scale_cols(np.array(case["b"]), np.array(case["v"]), out)
    return {
        "joseph": pj.tolist(),
        "add_gain": x.tolist(),
        "scale_row_col": ps.tolist(),
        "scale_cols": out.tolist(),
    }


def _expected(case) -> dict[str, np.ndarray]:
    n = len(case["x"])
    p = np.array(case["p"])
    k = np.array(case["gain"])[:, :3]
    h = np.hstack([np.eye(3), np.zeros((3, n - 3))])
    ikh = np.eye(n) - k @ h
    joseph = ikh @ p @ ikh.T + k @ np.diag(case["r"]) @ k.T
    d = np.ones(n)
    d[case["i"]] = case["a"]
    return {
        "joseph": 0.5 * (joseph + joseph.T),
        "add_gain": np.array(case["x"]) + k @ np.array(case["nu"]),
        "scale_row_col": np.diag(d) @ p @ np.diag(d),
        "scale_cols": np.array(case["b"]) @ np.diag(case["v"]),
    }


def _check(got: dict, case) -> None:
    for name, want in _expected(case).items():
        np.testing.assert_allclose(np.array(got[name]), want, rtol=1e-12, atol=1e-12, err_msg=name)


@pytest.mark.parametrize("k", range(len(CASES)))
def test_primitives_on_the_active_backend(k: int) -> None:
    _check(_run(_linalg, CASES[k]), CASES[k])


def test_primitives_on_the_python_backend() -> None:
    script = (
        "import json, sys\n"
        "sys.path.insert(0, sys.argv[1])\n"
        "import test_linalg as t\n"
        "from mecanum import _jit, _linalg\n"
        "assert not _jit.COMPILED\n"
        "print(json.dumps([t._run(_linalg, c) for c in t.CASES]))\n"
    )
    env = dict(os.environ, MECANUM_BACKEND="python")
    done = subprocess.run(
        [sys.executable, "-c", script, os.path.dirname(__file__)],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    for got, case in zip(json.loads(done.stdout), CASES, strict=True):
        _check(got, case)
