"""Every byte grainlab writes to disk: paths (never from user input), atomic writes, checksums."""

from __future__ import annotations

import hashlib
import os
import secrets
from collections.abc import Callable
from pathlib import Path

from core.config import get_settings


class StorageError(Exception):
    """Root of storage errors."""


class WriteRefused(StorageError, OSError):
    """The data directory refused a write (full, read-only, ...)."""


def data_dir() -> Path:
    return get_settings().data_dir


def resolve(relative: str) -> Path:
    """Absolute path of a stored relative path; refuses anything outside the data directory."""
    root = data_dir().resolve()
    path = (root / relative).resolve()
    if root != path and root not in path.parents:
        raise StorageError(f"path escapes the data directory: {relative}")
    return path


def case_result_path(case_id: int, attempt: int) -> str:
    return f"results/case-{int(case_id):08d}/attempt-{int(attempt):03d}.nc"


def specimen_path(specimen_id: str) -> str:
    if not specimen_id.isalnum():
        raise StorageError("bad specimen id")
    return f"specimens/{specimen_id}.yade.gz"


def study_dataset_path(study_id: int, key: str) -> str:
    if not key.isalnum():
        raise StorageError("bad dataset key")
    return f"datasets/study-{int(study_id):08d}/dataset-{key}.nc"


CHECKPOINTS = "checkpoints"


def case_checkpoints(case_id: int) -> Path:
    """Where a case's runs keep the checkpoints its next attempt resumes from (made by the child).
    Outside ``work/``: an attempt's scratch folder goes with it, its checkpoints stay until the case ends."""
    return data_dir() / CHECKPOINTS / f"case-{int(case_id):08d}"


def checkpoint_folders() -> dict[int, Path]:
    """The case checkpoint folders there are, by case id (the names case_checkpoints gives)."""
    root = data_dir() / CHECKPOINTS
    return {int(p.name.removeprefix("case-")): p for p in root.glob("case-*")
            if p.name.removeprefix("case-").isdigit()}


def work_dir(name: str) -> Path:
    """A scratch folder for a child process (inputs, raw outputs, log)."""
    path = data_dir() / "work" / name
    path.mkdir(parents=True, exist_ok=True)
    return path


def sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


LOW_SPACE_BYTES = 16 << 20


def _why(exc: OSError, where: Path) -> str:
    """The error, plus what the filesystem says: libraries (HDF5 under netCDF) often report a full disk
    as something else, such as 'Permission denied'."""
    text = exc.strerror or str(exc)
    for folder in (where, *where.parents):
        try:
            st = os.statvfs(folder)
        except OSError:
            continue
        if st.f_flag & os.ST_RDONLY:
            return f"{text} (the filesystem is read-only)"
        free = st.f_bavail * st.f_frsize
        if free < LOW_SPACE_BYTES:
            return f"{text} (the filesystem is full: {free} bytes free)"
        return text
    return text


def atomic_write(relative: str, write: Callable[[Path], None]) -> str:
    """Write a file through ``write(tmp_path)`` to a temporary name, fsync, then rename into place.

    A reader sees the old file or the whole new one, never a part. Returns the sha256.
    """
    target = resolve(relative)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp_path = target.with_name(f".{target.name}.{secrets.token_hex(6)}.tmp")
        # 0o666 less the umask, as open() gives: readable by whoever may read the data directory
        os.close(os.open(tmp_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    except OSError as exc:
        raise WriteRefused(f"cannot write under {relative}: {_why(exc, target.parent)}") from exc
    try:
        write(tmp_path)
        with open(tmp_path, "rb+") as fh:
            os.fsync(fh.fileno())
        checksum = sha256(tmp_path)
        os.replace(tmp_path, target)
        dir_fd = os.open(target.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
        return checksum
    except OSError as exc:
        tmp_path.unlink(missing_ok=True)
        raise WriteRefused(f"cannot write {relative}: {_why(exc, target.parent)}") from exc
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
