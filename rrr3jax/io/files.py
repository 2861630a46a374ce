"""IO layer: safe writes: checked before the work, never half-written, never over anything
but a regular file, and a command's outputs in place together or not at all.

`atomic_write` writes one file under a temporary name beside it and moves it into place;
without `overwrite` it creates the file exclusively (a hard link, or `O_EXCL`), so two
runs racing for one path cannot both win. `Outputs` stages every file and folder of a
command the same way and moves them into place when the command has finished.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path


def refuse_non_regular(path: str | Path) -> None:
    """Raises `ValueError` where `path` exists and is not a regular file (a folder, a
    device such as /dev/null, a pipe, a symbolic link): a write replaces regular files
    only, `--force` or not."""
    path = Path(path)
    if path.is_symlink():
        what = "a symbolic link"
    elif path.is_dir():
        what = "a folder"
    elif path.exists() and not path.is_file():
        what = "not a regular file"
    else:
        return
    raise ValueError(
        f"{path} exists and is {what}; rrr3jax replaces only regular files: give another path"
    )


def _check_parent(path: Path) -> None:
    """Raises `ValueError` where the folder that would hold `path` is missing or read-only."""
    parent = path.parent
    if parent.exists() and not parent.is_dir():
        raise ValueError(f"{path}: {parent} is not a folder; give a path in a folder")
    if not parent.is_dir():
        raise ValueError(f"{path}: the folder {parent} does not exist; create it first")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{path}: the folder {parent} is not writable; give another path")


def check_output_path(path: str | Path, force: bool) -> Path:
    """`path` as a `Path`, checked before anything is computed for it.

    Raises:
      ValueError: if `path` exists (without `force`, or as anything but a regular file),
        or its folder does not exist or is not writable.
    """
    path = Path(path)
    _check_parent(path)
    refuse_non_regular(path)
    if path.exists() and not force:
        raise ValueError(f"{path} exists; pass --force to overwrite it")
    return path


def check_output_folder(path: str | Path, force: bool) -> Path:
    """`path` as a `Path`, checked before anything is computed for the files it will hold.

    Raises:
      ValueError: if `path` exists and is not a folder, is not empty (without `force`) or
        not writable, or its parent folder does not exist or is not writable.
    """
    path = Path(path)
    _check_parent(path)
    if path.is_symlink() or (path.exists() and not path.is_dir()):
        raise ValueError(f"{path} exists and is not a folder; give a folder")
    if path.is_dir():
        if any(path.iterdir()) and not force:
            raise ValueError(f"{path} exists and is not empty; pass --force to write into it")
        if not os.access(path, os.W_OK | os.X_OK):
            raise ValueError(f"{path}: the folder is not writable; give another folder")
    return path


def _identity(path: str | Path) -> Path:
    """The absolute path with links resolved: two outputs with one identity are one file."""
    return Path(path).absolute().resolve()


def refuse_same_paths(**paths: Path | None) -> None:
    """Raises `ValueError` where two of the named output paths (`out=..., csv=...`, None
    for an option not given) are one file."""
    seen: dict[Path, str] = {}
    for name, path in paths.items():
        if path is None:
            continue
        key = _identity(path)
        if key in seen:
            raise ValueError(f"--{name} {path} is the --{seen[key]} file too; give two paths")
        seen[key] = name


def _new_mode(folder: bool = False) -> int:
    """The mode of a new file (0644 under the usual umask) or folder (0755)."""
    umask = os.umask(0)
    os.umask(umask)
    return (0o777 if folder else 0o666) & ~umask


def _temporary_beside(path: Path) -> Path:
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    except OSError as error:  # named after the output, not the temporary file
        raise type(error)(error.errno, error.strerror, str(path)) from None
    os.close(fd)
    return Path(tmp)


def _naming(error: OSError, finals: dict[str, str], what: str) -> OSError:
    """`error` as it concerns the user's outputs: a temporary file's name replaced by the
    output's (`finals`: temporary -> final), `what` where it names no file."""
    name = finals.get(str(error.filename), error.filename)
    return type(error)(error.errno, error.strerror or str(error), what if name is None else name)


def _appeared(path: Path) -> FileExistsError:
    return FileExistsError(
        f"{path} appeared while rrr3jax was writing it (another run?); pass --force to overwrite it"
    )


def _place(tmp: Path, path: Path, overwrite: bool) -> None:
    """Moves the finished file `tmp` to `path`: over a regular file with `overwrite`, else
    only where nothing is at `path` at that instant (a hard link fails if something is;
    `O_EXCL` reserves the name where the file system has no hard links)."""
    if overwrite:
        refuse_non_regular(path)
        os.replace(tmp, path)
        return
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise _appeared(path) from None
    except OSError:  # no hard links on this file system: reserve the name, move over it
        try:
            os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600))
        except FileExistsError:
            raise _appeared(path) from None
        os.replace(tmp, path)
        return
    tmp.unlink()


