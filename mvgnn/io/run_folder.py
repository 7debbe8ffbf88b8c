"""A run's folder cannot mislead: the outputs of an earlier run in it are replaced before the
new run starts, or the run is refused; a run that fails says so in the folder.

Hydra's default run folders are new for every run (``outputs/<app>/<date>/<time>``), but a
user who passes ``hydra.run.dir=RUN`` twice gets the same folder: without these rules a
second run killed halfway would leave the first run's ``poses.json`` looking complete beside
``.hydra/overrides.yaml`` naming the second run's input.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator, Sequence
from pathlib import Path

__all__ = ["FAILED", "claim_outputs", "earlier_outputs", "mark_failed", "refusal", "writing"]

#: The marker a failed run leaves in its folder (its message inside).
FAILED = "FAILED"


def claim_outputs(
    folder: str | os.PathLike,
    *,
    files: Sequence[str] = (),
    folders: Sequence[str] = (),
    overwrite: bool = False,
) -> Path:
    """Make ``folder`` ready for a run that writes ``files`` and ``folders`` there.

    Outputs of an earlier run (any of them, or a :data:`FAILED` marker) are removed when
    ``overwrite`` is true, before the run writes anything; otherwise the run is refused
    (``ValueError`` naming the folder, the outputs and the ``overwrite`` key). An output of
    the other kind (a folder where the run writes a file, a file where it writes a folder)
    is someone else's and is never removed: refused either way. Nothing is created: the run
    creates the folder when it writes (Hydra's run folder exists already). Returns it."""
    folder = Path(folder)
    for names, is_kind, kind in (
        (files, Path.is_file, "a file"),
        (folders, Path.is_dir, "a folder"),
    ):
        for name in names:
            path = folder / name
            if path.exists() and not is_kind(path):
                raise ValueError(f"{path}: the run writes {kind} here; this is another kind")
    earlier = earlier_outputs(folder, files=files, folders=folders)
    if earlier and not overwrite:
        raise ValueError(refusal(folder, earlier))
    for name in earlier:
        path = folder / name.rstrip("/")
        shutil.rmtree(path) if name.endswith("/") else path.unlink()
    (folder / FAILED).unlink(missing_ok=True)
    return folder


def earlier_outputs(
    folder: str | os.PathLike, *, files: Sequence[str] = (), folders: Sequence[str] = ()
) -> list[str]:
    """The outputs among ``files`` and ``folders`` that ``folder`` already holds (folders
    shown with a trailing ``/``)."""
    folder = Path(folder)
    return [f"{n}/" if n in folders else n for n in (*files, *folders) if (folder / n).exists()]


def refusal(folder, earlier: Sequence[str]) -> str:
    """The message refusing a run into ``folder``, which holds ``earlier`` outputs."""
    return (
        f"overwrite: {folder} already holds {', '.join(earlier)} of an earlier run; pass "
        "overwrite=true to replace them, or another hydra.run.dir"
    )


def mark_failed(folder: str | os.PathLike, message: str) -> Path | None:
    """Leave :data:`FAILED` (holding ``message``) in an existing run ``folder``; ``None``
    where the folder is not there or cannot be written (the error itself is reported)."""
    folder = Path(folder)
    if not folder.is_dir():
        return None
    try:
        path = folder / FAILED
        path.write_text(message.rstrip() + "\n", encoding="utf-8")
    except OSError:
        return None
    return path


@contextlib.contextmanager
def writing(path: str | os.PathLike) -> Iterator[None]:
    """Name ``path`` in an ``OSError`` raised while writing it: a write that fails on a full
    disk or past ``ulimit -f`` raises one without a file name, which no message could
    name."""
    try:
        yield
    except OSError as error:
        if error.filename is not None:
            raise
        raise OSError(error.errno, error.strerror or str(error), str(path)) from None
