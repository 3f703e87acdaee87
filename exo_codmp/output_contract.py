"""The output contract: a command replaces only what it made itself (``docs/outputs.md``).

Every command that writes a folder or a file claims its output path first
(:func:`claim_output`) and then writes through :func:`output_dir` or :func:`output_file`:

* a folder is built beside its destination under a hidden temporary name and swapped in
  only when complete; it carries a manifest (:data:`MANIFEST_NAME`) naming the command, the
  package version, the time and every file written (size and SHA-256);
* a single file is written the same way and gets a sidecar manifest
  (``.NAME.exo-codmp-manifest.json`` beside it);
* the destination may be absent, an empty folder, or an earlier output of the same command
  whose files all match its manifest. Anything else is refused (:class:`OutputRefused`, one
  line, exit status 2) unless ``force`` is given, and then it is moved aside to
  ``NAME.bak-YYYYmmddTHHMMSS[-N]`` next to it (never deleted) and the move is printed;
* an output that is, contains or lies inside one of the command's inputs, or that is the
  current folder or one of its parents, is always refused, ``force`` or not;
* when writing fails (read-only file system, permission, disk full, any ``OSError``) nothing
  new remains: no partial output, no hidden temporary, the old output back in place.
  A path problem the user can fix (read-only, permission, not a folder...) is an
  :class:`OutputPathError` (exit 2); anything else, disk full included, an
  :class:`OutputWriteError` (exit 1).

Only files listed in a manifest are ever deleted (when the same command replaces its own
earlier output); whatever else is found at that moment is moved to a backup instead.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import shutil
import stat
import sys
import tempfile
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from exo_codmp.errors import ExoCodmpError, InputError

__all__ = [
    "FORCE_HELP",
    "MANIFEST_FORMAT",
    "MANIFEST_NAME",
    "OutputClaim",
    "OutputPathError",
    "OutputRefused",
    "OutputWriteError",
    "as_claim",
    "claim_output",
    "file_sha256",
    "output_dir",
    "output_file",
    "write_manifest",
    "write_output_bytes",
]

MANIFEST_NAME = ".exo-codmp-manifest.json"
MANIFEST_FORMAT = "exo-codmp/output-manifest"
MANIFEST_VERSION = 1
# where every temporary beside an output is made (the boundary the tests inject faults at)
_mkdtemp = tempfile.mkdtemp
_mkstemp = tempfile.mkstemp

#: The ``--force`` option's help, the same for every command.
FORCE_HELP = ("replace an output this command did not make: the old one is moved aside to "
              "NAME.bak-<UTC time> next to it, never deleted (docs/outputs.md)")
#: A manifest larger than this is not ours (we never write one near that size).
_MANIFEST_MAX_BYTES = 16 * 1024 * 1024

Kind = Literal["dir", "file", "dataset"]

#: errno values that mean "this path cannot be written as given": the user fixes the path.
_PATH_ERRNOS = frozenset({
    errno.EROFS, errno.EACCES, errno.EPERM, errno.ENOTDIR, errno.EISDIR, errno.EEXIST,
    errno.ENAMETOOLONG, errno.ELOOP, errno.EBUSY, errno.EXDEV, errno.ENOENT, errno.EINVAL,
})


class OutputRefused(InputError):
    """The output path holds something this command did not make (or is an input)."""


class OutputPathError(InputError):
    """The output path cannot be written (read-only, permission...): exit status 2."""

    cause: OSError


class OutputWriteError(ExoCodmpError, OSError):
    """Writing the output failed for another reason (disk full, I/O error): exit status 1."""

    cause: OSError


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _os_error(err: BaseException, dest: Path) -> OutputPathError | OutputWriteError:
    """The one-line error for ``err`` met while writing ``dest`` (an error of a writer
    nested inside this one is named again after the outer destination)."""
    if isinstance(err, (OutputPathError, OutputWriteError)):
        err = err.cause
    assert isinstance(err, OSError)
    why = _one_line(err.strerror or str(err))
    out: OutputPathError | OutputWriteError
    if err.errno in (errno.ENOSPC, errno.EDQUOT):
        out = OutputWriteError(f"{dest}: cannot write the output: {why} (disk full?); "
                               "nothing was written, free some space or choose another path")
    elif err.errno in _PATH_ERRNOS:
        out = OutputPathError(f"cannot write the output here: {why}; nothing was written, "
                              "choose a writable path", source=str(dest))
    else:
        out = OutputWriteError(f"{dest}: cannot write the output: {why}; nothing was written")
    out.cause = err
    return out


# ------------------------------------------------------------------------------- claiming
@dataclass(frozen=True)
class OutputClaim:
    """A checked output path: what :func:`output_dir` / :func:`output_file` write to.

    ``state`` is what was found when it was claimed: ``"absent"``, ``"empty"`` (an empty
    folder), ``"ours"`` (an earlier output of ``command``), ``"dataset"`` (``kind="dataset"``:
    an existing dataset to append to) or ``"foreign"`` (anything else: only with ``force``).
    """

    path: Path
    command: str
    kind: Kind
    force: bool
    inputs: tuple[Path, ...]
    state: str

    def recheck(self) -> OutputClaim:
        """Claim the same path again (the folder may have changed since)."""
        return claim_output(self.path, command=self.command, kind=self.kind,
                            inputs=self.inputs, force=self.force)

    def make_room(self) -> Path | None:
        """Leave the path absent (for outputs written in place, e.g. streamed; finish them
        with :func:`write_manifest`): our own earlier output is removed (its listed files
        only), anything else moved to a backup (only when forced). Returns the backup's
        path, if one was made."""
        now = self.recheck()
        if now.state in ("absent", "dataset"):
            return None
        if now.state == "empty":
            _rmdir_quiet(self.path)
            return None
        try:
            if now.state == "ours" and self.kind != "file":
                return _remove_own_dir(self.path)
            if now.state == "ours":
                _remove_own_file(self.path)
                return None
            return _backup(self.path)
        except OSError as err:
            raise _os_error(err, self.path) from err


def _resolve(p: Path) -> Path:
    return Path(os.path.realpath(p))


def _is_relative_to(a: Path, b: Path) -> bool:
    return a == b or b in a.parents


def _input_root(p: Path) -> Path:
    """A dataset given as its ``dataset.toml`` counts as its folder."""
    r = _resolve(p)
    if r.name == "dataset.toml" and r.is_file():
        return r.parent
    return r


def _refuse_overlaps(dest: Path, inputs: Iterable[Path]) -> None:
    real = _resolve(dest)
    for inp in inputs:
        root = _input_root(inp)
        if real == root:
            raise OutputRefused(f"is the input {inp} itself; an output never replaces its "
                                "input (even with --force): give a new path", source=str(dest))
        if _is_relative_to(real, root):
            raise OutputRefused(f"is inside the input {inp}; an output never goes into its "
                                "input (even with --force): give a path outside it",
                                source=str(dest))
        if _is_relative_to(root, real):
            raise OutputRefused(f"holds the input {inp}; an output never replaces a folder "
                                "that holds its input (even with --force): give a new path",
                                source=str(dest))


def _refuse_current_folder(dest: Path) -> None:
    real = _resolve(dest)
    try:
        cwd = _resolve(Path.cwd())
    except OSError:  # pragma: no cover - the current folder was deleted
        cwd = None
    if cwd is not None and _is_relative_to(cwd, real):
        raise OutputRefused("is the current folder or one of its parents; a command never "
                            "replaces the folder it runs in (even with --force): give a new "
                            "path", source=str(dest))
    if real.parent == real:
        raise OutputRefused("is the file system's root: give a new path", source=str(dest))


def sidecar_path(path: Path) -> Path:
    """The sidecar manifest of a single-file output."""
    return path.with_name(f".{path.name}.exo-codmp-manifest.json")


def file_sha256(path: str | os.PathLike[str]) -> str:
    """SHA-256 (hex) of a file's bytes (manifests; what a campaign task names its data by)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _read_manifest(path: Path) -> dict[str, Any] | None:
    try:
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode) or st.st_size > _MANIFEST_MAX_BYTES:
            return None
        doc = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    if not (isinstance(doc, dict) and doc.get("format") == MANIFEST_FORMAT
            and isinstance(doc.get("command"), str) and isinstance(doc.get("files"), dict)):
        return None
    return doc


