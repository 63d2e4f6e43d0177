"""Writing outputs so that a run loses nothing of the user's and leaves nothing half-written.

An output folder is built in a temporary folder beside it and swapped into place at the end. Replacing a folder
deletes what it held, so it is replaced only when it is empty or holds nothing but an earlier output of ugvhdl:
every output folder carries a manifest (:data:`MANIFEST`: the command and the files it wrote, nothing of the
machine, so that outputs stay byte-identical) and the folder may hold only the files the manifest lists, plus
folders that are outputs themselves (``compare`` writes ``RUN/compare`` into a simulation folder). ``force``
overrides that check, but never allows replacing a folder that holds what the command reads or the current folder,
nor writing a file over one the command reads. What a command reads is what it names (``inputs``) and every file
read under :func:`ugvhdl._read.recording_inputs` (the design, its subsystem files, a pin file, however named);
a file is the same as an input if its real path or its device and inode are.

A temporary folder is named ``.OUT.ugvhdl-PID-RANDOM.tmp`` and holds a marker with the host and the pid. A
failed or interrupted run removes it; after a ``kill -9`` the next run into the same parent removes it once that
pid is no longer alive (name, marker, host and pid must all match: nothing else is ever removed). Runs into one
folder at once each build their own temporary folder and swap it in under a lock file beside the folder
(``fcntl.flock``), held only for the check and the swap, not for the run: runs take minutes and a run that waited
for another's whole run would gain nothing, since the last one to finish wins either way; the folder always
holds exactly one complete output.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import secrets
import shutil
import signal
import socket
import stat
import threading
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from ._read import file_kind, inputs_read

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no lock, one run per folder at a time
    fcntl = None  # type: ignore[assignment]

__all__ = [
    "MANIFEST",
    "OutputError",
    "atomic_dir",
    "check_file_target",
    "check_folder_target",
    "remove_stale",
    "write_atomic",
]

#: The mark of an output folder of ugvhdl: which command wrote it and which files.
MANIFEST = ".ugvhdl-output.json"
#: Inside a temporary folder: the host and pid of the run that made it.
_MARKER = ".ugvhdl-partial.json"
_TEMP = re.compile(r"\..*\.ugvhdl-(\d+)-[0-9a-f]{8}\.tmp", re.DOTALL)
#: Errors of the file system that an OSError without a file name can only be about: the output being written.
#: The longest path the system takes, with its terminating NUL (Linux: 4096).
_PATH_MAX = 4096
_STORAGE = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EIO}


class OutputError(Exception):
    """An output that may not or cannot be written; the message is a sentence that names the path."""


@contextlib.contextmanager
def atomic_dir(out: Path, *, command: str, force: bool = False, inputs: Iterable[Path | str] = ()) -> Iterator[Path]:
    """Yield a fresh temporary folder beside ``out``; on success it replaces ``out`` (see the module's rules).

    ``inputs`` are files and folders the command reads besides those recorded as read (see the module): ``out``
    may never contain them. Raises :class:`OutputError` before any work if ``out`` may not be replaced, and for a
    file-system error while the output is written (the previous ``out`` is then left as it was).
    """
    out = Path(out)
    inputs = tuple(inputs)
    _check_folder_target(out, force, inputs)
    parent = out.parent
    _make_parents(parent, out)
    remove_stale(parent)
    tmp = _attempt(lambda: _make_temp(parent, out.name), f"cannot write the output folder {out}", name=False)
    try:
        try:
            yield tmp
        except OSError as exc:
            mapped = _output_error(exc, tmp, out)
            if mapped is None:
                raise
            raise mapped from exc
        _attempt(lambda: _write_manifest(tmp, command), f"cannot write the output folder {out}", name=False)
        with _locked(parent, out.name):
            _check_folder_target(out, force, inputs)  # another run may have written there meanwhile
            with _signals_deferred():
                _attempt(lambda: _swap(tmp, out), f"cannot replace the output folder {out}", name=False)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def write_atomic(path: Path, data: str | bytes, *, inputs: Iterable[Path | str] = ()) -> None:
    """Write one file through a temporary name in the same folder, so that it is either old or new, never half."""
    path = Path(path)
    check_file_target(path, inputs)
    _make_parents(path.parent, path)
    tmp = path.parent / f".{_stem(path.name)}.ugvhdl-{os.getpid()}-{secrets.token_hex(4)}.tmp"
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # the user's umask, unlike mkstemp's 0600
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}.") from exc
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def check_file_target(path: Path, inputs: Iterable[Path | str] = ()) -> None:
    """Refuse a file to write that is a folder or one of the command's ``inputs`` (before any work is done)."""
    path = Path(path)
    with _checking(path):
        _check_file_target(path, inputs)


def _check_file_target(path: Path, inputs: Iterable[Path | str]) -> None:
    _check_name_lengths(path)
    if path.is_dir():
        raise OutputError(f"cannot write {path}: it is a folder.")
    if os.path.lexists(path):
        mode = os.lstat(path).st_mode
        if not (stat.S_ISREG(mode) or stat.S_ISLNK(mode)):
            # the file is written by renaming a new one over it: that would replace /dev/null itself
            raise OutputError(
                f"cannot write {path}: it is {file_kind(mode)}, which ugvhdl does not replace; name a file."
            )
    for p in _inputs(inputs):
        if _same(path, p):
            raise OutputError(f"cannot write {path}: this command reads that file.")
    _first_existing_is_folder(path.parent, path)


def remove_stale(parent: Path) -> list[Path]:
    """Remove the temporary folders of ugvhdl runs in ``parent`` that were killed; return them.

    A folder is removed only if its name has the pattern of ours, it holds our marker naming this host and
    the pid of the name, and no process of that pid is alive.
    """
    removed = []
    host = socket.gethostname()
    try:
        entries = list(os.scandir(parent))
    except OSError:
        return removed
    for entry in entries:
        m = _TEMP.fullmatch(entry.name)
        if m is None or not entry.is_dir(follow_symlinks=False):
            continue
        pid = int(m[1])
        try:
            marker = json.loads(Path(entry.path, _MARKER).read_text())
        except (OSError, ValueError):
            continue
        if marker != {"host": host, "pid": pid} or _alive(pid):
            continue
        shutil.rmtree(entry.path, ignore_errors=True)
        removed.append(Path(entry.path))
    return removed


# -- checks ------------------------------------------------------------------------------------------------------


@contextlib.contextmanager
def _checking(target: Path) -> Iterator[None]:
    """The checks of a target look at the file system (``stat``); an error there (a path too long, a folder
    that may not be searched) is said of the target, not raised as a traceback."""
    try:
        yield
    except OSError as exc:
        raise OutputError(f"cannot write {_shown(target)}: {exc.strerror or exc}.") from None


def _shown(path: Path) -> str:
    """``path`` for a message: a very long one is cut in the middle."""
    text = str(path)
    return text if len(text) <= 200 else f"{text[:100]}...{text[-60:]}"


def check_folder_target(out: Path, force: bool = False, inputs: Iterable[Path | str] = ()) -> None:
    """Refuse, as :func:`atomic_dir` would, a folder that may not become the output (before a long preparation)."""
    _check_folder_target(Path(out), force, tuple(inputs))


def _check_folder_target(out: Path, force: bool, inputs: tuple[Path | str, ...]) -> None:
    """Raise OutputError if ``out`` may not become the output folder; touches nothing."""
    with _checking(out):
        _check_folder_target_on_disk(out, force, inputs)


def _check_folder_target_on_disk(out: Path, force: bool, inputs: tuple[Path | str, ...]) -> None:
    here = _input(Path.cwd())
    why = None
    if _same(out, here):
        why = "it is the current folder"
    elif _inside(here, out):
        why = "it contains the current folder"
    else:
        for p in _inputs(inputs):
            if _same(out, p):
                why = f"it is {p.shown}, which this command reads"
            elif _inside(p, out):
                why = f"it contains {p.shown}, which this command reads"
            if why:
                break
    if why:
        raise OutputError(
            f"{out} cannot be the output folder: {why}, and replacing the folder would delete it; "
            "name another folder (--force does not override this)."
        )
    _check_name_lengths(out)
    _first_existing_is_folder(out.parent, out)
    if out.is_symlink():
        if not force:
            raise OutputError(
                f"{out} is a symbolic link, which ugvhdl never writes; replacing it would remove the link. "
                "Choose another folder, or give --force to replace it."
            )
        return
    if not out.exists():
        return
    if not out.is_dir():
        raise OutputError(f"{out} is a file, not a folder.")
    if force:
        return
    foreign = _foreign(out)
    if foreign is None:
        raise OutputError(
            f"{out} already exists and was not written by ugvhdl (it has no {MANIFEST}); replacing it would "
            "delete what it holds. Choose another folder, or give --force to replace it."
        )
    if foreign:
        names = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
        raise OutputError(
            f"{out} holds {names}, which ugvhdl did not write; replacing the folder would delete "
            f"{'it' if len(foreign) == 1 else 'them'}. Move {'it' if len(foreign) == 1 else 'them'} away, "
            "choose another folder, or give --force to replace it."
        )


def _foreign(folder: Path) -> list[str] | None:
    """What in ``folder`` ugvhdl did not write (paths relative to it, sorted); None if it is not an output.

    An empty folder is no one's and may be filled. Otherwise the folder needs the manifest; it may hold the
    files listed there, the folders on their way, empty folders and folders that are outputs themselves.
    """
    try:
        entries = sorted(os.scandir(folder), key=lambda e: e.name)
    except OSError:
        return None
    if not entries:
        return []
    try:
        listed = set(json.loads((folder / MANIFEST).read_text(encoding="utf-8"))["files"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    dirs = {p.as_posix() for f in listed for p in Path(f).parents}  # the folders on the way to listed files
    out: list[str] = []

    def walk(path: Path, rel: str) -> None:
        for e in sorted(os.scandir(path), key=lambda e: e.name):
            r = f"{rel}{e.name}"
            if not rel and e.name in (MANIFEST, _MARKER):
                continue
            if e.is_symlink():
                out.append(r)
            elif e.is_dir():
                if r in dirs:
                    walk(Path(e.path), r + "/")
                else:
                    sub = _foreign(Path(e.path))
                    if sub is None:
                        out.append(r + "/")
                    else:
                        out.extend(f"{r}/{s}" for s in sub)
            elif r not in listed:
                out.append(r)

    try:
        walk(folder, "")
    except OSError:
        return None
    return out


def _check_name_lengths(path: Path) -> None:
    size = len(os.fsencode(str(path)))
    if size >= _PATH_MAX:
        raise OutputError(
            f"cannot write {_shown(path)}: the path has {size} bytes; a path may have at most {_PATH_MAX - 1}."
        )
    limit = 255
    for part in path.parts:
        if len(os.fsencode(part)) > limit:
            short = part[:24] + "..."
            raise OutputError(
                f"cannot write {path}: the name '{short}' has {len(os.fsencode(part))} bytes; a file name may "
                f"have at most {limit}."
            )


def _first_existing_is_folder(parent: Path, target: Path) -> None:
    """``-o afile/sub``: the nearest existing ancestor must be a folder."""
    p = parent
    while not os.path.lexists(p) and p != p.parent:
        p = p.parent
    if os.path.lexists(p) and not p.is_dir():
        raise OutputError(f"cannot write {target}: {p} is a file, not a folder.")


@dataclass(frozen=True)
class _Input:
    """A file or folder the command reads: as named (for messages), its real path, its device and inode."""

    shown: str
    real: str
    ident: tuple[int, int] | None


def _ident(path: Path | str) -> tuple[int, int] | None:
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return None
    return st.st_dev, st.st_ino


def _input(path: Path | str) -> _Input:
    return _Input(str(path), os.path.realpath(path), _ident(path))


def _inputs(named: Iterable[Path | str]) -> list[_Input]:
    """The inputs ``named`` and the files read under ``recording_inputs``, each once."""
    found = [_input(p) for p in named]
    found += [_Input(p, os.path.realpath(p), (dev, ino)) for p, dev, ino in inputs_read()]
    out: list[_Input] = []
    for i in found:
        if not any(i.real == o.real or (i.ident is not None and i.ident == o.ident) for o in out):
            out.append(i)
    return out


def _same(path: Path, inp: _Input) -> bool:
    """Whether ``path`` is ``inp`` under any spelling: the same real path, or the same file (a hard link)."""
    return os.path.realpath(path) == inp.real or (inp.ident is not None and _ident(path) == inp.ident)


def _inside(inp: _Input, folder: Path) -> bool:
    """Whether ``inp`` lies inside ``folder`` (not equal to it): symbolic links resolved, and a folder on the way
    compared by device and inode too (a bind mount, another spelling the real path does not reveal)."""
    rp, rf = Path(inp.real), Path(os.path.realpath(folder))
    if rf in rp.parents:
        return True
    ident = _ident(folder)
    return ident is not None and any(_ident(p) == ident for p in rp.parents)


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: alive, another user's
        return True
    return True


# -- doing ---------------------------------------------------------------------------------------------------------


def _attempt(step, what: str, *, name: bool = True):
    """Run ``step``; an OSError becomes an OutputError that says ``what`` and why (and of which path, unless
    that is only one of our temporary names)."""
    try:
        return step()
    except OSError as exc:
        why = exc.strerror or str(exc)
        if name and exc.filename is not None:
            why += f" ({os.fsdecode(exc.filename)})"
        raise OutputError(f"{what}: {why}.") from exc


def _output_error(exc: OSError, tmp: Path, out: Path) -> OutputError | None:
    """An OSError while the output was written, said of the output's own path; None if it is not about it."""
    if exc.filename is not None:
        name = os.path.abspath(os.fsdecode(exc.filename))
        base = os.path.abspath(tmp)
        if name == base or name.startswith(base + os.sep):
            shown = out / os.path.relpath(name, base) if name != base else out
            return OutputError(f"cannot write {os.path.normpath(shown)}: {exc.strerror or exc}.")
        return None
    if exc.errno in _STORAGE:
        return OutputError(f"cannot write the output folder {out}: {exc.strerror or exc}.")
    return None


def _make_parents(parent: Path, target: Path) -> None:
    _first_existing_is_folder(parent, target)
    _attempt(lambda: parent.mkdir(parents=True, exist_ok=True), f"cannot write {target}")


def _stem(name: str) -> str:
    """``name`` cut so that the temporary names built from it stay within a file name's 255 bytes."""
    while len(os.fsencode(name)) > 180:
        name = name[:-1]
    return name


def _make_temp(parent: Path, name: str) -> Path:
    """A new, marked temporary folder (permissions from the umask, like any folder the user makes)."""
    for _ in range(100):
        path = parent / f".{_stem(name)}.ugvhdl-{os.getpid()}-{secrets.token_hex(4)}.tmp"
        try:
            path.mkdir()
        except FileExistsError:
            continue
        try:
            (path / _MARKER).write_text(json.dumps({"host": socket.gethostname(), "pid": os.getpid()}))
        except BaseException:
            shutil.rmtree(path, ignore_errors=True)
            raise
        return path
    raise FileExistsError(errno.EEXIST, "no free temporary name", str(parent))


def _write_manifest(folder: Path, command: str) -> None:
    files = []
    for root, dirs, names in os.walk(folder):
        dirs.sort()
        for n in names:
            p = Path(root, n)
            rel = p.relative_to(folder).as_posix()
            if rel not in (MANIFEST, _MARKER) and p.is_file() and not p.is_symlink():
                files.append(rel)
    text = json.dumps({"ugvhdl_output": 1, "command": command, "files": sorted(files)}, indent=1) + "\n"
    (folder / MANIFEST).write_text(text, encoding="utf-8")


def _swap(tmp: Path, out: Path) -> None:
    """Put ``tmp`` in the place of ``out``; the old ``out`` goes into a marked trash folder first, so that a kill
    at any moment leaves either the old or the new output, and at worst a temporary folder for a later run."""
    if not os.path.lexists(out):
        os.rename(tmp, out)
    else:
        trash = _make_temp(out.parent, out.name)
        old = trash / "old"
        try:
            os.rename(out, old)
            os.rename(tmp, out)
        except BaseException:
            if os.path.lexists(old):
                try:
                    os.rename(old, out)  # put the previous output back
                except OSError:
                    (trash / _MARKER).unlink()  # never removed as stale now: it holds the previous output
                    raise OutputError(
                        f"cannot replace the output folder {out}; the previous output is kept in {old}."
                    ) from None
            shutil.rmtree(trash, ignore_errors=True)
            raise
        shutil.rmtree(trash, ignore_errors=True)
    with contextlib.suppress(OSError):
        (out / _MARKER).unlink()


@contextlib.contextmanager
def _locked(parent: Path, name: str) -> Iterator[None]:
    """Hold the lock file of the output folder ``name`` (removed again, so that none is left behind)."""
    if fcntl is None:  # pragma: no cover
        yield
        return
    path = parent / f".{_stem(name)}.ugvhdl-lock"
    while True:
        fd = _attempt(lambda: os.open(path, os.O_RDWR | os.O_CREAT, 0o666), f"cannot lock {parent / name}")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            try:
                st = os.stat(path)
                same = (st.st_dev, st.st_ino) == (os.fstat(fd).st_dev, os.fstat(fd).st_ino)
            except FileNotFoundError:
                same = False  # the holder before us removed it: lock the new one
        except BaseException:
            os.close(fd)
            raise
        if same:
            break
        os.close(fd)
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)
        os.close(fd)


@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """Hold Ctrl-C and SIGTERM back for the few renames of a swap; one that came meanwhile is sent again right
    after, to the handlers the command had. Python-level handlers, not a signal mask: a mask covers only this
    thread, and a signal that another thread (a worker pool's, a progress line's) receives still runs its
    Python handler here."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    held = (signal.SIGINT, signal.SIGTERM)
    old = {s: signal.signal(s, lambda signum, frame: pending.append(signum)) for s in held}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)
        if pending:
            os.kill(os.getpid(), pending[0])