def atomic_write(path: str | Path, write: Callable[[str], None], overwrite: bool = True) -> None:
    """Runs `write(tmp)` on a new file beside `path` (with its suffix), then moves it to
    `path`: a reader never sees half a file, and a failed write leaves nothing behind.
    The file gets the mode of a new file (0644 under the usual umask), not mkstemp's 0600.

    Args:
      path: the file to write.
      write: `write(tmp)` writes the whole file at the path `tmp` (a string).
      overwrite: replace a regular file at `path`; False creates `path` exclusively, so
        it fails if another process created it meanwhile.

    Raises:
      ValueError: where `path` exists and is not a regular file (`refuse_non_regular`);
        nothing is written then.
      FileExistsError: without `overwrite`, where `path` exists when the file is ready.
    """
    path = Path(path)
    refuse_non_regular(path)
    tmp = _temporary_beside(path)
    try:
        write(str(tmp))
        os.chmod(tmp, _new_mode())
        _place(tmp, path, overwrite)
    except OSError as error:
        tmp.unlink(missing_ok=True)
        if isinstance(error, FileExistsError) and error.filename is None:
            raise  # `_appeared`: its message names the path
        raise _naming(error, {str(tmp): str(path)}, str(path)) from error
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def remove_temporaries(path: str | Path) -> None:
    """Removes the temporary files `atomic_write` leaves beside `path` when a process is
    killed while writing it (`.<stem>.<random><suffix>`). The name of `path` may hold
    glob wildcards (`chunks/chunk_*.npz`); only regular files are removed."""
    path = Path(path)
    for left in path.parent.glob(f".{path.stem}.*{path.suffix}"):
        if left.is_file() and not left.is_symlink():
            left.unlink()


class Outputs:
    """A command's output files and folders, written under temporary names beside them
    and moved into place together by `commit`, or removed by `discard`.

    Used as a context manager: `commit` when the block ends, `discard` when it raises.
    Each path is checked when it is staged (`check_output_path`, `check_output_folder`),
    so a command stages its outputs before its work starts.

    Example:
      >>> with Outputs(force=False) as outputs:  # doctest: +SKIP
      ...     np.save(outputs.file("a.npy"), x)
      ...     plot_into(outputs.folder("figures"))
    """

    def __init__(self, force: bool):
        self.force = force
        self._files: list[tuple[Path, Path]] = []  # (temporary, final)
        self._folders: list[tuple[Path, Path]] = []

    def file(self, path: str | Path) -> Path:
        """A temporary path to write the output file `path` at (same folder and suffix)."""
        path = check_output_path(path, self.force)
        self._refuse_twice(path)
        tmp = _temporary_beside(path)
        self._files.append((tmp, path))
        return tmp

    def folder(self, path: str | Path) -> Path:
        """A new temporary folder beside the output folder `path`, to write its files in."""
        path = check_output_folder(path, self.force)
        self._refuse_twice(path)
        tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}."))
        self._folders.append((tmp, path))
        return tmp

    def _refuse_twice(self, path: Path) -> None:
        staged = {_identity(final) for _, final in self._files + self._folders}
        if _identity(path) in staged:
            raise ValueError(f"{path} is given for two outputs; give each output its own path")

    def commit(self) -> None:
        """Moves every staged output into place. Without `force`, a file created meanwhile
        by someone else stops the commit, and the outputs it already placed are removed."""
        mode = _new_mode()
        placed: list[Path] = []  # new files and folders, removed again if a later one fails
        try:
            for tmp, path in self._files:
                os.chmod(tmp, mode)
                _place(tmp, path, self.force)
                placed.append(path)
            for tmp, path in self._folders:
                placed.extend(self._place_folder(tmp, path))
        except BaseException:
            if not self.force:
                for path in reversed(placed):
                    if path.is_dir():
                        shutil.rmtree(path)
                    else:
                        path.unlink(missing_ok=True)
            self.discard()
            raise
        self._files, self._folders = [], []

    def _place_folder(self, tmp: Path, path: Path) -> list[Path]:
        """Moves the staged folder `tmp` to `path` (a rename where `path` is new), or its
        files one by one into an existing `path`; returns what it created."""
        if not path.exists():
            try:
                os.chmod(tmp, _new_mode(folder=True))  # not mkdtemp's 0700
                os.rename(tmp, path)
                return [path]
            except OSError:  # created meanwhile
                path.mkdir(exist_ok=True)
        created, mode = [], _new_mode()
        for item in sorted(tmp.iterdir()):
            target = path / item.name
            if item.is_dir():
                raise ValueError(f"{target}: a staged output holds a folder; stage files only")
            os.chmod(item, mode)
            existed = target.exists()
            _place(item, target, self.force)
            if not existed:
                created.append(target)
        tmp.rmdir()
        return created

    def discard(self) -> None:
        """Removes every staged temporary file and folder; nothing is placed."""
        for tmp, _ in self._files:
            tmp.unlink(missing_ok=True)
        for tmp, _ in self._folders:
            shutil.rmtree(tmp, ignore_errors=True)
        self._files, self._folders = [], []

    def __enter__(self) -> Outputs:
        return self

    def __exit__(self, kind, error, traceback) -> None:
        if kind is None:
            self.commit()
            return
        finals = {str(tmp): str(path) for tmp, path in self._files + self._folders}
        self.discard()
        if isinstance(error, OSError) and not isinstance(error, FileExistsError):
            what = f"writing {', '.join(finals.values())}"
            raise _naming(error, finals, what) from error
