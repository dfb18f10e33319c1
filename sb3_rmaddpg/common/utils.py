"""Small helpers shared by the algorithm and the benchmarks."""

import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

#: Suffix of the temporary files of :func:`write_atomically`: ``.<name>.<pid>.sb3-rmaddpg.tmp``.
TMP_SUFFIX = ".sb3-rmaddpg.tmp"
_TMP_NAME = re.compile(r"^\..+\.(?P<pid>\d+)" + re.escape(TMP_SUFFIX) + "$")


def pid_alive(pid: int) -> bool:
    """Whether a process with this id runs on this machine (as any user); always ``True`` on Windows,
    where ``os.kill`` would end it."""
    if os.name == "nt":
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, owned by someone else
        return True
    return True


def remove_stale_temporary_files(folder: Path) -> list[Path]:
    """Remove the temporary files that a killed :func:`write_atomically` left in ``folder``.

    Only files named as this module names them and whose writer no longer runs are removed, so a save
    in progress in another process is never disturbed. Returns the removed paths.
    """
    removed = []
    for candidate in folder.glob(f".*{TMP_SUFFIX}"):
        match = _TMP_NAME.match(candidate.name)
        if match and not pid_alive(int(match["pid"])):
            candidate.unlink(missing_ok=True)
            removed.append(candidate)
    return removed


def write_atomically(path: Path, data: bytes | Callable[[BinaryIO], None]) -> None:
    """Write ``data`` (bytes, or a function that writes to an open binary file) to a temporary file beside
    ``path``, flush it to disk, then rename it over ``path``.

    A reader (or a crash) never sees half a file: ``path`` holds the old content or the new, whole. The
    temporary file is removed when writing fails, and the next save in the same folder removes those of
    writers that were killed (see :func:`remove_stale_temporary_files`).
    """
    remove_stale_temporary_files(path.parent)
    tmp = path.with_name(f".{path.name}.{os.getpid()}{TMP_SUFFIX}")
    try:
        with open(tmp, "wb") as file:
            if isinstance(data, bytes):
                file.write(data)
            else:
                data(file)
            file.flush()
            os.fsync(file.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
