"""Finished runs packed into one file per study, read as if they were still directories.

A study's runs are directories under ``<root>/raw/``. Once finished (their ``result.json`` written), their
files are packed into ``<root>/raw.zip`` (``python -m benchmarks.harness.archive ROOT...``), so that the
repository holds one file per study rather than a few per run. Readers see the archive's runs and the
directories as one tree: :func:`finished_runs` and :func:`finished_run` return a :class:`pathlib.Path` for
a run still in its directory and a :class:`zipfile.Path` for a packed one, and both answer ``/``,
``name``, ``is_file``, ``read_text`` and ``read_bytes`` alike. A directory that holds a ``result.json``
shadows the archive's copy of the same run (a run trained again after packing); a run in flight (no
``result.json`` yet, its checkpoints in its directory) is never packed, so resuming it is unchanged.

Only a finished run's own files are packed: its models (``*.zip``, which the repository does not hold)
and its subdirectories (checkpoints, chunk logs) stay where they are.
"""

import argparse
import functools
import os
import tempfile
import zipfile
from pathlib import Path, PurePosixPath

ARCHIVE = "raw.zip"
#: A run's directory, unpacked or in the archive.
RunDir = Path | zipfile.Path
#: Entries' time stamp, fixed so that packing the same runs gives the same bytes.
_DATE = (1980, 1, 1, 0, 0, 0)


@functools.lru_cache(maxsize=8)
def _open(path: Path, version: tuple[int, int]) -> zipfile.ZipFile:
    """The archive, opened once per version of the file (its inode and time: packing replaces it)."""
    return zipfile.ZipFile(path)


def open_archive(root: Path) -> zipfile.ZipFile | None:
    path = (root / ARCHIVE).resolve()
    if not path.is_file():
        return None
    stat = path.stat()
    return _open(path, (stat.st_ino, stat.st_mtime_ns))


def _matches(name: str, pattern: str) -> bool:
    path, glob = PurePosixPath(name), PurePosixPath(pattern)
    return len(path.parts) == len(glob.parts) and path.match(pattern)


def finished_runs(root: Path, pattern: str) -> list[RunDir]:
    """The finished runs whose directories match ``pattern`` (a glob relative to ``root``, such as
    ``raw/*/seed*``), unpacked or packed, in path order."""
    found: dict[PurePosixPath, RunDir] = {
        PurePosixPath(path.parent.relative_to(root).as_posix()): path.parent
        for path in root.glob(f"{pattern}/result.json")
    }
    archive = open_archive(root)
    for name in archive.namelist() if archive is not None else []:
        if _matches(name, f"{pattern}/result.json"):
            relative = PurePosixPath(name).parent
            found.setdefault(relative, zipfile.Path(archive, f"{relative}/"))
    return [found[relative] for relative in sorted(found)]


def finished_run(root: Path, relative: Path | str) -> RunDir | None:
    """The run at ``root / relative`` if it finished: its directory, else its packed copy, else ``None``."""
    directory = root / relative
    if (directory / "result.json").is_file():
        return directory
    archive = open_archive(root)
    if archive is None:
        return None
    packed = zipfile.Path(archive, f"{PurePosixPath(Path(relative).as_posix())}/")
    return packed if (packed / "result.json").exists() else None


def pack(root: Path) -> int:
    """Move the files of every finished run under ``root/raw`` into ``root/raw.zip`` and return how many
    runs were packed.

    The archive is written whole to a temporary file and renamed over the old one before any run's files
    are removed, so that a packing cut short loses nothing; a run packed again replaces its old entries.
    """
    runs = sorted(path.parent for path in (root / "raw").rglob("result.json"))
    if not runs:
        return 0
    packed = {run.relative_to(root).as_posix() + "/": run for run in runs}
    entries: dict[str, bytes] = {}
    if (root / ARCHIVE).is_file():
        with zipfile.ZipFile(root / ARCHIVE) as old:  # not the readers' copy, whose names list directories
            for name in old.namelist():
                if not any(name.startswith(prefix) for prefix in packed):
                    entries[name] = old.read(name)
    moved = []
    for prefix, run in packed.items():
        for path in sorted(run.iterdir()):
            if path.is_file() and path.suffix != ".zip":
                entries[prefix + path.name] = path.read_bytes()
                moved.append(path)
    with tempfile.NamedTemporaryFile(dir=root, suffix=".partial", delete=False) as file:
        with zipfile.ZipFile(file, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as archive:
            for name in sorted(entries):
                archive.writestr(zipfile.ZipInfo(name, _DATE), entries[name], zipfile.ZIP_DEFLATED)
        file.flush()
        os.fsync(file.fileno())
    os.chmod(file.name, 0o644)  # a temporary file is private; the archive is a result like any other
    os.replace(file.name, root / ARCHIVE)
    for path in moved:
        path.unlink()
    for run in runs:  # the emptied directories, up to raw/
        for directory in [run, *run.parents]:
            if directory == root / "raw" or any(directory.iterdir()):
                break
            directory.rmdir()
    return len(runs)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.harness.archive", description=__doc__.split("\n")[0]
    )
    parser.add_argument("roots", nargs="+", type=Path, help="study folders holding raw/")
    for root in parser.parse_args(argv).roots:
        if not (root / "raw").is_dir() and not (root / ARCHIVE).is_file():
            parser.error(f"argument roots: {root} holds neither raw/ nor {ARCHIVE}")
        print(f"{root}: packed {pack(root)} finished runs into {root / ARCHIVE}")


if __name__ == "__main__":
    main()