def _matches(path: Path, entry: Any) -> bool:
    if not isinstance(entry, dict):
        return False
    try:
        st = os.lstat(path)
    except OSError:
        return False
    if not stat.S_ISREG(st.st_mode) or st.st_size != entry.get("size"):
        return False
    try:
        return file_sha256(path) == entry.get("sha256")
    except OSError:
        return False


def _dir_state(path: Path, command: str) -> tuple[str, str]:
    """(state, why-not-ours) of an existing folder."""
    try:
        names = os.listdir(path)
    except OSError as err:
        return "foreign", f"cannot be listed ({err.strerror})"
    if not names:
        return "empty", ""
    doc = _read_manifest(path / MANIFEST_NAME)
    if doc is None:
        return "foreign", "is a folder with files this command did not write (no manifest)"
    if doc["command"] != command:
        return "foreign", f"holds the output of another command ({doc['command']!r})"
    files = doc["files"]
    for top, dirs, fnames in os.walk(path):
        for d in dirs:
            if os.path.islink(os.path.join(top, d)):
                rel = os.path.relpath(os.path.join(top, d), path)
                return "foreign", f"holds {rel!r}, which this command did not write"
        for f in fnames:
            rel = Path(os.path.relpath(os.path.join(top, f), path)).as_posix()
            if rel == MANIFEST_NAME:
                continue
            if not _matches(Path(top) / f, files.get(rel)):
                return "foreign", (f"holds {rel!r}, which this command did not write or "
                                   "which was changed since")
    return "ours", ""


