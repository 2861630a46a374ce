"""The harness of the bad-input tables (`test_bad_<command>.py`): each case runs the
command line in process and must exit 2 with one line on stderr that names the
problem, print nothing on stdout, and leave the folder exactly as it was (no output,
no temporary file, no input changed).

A case is `(id, argv, fragment)`: `argv` a list of strings where `{tmp}` stands for the
case's folder and `{result}`, `{data}`, `{config}` for the files `prepare` puts there;
`fragment` must appear in the error line (after the same substitution). Further
placeholders: `{huge_tau}` (data with a torque of 1e300), `{truncated}`, `{crc}` and
`{list_metadata}` (damaged copies of the result, see `damaged_npz`).
"""

from __future__ import annotations

import functools
import io
import os
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from helpers import canonical_path, damage_member

from rrr3jax import cli

SHORT = ["--set", "simulation.duration=0.05"]
"""Config overrides of every case that would simulate: 50 steps."""
PD = ["--set", "controller.kind=pd", "--set", "controller.joint_step=0.1", *SHORT]
"""A config with something to tune."""


@functools.cache
def _result_bytes() -> bytes:
    """A small simulate result (npz), made once per test run in a folder of its own."""
    import tempfile

    folder = Path(tempfile.mkdtemp())
    code = cli.main(["simulate", str(canonical_path()), *SHORT, "--out", str(folder / "r.npz")])
    assert code == 0
    data = (folder / "r.npz").read_bytes()
    shutil.rmtree(folder)
    return data


def _data_csv() -> str:
    """A measured trajectory of 20 samples at 1 ms: t, theta, tau."""
    t = np.arange(20) * 1e-3
    theta = np.stack([1.39 + 0.1 * t, 3.48 - 0.1 * t, -0.71 + 0 * t], 1)
    rows = [
        f"{a:.6f},{b:.6f},{c:.6f},{d:.6f},0.1,0.2,0.3"
        for a, (b, c, d) in zip(t, theta, strict=True)
    ]
    return "t,theta1,theta2,theta3,tau1,tau2,tau3\n" + "\n".join(rows) + "\n"


def prepare(folder: Path) -> dict[str, str]:
    """Writes the files cases refer to into `folder`; returns the placeholders."""
    (folder / "result.npz").write_bytes(_result_bytes())
    (folder / "data.csv").write_text(_data_csv())
    (folder / "config.toml").write_text(canonical_path().read_text())
    (folder / "file.txt").write_text("not a folder\n")
    (folder / "full").mkdir()
    (folder / "full" / "keep.txt").write_text("a user's file\n")
    (folder / "huge_tau.csv").write_text(_data_csv().replace(",0.1,0.2,0.3", ",1e300,0.2,0.3"))
    names = dict(
        tmp=str(folder),
        result=str(folder / "result.npz"),
        data=str(folder / "data.csv"),
        config=str(folder / "config.toml"),
        huge_tau=str(folder / "huge_tau.csv"),
    )
    for how in ("truncated", "crc", "list_metadata"):
        names[how] = str(damaged_npz(folder, how))
    return names


def damaged_npz(folder: Path, how: str) -> Path:
    """A copy of the shared result, damaged: `truncated`, `crc` (the last byte of an
    array flipped) or `list_metadata` (metadata that is a JSON list)."""
    path = folder / f"{how}.npz"
    data = _result_bytes()
    if how == "truncated":
        path.write_bytes(data[: len(data) // 3])
    elif how == "crc":
        path.write_bytes(data)
        damage_member(path, "theta")
    else:
        source = folder / "source.npz"
        source.write_bytes(data)
        with zipfile.ZipFile(source) as z, zipfile.ZipFile(path, "w") as out:
            for name in z.namelist():
                content = z.read(name)
                if name == "metadata.npy":
                    buffer = io.BytesIO()
                    np.save(buffer, np.array("[1, 2]"))
                    content = buffer.getvalue()
                out.writestr(name, content)
        source.unlink()
    return path


def snapshot(folder: Path) -> dict[str, tuple]:
    """Every entry under `folder` (hidden ones too): kind, mode and bytes."""
    entries = {}
    for path in sorted(folder.rglob("*")):
        info = path.lstat()
        content = path.read_bytes() if path.is_file() and not path.is_symlink() else None
        entries[str(path.relative_to(folder))] = (info.st_mode, content)
    return entries


def check_refused(folder: Path, capsys, command: str, argv: list[str], fragment: str) -> str:
    """Runs `rrr3jax COMMAND ARGV` in `folder` and checks the refusal; returns the line."""
    names = prepare(folder)
    capsys.readouterr()  # what making the shared result printed
    argv = [a.format(**names) for a in argv]
    before = snapshot(folder)
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        code = cli.main([command, *argv])
    finally:
        os.chdir(cwd)
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 2, captured.err
    assert captured.out == ""
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"rrr3jax {command}: error: "), lines[0]
    assert fragment.format(**names) in lines[0], lines[0]
    assert snapshot(folder) == before, "the folder changed"
    return lines[0]


def cases(table: list[tuple[str, list[str], str]]):
    """`pytest.mark.parametrize` of a table of `(id, argv, fragment)`."""
    return pytest.mark.parametrize(
        "argv, fragment", [pytest.param(a, f, id=i) for i, a, f in table]
    )
