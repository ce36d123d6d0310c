"""Compiled NLP functions and their disk cache (issue 10), measured by counting compilations."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from nmpc.mpc import MPC, ModelPlant, closed_loop
from nmpc.ocp.library import get_problem
from nmpc.transcription import codegen, prepare, solve

pytestmark = pytest.mark.skipif(codegen.find_compiler() is None, reason="no C compiler")

# Bryson-Denham at N = 10: a small NLP whose C code compiles in well under a second
PROBLEM, N = "bryson_denham", 10


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path))
    return tmp_path


def build(**kwargs):
    return prepare(get_problem(PROBLEM), "multiple_shooting", N=N, compiled=True, **kwargs)


def test_a_second_start_loads_the_library_and_solves_as_the_interpreted_path(cache):
    before = codegen.compilations()
    first = build()
    assert codegen.compilations() == before + 1 and first.solver.compiled
    second = build()
    assert codegen.compilations() == before + 1  # a hit: loaded, not compiled
    assert second.solver.library == first.solver.library
    assert Path(second.solver.library).parent == cache
    sol = second.solve()
    ref = solve(get_problem(PROBLEM), "multiple_shooting", N=N)
    # the same functions, evaluated in C: measured 0 difference in u, 1e-16 in J
    np.testing.assert_allclose(sol.u, ref.u, atol=1e-12)
    assert sol.objective == pytest.approx(ref.objective, rel=1e-12)
    assert sol.iterations == ref.iterations


def test_the_cache_misses_when_the_problem_or_generated_code_changes(cache):
    build()
    count = codegen.compilations()
    prepare(get_problem(PROBLEM), "multiple_shooting", N=N + 1, compiled=True)
    assert codegen.compilations() == count + 1  # another NLP
    prepare(get_problem(PROBLEM, limit=0.12), "multiple_shooting", N=N, compiled=True)
    assert codegen.compilations() == count + 1  # bounds are solver inputs, not code: a hit
    build(options={"hessian_approximation": "limited-memory"})
    assert codegen.compilations() == count + 2  # no Hessian function to generate
    build(solver="fatrop")
    assert codegen.compilations() == count + 3  # Fatrop asks for other derivatives
    build(options={"tol": 1e-6, "max_iter": 50})
    assert codegen.compilations() == count + 3  # options that change no code: a hit


def test_a_truncated_or_corrupted_library_is_rebuilt(cache):
    lib = Path(build().solver.library)
    count = codegen.compilations()
    lib.write_bytes(lib.read_bytes()[: lib.stat().st_size // 2])
    again = build()
    assert codegen.compilations() == count + 1 and again.solve().success
    manifest = next(cache.glob("*.json"))
    manifest.write_text("{not json")
    build()
    assert codegen.compilations() == count + 2
    assert json.loads(manifest.read_text())["sha256"]  # rewritten


def test_concurrent_starts_do_not_clobber_each_other(cache):
    script = textwrap.dedent(
        f"""
        from nmpc.ocp.library import get_problem
        from nmpc.transcription import prepare
        sol = prepare(get_problem({PROBLEM!r}), "multiple_shooting", N={N + 2},
                      compiled=True).solve()
        print(sol.success, sol.objective)
        """
    )
    env = {**os.environ, codegen.CACHE_ENV: str(cache)}
    procs = [
        subprocess.Popen([sys.executable, "-c", script], env=env, stdout=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    outs = [p.communicate(timeout=300)[0].split() for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert outs[0] == outs[1] and outs[0][0] == "True"
    count = codegen.compilations()
    prepare(get_problem(PROBLEM), "multiple_shooting", N=N + 2, compiled=True)
    assert codegen.compilations() == count  # the entry they left is valid
    assert not list(cache.glob("nmpc-cc-*"))  # no temporary left behind


def test_without_a_compiler_one_warning_and_the_interpreted_path(tmp_path):
    script = textwrap.dedent(
        f"""
        from nmpc.ocp.library import get_problem
        from nmpc.transcription import codegen, prepare
        a = prepare(get_problem({PROBLEM!r}), "multiple_shooting", N={N}, compiled=True)
        b = prepare(get_problem({PROBLEM!r}), "multiple_shooting", N={N}, compiled=True)
        print(a.solver.compiled, b.solver.compiled, codegen.compilations(),
              a.solve().success)
        """
    )
    env = {k: v for k, v in os.environ.items() if k != "CC"}
    env.update(PATH="", **{codegen.CACHE_ENV: str(tmp_path)})
    run = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["False", "False", "0", "True"]
    assert run.stderr.count("no C compiler found on the PATH") == 1, run.stderr


def test_a_compiled_controller_starts_from_the_cache(cache):
    ocp = get_problem("car_circle")
    before = codegen.compilations()
    a = MPC(ocp, "multiple_shooting", N=4, dt=0.05, compiled=True)
    b = MPC(ocp, "multiple_shooting", N=4, dt=0.05, compiled=True)
    assert codegen.compilations() == before + 1  # cold and warm instances share one library
    ref = MPC(ocp, "multiple_shooting", N=4, dt=0.05)
    us = []
    for ctrl in (b, ref):
        plant = ModelPlant(ocp)
        plant.reset(np.zeros(4))
        us.append(closed_loop(ctrl, plant, steps=5).u)
    np.testing.assert_allclose(us[0], us[1], atol=1e-10)  # measured 1e-15
    assert a.solver.library == b.solver.library