def claim_output(
    path: str | os.PathLike[str],
    *,
    command: str,
    kind: Kind = "dir",
    inputs: Iterable[str | os.PathLike[str]] = (),
    force: bool = False,
) -> OutputClaim:
    """Check that ``command`` may write ``path``; raise :class:`OutputRefused` if not.

    ``kind`` is ``"dir"`` (a folder the command replaces), ``"file"`` (one file) or
    ``"dataset"`` (a dataset folder that ``record`` creates or appends a trial to).
    ``inputs`` are the datasets (folders or their ``dataset.toml``) the command reads: the
    output may not be, contain or lie inside one of them, even with ``force``; neither may
    a replaced output be the current folder or one of its parents. Nothing on disk is
    changed.
    """
    dest = Path(path)
    ins = tuple(Path(p) for p in inputs)
    if str(path) == "":
        raise OutputRefused("an empty path is not an output: give a path", source="''")
    _refuse_overlaps(dest, ins)
    if kind == "dataset" and dest.is_dir() and os.path.lexists(dest / "dataset.toml"):
        return OutputClaim(dest, command, kind, force, ins, "dataset")  # appended to
    if kind != "file" or dest.is_dir():
        _refuse_current_folder(dest)
    def claim(state: str) -> OutputClaim:
        return OutputClaim(dest, command, kind, force, ins, state)

    def foreign(why: str) -> OutputClaim:
        if force:
            return claim("foreign")
        raise OutputRefused(f"{why}: refusing to replace it; give a new path, or --force to "
                            "move it aside to a backup", source=str(dest))

    if not os.path.lexists(dest):
        return claim("absent")  # (a stale sidecar alone is harmless: it is replaced)
    if os.path.islink(dest):
        return foreign("is a symbolic link")
    if kind == "file":
        if dest.is_dir():
            return foreign("is a folder, expected a file name")
        if not dest.is_file():
            return foreign("exists and is not a regular file")
        doc = _read_manifest(sidecar_path(dest))
        if doc is None:
            return foreign("is a file this command did not write (no manifest)")
        if doc["command"] != command:
            return foreign(f"is the output of another command ({doc['command']!r})")
        if not _matches(dest, doc["files"].get(dest.name)):
            return foreign("was changed since this command wrote it")
        return claim("ours")
    if not dest.is_dir():
        return foreign("is a file where a folder goes")
    state, why = _dir_state(dest, command)
    if state == "foreign":
        if kind == "dataset":
            why = why.replace("is a folder with", "is neither empty nor a dataset; it holds")
        return foreign(why)
    return claim(state)


