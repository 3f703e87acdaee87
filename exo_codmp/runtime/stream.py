"""Stream a recording to disk as it goes, so that a crash loses at most the last second.

A :class:`~exo_codmp.runtime.recorder.SessionRecorder` keeps every row in memory (the tick
appends one row, nothing more). A :class:`TrialStream` turns the rows appended since its last
call into CSV lines and appends them to a trial file that
:func:`exo_codmp.dataset.begin_trial` created (header only, entry ``status = "recording"``):

- :meth:`TrialStream.pump` formats at most ``rows_per_call`` rows (about 17 µs per row of 18
  columns on the development machine). It is meant to be the loop's ``idle`` function
  (:class:`~exo_codmp.runtime.loop.FixedRateLoop`): it runs while the loop waits for the next
  release, never inside the tick. Every ``write_s`` of loop time it appends the lines
  formatted so far with one ``os.write`` (into the page cache: from then on a SIGKILL of the
  process loses none of them; about 10-30 µs for a quarter second of rows).
- Every ``fsync_s`` it asks a helper thread (:class:`_Syncer`) to ``fsync`` the file (the
  disk may take milliseconds: never on the loop's thread), so a power cut loses at most
  about ``fsync_s`` + ``write_s``. The thread is woken rarely on purpose: it is not
  real-time, and each time it takes the GIL the loop's thread may have to wait for it
  (measured in ``benchmarks/record_stream.py``).
- A loop so late that it has no idle time left calls :meth:`TrialStream.catch_up` from its
  tick every few dozen ticks (after the control work): it does nothing unless the rows not
  yet written span more than 0.5 s, and then writes them all. On time it never works.
- :meth:`TrialStream.close` formats what is left (after the loop and its stop sequence),
  writes it, fsyncs and reports the number of rows on disk.

A write error (a full disk, a removed USB stick) stops the writing, never the loop: rows
keep being recorded in memory and :meth:`TrialStream.close` raises
:class:`StreamWriteError` naming the file (the trial stays ``"recording"``, its rows so far
readable).

The file only ever grows by whole lines, and only rows the caller declared ``ready`` are
written (the rig recorder holds back the rows after the rig's last frame), so a reader that
keeps the text up to the last newline (``exo_codmp.dataset.csvio.complete_rows``) reads
exactly the rows finished before a SIGKILL: at most ``write_s`` plus the formatting lag
are lost (measured in ``tests/runtime/test_runtime_stream_kill.py``).

:func:`begin_session` / :class:`SessionStream` do the same for a controller session
(``exo-codmp run --record``, ``exo-codmp bench --record``): a one-trial dataset folder in
format 1.1 whose ``session.json`` is written at the clean stop.
"""

from __future__ import annotations

import errno
import math
import os
import shutil
import threading
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from exo_codmp._atomic import atomic_write_text
from exo_codmp.dataset.csvio import csv_row_format
from exo_codmp.errors import ExoCodmpError
from exo_codmp.runtime.recorder import SessionRecorder, session_json_text

__all__ = ["CATCH_UP_EVERY", "SessionStream", "StreamWriteError", "TrialStream",
           "begin_session", "finish_claimed_session"]

#: Ticks between a loop's calls of :meth:`TrialStream.catch_up` (``record``, ``run``).
CATCH_UP_EVERY = 50


class StreamWriteError(ExoCodmpError):
    """The disk refused the recording (full, read-only, removed...): ``str`` is one line."""


class _Syncer(threading.Thread):
    """fsync a file descriptor when asked (at most once per request), off the loop's thread.

    The loop's thread only sets an event; this thread needs the GIL twice per fsync, so it
    is asked rarely (every ``fsync_s``): each time it takes the GIL while the loop's thread
    waits for it, that is a chance for the loop to be held up (the thread is not real-time).
    """

    def __init__(self, fd: int, source: str) -> None:
        super().__init__(name=f"exo-codmp fsync {source}", daemon=True)
        self.fd = fd
        self.wanted = threading.Event()
        self.stopping = False
        self.error: OSError | None = None
        self.syncs = 0

    def run(self) -> None:
        while True:
            self.wanted.wait()
            self.wanted.clear()
            if self.error is None:
                try:
                    os.fsync(self.fd)
                    self.syncs += 1
                except OSError as err:
                    self.error = err
            if self.stopping:
                return

    def stop(self) -> None:
        """End the thread (waits for an fsync in progress)."""
        self.stopping = True
        self.wanted.set()
        self.join()


