"""Atomic, owned outputs: the one rule of every command that writes (``--out``).

``reproduce``, ``envelope``, ``compare``, ``sensitivity`` (a folder written whole,
:func:`owned_output`), ``certify --out`` (a file, :func:`owned_file`), ``montecarlo``
and ``robustness-map`` (a study folder written incrementally, :func:`hold_study_folder`)
and any later command use it; the rule is described in ``docs/outputs.md``.

* **Checked first.** Before any work: the parent of ``--out`` is created and a file is
  created in it (a read-only place is refused at once); an ``--out`` that is a file
  where a folder is due (or a folder where a file is due), a symbolic link (dangling or
  not), or a folder this command did not write is refused, naming what it is.
* **Owned, by the marker alone.** A folder written by a command holds :data:`MARKER`
  (``.ahv-analysis-output.json``) naming the command.  A rerun of the same command
  replaces its folder; anything else (another command's output, a user's files, even
  files of the names the command writes) needs ``--force``.  A file (``certify``) is
  recognised by its content (the caller's ``owned`` check).
* **Nothing moved through a link.** ``--force`` on a symbolic link replaces the link
  itself; the folder or file it points to is left as it is.
* **Locked.** A lock file ``.<name>.lock`` beside ``--out`` (in the real parent
  folder, so two spellings of one path share it) is held with :func:`fcntl.flock`
  (released by the kernel when the process ends, even on ``kill -9``) while the
  command writes, by writers and resumers alike.  A second one is refused at once,
  naming the holder.  The lock file is removed when the command ends, refused or
  not (a ``kill -9`` leaves it, harmless: the next command locks and removes it).
* **Atomic.** A folder (or file) is written under a temporary name beside ``--out``
  (``.<name>.tmp-*``) and renamed into place when complete: the previous one is first
  renamed to ``.<name>.old-*``, then the new one into place, then the old one removed;
  a process killed between the two renames leaves the old one, which the next writer
  (holding the lock) puts back.
* **Modes from the umask.** The staging folder and file get ``0o777`` / ``0o666``
  less the process's umask, as a plain ``mkdir`` or ``open`` would give them.
"""

import argparse
import contextlib
import datetime
import fcntl
import json
import os
import shutil
import tempfile
from pathlib import Path

__all__ = ["MARKER", "OutputError", "OutputBusy", "owned_output", "owned_file",
           "hold_study_folder", "atomic_path", "atomic_write_text", "atomic_write_bytes",
           "atomic_write_json", "atomic_savefig", "add_force_argument", "finite_or_null"]

MARKER = ".ahv-analysis-output.json"


class OutputError(ValueError):
    """An ``--out`` that cannot be written, or that holds something else."""


class OutputBusy(OutputError):
    """Another process holds the lock of the same ``--out``."""


def add_force_argument(parser: argparse.ArgumentParser | argparse._ArgumentGroup, *,
                       what: str = "folder") -> None:
    """The ``--force`` flag of a command that writes ``--out``."""
    parser.add_argument("--force", action="store_true",
                        help=f"replace the --out {what} even if it holds something other "
                             "than this command's previous output")


@contextlib.contextmanager
def owned_output(out, command, *, force=False):
    """Write a folder atomically: yields a staging folder, renamed to ``out`` on success.

    Parameters
    ----------
    out : path-like
        The ``--out`` folder.
    command : str
        The command writing it (recorded in :data:`MARKER`).
    force : bool, optional
        Replace ``out`` whatever it holds (a symbolic link: the link alone).

    Yields
    ------
    pathlib.Path
        An empty folder beside ``out`` to write into.  On an exception it is removed
        and ``out`` is left as it was.

    Raises
    ------
    OutputError
        ``out`` cannot be created or written, is a file or a symbolic link, or holds
        something else (without ``force``).
    OutputBusy
        Another process is writing the same ``out``.
    """
    out = _target(out)
    _check_parent(out)
    with _Lock(out, command):
        _recover(out)
        if out.is_symlink():
            _refuse_link(out, force=force)
        elif out.exists():
            if not out.is_dir():
                raise OutputError(f"--out {str(out)!r} is a file; give a folder")
            _check_owned(out, command, force=force)
            _refuse_dangerous(out)      # it is about to be replaced whole
        staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
        try:
            os.chmod(staging, 0o777 & ~_umask())
            yield staging
            _write_marker(staging, command)
            _swap_in(staging, out)
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)
            raise


