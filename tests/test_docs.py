"""The documentation site: a strict build, every public name in the API reference, pages that
stay in step with the code (the DSL verbs, the README's commands, the included reports)."""

from __future__ import annotations

import importlib
import inspect
import re
import shlex
import warnings
from pathlib import Path

import pytest
from gallery import DOCS_MISSING, ROOT, SKIP_DOCS, built_site

from nmpc import OCP
from nmpc.cli import build_parser

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    tomllib = pytest.importorskip("tomli")

needs_docs = pytest.mark.skipif(bool(DOCS_MISSING), reason=SKIP_DOCS)
DOCS = ROOT / "docs"
PACKAGES = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]


@pytest.fixture(scope="module")
def site() -> Path:
    site, build = built_site()
    assert build.returncode == 0, f"mkdocs build --strict failed:\n{build.stderr[-5000:]}"
    return site


@pytest.fixture(scope="module")
def reference(site) -> str:
    return "\n".join(p.read_text() for p in sorted((site / "reference").rglob("*.html")))


def anchor(obj, package: str, name: str) -> str:
    """The id mkdocstrings gives the object where it is defined."""
    if inspect.ismodule(obj):
        return obj.__name__
    if inspect.isclass(obj) or inspect.isfunction(obj):
        return f"{obj.__module__}.{obj.__qualname__}"
    return ""  # a constant: found by its name under the package


def public_names():
    """(package, name, object) for the __all__ of every package of the wheel."""
    for package in PACKAGES:
        module = importlib.import_module(package)
        for name in module.__all__:
            obj = getattr(module, name, None)
            if obj is None:  # the modules that nmpc.sims and nmpc.benchmarks list
                obj = importlib.import_module(f"{package}.{name}")
            yield package, name, obj


def test_every_package_states_its_public_names():
    for package in PACKAGES:
        module = importlib.import_module(package)
        assert module.__all__, package
        missing = [n for n in module.__all__ if not hasattr(module, n)]
        for name in missing:  # only submodules may be listed without being imported
            importlib.import_module(f"{package}.{name}")


@needs_docs
def test_the_site_builds_strictly(site):
    for page in ("index.html", "getting-started/index.html", "about/index.html"):
        assert (site / page).is_file()
    for guide in ("dsl", "transcriptions", "solvers", "mpc", "sims", "benchmarks", "exact"):
        assert (site / "guide" / guide / "index.html").is_file()


@needs_docs
def test_every_public_name_is_in_the_api_reference(reference):
    ids = set(re.findall(r'id="(nmpc[\w.]*)"', reference))
    missing = []
    for package, name, obj in public_names():
        target = anchor(obj, package, name)
        if target:
            found = target in ids
        else:
            found = any(i.startswith(package + ".") and i.endswith("." + name) for i in ids)
        if not found:
            missing.append(f"{package}.{name} ({target or 'constant'})")
        if inspect.ismodule(obj):  # and everything public that the module defines
            for member, value in vars(obj).items():
                defined_here = getattr(value, "__module__", None) == obj.__name__
                if member.startswith("_") or not defined_here:
                    continue
                if inspect.isclass(value) or inspect.isfunction(value):
                    if f"{obj.__name__}.{member}" not in ids:
                        missing.append(f"{obj.__name__}.{member}")
    assert not missing, f"not in the API reference: {missing}"


@needs_docs
def test_the_reference_pages_link_each_public_name(site):
    for package in PACKAGES:
        page = (site / "reference" / package / "index.html").read_text()
        module = importlib.import_module(package)
        for name in module.__all__:
            assert f"<code>{name}</code></a>" in page, f"{package}.{name} is not linked"


@needs_docs
def test_included_pages_show_the_repository_files(site):
    problems = (site / "problems" / "index.html").read_text()
    assert "P1 cart-pole swing-up" in problems and "--8&lt;--" not in problems
    report = (site / "performance" / "index.html").read_text()
    assert "Best cells" in report and "Regenerating these tables" in report
    for png in re.findall(
        r"!\[\w+\]\((\w+\.png)\)", (ROOT / "benchmarks/report/README.md").read_text()
    ):
        assert (site / "performance" / png).is_file()
        assert f'src="{png}"' in report


def test_the_dsl_guide_names_every_verb():
    text = (DOCS / "guide" / "dsl.md").read_text()
    verbs = [n for n, v in vars(OCP).items() if not n.startswith("_") and callable(v)]
    assert len(verbs) >= 15
    missing = [v for v in verbs if f"ocp.{v}(" not in text]
    assert not missing, f"docs/guide/dsl.md does not show {missing}"


def test_getting_started_has_the_readmes_two_commands():
    readme = (ROOT / "README.md").read_text()
    page = (DOCS / "getting-started.md").read_text()
    for marker in ("main-command", "test-command"):
        command = readme.split(f"<!-- {marker} -->", 1)[1].split("```")[1].split("\n", 1)[1]
        assert command.strip() in page


def test_the_guides_commands_use_current_flags():
    parser = build_parser()
    for page in DOCS.rglob("*.md"):
        for line in re.findall(
            r"^(nmpc (?:solve|sim|bench|list)\b[^\n|#]*)", page.read_text(), re.M
        ):
            words = [w for w in shlex.split(line.rstrip("\\ ")) if w != "\\"]
            if any(ch in line for ch in "|[]") or "..." in line:
                continue  # a synopsis, not a command
            with warnings.catch_warnings():
                warnings.simplefilter("error")  # no deprecated spelling
                parser.parse_args(words[1:])


def test_getting_started_examples_run(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    text = (DOCS / "getting-started.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) == 3
    for i, block in enumerate(blocks):
        exec(compile(block, f"getting-started.md example {i + 1}", "exec"), {})
    out = capsys.readouterr().out
    assert "objective  12" in out  # the rest-to-rest optimum, J* = 12
    assert (tmp_path / "rest_to_rest.png").is_file() and (tmp_path / "car.png").is_file()