class TrialStream:
    """Append the rows of ``recorder`` to the CSV at ``path`` from the loop's idle time.

    Parameters
    ----------
    recorder:
        The session's recorder (rows appended by the tick).
    path:
        The trial CSV, created by :func:`exo_codmp.dataset.begin_trial` (header written).
    columns:
        The recorder columns to write, in the file's order (the header's).
    ready:
        Number of recorder rows that may be written so far (default: all appended rows).
    write_s:
        Loop time between writes (default 0.25 s: what a SIGKILL may lose, plus the
        formatting lag).
    fsync_s:
        Loop time between fsyncs (default 1 s; what a power cut may lose on top).
    rows_per_call:
        Rows formatted per :meth:`pump` call (default 2: about 35 µs with 18 columns, inside
        the loop's default 50 µs idle guard).
    """

    def __init__(
        self,
        recorder: SessionRecorder,
        path: str | Path,
        columns: Sequence[str],
        *,
        ready: Callable[[], int] | None = None,
        write_s: float = 0.25,
        fsync_s: float = 1.0,
        rows_per_call: int = 2,
        float_format: str = "%.10g",
    ) -> None:
        for name, v in (("write_s", write_s), ("fsync_s", fsync_s)):
            if not (math.isfinite(v) and 0.0 <= v <= 1.0):
                raise ValueError(f"{name} must be in [0, 1] s (a crash may lose it), got {v!r}")
        if rows_per_call < 1:
            raise ValueError(f"rows_per_call must be >= 1, got {rows_per_call!r}")
        self.recorder = recorder
        self.path = Path(path)
        self.columns = tuple(columns)
        self._idx = [recorder.index[c] for c in self.columns]
        self._time_col = recorder.index.get("time_s")
        self._all_columns = self._idx == list(range(len(recorder.columns)))
        self._fmt = csv_row_format(self.columns, float_format) + "\n"
        self._ready = ready
        self.write_s = float(write_s)
        self.fsync_s = float(fsync_s)
        self.rows_per_call = int(rows_per_call)
        self._pending: list[str] = []
        self._formatted = 0
        self._written = 0
        self._pending_rows = 0
        self._last_write = -math.inf
        self._last_fsync = -math.inf
        self._error: OSError | None = None
        self._closed = False
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        self._syncer = _Syncer(self._fd, str(self.path))
        self._syncer.start()

    @property
    def rows_formatted(self) -> int:
        return self._formatted

    @property
    def rows_written(self) -> int:
        """Rows appended to the file so far (after :meth:`close`: its data rows)."""
        return self._written

    @property
    def error(self) -> OSError | None:
        """The write or fsync error that stopped the writing, if any."""
        return self._error or self._syncer.error

    def _limit(self) -> int:
        return self.recorder.rows if self._ready is None else min(self._ready(),
                                                                   self.recorder.rows)

    def _format(self, n: int) -> None:
        start = self._formatted
        block = self.recorder.rows_between(start, start + n)
        if not self._all_columns:
            block = block[:, self._idx]
        fmt = self._fmt
        self._pending.extend(fmt % tuple(r) for r in block.tolist())
        self._formatted = start + n
        self._pending_rows += n

    def _write(self) -> None:
        if self._error is not None:
            return
        view = memoryview("".join(self._pending).encode("utf-8"))
        try:
            while view:
                view = view[os.write(self._fd, view):]
        except OSError as err:
            self._error = err
            return
        self._pending.clear()
        self._written += self._pending_rows
        self._pending_rows = 0

    def pump(self, now_s: float) -> bool:
        """Format up to ``rows_per_call`` ready rows; write every ``write_s``, ask for an
        fsync every ``fsync_s``. Returns whether there was a row to format (the loop's idle
        protocol: falsy = nothing left to do)."""
        n = min(self._limit() - self._formatted, self.rows_per_call)
        if n > 0:
            self._format(n)
        if self._pending and now_s - self._last_write >= self.write_s:
            self._last_write = now_s
            self._write()
            if now_s - self._last_fsync >= self.fsync_s:
                self._last_fsync = now_s
                self._syncer.wanted.set()
        return n > 0

    def catch_up(self, now_s: float, max_lag_s: float = 0.5) -> bool:
        """If the ready rows not yet written span more than ``max_lag_s`` of ``time_s``,
        format and write them all now; returns whether it did.

        For a loop so late that it has no idle time left (no :meth:`pump` call for many
        periods): the caller calls this from its tick every few dozen ticks, after the
        control work. On time it costs two array reads; it only works when pumping has
        fallen behind, which keeps what a crash loses under ``max_lag_s + write_s``.
        """
        limit = self._limit()
        if limit <= self._formatted or self._time_col is None:
            return False
        rec = self.recorder
        t_new = float(rec.rows_between(limit - 1, limit)[0, self._time_col])
        t_old = float(rec.rows_between(self._formatted, self._formatted + 1)[0, self._time_col])
        if t_new - t_old < max_lag_s:
            return False
        self._format(limit - self._formatted)
        self._last_write = now_s
        self._write()
        if now_s - self._last_fsync >= self.fsync_s:
            self._last_fsync = now_s
            self._syncer.wanted.set()
        return True

    def close(self) -> int:
        """Write every ready row, fsync, close the file; return the data rows written.

        Raises :class:`StreamWriteError` (one line naming the file) if the disk refused.
        """
        if self._closed:
            return self._written
        self._closed = True
        try:
            left = self._limit() - self._formatted
            if left > 0:
                self._format(left)
            if self._pending:
                self._write()
            self._syncer.stop()
            if self.error is None:
                try:
                    os.fsync(self._fd)  # the last rows
                except OSError as sync_err:
                    self._error = sync_err
        finally:
            os.close(self._fd)
        failed = self.error
        if failed is not None:
            raise StreamWriteError(f"{self.path}: recording could not be written: "
                                   f"{failed.strerror or failed}")
        return self._written


