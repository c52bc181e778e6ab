"""Writing files so that nothing is ever half-written: a temporary name, then a rename.

- :func:`atomic_path` / :func:`write_text`: one file, a hidden temporary beside it, renamed
  onto it when complete. The temporary name keeps at most a prefix of the file's name, so a
  legal 255-byte name never becomes an illegal one.
- :class:`Staged`: several files that appear together or not at all. Each is written under
  its own name in a hidden staging folder beside its final place (same file system, so the
  renames are atomic); :meth:`Staged.commit` moves them all in, :meth:`Staged.abort` (or an
  exception inside ``with``) removes the staging folders and leaves the old files as they were.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

from .errors import OutputError

NAME_KEEP = 64    # bytes of the file's name kept in a temporary name
STAGE_PREFIX = ".armnav-stage-"


def _short(name: str, keep: int = NAME_KEEP) -> str:
    """At most ``keep`` bytes of ``name`` (in the file system's encoding), whole characters only."""
    out, size = [], 0
    for ch in name:
        size += len(os.fsencode(ch))
        if size > keep:
            break
        out.append(ch)
    return "".join(out) or "f"


def _suffix(path: Path) -> str:
    s = path.suffix
    return s if 0 < len(os.fsencode(s)) <= 16 else ".tmp"


@contextmanager
def atomic_path(path: str | Path):
    """Yield a temporary path beside ``path``; on success it is renamed onto ``path``.

    The temporary name is ``.<at most 64 bytes of the name>.<random><suffix>`` (the suffix is
    kept: writers such as matplotlib pick the format from it), at most ~90 bytes long.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{_short(path.name)}.", suffix=_suffix(path), dir=path.parent)
    except OSError as exc:
        raise OutputError.from_os(exc, path) from None
    os.close(fd)
    try:
        yield Path(tmp)
        # mkstemp makes the file private (0600); give it the mode a plain open() would
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except OSError as exc:
        raise OutputError.from_os(exc, path) from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text(path: str | Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


class Staged:
    """Files written together, committed together (see the module docstring).

    ``path(final)`` gives the place to write ``final`` to; ``commit()`` renames every staged
    file that exists onto its final path and returns those final paths, in order.
    """

    def __init__(self):
        self._stages: dict[Path, Path] = {}
        self._files: list[tuple[Path, Path]] = []

    def path(self, final: str | Path) -> Path:
        final = Path(final)
        parent = final.parent
        if parent not in self._stages:
            try:
                parent.mkdir(parents=True, exist_ok=True)
                # the pid in the name: a later owner of the folder knows when its writer is gone
                self._stages[parent] = Path(tempfile.mkdtemp(prefix=f"{STAGE_PREFIX}{os.getpid()}-", dir=parent))
            except OSError as exc:
                raise OutputError.from_os(exc, final) from None
        tmp = self._stages[parent] / final.name
        self._files.append((tmp, final))
        return tmp

    def commit(self) -> list[Path]:
        from .interrupts import deferred
        with deferred():   # a signal must not leave half of the set moved in
            return self._commit()

    def _commit(self) -> list[Path]:
        done = []
        try:
            for tmp, final in self._files:
                if tmp.is_file():
                    os.chmod(tmp, 0o666 & ~_umask())
                    os.replace(tmp, final)
                    done.append(final)
        except OSError as exc:
            raise OutputError.from_os(exc, final) from None
        finally:
            self.abort()
        return done

    def abort(self) -> None:
        for stage in self._stages.values():
            shutil.rmtree(stage, ignore_errors=True)
        self._stages.clear()
        self._files.clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.abort()


def stage_owner_alive(stage: Path) -> bool | None:
    """Whether the process that made the staging folder ``stage`` still runs (None: its name
    has no process id, as before 0.2)."""
    pid = stage.name[len(STAGE_PREFIX):].split("-", 1)[0]
    if not pid.isdigit():
        return None
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return True     # another user's process (or an id that is not a pid): leave it
    return True


def json_text(obj, **kw) -> str:
    """Strict JSON (:mod:`armnav.support.strict_json`: null for missing or non-finite numbers), ending
    with a newline."""
    from .strict_json import dumps
    return dumps(obj, **{"indent": 2, **kw}) + "\n"


def write_json(path: str | Path, obj, **kw) -> None:
    write_text(path, json_text(obj, **kw))
