"""Atomic file output: write to a temporary file in the target folder, then rename over the target."""

from __future__ import annotations

import contextlib
import os
import tempfile


def _default_mode() -> int:
    # The umask can only be read by setting it; the window with umask 0 is two syscalls long.
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def _remove_orphans(folder: str, prefix: str) -> None:
    """Remove temporary files of ``prefix`` left by writers that were killed (SIGKILL, power loss) mid-write.

    The writer's pid is part of the name; a file whose writer no longer runs is an orphan. A writer that is still
    running (another process writing the same target) keeps its file.
    """
    try:
        names = [n for n in os.listdir(folder) if n.startswith(prefix)]
    except OSError:
        return
    for name in names:
        pid_text = name[len(prefix):].split("-", 1)[0]
        if not pid_text.isdigit() or int(pid_text) == os.getpid():
            continue
        try:
            os.kill(int(pid_text), 0)
            continue  # alive (or not ours to signal): leave it
        except ProcessLookupError:
            pass
        except OSError:
            continue
        try:
            os.remove(os.path.join(folder, name))
        except OSError:
            pass


@contextlib.contextmanager
def atomic_path(path: str, suffix: str | None = None, mode: int | None = None):
    """Yield a temporary path beside ``path``; on success it is renamed to ``path``, on error removed.

    The result gets permission bits ``mode``, else those of the file it replaces, else what a plain ``open`` gives
    under the umask (``mkstemp`` alone would leave it private, 0600).
    """
    path = os.path.abspath(path)
    folder = os.path.dirname(path)
    os.makedirs(folder, exist_ok=True)
    suffix = suffix if suffix is not None else os.path.splitext(path)[1]
    prefix = ".tmp-" + os.path.basename(path) + "-"
    _remove_orphans(folder, prefix)
    fd, tmp = tempfile.mkstemp(prefix=f"{prefix}{os.getpid()}-", suffix=suffix, dir=folder)
    os.close(fd)
    try:
        yield tmp
        if mode is None:
            mode = (os.stat(path).st_mode & 0o777) if os.path.exists(path) else _default_mode()
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def atomic_write_text(path: str, text: str) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "w") as f:
            f.write(text)


def check_writable(path: str) -> str:
    """Refuse an output path that cannot be written, before any work is done; returns the absolute path.

    The rule for every command that writes: missing parent folders are created when the output is written (not
    here, so a run that fails leaves none behind); the path must not be a directory, and the nearest existing folder
    above it must accept a new file (tried with a probe file, which also catches read-only file systems and
    permissions that ``os.access`` misjudges for root).
    """
    from dgn_warp.errors import InputError

    path = os.path.abspath(path)
    if os.path.isdir(path):
        raise InputError(path, "is a directory; give a file name for the output")
    if os.path.lexists(path) and not os.path.isfile(path):
        raise InputError(path, "exists and is not a regular file")
    folder = os.path.dirname(path)
    while not os.path.lexists(folder):
        folder = os.path.dirname(folder)
    if not os.path.isdir(folder):
        raise InputError(path, f"cannot create its folder: {folder} is a file")
    try:
        fd, probe = tempfile.mkstemp(prefix=".tmp-probe-", dir=folder)
    except OSError as e:
        raise InputError(path, f"cannot write into folder {folder} ({e.strerror or e})") from None
    os.close(fd)
    os.remove(probe)
    return path