class SessionStream:
    """A controller session streamed into a one-trial dataset folder (:func:`begin_session`).

    ``pump`` is the loop's ``idle`` function (or part of it); :meth:`finish` closes the
    stream, completes the trial entry and writes ``session.json``.
    """

    def __init__(self, out_dir: Path, stream: TrialStream, pair: int, trial: int) -> None:
        self.out_dir = out_dir
        self.stream = stream
        self.pair = pair
        self.trial = trial
        self.pump = stream.pump

    def finish(self, stop_reason: str, session: Mapping[str, Any]) -> int:
        """Write the rest, mark the trial complete, write ``session.json``; return the rows."""
        from exo_codmp.dataset import finish_trial

        rows = self.stream.close()
        rec = self.stream.recorder
        duration = float(rec.rows_between(rows - 1, rows)[0, rec.index["time_s"]]
                         - rec.rows_between(0, 1)[0, rec.index["time_s"]]) if rows else 0.0
        finish_trial(self.out_dir, pair=self.pair, trial=self.trial, samples=rows,
                     duration_s=max(duration, 0.0), stop_reason=stop_reason)
        atomic_write_text(self.out_dir / "session.json",
                          session_json_text({**session, "samples_written": rows}))
        return rows


def begin_session(
    out_dir: str | Path,
    recorder: SessionRecorder,
    *,
    name: str,
    participants: Sequence[Mapping[str, Any]] | None = None,
    pair: int = 1,
    trial: int = 1,
    comments: Sequence[str] = (),
    write_s: float = 0.25,
) -> SessionStream:
    """Prepare the session's output folder and start streaming ``recorder`` into it.

    This is where ``run --record`` and ``bench --record`` prepare their output folder
    (``out_dir`` is created if missing; the output contract's check on it runs before): it
    writes ``dataset.toml`` (never over an existing one; participants P1 "wearer" and P2
    "controller", both tied leg "R", by default), creates the trial's CSV with its header
    and the ``[[trials]]`` entry ``status = "recording"`` (format 1.1), and returns the
    stream. Every recorder column is written.
    """

    out = Path(out_dir)
    existed = os.path.lexists(out)
    try:
        return _begin_session(out, recorder, name=name, participants=participants, pair=pair,
                              trial=trial, comments=comments, write_s=write_s)
    except BaseException as err:
        if not existed:  # the folder is this call's own, just made: leave nothing of it
            shutil.rmtree(out, ignore_errors=True)
        if isinstance(err, OSError) and not isinstance(err, ExoCodmpError):
            raise _write_error(err, out, "cannot start the recording; nothing was "
                               "written") from err
        raise


def _write_error(err: OSError, out: Path, what: str) -> Exception:
    from exo_codmp.output_contract import OutputPathError, OutputWriteError

    why = " ".join(str(err.strerror or err).split())
    failed: OutputPathError | OutputWriteError
    if err.errno in (errno.EROFS, errno.EACCES, errno.EPERM, errno.ENOTDIR, errno.EEXIST,
                     errno.EISDIR, errno.ENAMETOOLONG, errno.ELOOP):
        failed = OutputPathError(f"{what}: {why}; choose a writable path", source=str(out))
    else:
        failed = OutputWriteError(f"{out}: {what}: {why}")
    failed.cause = err
    return failed


def finish_claimed_session(claim: Any) -> None:
    """Write the output manifest of a session folder after its clean stop
    (:func:`exo_codmp.output_contract.write_manifest`). If that fails, the recording stays
    (it is complete and the user's data) and the error says so in one line."""
    from exo_codmp.output_contract import OutputPathError, OutputWriteError, write_manifest

    try:
        write_manifest(claim)
    except (OutputPathError, OutputWriteError) as err:
        raise _write_error(err.cause, claim.path, "the recording is complete and kept, but "
                           "its output manifest could not be written (a rerun onto it is "
                           "refused)") from err


def _begin_session(
    out: Path,
    recorder: SessionRecorder,
    *,
    name: str,
    participants: Sequence[Mapping[str, Any]] | None,
    pair: int,
    trial: int,
    comments: Sequence[str],
    write_s: float,
) -> SessionStream:
    from exo_codmp.dataset import begin_dataset, begin_trial

    parts = list(participants) if participants is not None else [
        {"id": "wearer", "pair": pair, "role": "P1", "tied_leg": "R"},
        {"id": "controller", "pair": pair, "role": "P2", "tied_leg": "R"},
    ]
    begin_dataset(out, name=name, participants=parts)
    _, path = begin_trial(out, pair=pair, trial=trial, columns=recorder.columns,
                          comments=comments)
    stream = TrialStream(recorder, path, recorder.columns, write_s=write_s)
    return SessionStream(out, stream, pair, trial)
