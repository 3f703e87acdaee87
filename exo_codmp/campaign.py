"""Campaigns: many independent tasks, on local processes or on a Dask cluster (docs/campaigns.md).

One execution layer for every command that runs many independent computations (``sweep``, a
cohort ``fit``, the bench's population runs). A *task* is a call ``fn(inputs, settings, seed)``
of a top-level (picklable) function that returns plain data (numbers, strings, lists, dicts;
numpy values are converted); ``inputs`` and ``settings`` are plain JSON-able data. Each task
has a stable *key*: the SHA-256 of the function's qualified name, the settings, the inputs and
the seed (:func:`task_key`), so the same campaign has the same keys on any machine.

:func:`run_campaign` runs the tasks

* on ``jobs`` local processes (the default; ``jobs=1`` runs them in this process), with no
  Dask needed and no Dask imported; or
* on a running Dask scheduler (``scheduler="tcp://host:8786"``; the optional extra
  ``pip install "exo_codmp[cluster]"``).

Every result goes through the same canonical JSON text (:func:`canonical_json`) before the
caller sees it, and results are assembled by key, never by completion order: a campaign gives
bit-identical results locally and on Dask, in any task order, fresh or resumed.

With a :class:`CampaignFolder` the campaign is resumable: each result is written atomically to
``DIR/tasks/KEY.json`` as it arrives, and a rerun over the same folder computes only the
missing tasks (a crash, Ctrl-C or a killed client loses at most the tasks in flight).

Failures: a task that raises is reported with its inputs (:class:`TaskFailure`) and the
campaign goes on; a task whose worker process dies is retried, ``max_attempts`` in all
(locally: every task that was running in the broken pool counts one attempt; on Dask: the
scheduler's own ``distributed.scheduler.allowed-failures``, default 3, then ``KilledWorker``).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import socket
import stat
import sys
import uuid
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Protocol

from exo_codmp._atomic import atomic_write_bytes
from exo_codmp.errors import InputError
from exo_codmp.output_contract import (
    MANIFEST_FORMAT,
    MANIFEST_NAME,
    OutputClaim,
    OutputRefused,
    claim_output,
    file_sha256,
    write_manifest,
)

__all__ = [
    "CAMPAIGN_FILE",
    "CampaignFolder",
    "CampaignResult",
    "CampaignTaskError",
    "Task",
    "TaskFailure",
    "add_campaign_arguments",
    "campaign_exit",
    "canonical_json",
    "check_scheduler",
    "file_sha256",
    "function_name",
    "run_campaign",
    "task_key",
]

#: The campaign's description inside its folder (listed in the folder's manifest).
CAMPAIGN_FILE = "campaign.json"
CAMPAIGN_FORMAT = "exo-codmp/campaign"
RESULT_FORMAT = "exo-codmp/campaign-result"
FORMAT_VERSION = 1
#: Where the task results go inside a campaign folder.
TASKS_DIR = "tasks"
_KEY_RE = re.compile(r"^[0-9a-f]{64}$")
_RECORD_RE = re.compile(r"^([0-9a-f]{64})\.json$")
_PARTIAL_RE = re.compile(r"^\.[0-9a-f]{64}\.json\.[A-Za-z0-9_]+\.tmp$")
_RECORD_MAX_BYTES = 64 * 1024 * 1024
#: Tasks submitted ahead of the results (per local process; at least this many on Dask).
_AHEAD_PER_JOB = 2
_DASK_WINDOW = 1024
_DASK_REFILL = 256
#: Failures named one by one on stderr (the rest are counted).
_SHOWN_FAILURES = 10


class _Clock(Protocol):
    def now(self) -> float: ...


TaskFn = Callable[[Any, Any, int], Any]


# ----------------------------------------------------------------------------- tasks, keys
def canonical_json(obj: Any) -> str:
    """The one JSON text of plain data: sorted keys, no spaces, floats as ``repr`` (exact
    round trip), NaN and infinities as JSON's usual extension. numpy scalars and arrays are
    converted first (:func:`_plain`)."""
    return json.dumps(_plain(obj), sort_keys=True, separators=(",", ":"), allow_nan=True,
                      ensure_ascii=True)


def _plain(obj: Any) -> Any:
    """``obj`` as plain Python data (numpy arrays to lists, numpy scalars to int/float)."""
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    if isinstance(obj, Mapping):
        out: dict[str, Any] = {}
        for k, v in obj.items():
            if not isinstance(k, str):
                raise TypeError(f"campaign data: mapping keys must be strings, got {k!r}")
            out[k] = _plain(v)
        return out
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    tolist = getattr(obj, "tolist", None)  # numpy arrays and scalars
    if callable(tolist):
        return _plain(tolist())
    raise TypeError(f"campaign data must be plain (numbers, strings, lists, dicts), got "
                    f"{type(obj).__name__}")


def function_name(fn: Callable[..., Any]) -> str:
    """``module:qualname`` of a top-level function (what workers import by name)."""
    mod = getattr(fn, "__module__", None)
    qual = getattr(fn, "__qualname__", None)
    if not isinstance(mod, str) or not isinstance(qual, str) or "<" in qual or "." in qual:
        raise TypeError(f"a campaign task must be a top-level function, got {fn!r}")
    return f"{mod}:{qual}"


def task_key(fn_name: str, settings: Any, inputs: Any, seed: int) -> str:
    """The stable key of a task: SHA-256 (hex) of its function, settings, inputs and seed."""
    text = "\n".join((fn_name, canonical_json(settings), canonical_json(inputs), str(int(seed))))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


@dataclass(frozen=True)
class Task:
    """One task: ``fn(inputs, settings, seed)``; ``inputs`` plain JSON-able data."""

    inputs: Any
    seed: int = 0


@dataclass(frozen=True)
class TaskFailure:
    """A task that did not produce a result: its inputs, the error, the attempts made."""

    key: str
    inputs: Any
    seed: int
    error: str
    attempts: int

    def to_json(self) -> dict[str, Any]:
        return {"key": self.key, "inputs": _plain(self.inputs), "seed": self.seed,
                "error": self.error, "attempts": self.attempts}


@dataclass
class CampaignResult:
    """What a campaign produced: results by key (decoded canonical JSON), failures."""

    keys: list[str]                       #: one per task, in the task list's order
    results: dict[str, Any]               #: key -> result, for every task that succeeded
    failures: list[TaskFailure]
    reused: int                           #: results found in the campaign folder
    computed: int                         #: results computed by this run
    elapsed_s: float
    mode: str                             #: "local" or "dask"
    workers: int = 0

    def ordered(self) -> list[Any]:
        """Results in the task list's order (``None`` where a task failed)."""
        return [self.results.get(k) for k in self.keys]

    @property
    def ok(self) -> bool:
        return not self.failures

    def summary_json(self) -> dict[str, Any]:
        return {"tasks": len(self.keys), "reused": self.reused, "computed": self.computed,
                "failed": [f.to_json() for f in self.failures]}


