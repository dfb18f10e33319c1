"""Checkpoints that a kill cannot leave without a loadable model and replay buffer.

Each file is written atomically (:func:`~sb3_rmaddpg.common.utils.write_atomically`), so a kill leaves
every file whole or absent. What remains is the order: SB3's ``CheckpointCallback`` saves the model, then
the buffer, so a kill during the buffer's save (the long one) leaves the newest model without its buffer.
:class:`CheckpointCallback` takes SB3's arguments and writes SB3's file names, in the other order: buffer
(and ``VecNormalize`` statistics) first, model last, so the newest model zip always has its buffer beside
it. :func:`latest_checkpoint` finds the newest complete checkpoint in a folder written by either callback.
"""

import re
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

from stable_baselines3.common import callbacks

from sb3_rmaddpg.common.save_util import HEADER


class CheckpointCallback(callbacks.CheckpointCallback):
    """SB3's ``CheckpointCallback`` (same arguments, same files), writing the model last: a checkpoint's
    model zip exists only once its replay buffer (and ``VecNormalize`` statistics) are written."""

    def _save(self, kind: str, extension: str, save: Callable[[str], None]) -> None:
        path = self._checkpoint_path(kind, extension=extension)
        save(path)
        if self.verbose >= 2:
            print(f"Saved {kind.replace('_', ' ') or 'model '}checkpoint to {path}")

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            if self.save_replay_buffer and getattr(self.model, "replay_buffer", None) is not None:
                self._save("replay_buffer_", "pkl", self.model.save_replay_buffer)  # type: ignore[attr-defined]
            vec_normalize = self.model.get_vec_normalize_env()
            if self.save_vecnormalize and vec_normalize is not None:
                self._save("vecnormalize_", "pkl", vec_normalize.save)
            self._save("", "zip", self.model.save)
        return True


class Checkpoint(NamedTuple):
    """The files of one checkpoint, after ``steps`` steps."""

    steps: int
    model: Path
    replay_buffer: Path | None


def _complete_zip(path: Path, member: str) -> bool:
    """Whether ``path`` is a whole zip (its directory, at the end, reads) holding ``member``."""
    try:
        with zipfile.ZipFile(path) as archive:
            return member in archive.namelist()
    except (OSError, zipfile.BadZipFile):
        return False


def latest_checkpoint(
    save_path: str | Path, name_prefix: str = "rl_model", replay_buffer: bool = True
) -> Checkpoint | None:
    """The newest checkpoint of a ``CheckpointCallback`` (this package's or SB3's) in ``save_path`` whose
    model zip and, with ``replay_buffer``, buffer file are both whole; ``None`` when there is none.

    With SB3's callback a kill can leave the newest model without its buffer; that checkpoint is skipped
    for the one before it.
    """
    folder = Path(save_path)
    pattern = re.compile(rf"^{re.escape(name_prefix)}_(\d+)_steps\.zip$")
    found = (pattern.match(path.name) for path in folder.iterdir()) if folder.is_dir() else ()
    for steps in sorted((int(match[1]) for match in found if match), reverse=True):
        model = folder / f"{name_prefix}_{steps}_steps.zip"
        buffer = folder / f"{name_prefix}_replay_buffer_{steps}_steps.pkl" if replay_buffer else None
        if _complete_zip(model, "data") and (buffer is None or _complete_zip(buffer, HEADER)):
            return Checkpoint(steps, model, buffer)
    return None
