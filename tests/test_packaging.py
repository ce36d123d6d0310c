"""Packaging: one import namespace ``nmpc``, built into a real wheel and imported from it."""

from __future__ import annotations

import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: the design card's top-level folders, mapped to nmpc.<folder>, and the namespace's own
FOLDERS = ("ocp", "transcription", "mpc", "sims", "benchmarks", "nmpc")
GENERIC = ("mpc", "ocp", "transcription", "sims", "benchmarks")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """A wheel built from the working tree by pip, the way a user's install builds it."""
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(ROOT)],
        check=True,
        capture_output=True,
        text=True,
    )
    (path,) = out.glob("nmpc-*.whl")
    return path


def test_the_wheel_holds_only_the_nmpc_namespace(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    outside = [n for n in names if not n.startswith("nmpc/") and ".dist-info/" not in n]
    assert outside == []
    modules = {n for n in names if n.endswith(".py")}
    # every module of every folder is in the wheel, under nmpc/<folder>/ (nmpc's own at nmpc/)
    for folder in FOLDERS:
        for src in (ROOT / folder).rglob("*.py"):
            rel = src.relative_to(ROOT / folder).as_posix()
            target = f"nmpc/{rel}" if folder == "nmpc" else f"nmpc/{folder}/{rel}"
            assert target in modules, f"{src.relative_to(ROOT)} is missing from the wheel"
    for data in (
        "nmpc/sims/assets/quadrotor.xml",
        "nmpc/sims/assets/car.xml",
        "nmpc/benchmarks/schema.json",
        "nmpc/benchmarks/PROBLEMS.md",
    ):
        assert data in names


def test_a_venv_with_only_the_wheel_imports_nmpc_and_no_generic_names(wheel, tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    subprocess.run(
        [str(py), "-m", "pip", "install", "-q", "--no-deps", str(wheel)],
        check=True,
        capture_output=True,
    )
    # the dependencies (numpy, casadi, ...) come from this test's environment: a path entry, so
    # its .pth files (among them the editable nmpc's finder) are not run
    site = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    Path(site, "deps.pth").write_text(sysconfig.get_path("purelib") + "\n")
    code = (
        "import importlib.util, nmpc.mpc, nmpc.sims; "
        "print(nmpc.__file__); "
        f"print([m for m in {GENERIC!r} if importlib.util.find_spec(m) is not None])"
    )
    out = subprocess.run(
        [str(py), "-c", code], cwd=tmp_path, check=True, capture_output=True, text=True
    ).stdout.splitlines()
    assert out[0].startswith(site)
    assert out[1] == "[]"
    for name in GENERIC:
        res = subprocess.run(
            [str(py), "-c", f"import {name}"], cwd=tmp_path, capture_output=True, text=True
        )
        assert res.returncode != 0 and "No module named" in res.stderr


def test_the_installed_environment_has_no_generic_top_level_names(tmp_path):
    code = f"import importlib.util; print([m for m in {GENERIC!r} if importlib.util.find_spec(m)])"
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, check=True, capture_output=True, text=True
    ).stdout.strip()
    assert out == "[]"


def test_the_top_level_names_a_user_needs_first():
    import nmpc

    assert set(nmpc.__all__) == {
        "OCP",
        "solve",
        "resimulate",
        "MPC",
        "closed_loop",
        "ModelPlant",
        "__version__",
    }
    from nmpc.mpc import MPC, ModelPlant, closed_loop
    from nmpc.ocp import OCP
    from nmpc.transcription import resimulate, solve

    assert (nmpc.OCP, nmpc.solve, nmpc.resimulate, nmpc.MPC, nmpc.closed_loop, nmpc.ModelPlant) == (
        OCP,
        solve,
        resimulate,
        MPC,
        closed_loop,
        ModelPlant,
    )


def test_imports_inside_the_project_are_relative_or_qualified():
    import re

    bare = re.compile(r"^\s*(from|import)\s+(ocp|transcription|mpc|sims|benchmarks)\b", re.M)
    offenders = [
        str(p.relative_to(ROOT))
        for folder in (*FOLDERS, "tests")
        for p in (ROOT / folder).rglob("*.py")
        if bare.search(p.read_text())
    ]
    assert offenders == []


def test_citations_of_the_standard_problems_point_into_the_repository():
    tracked = subprocess.run(
        ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    assert "benchmarks/PROBLEMS.md" in tracked
    for name in tracked:
        path = ROOT / name
        if (
            name == "tests/test_packaging.py"
            or path.suffix in (".png", ".mp4", ".gif")
            or not path.is_file()
        ):
            continue
        text = path.read_text(errors="ignore")
        for line in text.splitlines():
            if "PROBLEMS.md" in line:
                assert "benchmarks/PROBLEMS.md" in line, f"{name}: {line.strip()}"
        assert "../shared" not in text, name