@contextlib.contextmanager
def owned_file(out, command, *, force=False, owned=None):
    """Write one file atomically: yields a staging path, renamed to ``out`` on success.

    Parameters
    ----------
    out : path-like
        The ``--out`` file.
    command : str
        The command writing it (named in the lock).
    force : bool, optional
        Replace an existing file that ``owned`` does not recognise (a symbolic link:
        the link alone).
    owned : callable, optional
        ``owned(path) -> bool``: True when an existing file is an earlier output of the
        command (then it is replaced); default: never (an existing file needs ``force``).
    """
    out = _target(out)
    _check_parent(out)
    with _Lock(out, command):
        if out.is_symlink():
            _refuse_link(out, force=force)
        elif out.is_dir():
            raise OutputError(f"--out {str(out)!r} is a folder; give a file name")
        elif out.exists() and not force and not (owned is not None and owned(out)):
            raise OutputError(f"--out {str(out)!r} exists and is not an output of "
                              f"`ahv-analysis {command}`; pass --force to replace it")
        fd, name = tempfile.mkstemp(prefix=f".{out.name}.tmp-", dir=out.parent)
        staging = Path(name)
        try:
            os.fchmod(fd, 0o666 & ~_umask())
            os.close(fd)
            yield staging
            os.replace(staging, out)    # a link at ``out`` is replaced, not followed
        except BaseException:
            staging.unlink(missing_ok=True)
            raise


@contextlib.contextmanager
def hold_study_folder(out, command, *, resume=False, force=False):
    """Lock a study folder for the study's life and check that it may be written.

    ``out`` is created (so that it is known to be writable before any run) and marked.
    Absent or empty: a new study.  A study of ``command`` (its :data:`MARKER`): only
    with ``resume`` (to finish it) or ``force`` (it is removed, a new study starts).
    Anything else: refused unless ``force``.  A symbolic link is refused; with
    ``force`` the link alone is removed and a folder made in its place.

    Yields
    ------
    pathlib.Path
        ``out``, locked until the block ends.
    """
    out = _target(out)
    _check_parent(out)
    with _Lock(out, command):
        if out.is_symlink():
            _refuse_link(out, force=force)
            out.unlink()                # the link, never what it points to
        if out.exists() and not out.is_dir():
            raise OutputError(f"--out {str(out)!r} is a file; give a folder")
        entries = _entries(out)
        marker = _read_marker(out) if out.is_dir() else None
        if entries or (out / MARKER).exists():
            is_study = marker is not None and marker.get("command") == command
            if force:
                _refuse_dangerous(out)
                shutil.rmtree(out)
            elif not is_study:
                raise OutputError(
                    f"--out {str(out)!r} holds {_describe(entries, marker)}, not a "
                    f"`{command}` study; choose another folder, or pass --force to "
                    "replace it")
            elif entries and not resume:
                raise OutputError(
                    f"--out {str(out)!r} already holds a `{command}` study; pass "
                    "--resume to finish it, --force to start a new one there, or choose "
                    "a new folder")
        created = not out.exists()
        try:
            out.mkdir(parents=True, exist_ok=True)
            _write_marker(out, command)
        except OSError as exc:
            raise OutputError(f"--out {str(out)!r} cannot be written: "
                              f"{exc.strerror or exc}") from exc
        try:
            yield out
        except BaseException:
            # A study refused or unable to start leaves no folder it created for nothing.
            if created and not _entries(out):
                shutil.rmtree(out, ignore_errors=True)
            raise


