"""Fault injection: a write that fails halfway, an interrupt and a termination, a race
for one output. Whatever happens, a command leaves either all of its outputs or none,
never a temporary file, and a sweep interrupted by SIGINT resumes to the same table."""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from bad_input import SHORT, snapshot

from rrr3jax import cli
from rrr3jax.io.files import Outputs, atomic_write


def _run(capsys, *argv) -> tuple[int, str, str]:
    code = cli.main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_a_write_that_fails_halfway_leaves_nothing(tmp_path, capsys):
    """A file-size limit above the npz and the CSV (about 20 kB each) and below a figure
    (more than 30 kB): the npz and the CSV are written, the first figure fails, the
    command says so in one line (exit 2), and no file, folder or temporary is left."""
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (25_000, hard))
    try:
        code, out, err = _run(
            capsys, "simulate", "canonical-1", *SHORT, "--out", tmp_path / "r.npz",
            "--csv", tmp_path / "r.csv", "--plot", tmp_path / "plots",
        )  # fmt: skip
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
    assert code == 2, err
    assert err.startswith("rrr3jax simulate: error: ") and err.count("\n") == 1, err
    assert "File too large" in err and "plots" in err, err
    assert snapshot(tmp_path) == {}


def test_outputs_appear_together_or_not_at_all(tmp_path):
    """`Outputs`: nothing is in place before the block ends; an error inside it removes
    every staged file and folder; at the end all of them appear, with the usual modes."""
    with pytest.raises(RuntimeError), Outputs(force=False) as outputs:
        Path(outputs.file(tmp_path / "a.txt")).write_text("a")
        (outputs.folder(tmp_path / "figures") / "f.png").write_bytes(b"png")
        raise RuntimeError("the work failed")
    assert snapshot(tmp_path) == {}
    with Outputs(force=False) as outputs:
        Path(outputs.file(tmp_path / "a.txt")).write_text("a")
        (outputs.folder(tmp_path / "figures") / "f.png").write_bytes(b"png")
        assert not (tmp_path / "a.txt").exists() and not (tmp_path / "figures").exists()
    umask = os.umask(0)
    os.umask(umask)
    assert (tmp_path / "a.txt").read_text() == "a"
    assert (tmp_path / "figures" / "f.png").read_bytes() == b"png"
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o666 & ~umask
    assert (tmp_path / "figures").stat().st_mode & 0o777 == 0o777 & ~umask
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "figures"]


def test_a_file_created_meanwhile_is_kept_and_the_commit_undone(tmp_path):
    """Without --force, another process's file that appears while the outputs are staged
    wins: the commit raises, keeps that file, and removes the outputs it had placed."""
    outputs = Outputs(force=False)
    Path(outputs.file(tmp_path / "a.txt")).write_text("mine")
    Path(outputs.file(tmp_path / "b.txt")).write_text("mine")
    (tmp_path / "b.txt").write_text("theirs")
    with pytest.raises(FileExistsError, match="appeared while rrr3jax was writing it"):
        outputs.commit()
    assert (tmp_path / "b.txt").read_text() == "theirs"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.txt"]


def test_racing_writers_without_force_cannot_both_win(tmp_path):
    """Eight threads create one path with `atomic_write(..., overwrite=False)` at once:
    exactly one succeeds, the file holds its bytes whole, no temporary file is left."""
    path, barrier, outcome = tmp_path / "r.txt", threading.Barrier(8), {}

    def write(k: int) -> None:
        def content(tmp):
            Path(tmp).write_text(f"writer {k}\n" * 1000)
            barrier.wait()  # every writer has its file ready before any moves it

        try:
            atomic_write(path, content, overwrite=False)
            outcome[k] = "won"
        except FileExistsError:
            outcome[k] = "lost"

    threads = [threading.Thread(target=write, args=(k,)) for k in range(8)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    winners = [k for k, v in outcome.items() if v == "won"]
    assert len(winners) == 1 and len(outcome) == 8
    assert path.read_text() == f"writer {winners[0]}\n" * 1000
    assert [p.name for p in tmp_path.iterdir()] == ["r.txt"]


CLI_WITH_INTERRUPTS = (
    "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
    "from rrr3jax.cli import main; sys.exit(main(sys.argv[1:]))"
)
"""`python -m rrr3jax` with Ctrl-C's KeyboardInterrupt installed: a job a shell starts in
the background (as CI may run the tests) inherits SIGINT ignored, which Python keeps."""


def _sweep_command(folder: Path, *extra: str) -> list[str]:
    return [
        sys.executable, "-c", CLI_WITH_INTERRUPTS, "sweep", "canonical-1",
        "--set", "controller.kind=pd", "--set", "controller.joint_step=0.1",
        "--set", "simulation.duration=0.2", "--set", "simulation.dt=0.0001",
        "--set", "simulation.save_every=10", "--grid", "kp=1:20:24", "--chunk-size", "1",
        "--out", str(folder), "--quiet", *extra,
    ]  # fmt: skip


def _interrupted(folder: Path, signum: int) -> subprocess.CompletedProcess:
    """Starts a sweep of 24 chunks and sends `signum` once two chunks are stored."""
    process = subprocess.Popen(
        _sweep_command(folder), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    deadline = time.monotonic() + 120
    while len(list((folder / "chunks").glob("chunk_*.npz"))) < 2:
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "no chunk was stored within 2 minutes"
        time.sleep(0.005)
    process.send_signal(signum)
    out, err = process.communicate(timeout=120)
    return subprocess.CompletedProcess(process.args, process.returncode, out, err)


@pytest.fixture(scope="module")
def whole_table(tmp_path_factory) -> bytes:
    """The metrics table of the sweep of `_sweep_command` run without interruption."""
    folder = tmp_path_factory.mktemp("whole") / "sw"
    whole = subprocess.run(_sweep_command(folder), capture_output=True, text=True, timeout=300)
    assert whole.returncode == 0, whole.stderr
    return (folder / "metrics.csv").read_bytes()


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_sweep_resumes_to_the_same_table(tmp_path, signum, whole_table):
    """SIGINT (exit 130, "interrupted") or SIGTERM (exit 143) while chunks are being
    stored: some chunks are kept, no temporary file is left, and `--resume` finishes the
    sweep with the table an uninterrupted sweep writes, byte for byte."""
    folder = tmp_path / "sw"
    stopped = _interrupted(folder, signum)
    assert stopped.returncode == (130 if signum == signal.SIGINT else 143), stopped.stderr
    if signum == signal.SIGINT:
        assert stopped.stderr.strip().splitlines()[-1] == "rrr3jax sweep: interrupted"
    assert "Traceback" not in stopped.stderr
    kept = sorted(p.name for p in (folder / "chunks").iterdir())
    assert 2 <= len(kept) < 24 and all(not name.startswith(".") for name in kept)
    resumed = subprocess.run(
        _sweep_command(folder, "--resume"), capture_output=True, text=True, timeout=300
    )
    assert resumed.returncode == 0, resumed.stderr
    assert (folder / "metrics.csv").read_bytes() == whole_table
    assert not [p for p in folder.rglob(".*")]
