"""Output files of the commands: checked before any work, written all or nothing.

:func:`check_output` refuses a path that cannot be written (empty, a folder, under a regular
file, a name too long, a folder without write permission) with an error naming the flag.
:class:`Staged` writes every output of a command to temporary files beside their targets and
renames them into place only when all were written, so a command that fails leaves nothing.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .errors import OctnetError


def check_output(path: str | os.PathLike | None, flag: str) -> Path:
    """Return ``path`` as a Path if a file can be written there, else raise OctnetError."""
    if path is None or str(path) == "":
        raise OctnetError(f"{flag}: give a file name (got an empty path)")
    p = Path(path)
    name_max = _name_max(p)
    for part in p.parts:
        if len(os.fsencode(part)) > name_max:
            raise OctnetError(f"{flag}: a name in {str(p)[:60]}... is {len(os.fsencode(part))} bytes long, "
                              f"more than the {name_max} this file system allows")
    if p.is_dir():
        raise OctnetError(f"{flag} {p}: is a folder; give a file name")
    existing = _existing_ancestor(p)
    if not existing.is_dir():
        raise OctnetError(f"{flag} {p}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise OctnetError(f"{flag} {p}: cannot write in {existing} (permission denied)")
    return p


def _existing_ancestor(p: Path) -> Path:
    for a in [p.parent, *p.parent.parents]:
        try:
            if a.exists():
                return a
        except OSError:  # e.g. a name too long for the file system
            continue
    return Path(".")


def _name_max(p: Path) -> int:
    try:
        return os.pathconf(_existing_ancestor(p), "PC_NAME_MAX")
    except (OSError, ValueError):
        return 255


class Staged:
    """Outputs written all or nothing.

    ``with Staged() as s: s.path(target)`` -> a temporary file to write ``target``'s content
    to; when the block ends without an error every staged file replaces its target (folders
    created), otherwise every temporary file is removed and no target is touched.
    """

    def __init__(self) -> None:
        self._files: list[tuple[Path, Path]] = []

    def __enter__(self) -> "Staged":
        return self

    def path(self, target: str | os.PathLike) -> Path:
        """Return the temporary file for ``target`` (same suffix, in its nearest existing folder)."""
        target = Path(target)
        fd, name = tempfile.mkstemp(prefix=f".{target.name[:40]}.", suffix=target.suffix,
                                    dir=_existing_ancestor(target))
        os.close(fd)
        self._files.append((Path(name), target))
        return Path(name)

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            try:
                for tmp, target in self._files:
                    target.parent.mkdir(parents=True, exist_ok=True)
                    os.replace(tmp, target)
            except OSError as e:
                self._discard()
                raise OctnetError(f"cannot write {target}: {e.strerror}") from None
        else:
            self._discard()

    def _discard(self) -> None:
        for tmp, _ in self._files:
            tmp.unlink(missing_ok=True)
