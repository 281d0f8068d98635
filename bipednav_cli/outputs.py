"""Atomic output: a command's files appear all together or not at all."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Iterator

from .errors import OutputError


def ensure_writable_dir(path: Path) -> Path:
    """Create `path` (and parents) if needed and check that files can be written in it."""
    path = Path(path)
    blocker = next((a for a in (path, *path.parents) if a.exists() and not a.is_dir()), None)
    if blocker is not None:
        what = "it" if blocker == path else str(blocker)
        raise OutputError(f"cannot write to {path}: {what} is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".probe-", delete=True):
            pass
    except OSError as exc:
        reason = exc.strerror or str(exc)
        if path.is_dir():
            reason = f"no file can be created in it ({reason})"
        raise OutputError(f"cannot write to {path}: {reason}") from None
    return path


def check_writable(out_dir: Path) -> None:
    """Fail early, creating nothing, if `out_dir` could not be created and written.

    Probes the folder itself if it exists, else its nearest existing ancestor."""
    target = Path(out_dir).resolve()
    if target.exists() and not target.is_dir():
        raise OutputError(f"{out_dir} exists and is not a folder")
    probe = target
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise OutputError(f"cannot write to {out_dir}: {probe} is not a folder")
    try:
        with tempfile.NamedTemporaryFile(dir=probe, prefix=".probe-", delete=True):
            pass
    except OSError as exc:
        raise OutputError(f"cannot write to {out_dir}: {exc.strerror or exc}") from None


@contextlib.contextmanager
def staged_dir(out_dir: Path) -> Iterator[Path]:
    """Yield a hidden staging folder beside `out_dir`; on success move its files into `out_dir`.

    If the body raises, the staging folder is removed and `out_dir` is left as it was.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"{out_dir} exists and is not a folder")
    if out_dir.exists():
        ensure_writable_dir(out_dir)
    parent = out_dir.resolve().parent
    ensure_writable_dir(parent)
    stage = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.partial-", dir=parent))
    try:
        yield stage
        ensure_writable_dir(out_dir)
        for item in sorted(stage.iterdir()):
            os.replace(item, out_dir / item.name)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


@contextlib.contextmanager
def atomic_file(target: Path, *, mode: int = 0o644) -> Iterator[Path]:
    """Yield a temporary path in `target`'s folder; when the body succeeds, rename it onto `target`.

    The folder is created if missing. A symbolic link is written through: the file it points to
    is replaced, the link kept. A folder that cannot be written, or a target that is a folder
    or anything else but a regular file (a device, a pipe), raises `OutputError`; if the body
    raises, the temporary file is removed and `target` is left as it was.
    """
    target = Path(target)
    if target.is_symlink():
        target = Path(os.path.realpath(target))
    if target.is_dir():
        raise OutputError(f"cannot write to {target}: it is a folder")
    if target.exists() and not target.is_file():
        raise OutputError(f"cannot write to {target}: it is not a regular file")
    ensure_writable_dir(target.parent)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.partial-", dir=target.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        os.chmod(tmp, mode)
        os.replace(tmp, target)
    except OSError as exc:
        raise OutputError(f"cannot write {target}: {exc.strerror or exc}") from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def write_json_atomic(path: Path, payload: Any) -> None:
    """Write `payload` as indented JSON to `path` through `atomic_file`."""
    with atomic_file(Path(path)) as tmp:
        with open(tmp, "w") as fh:
            json.dump(payload, fh, indent=2, sort_keys=False, default=_json_default)
            fh.write("\n")


def _json_default(obj: Any) -> Any:
    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