class CampaignTaskError(RuntimeError):
    """A task raised: the one-line text of its exception (picklable whatever it was)."""


def _call(fn: TaskFn, inputs: Any, settings: Any, seed: int) -> str:
    """Worker side: run one task, return its result as canonical JSON text."""
    try:
        return canonical_json(fn(inputs, settings, seed))
    except Exception as err:  # reported with the task's inputs, the campaign goes on
        raise CampaignTaskError(_one_line(f"{type(err).__name__}: {err}")) from None


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


# ----------------------------------------------------------------------------- progress
class Progress:
    """A line-based progress report on a stream (``\\r``-updated on a terminal)."""

    def __init__(self, label: str, total: int, clock: _Clock | None,
                 stream: IO[str] | None, *, reused: int = 0) -> None:
        self.label = label
        self.total = total
        self.done = reused
        self.reused = reused
        self.failed = 0
        self.clock = clock
        self.t0 = clock.now() if clock is not None else 0.0
        self.stream = stream
        self.tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())

    def elapsed(self) -> float:
        return self.clock.now() - self.t0 if self.clock is not None else 0.0

    def step(self, *, failed: bool = False) -> None:
        self.done += 1
        self.failed += int(failed)
        if self.stream is None:
            return
        width = 30
        k = int(width * self.done / max(self.total, 1))
        el = self.elapsed()
        fresh = self.done - self.reused
        eta = el / fresh * (self.total - self.done) if fresh > 0 else 0.0
        extra = f", {self.failed} failed" if self.failed else ""
        line = (f"{self.label} [{'#' * k}{'.' * (width - k)}] {self.done}/{self.total} tasks"
                f"{extra} {el:6.1f} s elapsed, ~{eta:5.1f} s left")
        if self.tty:
            end = "\n" if self.done == self.total else ""
            self.stream.write("\r" + line + end)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