def as_claim(
    out: str | os.PathLike[str] | OutputClaim, *, command: str, kind: Kind = "dir",
    inputs: Iterable[str | os.PathLike[str]] = (),
) -> OutputClaim:
    """``out`` if it is a claim already, else :func:`claim_output` of it (no ``force``)."""
    if isinstance(out, OutputClaim):
        return out
    return claim_output(out, command=command, kind=kind, inputs=inputs)


# --------------------------------------------------------------------------- moving aside
def backup_path(path: Path) -> Path:
    """``NAME.bak-YYYYmmddTHHMMSS`` next to ``path`` (``-N`` appended if taken)."""
    stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime())
    base = path.with_name(f"{path.name}.bak-{stamp}")
    cand, n = base, 1
    while os.path.lexists(cand):
        cand = base.with_name(f"{base.name}-{n}")
        n += 1
    return cand


def _backup(path: Path, *, announce: bool = True) -> Path:
    """Rename ``path`` (and a single file's sidecar manifest) to :func:`backup_path`."""
    dest = backup_path(path)
    os.rename(path, dest)
    side = sidecar_path(path)
    if os.path.lexists(side) and not os.path.lexists(sidecar_path(dest)):
        os.rename(side, sidecar_path(dest))
    if announce:
        _announce(path, dest)
    return dest


def _announce(path: Path, backup: Path) -> None:
    print(f"exo-codmp: moved the existing {path} aside to {backup}", file=sys.stderr)


def _unbackup(backup: Path, path: Path) -> None:
    """Undo :func:`_backup` (the new output could not be put in place)."""
    os.rename(backup, path)
    side = sidecar_path(backup)
    if os.path.lexists(side) and not os.path.lexists(sidecar_path(path)):
        os.rename(side, sidecar_path(path))


def _rmdir_quiet(path: Path) -> None:
    with contextlib.suppress(OSError):
        os.rmdir(path)


def _remove_own_dir(old: Path) -> Path | None:
    """Delete the files ``old``'s manifest lists (and the manifest), then the folders left
    empty. Anything else found there is kept: ``old`` is then moved to a backup."""
    doc = _read_manifest(old / MANIFEST_NAME) or {"files": {}}
    for rel, entry in doc["files"].items():
        p = old / rel
        if isinstance(rel, str) and ".." not in Path(rel).parts and _matches(p, entry):
            os.unlink(p)
    with contextlib.suppress(FileNotFoundError):
        os.unlink(old / MANIFEST_NAME)
    for top, _dirs, _files in sorted(os.walk(old), key=lambda w: -len(w[0])):
        _rmdir_quiet(Path(top))
    if os.path.lexists(old):
        return _backup(old)
    return None


def _remove_own_file(path: Path) -> None:
    os.unlink(path)
    with contextlib.suppress(FileNotFoundError):
        os.unlink(sidecar_path(path))


