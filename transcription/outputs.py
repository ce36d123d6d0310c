"""Output files: checked before a run starts, written whole or not at all.

'output_path' is the one rule for every file the project writes (Trace.save, Solution.save,
--out, --plot, --video, --report): a missing parent directory is created, and a directory
where the file should be, a file where a directory should be, an unwritable directory or
a suffix outside the allowed ones is a ValueError naming the argument, before any work.
'write_atomic' writes through a temporary file in the same directory and 'os.replace', so an
interrupted write leaves the previous file (or none), never half of one.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path


def figure_formats() -> tuple[str, ...]:
    """The suffixes matplotlib can save a figure as ('.png', '.pdf', '.svg', ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return tuple("." + k for k in FigureCanvasBase.get_supported_filetypes())


def output_path(path: str | os.PathLike, what: str, suffixes: Sequence[str] = ()) -> Path:
    """'path' as a Path, its parent directories created; 'what' names the argument in the
    errors ('--out', 'path'); 'suffixes' (lower case, with the dot) are the formats allowed."""
    if not isinstance(path, (str, os.PathLike)) or isinstance(path, bytes):
        raise TypeError(f"{what} must be a file path, got {type(path).__name__}")
    path = Path(path)
    if str(path) in ("", "."):
        raise ValueError(f"{what} must be a file path, got {str(path)!r}")
    if suffixes and path.suffix.lower() not in suffixes:
        raise ValueError(
            f"{what} must end in one of {tuple(suffixes)} (the suffix picks the format), "
            f"got {str(path)!r}"
        )
    if path.is_dir():
        raise ValueError(f"{what} {str(path)!r} is a directory, not a file")
    parent = path.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        blocker = next((p for p in (parent, *parent.parents) if p.is_file()), parent)
        raise ValueError(
            f"{what} {str(path)!r}: cannot create its directory, {str(blocker)!r} is a file"
        ) from None
    except OSError as err:
        raise ValueError(f"{what} {str(path)!r}: cannot create its directory: {err}") from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{what} {str(path)!r}: the directory {str(parent)!r} is not writable")
    return path


def write_atomic(path: str | os.PathLike, write: Callable[[Path], None]) -> Path:
    """Call 'write(tmp)' on a temporary file next to 'path' (same suffix), then rename it
    onto 'path'; the temporary file is removed if 'write' raises."""
    path = Path(path)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(fd)
    tmp = Path(name)
    umask = os.umask(0)
    os.umask(umask)
    try:
        os.chmod(tmp, 0o666 & ~umask)  # as a plain open() would have made it
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """'write_atomic' of a text file."""
    return write_atomic(path, lambda tmp: tmp.write_text(text))