# ----------------------------------------------------------------------------- the folder
def _read_json(path: Path, limit: int = _RECORD_MAX_BYTES) -> Any:
    """A small regular file's JSON, or None (missing, too large, not JSON)."""
    try:
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode) or st.st_size > limit:
            return None
        return json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, ValueError, RecursionError):
        return None


def _write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a hidden temporary beside it (fsync, rename)."""
    atomic_write_bytes(path, data, mode=0o644)


@dataclass
class CampaignFolder:
    """A campaign's output folder, claimed under the output contract (docs/outputs.md).

    Open it with :meth:`open` before any work. The folder is accepted when it is absent,
    empty, an earlier output of ``command`` (complete: every file in its manifest), or an
    *unfinished* campaign of ``command``: its manifest names the command and lists
    ``campaign.json`` (unchanged), and every file it does not list is a result record
    ``tasks/KEY.json`` whose KEY is the key of the record's own inputs under that campaign's
    function and settings (or a temporary of such a record, left by a crash, which is
    removed). Anything else is refused as the contract refuses it (``--force``: moved aside).

    Results of tasks that belong to the new task list are reused; records of other tasks
    (a changed grid, other settings) and the previous run's final outputs are removed (they
    are this command's own). The manifest is rewritten when the campaign starts and when
    it finishes (:meth:`finish`).
    """

    claim: OutputClaim
    removed: int = 0
    _lock_fd: int | None = None

    @property
    def path(self) -> Path:
        return self.claim.path

    @classmethod
    def open(cls, path: str | os.PathLike[str], *, command: str,
             inputs: Iterable[str | os.PathLike[str]] = (),
             force: bool = False) -> CampaignFolder:
        """Claim ``path`` for a campaign of ``command`` (nothing on disk changes yet);
        ``inputs`` are the datasets it reads (never the output, as in the contract)."""
        ins = tuple(Path(p) for p in inputs)
        try:
            claim = claim_output(path, command=command, kind="dir", inputs=ins, force=force)
        except OutputRefused:
            claim_or_none = _unfinished_campaign(Path(path), command, ins, force)
            if claim_or_none is None:
                raise
            claim = claim_or_none
        return cls(claim=claim)

    # -- starting
    def begin(self, fn_name: str, settings: Any, keys: Sequence[str]) -> dict[str, str]:
        """Make the folder ready for the campaign of ``fn_name`` with ``settings`` (plain)
        and ``keys``; return the reusable results (key -> canonical JSON text)."""
        root = self.path
        tdir = root / TASKS_DIR
        reusable: dict[str, str] = {}
        old = _read_json(root / CAMPAIGN_FILE) if self.claim.state == "ours" else None
        if not (isinstance(old, dict) and old.get("format") == CAMPAIGN_FORMAT):
            # absent, empty, foreign (forced) or the command's own output that is not a
            # campaign (a single-dataset fit): the contract makes room, the campaign starts
            self.claim.make_room()
            root.mkdir(parents=True, exist_ok=False)
            self._lock()
            tdir.mkdir()
        else:  # our campaign: complete or unfinished
            self._lock()
            old_fn = old.get("function")
            old_settings = old.get("settings")
            wanted = set(keys)
            tdir.mkdir(exist_ok=True)
            for name in sorted(os.listdir(tdir)):
                p = tdir / name
                m = _RECORD_RE.match(name)
                text = _record_result_text(p, m.group(1), old_fn, old_settings) if m else None
                if m and text is not None and m.group(1) in wanted:
                    reusable[m.group(1)] = text
                    continue
                os.unlink(p)  # ours (checked at the claim): another task's, or a partial write
                self.removed += 1
            for name in os.listdir(root):
                p = root / name
                if name in (TASKS_DIR, MANIFEST_NAME) or not p.is_file():
                    continue
                os.unlink(p)  # the previous run's campaign.json and final outputs (ours)
        doc = {"format": CAMPAIGN_FORMAT, "version": FORMAT_VERSION,
               "command": self.claim.command, "function": fn_name,
               "settings": settings, "tasks": len(keys),
               "tasks_sha256": hashlib.sha256("\n".join(keys).encode()).hexdigest()}
        _write_atomic(root / CAMPAIGN_FILE, (json.dumps(doc, indent=1) + "\n").encode())
        write_manifest(self.claim)
        return reusable

    # -- results
    def save(self, key: str, task: Task, result_text: str) -> None:
        """Write one task's result record atomically (``tasks/KEY.json``)."""
        _write_atomic(self.path / TASKS_DIR / f"{key}.json",
                      _record_bytes(key, task, result_text))

    def write_output(self, name: str, data: bytes) -> Path:
        """Write a final output file (e.g. the assembled table) atomically into the folder."""
        if "/" in name or name in (CAMPAIGN_FILE, MANIFEST_NAME, TASKS_DIR):
            raise ValueError(f"not a campaign output name: {name!r}")
        p = self.path / name
        _write_atomic(p, data)
        return p

    def finish(self) -> None:
        """List every file in the manifest: the folder is a complete output of the command."""
        write_manifest(self.claim)
        self.release()

    def _lock(self) -> None:
        """One campaign at a time in a folder: an advisory lock on the folder itself (released
        when the process ends, however it ends)."""
        import fcntl

        fd = os.open(self.path, os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise InputError("another campaign is running in this folder; wait for it to end "
                             "or give another path", source=str(self.path)) from None
        self._lock_fd = fd

    def release(self) -> None:
        """Release the folder's lock (done by :meth:`finish`)."""
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None


def _record_bytes(key: str, task: Task, result_text: str) -> bytes:
    # the result's canonical text is embedded as is: the bytes depend only on the task
    head = canonical_json({"format": RESULT_FORMAT, "version": FORMAT_VERSION, "key": key,
                           "seed": int(task.seed), "inputs": task.inputs})
    return (head[:-1] + ',"result":' + result_text + "}\n").encode("utf-8")


def _record_result_text(path: Path, key: str, fn_name: Any, settings: Any) -> str | None:
    """The result's canonical text if ``path`` is a valid record of ``key`` under the
    campaign's function and settings, else None."""
    if not isinstance(fn_name, str):
        return None
    doc = _read_json(path)
    if not (isinstance(doc, dict) and doc.get("format") == RESULT_FORMAT
            and doc.get("key") == key and "result" in doc and isinstance(doc.get("seed"), int)):
        return None
    if task_key(fn_name, settings, doc.get("inputs"), doc["seed"]) != key:
        return None
    return canonical_json(doc["result"])


def _unfinished_campaign(path: Path, command: str, inputs: tuple[Path, ...],
                         force: bool) -> OutputClaim | None:
    """The claim of an unfinished campaign of ``command`` at ``path``, or None (not one)."""
    if os.path.islink(path) or not path.is_dir():
        return None
    manifest = _read_json(path / MANIFEST_NAME, 16 * 1024 * 1024)
    if not (isinstance(manifest, dict) and manifest.get("format") == MANIFEST_FORMAT
            and manifest.get("command") == command and isinstance(manifest.get("files"), dict)):
        return None
    listed: dict[str, Any] = manifest["files"]
    entry = listed.get(CAMPAIGN_FILE)
    cpath = path / CAMPAIGN_FILE
    if not (isinstance(entry, dict) and cpath.is_file() and not cpath.is_symlink()
            and cpath.stat().st_size == entry.get("size")
            and file_sha256(cpath) == entry.get("sha256")):
        return None
    camp = _read_json(cpath)
    if not (isinstance(camp, dict) and camp.get("format") == CAMPAIGN_FORMAT):
        return None
    for top, dirs, names in os.walk(path):
        for d in dirs:
            if os.path.islink(os.path.join(top, d)):
                return None
        for name in names:
            p = Path(top) / name
            rel = Path(os.path.relpath(p, path)).as_posix()
            if rel == MANIFEST_NAME:
                continue
            if p.is_symlink():
                return None
            ent = listed.get(rel)
            if isinstance(ent, dict) and p.stat().st_size == ent.get("size") and (
                    file_sha256(p) == ent.get("sha256")):
                continue
            if Path(top) != path / TASKS_DIR:
                return None
            if _PARTIAL_RE.match(name):
                continue  # a record's temporary, left by a crash: removed at the start
            m = _RECORD_RE.match(name)
            if m is None or _record_result_text(p, m.group(1), camp.get("function"),
                                                camp.get("settings")) is None:
                return None
    return OutputClaim(path, command, "dir", force, inputs, "ours")


# ----------------------------------------------------------------------------- running
def run_campaign(
    fn: TaskFn,
    tasks: Sequence[Task],
    settings: Any,
    *,
    jobs: int = 1,
    scheduler: str | None = None,
    folder: CampaignFolder | None = None,
    progress: IO[str] | None = None,
    clock: _Clock | None = None,
    label: str = "campaign",
    max_attempts: int = 3,
    connect_timeout_s: float = 10.0,
) -> CampaignResult:
    """Run ``fn(task.inputs, settings, task.seed)`` for every task; results by key.

    Parameters
    ----------
    fn:
        A top-level function (workers import it by name) returning plain data.
    tasks:
        The task list (duplicates, i.e. equal keys, are computed once).
    jobs:
        Local worker processes (1: in this process). Ignored with ``scheduler``.
    scheduler:
        Address of a running Dask scheduler (``tcp://HOST:PORT``); needs the ``cluster``
        extra. An unreachable address or a missing extra is an :class:`InputError`.
    folder:
        A claimed :class:`CampaignFolder`: finished results are reused from it and each
        new one written to it as it arrives. ``None``: nothing is written.
    progress:
        Stream for the progress lines (``sys.stderr`` in the CLI), ``None`` for silence.
    clock:
        Anything with ``now()`` (elapsed time in the progress and the result).
    max_attempts:
        Attempts of a task whose local worker process died (on Dask the scheduler's
        ``allowed-failures`` applies).
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise InputError(f"jobs must be an integer >= 1, got {jobs!r}", key="--jobs")
    fn_name = function_name(fn)
    plain_settings = _plain(settings)
    keys = [task_key(fn_name, plain_settings, t.inputs, t.seed) for t in tasks]
    by_key: dict[str, Task] = {}
    for k, t in zip(keys, tasks, strict=True):
        by_key.setdefault(k, Task(inputs=_plain(t.inputs), seed=int(t.seed)))
    texts: dict[str, str] = {}
    if folder is not None:
        texts.update(folder.begin(fn_name, plain_settings, list(by_key)))
    reused = len(texts)
    todo = [k for k in by_key if k not in texts]
    bar = Progress(label, len(by_key), clock, progress, reused=reused)
    if progress is not None:
        where = f" in {folder.path}" if folder is not None else ""
        progress.write(f"{label}: {len(by_key)} tasks, {reused} reused{where}, {len(todo)} to "
                       f"compute ({'dask ' + scheduler if scheduler else f'{jobs} local'}"
                       f"{'' if scheduler else ' process' + ('es' if jobs > 1 else '')})\n")
    failures: list[TaskFailure] = []

    def done(key: str, text: str) -> None:
        texts[key] = text
        if folder is not None:
            folder.save(key, by_key[key], text)
        bar.step()

    def failed(key: str, error: str, attempts: int) -> None:
        t = by_key[key]
        failures.append(TaskFailure(key, t.inputs, t.seed, error, attempts))
        bar.step(failed=True)

    if scheduler is not None:
        mode, workers = "dask", _run_dask(fn, todo, by_key, plain_settings, scheduler, done,
                                          failed, connect_timeout_s)
    else:
        mode, workers = "local", jobs
        _run_local(fn, todo, by_key, plain_settings, jobs, done, failed, max_attempts)
    failures.sort(key=lambda f: keys.index(f.key))
    results = {k: json.loads(v) for k, v in texts.items()}
    return CampaignResult(keys=keys, results=results, failures=failures, reused=reused,
                          computed=len(texts) - reused, elapsed_s=bar.elapsed(), mode=mode,
                          workers=workers)


def _run_local(fn: TaskFn, todo: list[str], by_key: Mapping[str, Task], settings: Any,
               jobs: int, done: Callable[[str, str], None],
               failed: Callable[[str, str, int], None], max_attempts: int) -> None:
    if jobs == 1:
        for key in todo:
            t = by_key[key]
            try:
                text = _call(fn, t.inputs, settings, t.seed)
            except CampaignTaskError as err:
                failed(key, str(err), 1)
            else:
                done(key, text)
        return
    from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    # A dead worker process breaks the whole pool and fails every task it held. Only a task
    # that was alone in the pool is known to have died: it counts an attempt. The others
    # become suspects and are rerun one at a time (so the next death is attributed).
    queue = deque(todo)
    suspects: deque[str] = deque()
    attempts: dict[str, int] = {}
    while queue or suspects:
        pool = ProcessPoolExecutor(max_workers=jobs)
        running: dict[Future[str], str] = {}
        broken = False
        try:
            while (queue or suspects or running) and not broken:
                if suspects:
                    if not running:
                        key = suspects.popleft()
                        t = by_key[key]
                        running[pool.submit(_call, fn, t.inputs, settings, t.seed)] = key
                else:
                    while queue and len(running) < _AHEAD_PER_JOB * jobs:
                        key = queue.popleft()
                        t = by_key[key]
                        running[pool.submit(_call, fn, t.inputs, settings, t.seed)] = key
                alone = len(running) == 1
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                if any(isinstance(f.exception(), BrokenProcessPool) for f in finished):
                    broken = True
                    finished, _ = wait(running)  # every future of a broken pool fails
                for fut in finished:
                    key = running.pop(fut)
                    exc = fut.exception()
                    if isinstance(exc, BrokenProcessPool):
                        if not alone:
                            suspects.append(key)
                            continue
                        attempts[key] = attempts.get(key, 0) + 1
                        if attempts[key] >= max_attempts:
                            failed(key, f"worker process died ({attempts[key]} attempts)",
                                   attempts[key])
                        else:
                            suspects.append(key)
                    elif isinstance(exc, CampaignTaskError):
                        failed(key, str(exc), attempts.get(key, 0) + 1)
                    elif exc is not None:
                        failed(key, _one_line(f"{type(exc).__name__}: {exc}"),
                               attempts.get(key, 0) + 1)
                    else:
                        done(key, fut.result())
        finally:
            pool.shutdown(wait=not broken and not running, cancel_futures=True)


def _check_reachable(address: str, timeout_s: float) -> None:
    """One-line InputError unless a TCP connection to the scheduler's address opens."""
    rest = address.split("://", 1)[1] if "://" in address else address
    proto = address.split("://", 1)[0] if "://" in address else "tcp"
    host, sep, port = rest.rpartition(":")
    if proto not in ("tcp", "tls") or not sep or not port.isdigit():
        raise InputError(f"expected a scheduler address tcp://HOST:PORT, got {address!r}",
                         key="--scheduler")
    host = host.strip("[]")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except OSError as err:
        why = _one_line(err.strerror or str(err) or type(err).__name__)
        raise InputError(f"cannot reach the Dask scheduler at {address}: {why}",
                         key="--scheduler") from None


def check_scheduler(address: str, *, timeout_s: float = 10.0) -> None:
    """Fail fast, before any work: an :class:`InputError` (one line, exit 2 at the CLI) when
    the ``cluster`` extra is missing or nothing listens at the scheduler's address."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise InputError("--scheduler needs dask.distributed, which is not installed: "
                         "pip install \"exo_codmp[cluster]\"", key="--scheduler") from None
    _check_reachable(address, timeout_s)


def _run_dask(fn: TaskFn, todo: list[str], by_key: Mapping[str, Task], settings: Any,
              address: str, done: Callable[[str, str], None],
              failed: Callable[[str, str, int], None], timeout_s: float) -> int:
    check_scheduler(address, timeout_s=timeout_s)
    from distributed import Client, as_completed
    from distributed.scheduler import KilledWorker

    try:
        client = Client(address, timeout=f"{math.ceil(timeout_s)}s", set_as_default=False)
    except (OSError, ValueError, TimeoutError) as err:
        raise InputError(f"cannot connect to the Dask scheduler at {address}: "
                         f"{_one_line(str(err))}", key="--scheduler") from None
    nonce = uuid.uuid4().hex[:8]  # a run's own task names on the scheduler
    try:
        workers = len(client.scheduler_info().get("workers", {}))
        queue = deque(todo)
        names: dict[str, str] = {}  # the scheduler's task name -> the campaign's key
        window = max(_DASK_WINDOW, 4 * workers)

        def submit(n: int) -> list[Any]:
            """Submit the next ``n`` tasks in one message (client.map)."""
            ks = [queue.popleft() for _ in range(min(n, len(queue)))]
            if not ks:
                return []
            ts = [by_key[k] for k in ks]
            futs = client.map(_call, [fn] * len(ks), [t.inputs for t in ts],
                              [settings] * len(ks), [t.seed for t in ts],
                              key=[f"exo-codmp-{k[:24]}-{nonce}" for k in ks], pure=False,
                              retries=0)
            for f, k in zip(futs, ks, strict=True):
                names[str(f.key)] = k
            return list(futs)

        ac = as_completed(submit(window), loop=client.loop)
        for batch in ac.batches():
            finished = [f for f in batch if f.status == "finished"]
            values = client.gather(finished) if finished else []  # one round trip
            for fut, value in zip(finished, values, strict=True):
                done(names.pop(str(fut.key)), value)
            for fut in batch:
                if fut.status == "finished":
                    continue
                key = names.pop(str(fut.key))
                exc = fut.exception()
                if isinstance(exc, KilledWorker):
                    failed(key, "worker died while running it (the scheduler's "
                           "allowed-failures exhausted)", 0)
                elif isinstance(exc, CampaignTaskError):
                    failed(key, str(exc), 1)
                else:
                    failed(key, _one_line(f"{type(exc).__name__}: {exc}"), 1)
            del batch, finished, values  # the futures go: the scheduler forgets their results
            room = window - len(names)  # refilled in batches of at least _DASK_REFILL
            if queue and (room >= _DASK_REFILL or len(queue) <= room):
                for f in submit(room):
                    ac.add(f)
    finally:
        client.close()
    return workers


# ----------------------------------------------------------------------------- the CLI side
def add_campaign_arguments(p: Any, *, jobs_default: int = 1) -> None:
    """``--jobs N`` and ``--scheduler ADDRESS`` (mutually exclusive) on a command's parser."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--jobs", type=int, default=jobs_default,
                   help=f"local worker processes (default {jobs_default}; no Dask needed)")
    g.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run the tasks on a running Dask scheduler, e.g. tcp://10.0.0.5:8786 "
                   "(needs the cluster extra; docs/campaigns.md); default: local processes")


def campaign_exit(command: str, result: CampaignResult, *, file: Any = None) -> int:
    """Report a campaign's failures (one line each, on stderr) and return the exit status:
    0 when every task produced a result, 1 (FAILURE) when any task failed."""
    from exo_codmp.cli.exit_codes import ExitCode, finish

    out = sys.stderr if file is None else file
    if not result.failures:
        return int(ExitCode.OK)
    for f in result.failures[:_SHOWN_FAILURES]:
        print(f"exo-codmp {command}: task failed: inputs {canonical_json(f.inputs)[:300]} "
              f"seed {f.seed}: {f.error}", file=out)
    more = len(result.failures) - _SHOWN_FAILURES
    if more > 0:
        print(f"exo-codmp {command}: ... and {more} more failed tasks", file=out)
    return finish(command, ExitCode.FAILURE,
                  f"{len(result.failures)} of {len(result.keys)} tasks failed; a rerun computes "
                  "only what is missing", file=out)