def finite_or_null(data):
    """``data`` made strict JSON: every NaN or infinity replaced by ``None`` (null).

    ``json.dumps`` writes ``NaN`` and ``Infinity`` by default, which strict JSON parsers
    (JavaScript's, ``jq``, ``json.loads(parse_constant=...)``) reject; a report that
    holds a missing number says ``null`` and counts it instead.

    Returns
    -------
    tuple
        ``(clean, missing)``: a copy of ``data`` (dicts, lists, tuples as lists,
        NumPy scalars as Python numbers) and the key paths (``a.b[2]``) of the
        values replaced, in order.
    """
    import math

    missing = []

    def clean(value, path):
        if isinstance(value, dict):
            return {k: clean(v, f"{path}.{k}" if path else str(k)) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [clean(v, f"{path}[{i}]") for i, v in enumerate(value)]
        if hasattr(value, "item") and not isinstance(value, (str, bytes)) and \
                getattr(value, "ndim", None) == 0:
            value = value.item()            # a NumPy scalar
        if isinstance(value, float) and not math.isfinite(value):
            missing.append(path)
            return None
        return value

    return clean(data, ""), missing


@contextlib.contextmanager
def atomic_path(path, *, mtime_ns=None):
    """A temporary path beside ``path`` to write; renamed onto ``path`` when it is done.

    The one atomic writer of the package: a reader sees the old file or the whole new
    one, never part of it.  The temporary name is ``.<name>.<pid>.tmp`` (hidden, and
    matched by a ``*.tmp`` clean-up of stale files); on an exception (an interruption
    included) it is removed and ``path`` is left as it was.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write.
    mtime_ns : int, optional
        Modification time [ns] given to the file before the rename.

    Yields
    ------
    pathlib.Path
        The temporary path; the caller writes the file there (any writer: text, bytes,
        ``pyarrow.parquet.write_table``, ``savefig``).
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        if mtime_ns is not None:
            os.utime(tmp, ns=(mtime_ns, mtime_ns))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` under a temporary name, then rename it into place."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def atomic_write_bytes(path, data, *, mtime_ns=None):
    """Write ``data`` to ``path`` under a temporary name, then rename it into place."""
    with atomic_path(path, mtime_ns=mtime_ns) as tmp:
        tmp.write_bytes(data)


def atomic_write_json(path, data, *, indent=2):
    """``data`` as JSON (ending in a newline) written atomically to ``path``."""
    atomic_write_text(path, json.dumps(data, indent=indent) + "\n")


def atomic_savefig(fig, path, **kwargs):
    """``fig.savefig`` to a temporary name beside ``path``, then renamed into place."""
    kwargs.setdefault("format", Path(path).suffix.lstrip(".") or None)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, **kwargs)


# -------------------------------------------------------------------------------------
class _Lock:
    """``fcntl.flock`` on ``.<name>.lock`` beside ``out``, refused when held.

    The lock file is removed on release, by its holder, while still locked.  So that a
    process that opened the file just before it was removed does not lock a file
    nobody else sees, a lock is taken only when the locked file is still the one at
    the path (same device and inode); otherwise the file is opened again.
    """

    def __init__(self, out, command):
        self.path = Path(os.path.realpath(out.parent)) / f".{out.name}.lock"
        self.out = out
        self.command = command
        self.fd = None

    def __enter__(self):
        for _ in range(100):
            fd = self._open()
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 4096, 0).decode(errors="replace")
                os.close(fd)
                raise OutputBusy(f"--out {str(self.out)!r} is being written by "
                                 f"{_holder(holder)}; wait for it to finish or choose "
                                 "another folder") from None
            if self._current(fd):
                break
            os.close(fd)            # removed by its last holder meanwhile: again
        else:
            raise OutputError(f"--out {str(self.out)!r}: the lock file "
                              f"{str(self.path)!r} keeps being replaced")
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps({"command": self.command, "pid": os.getpid(),
                                  "since": _now()}).encode(), 0)
        self.fd = fd
        return self

    def _open(self):
        try:
            return os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o666)
        except OSError as exc:
            raise OutputError(f"--out {str(self.out)!r}: cannot create the lock file "
                              f"{str(self.path)!r}: {exc.strerror or exc}") from exc

    def _current(self, fd):
        try:
            now = os.stat(self.path, follow_symlinks=False)
        except FileNotFoundError:
            return False
        mine = os.fstat(fd)
        return (now.st_dev, now.st_ino) == (mine.st_dev, mine.st_ino)

    def __exit__(self, *exc):
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)
        fcntl.flock(self.fd, fcntl.LOCK_UN)
        os.close(self.fd)
        self.fd = None
        return False


def _holder(text):
    try:
        info = json.loads(text)
        return (f"`ahv-analysis {info.get('command')}`, process {info.get('pid')}, "
                f"since {info.get('since')}")
    except (ValueError, AttributeError):
        return "another process"


def _umask():
    """The process's umask (read from /proc where it can be, without changing it)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _refuse_link(out, *, force):
    """Refuse a symbolic ``--out`` unless ``force`` (which replaces the link alone)."""
    if force:
        return
    target = os.readlink(out)
    state = "" if out.exists() else ", which does not exist"
    raise OutputError(f"--out {str(out)!r} is a symbolic link (to {target!r}{state}); an "
                      "output is never written through a link: give the real path, or "
                      "pass --force to replace the link itself (what it points to is "
                      "left as it is)")


def _target(out):
    if out is None or str(out).strip() == "":
        raise OutputError(f"--out {out!r}: give a path")
    path = Path(os.path.abspath(os.path.expanduser(str(out))))
    if path.parent == path:
        raise OutputError(f"--out {str(out)!r}: cannot write the file-system root")
    return path


def _check_parent(out):
    """Create the parent of ``out`` and write a probe file there (before any work)."""
    parent = out.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputError(f"--out {str(out)!r}: {str(_first_file(parent))!r} is a file, "
                          "not a folder") from None
    except OSError as exc:
        raise OutputError(f"--out {str(out)!r}: cannot create {str(parent)!r}: "
                          f"{exc.strerror or exc}") from exc
    try:
        with tempfile.TemporaryFile(dir=parent, prefix=".ahv-probe-"):
            pass
    except OSError as exc:
        raise OutputError(f"--out {str(out)!r}: cannot write in {str(parent)!r}: "
                          f"{exc.strerror or exc}") from exc


def _first_file(path):
    for candidate in [path, *path.parents]:
        if candidate.exists() and not candidate.is_dir():
            return candidate
    return path


def _entries(out):
    if not out.is_dir():
        return []
    return sorted(p.name for p in out.iterdir() if p.name != MARKER)


def _read_marker(out):
    try:
        data = json.loads((out / MARKER).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _write_marker(folder, command):
    from ahv_analysis._version import __version__

    atomic_write_text(folder / MARKER, json.dumps(
        {"command": command, "written_utc": _now(), "ahv_analysis": __version__},
        indent=2) + "\n")


def _check_owned(out, command, *, force):
    """Ownership by :data:`MARKER` alone: never by the names of the files there."""
    entries = _entries(out)
    if not entries and not (out / MARKER).exists():
        return
    marker = _read_marker(out)
    if marker is not None and marker.get("command") == command:
        return
    if force:
        _refuse_dangerous(out)
        return
    raise OutputError(f"--out {str(out)!r} holds {_describe(entries, marker)}, not an "
                      f"output of `ahv-analysis {command}`; choose another folder, or "
                      "pass --force to replace it")


def _describe(entries, marker):
    if marker is not None and marker.get("command"):
        return f"the output of `ahv-analysis {marker['command']}`"
    shown = ", ".join(entries[:5]) + (f" and {len(entries) - 5} more" if len(entries) > 5
                                      else "")
    return f"other files ({shown})"


def _refuse_dangerous(out):
    """Never replace the current folder, one above it, or the home folder."""
    cwd = Path.cwd().resolve()
    real = out.resolve()
    if real == Path.home().resolve() or cwd == real or real in cwd.parents:
        raise OutputError(f"--out {str(out)!r} is the current folder, one above it or "
                          "the home folder, which a command's output never replaces; give "
                          "a folder below it")


def _swap_in(staging, out):
    if os.path.lexists(out):
        old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
        os.rmdir(old)
        os.rename(out, old)             # a link is renamed itself, not followed
        os.rename(staging, out)
        _remove(old)
    else:
        os.rename(staging, out)


def _remove(path):
    """Remove a folder, a file or a link (a link alone, never what it points to)."""
    if path.is_symlink() or not path.is_dir():
        path.unlink(missing_ok=True)
    else:
        shutil.rmtree(path, ignore_errors=True)


def _recover(out):
    """Under the lock: remove staging folders of dead writers, put back a lost output."""
    parent = out.parent
    olds = sorted(parent.glob(f".{out.name}.old-*"), key=lambda p: p.lstat().st_mtime)
    if olds and not os.path.lexists(out):
        os.rename(olds.pop(), out)
    for stale in olds + list(parent.glob(f".{out.name}.tmp-*")):
        _remove(stale)


def _now():
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