# -------------------------------------------------------------------------------- writing
def _manifest_doc(command: str, files: dict[str, dict[str, Any]]) -> dict[str, Any]:
    from exo_codmp import __version__

    return {"format": MANIFEST_FORMAT, "version": MANIFEST_VERSION, "command": command,
            "exo_codmp_version": __version__,
            "written_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "files": files}


def _list_files(root: Path) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for top, _dirs, fnames in os.walk(root):
        for f in sorted(fnames):
            p = Path(top) / f
            rel = Path(os.path.relpath(p, root)).as_posix()
            if rel == MANIFEST_NAME or p.is_symlink():
                continue
            out[rel] = {"size": p.stat().st_size, "sha256": file_sha256(p)}
    return dict(sorted(out.items()))


def _write_fsync(path: Path, data: bytes) -> None:
    with open(path, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())


def _is_write_error(err: BaseException, dest: Path) -> bool:
    """Whether ``err`` (raised while an output was being written) is about writing it: a
    nested writer's error, a full or read-only file system, or a file beside ``dest``.
    Anything else (a bus's socket error during a logged run...) passes through unchanged."""
    if isinstance(err, (OutputPathError, OutputWriteError)):
        return True
    if not isinstance(err, OSError) or isinstance(err, ExoCodmpError):
        return False
    if err.errno in (errno.ENOSPC, errno.EDQUOT, errno.EROFS):
        return True
    name = err.filename
    parent = str(dest.absolute().parent)
    return isinstance(name, str) and os.path.abspath(name).startswith(parent)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _make_parent(dest: Path) -> list[Path]:
    """Create ``dest``'s missing parent folders; return them (outermost first)."""
    missing: list[Path] = []
    p = dest.absolute().parent
    while not os.path.lexists(p):
        missing.append(p)
        p = p.parent
    missing.reverse()
    try:
        for m in missing:
            os.mkdir(m)
    except OSError:
        _remove_made(missing)
        raise
    return missing


def _remove_made(made: list[Path]) -> None:
    for m in reversed(made):
        _rmdir_quiet(m)


@contextlib.contextmanager
def output_dir(
    out: str | os.PathLike[str] | OutputClaim, *, command: str = "exo_codmp",
    inputs: Iterable[str | os.PathLike[str]] = (),
) -> Iterator[Path]:
    """Build the output folder of a claim beside it and swap it in if the block succeeds.

    Yields the temporary folder to write into. On success the manifest is written, the
    claim re-checked, and the folder swapped in: an earlier output of the same command has
    its listed files removed, anything else (only when forced) is moved to a backup. On
    any exception nothing new remains and the destination is as it was; an ``OSError`` is
    raised again as :class:`OutputPathError` or :class:`OutputWriteError` (one line).
    A plain path is claimed with ``command`` (never forced).
    """
    claim = as_claim(out, command=command, inputs=inputs)
    dest = claim.path
    made: list[Path] = []
    try:
        made = _make_parent(dest)
        tmp = Path(_mkdtemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent))
        os.chmod(tmp, 0o777 & ~_umask())  # as mkdir would make it (mkdtemp: 0700)
    except OSError as err:
        _remove_made(made)
        raise _os_error(err, dest) from err
    try:
        yield tmp
        files = _list_files(tmp)
        _write_fsync(tmp / MANIFEST_NAME, (json.dumps(
            _manifest_doc(claim.command, files), indent=1) + "\n").encode())
        now = claim.recheck()
        _swap_in(tmp, dest, now)
    except BaseException as err:
        shutil.rmtree(tmp, ignore_errors=True)
        _remove_made(made)
        if _is_write_error(err, dest):
            raise _os_error(err, dest) from err
        raise


def write_manifest(claim: OutputClaim) -> Path:
    """Write the manifest of a folder written in place (after :meth:`OutputClaim.make_room`,
    e.g. a recording streamed as it goes), listing every file now in it; returns its path.
    Until it is written the folder is nobody's output: a rerun refuses it (a crashed
    recording is kept)."""
    folder = claim.path
    try:
        doc = _manifest_doc(claim.command, _list_files(folder))
        fd, name = _mkstemp(prefix=f".{MANIFEST_NAME}.", suffix=".tmp", dir=folder)
        os.close(fd)
        try:
            os.chmod(name, 0o666 & ~_umask())
            _write_fsync(Path(name), (json.dumps(doc, indent=1) + "\n").encode())
            os.replace(name, folder / MANIFEST_NAME)
        except BaseException:
            _unlink_quiet(Path(name))
            raise
    except OSError as err:
        raise _os_error(err, folder) from err
    return folder / MANIFEST_NAME


