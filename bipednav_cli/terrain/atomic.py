"""Writing one file atomically: into a temporary file beside it, then `os.replace` onto it."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Iterator

from ..errors import OutputError
from ..outputs import ensure_writable_dir


@contextlib.contextmanager
def atomic_file(target: Path, *, mode: int = 0o644) -> Iterator[Path]:
    """Yield a temporary path in `target`'s folder; when the body succeeds, rename it onto `target`.

    The folder is created if missing. A folder that cannot be written, or a target that is a
    folder, raises `OutputError`; if the body raises, the temporary file is removed and
    `target` is left as it was.
    """
    target = Path(target)
    if target.is_dir():
        raise OutputError(f"cannot write to {target}: it is a folder")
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
