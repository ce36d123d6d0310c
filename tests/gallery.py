"""Shared by test_examples.py and test_docs.py: every example run once, the site built once.

Both are cached for the test session, so the examples run once (in quick mode) and the strict
docs build reuses their figures and printed outputs instead of running them again.
"""

from __future__ import annotations

import atexit
import functools
import importlib.util
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))
#: what the docs extra installs: without it the site cannot be built
DOCS_PACKAGES = ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python")
DOCS_MISSING = [p for p in DOCS_PACKAGES if importlib.util.find_spec(p.split(".")[0]) is None]
SKIP_DOCS = f"the docs extra is not installed (pip install -e '.[docs]'): no {DOCS_MISSING}"


def _tmpdir(prefix: str) -> Path:
    path = Path(tempfile.mkdtemp(prefix=prefix))
    atexit.register(shutil.rmtree, path, ignore_errors=True)
    return path


@functools.cache
def example_runs() -> tuple[Path, dict[str, subprocess.CompletedProcess]]:
    """(folder, runs): each example run as 'python examples/NAME.py --quick --out NAME.png' in
    folder, which then holds NAME.png and NAME.txt (what it printed), as the docs hook would."""
    folder = _tmpdir("nmpc-examples-")
    runs = {}
    for script in EXAMPLES:
        figure = folder / f"{script.stem}.png"
        cmd = [sys.executable, str(script), "--quick", "--out", figure.name]
        runs[script.stem] = done = subprocess.run(
            cmd, cwd=folder, capture_output=True, text=True, timeout=600
        )
        (folder / f"{script.stem}.txt").write_text(done.stdout)
    return folder, runs


@functools.cache
def built_site() -> tuple[Path, subprocess.CompletedProcess]:
    """(site, build): 'mkdocs build --strict' into a temporary folder, the gallery from the
    example runs."""
    figures, _ = example_runs()
    site = _tmpdir("nmpc-site-")
    env = {**os.environ, "NMPC_DOCS_FIGURES": str(figures), "NMPC_DOCS_QUICK": "1"}
    env["NO_MKDOCS_2_WARNING"] = "1"  # Material's notice about its successor
    cmd = [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml")]
    build = subprocess.run(
        [*cmd, "-d", str(site)], cwd=ROOT, env=env, capture_output=True, text=True, timeout=900
    )
    return site, build
