"""The README's examples run verbatim, and its two commands use the documented flags."""

from __future__ import annotations

import re
import shlex
import warnings
from pathlib import Path

import pytest

from nmpc.cli import build_parser

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()
EXAMPLES = re.findall(r"```python\n(.*?)```", README, re.S)


def test_the_readme_has_examples():
    assert len(EXAMPLES) >= 2


@pytest.mark.parametrize("index", range(len(EXAMPLES)))
def test_a_readme_example_runs_verbatim(index, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    exec(compile(EXAMPLES[index], f"README.md example {index + 1}", "exec"), {})
    assert capsys.readouterr().out.strip()


@pytest.mark.parametrize("marker", ["main-command", "test-command"])
def test_the_readme_commands_use_current_flags(marker):
    block = README.split(f"<!-- {marker} -->", 1)[1].split("```")[1]
    command = block.split("\n", 1)[1].strip()
    for part in command.split("&&"):
        words = shlex.split(part)
        if words[0].endswith("/nmpc"):
            with warnings.catch_warnings():
                warnings.simplefilter("error")  # no deprecated spelling
                build_parser().parse_args(words[1:])
