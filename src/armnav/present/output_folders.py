"""Output folders and files: checked before the work, owned while in use, left consistent.

- :func:`check_folder` / :func:`check_file`: what can be known before any work is done (the
  path is an existing file or folder of the wrong kind, a parent is a file, a name is longer
  than the file system allows, no permission, a read-only or full file system), as a one-line
  :class:`~armnav.support.errors.OutputError`.
- :class:`OutputFolder`: one command's folder (``armnav run``, ``sweep``, ``tune``). Entering
  it creates it, takes its lock (``.armnav.lock``, an ``flock``: a second armnav run into the
  same folder is refused while the first is alive, and a crashed run leaves no stale lock),
  and stages the files (:class:`armnav.support.files.Staged`). :meth:`OutputFolder.commit` moves the
  new set in at once, removes what *this command* wrote there last time and did not write now,
  and records the new set. Leaving without a commit (an error, a signal) keeps the folder as
  it was.

The ownership rule, for every command: ``.armnav-outputs.json`` lists, per command, the files
it wrote there. A command owns only its own list: it never removes a file it reads (its
``inputs``: a scenario inside the folder is refused up front as an output name and never
removed as a stale one), never removes another command's files, and replaces another
command's file only by writing one of its own outputs under that name, with a warning
naming both. Files no command listed are never touched.

A file armnav did not write is never replaced (issue 27): beside each file it lists, the
manifest keeps the file's SHA-256 as written. Before any work, an output name taken by a file
no command lists, or by a listed file whose content changed since (the user edited it), is
refused in one line naming the file, unless the command has ``--force`` (``force=True``). A
single-file output (``example --out``, ``export``, ``--trajectory``) is listed in the manifest
of the folder it is written in, under ``"<command> <option>"`` (never a folder command's own
list, so no folder command removes it as stale). A stale file the user changed is not removed
either. Manifests written before the hashes (no ``sha256`` table) and the legacy marker files
are trusted as they were.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import warnings
from pathlib import Path

from ..support.errors import OutputError
from ..support.files import Staged, write_text
from ..support.text import path as show

LOCK = ".armnav.lock"
MANIFEST = ".armnav-outputs.json"
MIN_FREE = 1 << 20           # bytes: a file system with less than this free is refused up front

# What each command wrote before manifests existed: removed as stale only when the folder's
# own marker file shows armnav wrote it.
LEGACY = {
    "run": ("summary.json", ("status", "n_links"),
            ("summary.json", "trajectory.csv", "workspace.png", "angles.png", "lyapunov.png",
             "animation.gif", "animation.mp4")),
    "sweep": ("summary.json", ("runs_planned", "status_counts"),
              ("summary.json", "sweep.csv", "success_rate.png", "basin.png")),
    "physics": ("summary.json", ("status", "kinematic"),
                ("summary.json", "trajectory.csv", "arm.xml", "workspace.png", "angles.png", "tracking.png",
                 "animation.gif", "animation.mp4")),
    "tune": ("report.json", ("best_trial", "evaluation"), ("best.toml", "report.json", "report.md")),
}


def _name_max(existing: Path) -> int:
    try:
        return os.pathconf(existing, "PC_NAME_MAX")
    except (OSError, ValueError, AttributeError):
        return 255


def _existing_ancestor(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _fail(option: str, path, reason: str, code: int | None = None) -> OutputError:
    return OutputError(code, f"`{option}` {show(path)}: {reason}")


def _check_path(path: Path, option: str, *, folder: bool, reserve: int = 0) -> Path:
    """Shared checks; returns the nearest existing ancestor (``path`` itself if it exists).
    ``reserve``: bytes a name inside the folder may still need (the longest output's name)."""
    path = Path(os.path.abspath(os.fsdecode(path)))
    if len(os.fsencode(str(path))) >= 4096:
        raise _fail(option, path, "the path is longer than the file system allows (4096 bytes)",
                    errno.ENAMETOOLONG)
    for part in path.parts:   # before anything asks the file system about the path
        if len(os.fsencode(part)) > 255:
            raise _fail(option, path, f"the name {show(part)} is {len(os.fsencode(part))} bytes, longer "
                        f"than the file system allows (255)", errno.ENAMETOOLONG)
    if path.exists():
        if folder and not path.is_dir():
            raise _fail(option, path, "is an existing file, not a folder", errno.ENOTDIR)
        if not folder and path.is_dir():
            raise _fail(option, path, "is an existing folder, not a file", errno.EISDIR)
        if not folder and not path.is_file():   # a device or a pipe: a rename would replace it
            raise _fail(option, path, "exists and is not a regular file (a device or a pipe?)", errno.EINVAL)
    # a file target may exist (it is replaced): its folder is what must be writable
    anc = _existing_ancestor(path) if folder else _existing_ancestor(path.parent)
    if not anc.is_dir():
        raise _fail(option, path, f"{show(anc)} is a file, not a folder", errno.ENOTDIR)
    limit = _name_max(anc)
    for part in path.relative_to(anc).parts if anc != path else ():
        if len(os.fsencode(part)) > limit:
            raise _fail(option, path, f"the name {show(part)} is {len(os.fsencode(part))} bytes, longer "
                        f"than the file system allows ({limit})", errno.ENAMETOOLONG)
    if reserve > limit:
        raise _fail(option, path, f"a name of {reserve} bytes is longer than the file system allows "
                    f"({limit})", errno.ENAMETOOLONG)
    writable = anc if anc.is_dir() else anc.parent
    if not os.access(writable, os.W_OK | os.X_OK):
        raise _fail(option, path, f"no permission to write in {show(writable)}", errno.EACCES)
    try:
        st = os.statvfs(writable)
    except (OSError, AttributeError):   # AttributeError: not POSIX
        return anc
    if st.f_flag & getattr(os, "ST_RDONLY", 1):
        raise _fail(option, path, f"{show(writable)} is on a read-only file system", errno.EROFS)
    if getattr(st, "f_blocks", None) == 0:   # proc, sysfs: no storage at all, so "0 bytes free" would mislead
        raise _fail(option, path, f"{show(writable)} is on a virtual file system with no storage (such as "
                    f"/proc or /sys), where armnav cannot create files; choose a folder on a disk", errno.EROFS)
    free = st.f_bavail * st.f_frsize
    if free < MIN_FREE:
        raise _fail(option, path, f"the file system has only {free} bytes free", errno.ENOSPC)
    return anc


def check_folder(path, option: str = "--out", names=(), inputs=(), force: bool = False) -> Path:
    """Raise OutputError (one line, naming ``option``) unless ``path`` can be an output folder
    into which the files ``names`` can be written (none of them is in the way as a folder,
    a device or a pipe, nor is one of the files ``inputs`` the command reads, nor, unless
    ``force``, a file armnav did not write there: :func:`check_ours`)."""
    _check_path(Path(path), option, folder=True)
    for name in names:
        p = Path(path) / name
        if (p.exists() or p.is_symlink()) and not (p.is_file() or p.is_symlink()):
            raise _fail(option, path, f"{show(name)} in it is not a regular file (a folder?) and "
                        f"armnav must write one there", errno.EISDIR)
        _not_an_input(p, option, path, inputs)
        if not force:
            check_ours(p, option, path)
    return Path(path)


def check_file(path, option: str, inputs=(), force: bool = False) -> Path:
    """Raise OutputError unless ``path`` can be written as a file (it may exist: it is replaced
    if armnav wrote it, or with ``force``), and is none of the files ``inputs`` the command reads."""
    _check_path(Path(path), option, folder=False)
    _not_an_input(Path(path), option, path, inputs)
    if not force:
        check_ours(Path(path), option, path)
    return Path(path)


def digest(path) -> str | None:
    """The SHA-256 of a file's content (hex), None if it cannot be read."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    except OSError:
        return None
    return h.hexdigest()


def check_ours(target: Path, option: str, shown) -> None:
    """Raise OutputError unless the file ``target`` (an output name about to be written) is
    absent, or was written there by armnav and is unchanged since (the manifest of its folder
    lists it, with the same SHA-256 when the manifest has one)."""
    target = Path(target)
    if not (target.exists() or target.is_symlink()):
        return
    what = "it " if Path(shown) == target else f"{show(target.name)} in it "
    owners = _owners(target.parent)
    who = [c for c, files in owners.items() if target.name in files]
    if not who:
        raise _fail(option, shown, f"{what}is a file armnav did not write (no armnav command lists it in "
                    f"{show(target.parent / MANIFEST)}); move it away, or pass `--force` to replace it",
                    errno.EEXIST)
    recorded = _hashes(target.parent).get(target.name)
    if recorded is not None and digest(target) != recorded:
        raise _fail(option, shown, f"{what}was changed since `armnav {who[0]}` wrote it; move it away, or "
                    f"pass `--force` to replace it", errno.EEXIST)


def _read_manifest(folder: Path):
    try:
        return json.loads((Path(folder) / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _hashes(folder: Path) -> dict[str, str]:
    """The SHA-256 of each listed file as armnav wrote it (empty for a manifest without them)."""
    data = _read_manifest(folder)
    table = data.get("sha256") if isinstance(data, dict) else None
    if not isinstance(table, dict):
        return {}
    return {str(n): h for n, h in table.items() if isinstance(h, str)}


def _unchanged(p: Path, hashes: dict) -> bool:
    """Whether the file ``p`` is as armnav wrote it (no hash recorded: trusted)."""
    recorded = hashes.get(p.name)
    return recorded is None or digest(p) == recorded


def _write_manifest(folder: Path, owners: dict, hashes: dict) -> None:
    owners = {c: f for c, f in owners.items() if f}
    listed = {n for files in owners.values() for n in files}
    write_text(Path(folder) / MANIFEST, json.dumps({"owners": owners, "sha256": {
        n: h for n, h in sorted(hashes.items()) if n in listed and h is not None}}) + "\n")


def _owners(folder: Path) -> dict[str, list[str]]:
    """Which command wrote which files in ``folder`` (the manifest; else the legacy marker files)."""
    folder = Path(folder)
    data = _read_manifest(folder)
    if isinstance(data, dict) and isinstance(data.get("owners"), dict):
        table = data["owners"]
    elif isinstance(data, dict) and isinstance(data.get("command"), str):   # one owner (before 0.2)
        table = {data["command"]: data.get("files", [])}
    elif data is not None:
        table = {}
    else:
        table = {}
        for command, (marker, keys, names) in LEGACY.items():
            try:
                marked = json.loads((folder / marker).read_text(encoding="utf-8"))
            except (OSError, ValueError):
                continue
            if isinstance(marked, dict) and all(k in marked for k in keys):
                table[command] = list(names)
    return {str(c): [f for f in files if isinstance(f, str) and "/" not in f and f not in ("", ".", "..")]
            for c, files in table.items() if isinstance(files, list)}


def claim_file(path, command: str, option: str) -> None:
    """``path`` was just written by ``command`` as a single file (its ``option``): list it, with
    its SHA-256, in the manifest of its folder under ``"<command> <option>"`` (so that the next
    write there knows armnav wrote it). If the manifest listed it as another command's output,
    say so and take it off that list (so that command's next run never removes it as stale)."""
    path = Path(path)
    folder = path.parent
    owners = _owners(folder)
    hashes = _hashes(folder)
    key = f"{command} {option}"
    had = [c for c, files in owners.items() if path.name in files and c != key]
    for c in had:
        owners[c] = [f for f in owners[c] if f != path.name]
    owners[key] = [f for f in owners.get(key, []) if f != path.name] + [path.name]
    hashes[path.name] = digest(path)
    try:
        _write_manifest(folder, owners, hashes)
    except OutputError:
        pass
    if had:
        warnings.warn(f"`{option}` {show(path)}: replaced {show(path.name)} (written by "
                      f"{', '.join(f'`armnav {c}`' for c in had)} in {show(path.parent)}) with this "
                      f"`armnav {command}`'s", UserWarning, stacklevel=2)


def _not_an_input(target: Path, option: str, shown, inputs) -> None:
    for source in inputs:
        if source is not None and same_file(target, source):
            what = "" if Path(shown) == target else f"{show(target.name)} in it "
            raise _fail(option, shown, f"{what}is {show(source)}, which this command reads; writing "
                        f"there would replace its own input: choose another path", errno.EEXIST)


def same_file(a, b) -> bool:
    """Whether two paths name the same file (whether or not it exists yet)."""
    a, b = Path(a), Path(b)
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return Path(os.path.realpath(a)) == Path(os.path.realpath(b))


class OutputFolder:
    """An output folder owned by one armnav command while it runs (see the module docstring).

    ``with OutputFolder(out, "run") as folder:`` ... ``folder.path("summary.json")`` gives where
    to write a file; ``folder.commit()`` makes the staged set the folder's contents.
    """

    def __init__(self, path, command: str, option: str = "--out", *, names=(), inputs=(), force: bool = False):
        self.path_ = Path(path)
        self.force = force              # replace a file armnav did not write (checked on entering)
        self.command = command
        self.option = option
        self.names = tuple(names)       # what it may write (checked against the inputs up front)
        self.inputs = tuple(p for p in inputs if p is not None)
        self.staged = Staged()
        self._lock_fd = None
        self._created = []
        self.committed: list[str] | None = None

    # -- owning the folder -------------------------------------------------------------------

    def __enter__(self):
        check_folder(self.path_, self.option, self.names, self.inputs, self.force)
        missing = []
        p = Path(os.path.abspath(self.path_))
        while not p.exists():
            missing.append(p)
            p = p.parent
        try:
            self.path_.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise _fail(self.option, self.path_, exc.strerror or str(exc), exc.errno) from None
        self._created = missing
        try:
            self._lock()
        except BaseException:
            self._remove_created()
            raise
        self._sweep_stale_stages()
        return self

    def _sweep_stale_stages(self, age: float = 3600.0):
        """Staging folders a killed armnav left here (SIGKILL cannot be caught): we hold the lock,
        so none is this folder's own run's; one whose process is gone is no run's in progress
        (another command may stage a single file here, e.g. ``--trajectory``); one without a
        process id in its name, when an hour old."""
        import shutil
        import time
        from ..support.files import STAGE_PREFIX, stage_owner_alive
        for p in self.path_.glob(STAGE_PREFIX + "*"):
            try:
                if not p.is_dir() or p.is_symlink():
                    continue
                alive = stage_owner_alive(p)
                if alive is False or (alive is None and time.time() - p.stat().st_mtime > age):
                    shutil.rmtree(p, ignore_errors=True)
            except OSError:
                pass

    def _lock(self):
        try:
            import fcntl
        except ImportError:   # not POSIX (Windows): no lock, the rest holds
            return
        lock = self.path_ / LOCK
        while True:
            try:
                fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise _fail(self.option, self.path_, f"cannot write in it: {exc.strerror}", exc.errno) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                other = os.read(fd, 100).decode("ascii", "replace").strip()
                os.close(fd)
                raise _fail(self.option, self.path_, f"in use by another armnav run"
                            f"{f' (process {other})' if other.isdigit() else ''}; wait for it or "
                            f"choose another folder", errno.EBUSY) from None
            # the file we locked may have been removed by its previous owner meanwhile
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(lock))
            except OSError:
                same = False
            if same:
                break
            os.close(fd)
        try:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
        except OSError as exc:   # e.g. a full disk: found before any work
            os.close(fd)
            raise _fail(self.option, self.path_, f"cannot write in it: {exc.strerror}", exc.errno) from None
        self._lock_fd = fd

    def __exit__(self, *exc):
        self.staged.abort()
        if self._lock_fd is not None:
            try:
                os.unlink(self.path_ / LOCK)
            except OSError:
                pass
            os.close(self._lock_fd)
            self._lock_fd = None
        if self.committed is None:
            self._remove_created()

    def _remove_created(self):
        for p in self._created:   # folders this command made and left empty: nothing written
            try:
                p.rmdir()
            except OSError:
                break

    # -- the files ---------------------------------------------------------------------------

    def path(self, name: str) -> Path:
        """Where to write the output ``name`` (staged until :meth:`commit`)."""
        return self.staged.path(self.path_ / name)

    def stage_dir(self, names) -> Path:
        """The staging folder, with ``names`` registered: for writers that take a folder (or
        write a sibling file, as the animation's MP4) rather than one path."""
        paths = [self.path(n) for n in names]
        return paths[0].parent

    def final(self, name: str) -> Path:
        return self.path_ / name

    def owners(self) -> dict[str, list[str]]:
        """Which command wrote which files here (the manifest; else the legacy marker files)."""
        return _owners(self.path_)

    def previous(self) -> list[str]:
        """The files this command wrote here last time."""
        return self.owners().get(self.command, [])

    def commit(self) -> list[str]:
        """Move the staged files in, remove this command's stale ones, record the set. Returns the names."""
        from ..support.interrupts import deferred
        with deferred():   # a signal is acted on once the folder is consistent again
            return self._commit()

    def _commit(self) -> list[str]:
        owners = self.owners()
        hashes = _hashes(self.path_)
        old = owners.pop(self.command, [])
        names = [p.name for p in self.staged.commit()]
        replaced = {}
        for other, files in owners.items():
            replaced.update({n: other for n in files if n in names})
            owners[other] = [f for f in files if f not in names]
        others = {f for files in owners.values() for f in files}
        for name in old:
            p = self.path_ / name
            if (name in names or name in (LOCK, MANIFEST) or name in others
                    or any(same_file(p, source) for source in self.inputs)
                    or not _unchanged(p, hashes)):   # the user changed it since: theirs now
                continue
            try:
                if p.is_file() and not p.is_symlink():
                    p.unlink()
            except OSError:
                pass
        owners[self.command] = names
        hashes.update({n: digest(self.path_ / n) for n in names})
        _write_manifest(self.path_, owners, hashes)
        self.committed = names
        if replaced:
            by = {}
            for n, other in replaced.items():
                by.setdefault(other, []).append(n)
            warnings.warn(f"`{self.option}` {show(self.path_)}: replaced "
                          + "; ".join(f"{', '.join(ns)} (written by `armnav {c}`)" for c, ns in by.items())
                          + f" with this `armnav {self.command}`'s", UserWarning, stacklevel=3)
        return names
