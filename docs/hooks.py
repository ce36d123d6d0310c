"""MkDocs hooks: the API reference pages, the example gallery and the benchmark figures.

'on_config' lays the sources out as the wheel does (nmpc/ocp, nmpc/mpc, ... as symbolic links to
the top-level folders that pyproject.toml maps with package-dir) in build/docs-src, where
mkdocstrings reads them. 'on_files' adds the generated pages: one reference page per package
(its public names, linked to where they are defined, then every module), the gallery (each
script of examples/ run into a figure, with its source), and the report's figures beside the
performance page.

The gallery runs each example in a subprocess with '--out FIGURE' (and '--quick' when the
environment variable NMPC_DOCS_QUICK is set); the text of a gallery page is the example's
docstring, followed by the figure, what the script printed and its source. NMPC_DOCS_FIGURES
names a folder of figures and printed outputs already made (NAME.png, NAME.txt, as the tests
leave them), which are used instead of running the examples again.
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import griffe
from mkdocs.structure.files import File

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
TREE = ROOT / "build" / "docs-src"
EXAMPLES = ROOT / "examples"
REPORT = ROOT / "benchmarks" / "report"


def packages() -> dict[str, str]:
    """The package -> folder map of pyproject.toml ('nmpc.ocp' -> 'ocp')."""
    setup = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    return setup["package-dir"]


def lay_out() -> None:
    """Lay the sources out under build/docs-src/nmpc: the namespace's own modules copied (griffe
    resolves links, and would then look for the subpackages beside the originals), each mapped
    subpackage a link to its folder."""
    top = TREE / "nmpc"
    top.mkdir(parents=True, exist_ok=True)
    for package, folder in packages().items():
        if package == "nmpc":
            for module in (ROOT / folder).glob("*.py"):
                shutil.copyfile(module, top / module.name)
            continue
        link = TREE.joinpath(*package.split("."))
        if not link.is_symlink():
            link.symlink_to(ROOT / folder)


# at import, when mkdocs loads the config: mkdocstrings reads its 'paths' before any hook's
# on_config runs, and drops a path that does not exist yet (a fresh clone has no build/)
lay_out()


def on_config(config):
    """Refresh the layout (a module added since the import)."""
    lay_out()
    return config


def public_modules(package: griffe.Module) -> list[str]:
    """The package's own modules, sorted, without private ones and __main__."""
    return sorted(
        m.path
        for name, m in package.modules.items()
        if not name.startswith("_") and not m.is_package
    )


def reference_page(package: griffe.Module) -> str:
    """The page of one package: docstring, its public names linked to their definitions, and
    the documentation of each of its modules (names defined in the package itself follow)."""
    lines = [f"# {package.path}", "", f"::: {package.path}", "    options:"]
    lines += ["      members: false", "      show_root_heading: false"]
    own = []
    exported = package.exports or []
    if exported:
        lines += ["", "## Public names", "", "| name | defined in |", "| --- | --- |"]
        for name in exported:
            member = package.members[name]
            target = member.final_target if member.is_alias else member
            if target.is_module and name in target.members:  # 'solve', module and function
                target = target.members[name]
            if not member.is_alias and not member.is_module:
                own.append(target.path)
            where = target.path if target.is_module else target.parent.path
            lines.append(f"| [`{name}`][{target.path}] | `{where}` |")
    for path in [*public_modules(package), *own]:
        lines += ["", f"::: {path}"]
    return "\n".join(lines) + "\n"


def example_docstring(path: Path) -> tuple[str, str]:
    """(title, body) of an example's module docstring: the first line and the rest."""
    doc = ast.get_docstring(ast.parse(path.read_text())) or path.stem
    title, _, body = doc.partition("\n")
    return title.strip().rstrip("."), body.strip()


def run_example(path: Path, folder: Path) -> tuple[bytes, str]:
    """(figure, printed output) of one example run in 'folder' (quick if NMPC_DOCS_QUICK is
    set), or those found there (a run of the tests leaves NAME.png and NAME.txt)."""
    figure, output = folder / f"{path.stem}.png", folder / f"{path.stem}.txt"
    if not (figure.is_file() and output.is_file()):
        cmd = [sys.executable, str(path), "--out", figure.name]  # prints "wrote NAME.png"
        cmd += ["--quick"] if os.environ.get("NMPC_DOCS_QUICK") else []
        done = subprocess.run(cmd, cwd=folder, capture_output=True, text=True, timeout=900)
        if done.returncode != 0 or not figure.is_file():
            raise RuntimeError(f"example {path.name} failed:\n{done.stdout}\n{done.stderr}")
        output.write_text(done.stdout)
    return figure.read_bytes(), output.read_text()


def gallery(config, files, folder: Path) -> None:
    """One page per example (docstring, figure, output, source) and an index of thumbnails."""
    cards = ["# Gallery", "", "Every example is a short script in `examples/`: run it with", ""]
    cards += ["    python examples/NAME.py [--quick] [--out FIGURE.png]", ""]
    cards += ["and it writes its figure (default `NAME.png` in the current folder).", ""]
    cards += ['<div class="grid cards" markdown>', ""]
    for script in sorted(EXAMPLES.glob("*.py")):
        name = script.stem
        figure, output = run_example(script, folder)
        title, body = example_docstring(script)
        files.append(File.generated(config, f"gallery/{name}.png", content=figure))
        page = [f"# {title}", "", body, "", f"![{title}]({name}.png)", ""]
        page += [f"`python examples/{script.name}` prints", "", "```text", output.rstrip()]
        code = script.read_text().split('"""', 2)[2].strip()  # the docstring is the text above
        page += ["```", "", "The script (its docstring is the text above):", "", "```python"]
        page += [code, "```", ""]
        files.append(File.generated(config, f"gallery/{name}.md", content="\n".join(page)))
        cards += [f"-   [![{title}]({name}.png)]({name}.md)", "", f"    [{title}]({name}.md)", ""]
    cards += ["</div>", ""]
    files.append(File.generated(config, "gallery/index.md", content="\n".join(cards)))


def on_files(files, config):
    loader = griffe.GriffeLoader(search_paths=[TREE], docstring_parser="numpy")
    root = loader.load("nmpc", try_relative_path=False)  # not the nmpc/ folder of the cwd
    loader.resolve_aliases(implicit=False, external=False)
    for package in packages():
        obj = root if package == "nmpc" else root[package.removeprefix("nmpc.")]
        content = reference_page(obj)
        files.append(File.generated(config, f"reference/{package}.md", content=content))
    for png in sorted(REPORT.glob("*.png")):
        files.append(File.generated(config, f"performance/{png.name}", abs_src_path=str(png)))
    ready = os.environ.get("NMPC_DOCS_FIGURES")
    if ready:
        gallery(config, files, Path(ready))
    else:
        with tempfile.TemporaryDirectory() as tmp:
            gallery(config, files, Path(tmp))
    return files
