"""Killed runs keep their results (issue 14, must-show 2 and 4), and output paths are checked
before a run starts.

'nmpc bench' and 'nmpc sim' run in subprocesses that get SIGTERM or SIGINT part-way: the
bench leaves valid JSON Lines of the cells that finished and '--resume' completes the matrix
with the same non-timing results as an uninterrupted run; the sim still writes its trace and
plot. Exit statuses are 128 + the signal.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import imageio.v3 as iio3
import numpy as np
import pytest

from nmpc.benchmarks import schema, suite
from nmpc.cli import main as nmpc_main
from nmpc.mpc import Trace

#: 10 open-loop cells of about 0.4 s each (measured)
MATRIX = [
    "--problems",
    "bryson_denham",
    "-N",
    "4,6,8,10,12,14,16,18,20,22",
    "--method",
    "multiple_shooting",
    "--no-baseline",
    "--repeat",
    "1",
    "-q",
]
ENV = {**os.environ, "MUJOCO_GL": "egl"}


def lines(path: Path) -> list[str]:
    return path.read_text().splitlines() if path.exists() else []


def wait_for(predicate, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the run did not get far enough"
        time.sleep(0.05)


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("whole") / "r.json"
    assert nmpc_main(["bench", *MATRIX, "--out", str(out)]) == 0
    return suite.load(out)


@pytest.mark.parametrize(
    ("sig", "jobs"), [(signal.SIGTERM, "2"), (signal.SIGINT, "1")], ids=["SIGTERM-pool", "SIGINT"]
)
def test_a_killed_bench_keeps_its_cells_and_resumes(tmp_path, uninterrupted, sig, jobs):
    out = tmp_path / "results" / "r.json"  # the directory is created
    journal = tmp_path / "results" / "r.jsonl"
    cmd = [sys.executable, "-m", "nmpc", "bench", *MATRIX, "--jobs", jobs, "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_for(lambda: len(lines(journal)) >= 2, proc)
    start = time.monotonic()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    stopped = time.monotonic() - start
    print(f"\n{signal.Signals(sig).name}, --jobs {jobs}: exit {stopped:.3f} s after the signal")
    assert proc.returncode == 128 + sig, err
    # measured 0.03 to 0.09 s from the signal to the exit, the document and the CSV written
    assert stopped < 2.0, stopped
    cells = [json.loads(line) for line in lines(journal)]  # every line a whole cell
    assert 2 <= len(cells) < 10, err
    assert all(c["ok"] and c["metrics"]["success"] for c in cells)  # none cut short as failed
    partial = suite.load(out)
    schema.validate(partial)
    assert partial["interrupted"] == signal.Signals(sig).name
    assert [c["id"] for c in partial["cells"]] == sorted(
        (c["id"] for c in cells), key=[c["id"] for c in uninterrupted["cells"]].index
    )
    assert f"resume with --resume {journal}" in err
    # the rest of the matrix, in this process
    assert nmpc_main(["bench", *MATRIX, "--out", str(out), "--resume", str(journal)]) == 0
    whole = suite.load(out)
    schema.validate(whole)
    assert "interrupted" not in whole
    assert suite.compare(whole, uninterrupted) == []
    assert len(lines(journal)) == 10  # the resumed cells and the new ones, each once
    resumed = {c["id"]: c for c in cells}
    for c in whole["cells"]:  # the finished cells are kept as they were, timings included
        if c["id"] in resumed:
            assert c["timing"]["cell_time"] == resumed[c["id"]]["timing"]["cell_time"]


def test_resume_skips_a_cut_line_and_rejects_what_is_not_a_journal(tmp_path, uninterrupted):
    journal = tmp_path / "r.jsonl"
    whole = [json.dumps(c) for c in uninterrupted["cells"][:3]]
    journal.write_text("\n".join(whole) + "\n" + whole[3 - 1][:40])  # killed mid-line
    assert [c["id"] for c in suite.read_journal(journal)] == [
        c["id"] for c in uninterrupted["cells"][:3]
    ]
    journal.write_text("not json\n" + whole[0] + "\n")
    with pytest.raises(ValueError, match="--resume .*line 1 is not JSON"):
        suite.read_journal(journal)
    assert nmpc_main(["bench", *MATRIX, "--resume", str(tmp_path / "missing.jsonl")]) == 2


def test_an_interrupted_sim_writes_its_trace_and_plot(tmp_path):
    """SIGINT after five solves (counted in the solver output of -v) of a 20 s car run with a
    GIF of one frame per step."""
    out, plot, video = tmp_path / "t.npz", tmp_path / "p.png", tmp_path / "v.gif"
    cmd = [sys.executable, "-m", "nmpc", "sim", "car", "--duration", "20", "-q", "-v"]
    cmd += ["--out", str(out), "--plot", str(plot), "--video", str(video)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    solves = 0
    for line in proc.stdout:
        solves += line.startswith("EXIT:")
        if solves >= 5:
            break
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    tr = Trace.load(out)
    # the fifth solve done, its step maybe not (measured: 4 to 7 steps)
    assert 4 <= tr.steps < 400 and tr.failure == "Interrupted: SIGINT"
    assert np.all(tr.success) and len(tr.t) == tr.steps + 1 and tr.x_true.shape[0] == len(tr.t)
    np.testing.assert_allclose(np.diff(tr.t), 0.05, atol=1e-9)  # the scenario's 20 Hz
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"stopped after {tr.steps} steps" in err
    frames = re.search(r"video .*v\.gif \((\d+) frames\)", err)
    if frames is None:
        pytest.skip("no offscreen rendering here: " + err[-300:])
    # one frame per finished step (the last one may have been cut in its callback)
    n = len(iio3.imread(video, index=None))
    assert int(frames.group(1)) == n and tr.steps - 1 <= n <= tr.steps


class Ran(Exception):
    """Raised by the patched runners: the run started although an output path was bad."""


@pytest.fixture
def no_run(monkeypatch):
    def ran(*args, **kwargs):
        raise Ran

    import nmpc.sims.runner
    import nmpc.sims.scenarios
    import nmpc.transcription

    monkeypatch.setattr(suite, "run_cells", ran)
    monkeypatch.setattr(nmpc.sims.runner, "run", ran)
    monkeypatch.setattr(nmpc.sims.scenarios, "build", ran)
    monkeypatch.setattr(nmpc.transcription, "solve", ran)


BAD_PATHS = [
    (["bench", *MATRIX], "--out", "file/r.json", "'.*file' is a file"),
    (["bench", *MATRIX], "--out", "r.csv", r"--out must end in one of \('.json',\)"),
    (["bench", *MATRIX], "--plot", "file/p.png", "--plot .*'.*file' is a file"),
    (["bench", *MATRIX], "--report", "dir.md", "--report .*is a directory"),
    (["sim", "car"], "--out", "file/t.npz", "--out .*'.*file' is a file"),
    (["sim", "car"], "--out", "t.txt", "--out must end in one of"),
    (["sim", "car"], "--video", "file/v.mp4", "--video .*'.*file' is a file"),
    (["sim", "car"], "--plot", "dir.png", "--plot .*is a directory"),
    (["sim", "car"], "--plot", "p.xyz", "--plot must end in one of .*'.png'"),
    (["bench", *MATRIX], "--plot", "p.xyz", "--plot must end in one of"),
    (["solve", "bryson_denham"], "--plot", "file/p.png", "--plot .*'.*file' is a file"),
    (["solve", "bryson_denham"], "--out", "s.txt", "--out must end in one of"),
]


@pytest.mark.parametrize(("argv", "flag", "path", "message"), BAD_PATHS)
def test_bad_output_paths_fail_before_the_run(tmp_path, capsys, no_run, argv, flag, path, message):
    (tmp_path / "file").write_text("in the way")
    (tmp_path / "dir.md").mkdir()
    (tmp_path / "dir.png").mkdir()
    assert nmpc_main([*argv, flag, str(tmp_path / path)]) == 2  # not Ran: nothing started
    assert re.search(message, capsys.readouterr().err)


def test_a_missing_directory_is_created_before_the_run(tmp_path, no_run):
    with pytest.raises(Ran):
        nmpc_main(["sim", "car", "--out", str(tmp_path / "a/b/t.csv")])
    assert (tmp_path / "a" / "b").is_dir() and not (tmp_path / "a/b/t.csv").exists()


def test_interruptible_records_the_signal_and_leaves_ignored_ones_alone():
    import pickle

    from nmpc.transcription import interrupt

    previous = signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        with interrupt.interruptible(signal.SIGINT, signal.SIGTERM):
            assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN  # a worker's stays
            with pytest.raises(interrupt.Interrupted) as info:
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(1.0)  # the handler runs before this returns
            assert interrupt.pending() == signal.SIGINT
            with pytest.raises(interrupt.Interrupted):  # what a solver calls after a solve
                interrupt.check()
        assert interrupt.pending() is None
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        back = pickle.loads(pickle.dumps(info.value))  # from a worker to the parent
        assert back.signum == signal.SIGINT and back.exit_status == 130
    finally:
        signal.signal(signal.SIGTERM, previous)