def _swap_in(tmp: Path, dest: Path, now: OutputClaim) -> None:
    """Put ``tmp`` at ``dest`` given what is there now (``now.state``)."""
    if now.state == "foreign":
        backup = _backup(dest, announce=False)
        try:
            os.rename(tmp, dest)
        except BaseException:
            _unbackup(backup, dest)
            raise
        _announce(dest, backup)
        return
    if now.state in ("absent", "empty"):
        os.replace(tmp, dest)  # onto nothing, or onto an empty folder
        return
    # our own earlier output: move it aside, swap, then remove its listed files
    old = Path(_mkdtemp(prefix=f".{dest.name}.", suffix=".old", dir=dest.parent))
    os.rmdir(old)
    os.rename(dest, old)
    try:
        os.rename(tmp, dest)
    except BaseException:
        os.rename(old, dest)
        raise
    kept = _remove_own_dir(old)
    if kept is not None:  # pragma: no cover - a file appeared between the check and the swap
        os.rename(kept, backup_path(dest))


@contextlib.contextmanager
def output_file(
    out: str | os.PathLike[str] | OutputClaim, *, command: str = "exo_codmp",
    inputs: Iterable[str | os.PathLike[str]] = (),
) -> Iterator[Path]:
    """Yield a temporary file name beside a single-file output (same suffix, so loggers
    that pick their format from it still do); on success swap it in with its sidecar
    manifest, exactly as :func:`output_dir` does for folders."""
    claim = out if isinstance(out, OutputClaim) else claim_output(
        out, command=command, kind="file", inputs=inputs)
    dest = claim.path
    made: list[Path] = []
    try:
        made = _make_parent(dest)
        # ".x_asc_XXXX_tmp.asc": the name's own dots hidden, so python-can's logger sees
        # exactly the suffixes it picks the format from (two for a ".asc.gz")
        fd, name = _mkstemp(prefix=f".{dest.name.replace('.', '_')}_",
                            suffix=f"_tmp{_format_suffix(dest)}", dir=dest.parent)
        os.close(fd)
        os.chmod(name, 0o666 & ~_umask())  # as open() would make it (mkstemp: 0600)
    except OSError as err:
        _remove_made(made)
        raise _os_error(err, dest) from err
    tmp = Path(name)
    side_tmp: Path | None = None
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        doc = _manifest_doc(claim.command, {dest.name: {"size": tmp.stat().st_size,
                                                        "sha256": file_sha256(tmp)}})
        fd, sname = _mkstemp(prefix=f".{dest.name}.", suffix=".tmp",
                                     dir=dest.parent)
        os.close(fd)
        side_tmp = Path(sname)
        os.chmod(side_tmp, 0o666 & ~_umask())
        _write_fsync(side_tmp, (json.dumps(doc, indent=1) + "\n").encode())
        now = claim.recheck()
        backup = _backup(dest, announce=False) if now.state == "foreign" else None
        try:
            # the sidecar first: if the file's rename then failed, the old file would not
            # match it and so would be refused, never taken for ours
            os.replace(side_tmp, sidecar_path(dest))
            os.replace(tmp, dest)
        except BaseException:
            if backup is not None:
                _unbackup(backup, dest)
            raise
        if backup is not None:
            _announce(dest, backup)
    except BaseException as err:
        _unlink_quiet(tmp, side_tmp)
        _remove_made(made)
        if _is_write_error(err, dest):
            raise _os_error(err, dest) from err
        raise


def _format_suffix(path: Path) -> str:
    """The suffix a logger reads the format from: ``.asc``, or ``.asc.gz`` for a compressed
    one (python-can looks at the suffix before ``.gz``)."""
    if path.suffix.lower() == ".gz" and len(path.suffixes) >= 2:
        return "".join(path.suffixes[-2:])
    return path.suffix


def _unlink_quiet(*paths: Path | None) -> None:
    for p in paths:
        if p is not None:
            with contextlib.suppress(OSError):
                os.unlink(p)


def write_output_bytes(
    out: str | os.PathLike[str] | OutputClaim, data: bytes, *, command: str = "exo_codmp",
    inputs: Iterable[str | os.PathLike[str]] = (),
) -> Path:
    """Write one file under the contract (:func:`output_file`); returns its path."""
    with output_file(out, command=command, inputs=inputs) as tmp:
        _write_fsync(tmp, data)
    return out.path if isinstance(out, OutputClaim) else Path(out)
