"""Compiled functions with a disk cache: C code from CasADi's code generator, compiled once.

'nlp_library' generates C for the functions a solver evaluates (the NLP and the derivatives
the solver asks for), compiles it with the system C compiler to a shared library and keeps
the library in a cache directory (NMPC_CACHE_DIR, else the user cache directory), so the next
start of the same problem loads it instead of compiling; 'compiled_function' does the same
for any CasADi Function.

The cache key is the SHA-256 of the generated code of the NLP itself (or of the function),
of what else decides the generated code (the solver plugin and its options that change
which derivatives are generated, the CasADi version) and of the compiler (its path and
version line) and flags. An entry is a library named by key and content hash plus a
manifest; both are written under temporary names and renamed into place, so concurrent
starts never see half a file, and an entry whose library does not match its manifest's size
and hash (truncated, corrupted) is rebuilt. Without a C compiler on the PATH there is one
warning and the interpreted path.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca

if TYPE_CHECKING:
    from .solvers import Solver

CACHE_ENV = "NMPC_CACHE_DIR"
#: optimisation level: -O1 compiles a P2 NLP several times faster than -O2 for a similar speed
CFLAGS = ("-O1", "-fPIC", "-shared")

_counter = {"compilations": 0}
_warned = {"no_compiler": False}


def compilations() -> int:
    """How many times this process ran the C compiler (cache misses)."""
    return _counter["compilations"]


def cache_dir() -> Path:
    """$NMPC_CACHE_DIR, else the user cache directory: $XDG_CACHE_HOME/nmpc or ~/.cache/nmpc
    (~/Library/Caches/nmpc on macOS, %LOCALAPPDATA%/nmpc/Cache on Windows)."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches" / "nmpc"
    if sys.platform == "win32":
        return Path(os.environ.get("LOCALAPPDATA", Path.home())) / "nmpc" / "Cache"
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "nmpc"


@functools.cache
def _compiler(path_env: str, cc_env: str) -> tuple[str, str] | None:
    names = [cc_env] if cc_env else ["cc", "gcc", "clang"]
    for name in names:
        exe = shutil.which(name, path=path_env)
        if exe:
            try:
                out = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=30)
            except (OSError, subprocess.SubprocessError):
                continue
            return exe, (out.stdout.splitlines() or [""])[0]
    return None


def find_compiler() -> tuple[str, str] | None:
    """($CC or the first of cc, gcc, clang on the PATH, its version line), or None."""
    return _compiler(os.environ.get("PATH", ""), os.environ.get("CC", ""))


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _valid(directory: Path, key: str) -> Path | None:
    """The cached library of 'key' if its manifest and content agree."""
    try:
        manifest = json.loads((directory / f"{key}.json").read_text())
        lib = directory / manifest["library"]
        if lib.stat().st_size == manifest["size"] and _digest(lib) == manifest["sha256"]:
            return lib
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return None


def cached_library(parts: list[str], write_source: Callable[[Path], Path]) -> Path | None:
    """The shared library for the code identified by 'parts': from the cache, or written
    by 'write_source(directory) -> C file' and compiled. None without a compiler."""
    cc = find_compiler()
    if cc is None:
        if not _warned["no_compiler"]:
            _warned["no_compiler"] = True
            warnings.warn(
                "compiled=True: no C compiler found on the PATH (cc, gcc, clang or $CC); "
                "using the interpreted NLP functions",
                RuntimeWarning,
                stacklevel=3,
            )
        return None
    h = hashlib.sha256()
    for part in [*parts, ca.__version__, *cc, *CFLAGS]:
        h.update(part.encode())
        h.update(b"\0")
    key = h.hexdigest()[:32]
    directory = cache_dir()
    directory.mkdir(parents=True, exist_ok=True)
    lib = _valid(directory, key)
    if lib is not None:
        return lib
    with tempfile.TemporaryDirectory(prefix="nmpc-cc-", dir=directory) as tmp:
        source = write_source(Path(tmp))
        built = Path(tmp) / "lib.so"
        _counter["compilations"] += 1
        run = subprocess.run(
            [cc[0], *CFLAGS, str(source), "-o", str(built), "-lm"], capture_output=True, text=True
        )
        if run.returncode != 0:
            raise RuntimeError(f"compiling {source.name} failed:\n{run.stderr[-2000:]}")
        digest = _digest(built)
        lib = directory / f"{key}-{digest[:16]}.so"
        os.replace(built, lib)
        manifest = {"library": lib.name, "size": lib.stat().st_size, "sha256": digest}
        manifest.update(casadi=ca.__version__, compiler=list(cc), flags=list(CFLAGS))
        staged = Path(tmp) / "manifest.json"
        staged.write_text(json.dumps(manifest, indent=1))
        os.replace(staged, directory / f"{key}.json")
    return lib


def _code(functions: list[ca.Function]) -> str:
    cg = ca.CodeGenerator("nmpc_code.c", {"with_header": False})
    for fn in functions:
        cg.add(fn)
    return cg.dump()


def nlp_library(solver: Solver, problem: dict, options: dict) -> str | None:
    """A compiled library of the NLP 'problem' and the derivatives 'solver' (built with
    the CasADi 'options') evaluates, for ca.nlpsol(name, plugin, library, options)."""
    x, p = problem["x"], problem["p"]
    oracle = ca.Function("nlp", [x, p], [problem["f"], problem["g"]], ["x", "p"], ["f", "g"])
    top, native = solver.split_options(solver.options)
    key = json.dumps(solver.codegen_key(top, native), sort_keys=True, default=repr)

    def write(directory: Path) -> Path:
        with contextlib.redirect_stdout(io.StringIO()):
            first = ca.nlpsol("nmpc_codegen", solver.plugin, problem, options)
        cg = ca.CodeGenerator("nmpc_nlp.c", {"with_header": False})
        cg.add(first.oracle())
        for name in first.get_function():
            cg.add(first.get_function(name))
        cg.generate(str(directory) + os.sep)
        return directory / "nmpc_nlp.c"

    lib = cached_library([_code([oracle]), solver.plugin, key], write)
    return None if lib is None else str(lib)


def compiled_function(fn: ca.Function) -> ca.Function:
    """'fn' compiled (and cached) as a shared library and loaded back; 'fn' itself
    without a compiler."""

    def write(directory: Path) -> Path:
        cg = ca.CodeGenerator("nmpc_fn.c", {"with_header": False})
        cg.add(fn)
        cg.generate(str(directory) + os.sep)
        return directory / "nmpc_fn.c"

    lib = cached_library([_code([fn])], write)
    return fn if lib is None else ca.external(fn.name(), str(lib))
