"""An output folder made safe before any solve: checked writable, locked against a second writer,
and written atomically.

- `prepare(path)`: the folder exists (created if needed) and accepts files, or a SceneError naming
  it (exit 2) before the first solve, so that a long FOS search is not lost at the end to a
  read-only or mistyped `--out`.
- `FolderLock(path)`: one writer at a time. Two runs into the same folder would mix their rows in
  `history.csv`, so the second stops with exit 2 naming the first one's pid. A lock left by a
  process that no longer exists is taken over.
- `write_text_atomic(path, text)`: temporary file, fsync, `os.replace`: a reader (or a resume)
  sees the old file or the new one, never a part of one.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

from pfemkit.errors import SceneError

LOCK_FILE = ".pfemkit.lock"


def prepare(path: str | os.PathLike[str], key: str = "--out") -> Path:
    """The folder `path`, created if missing and checked writable; SceneError (exit 2) otherwise."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise SceneError(f"{key} {path}: exists and is not a folder", key=key)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".pfemkit-write-test.{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise SceneError(f"{key} {path}: cannot write there ({exc.strerror or exc})", key=key) from None
    return path


def write_text_atomic(path: str | Path, text: str) -> Path:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w", encoding="utf-8", newline="") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return path


def _alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except OSError as exc:
        return exc.errno == errno.EPERM  # exists, owned by someone else
    return True


def _holder(lock: Path) -> int | None:
    try:
        return int(lock.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None


class FolderLock:
    """`with FolderLock(folder, key):` the only pfemkit process writing into `folder`."""

    def __init__(self, folder: str | Path, key: str = "--out"):
        self.folder = Path(folder)
        self.key = key
        self.path = self.folder / LOCK_FILE
        self.held = False

    def acquire(self) -> FolderLock:
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                pid = _holder(self.path)
                if pid is not None and _alive(pid):
                    raise SceneError(
                        f"{self.key} {self.folder}: another pfemkit process (pid {pid}) is writing "
                        f"there; wait for it or choose another folder (a stale lock: {self.path})",
                        key=self.key,
                    ) from None
                # the holder died (or the file is empty and old): take it over
                try:
                    self.path.unlink()
                except FileNotFoundError:
                    pass
                continue
            except OSError as exc:
                raise SceneError(
                    f"{self.key} {self.folder}: cannot lock the folder ({exc.strerror or exc})", key=self.key
                ) from None
            with os.fdopen(fd, "w") as fh:
                fh.write(f"{os.getpid()}\n")
            self.held = True
            return self
        raise SceneError(f"{self.key} {self.folder}: cannot take the lock {self.path}", key=self.key)

    def release(self) -> None:
        if self.held and _holder(self.path) == os.getpid():
            try:
                self.path.unlink()
            except FileNotFoundError:
                pass
        self.held = False

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
