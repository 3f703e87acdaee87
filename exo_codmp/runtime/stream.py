"""Stream a recording to disk as it goes, so that a crash loses at most the last second.

A :class:`~exo_codmp.runtime.recorder.SessionRecorder` keeps every row in memory (the tick
appends one row, nothing more). A :class:`TrialStream` turns the rows appended since its last
call into CSV lines and appends them to a trial file that
:func:`exo_codmp.dataset.begin_trial` created (header only, entry ``status = "recording"``):

- :meth:`TrialStream.pump` formats at most ``rows_per_call`` rows (about 17 µs per row of 18
  columns on the development machine). It is meant to be the loop's ``idle`` function
  (:class:`~exo_codmp.runtime.loop.FixedRateLoop`): it runs while the loop waits for the next
  release, never inside the tick. Every ``handoff_s`` of loop time it hands the lines
  formatted so far to a writer thread.
- The writer thread (:class:`_SyncWriter`) appends each chunk with ``os.write`` and then
  ``os.fsync`` (both release the GIL), so the loop never waits for the disk. Its queue is
  bounded (``queue_chunks``): when the disk falls behind, the lines stay in the stream's
  buffer and go with the next hand-off instead of blocking the loop.
- :meth:`TrialStream.close` formats what is left (after the loop and its stop sequence),
  writes it, fsyncs and reports the number of rows on disk.

The file only ever grows by whole lines, and only rows the caller declared ``ready`` are
written (the rig recorder holds back the rows after the rig's last frame), so a reader that
keeps the text up to the last newline (``exo_codmp.dataset.csvio.complete_rows``) reads
exactly the rows finished before a SIGKILL: at most ``handoff_s`` plus the formatting lag
are lost (measured in ``tests/runtime/test_runtime_stream_kill.py``).

:func:`begin_session` / :class:`SessionStream` do the same for a controller session
(``exo-codmp run --record``, ``exo-codmp bench --record``): a one-trial dataset folder in
format 1.1 whose ``session.json`` is written at the clean stop.
"""

from __future__ import annotations

import math
import os
import queue
import threading
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from exo_codmp._atomic import atomic_write_text
from exo_codmp.dataset.csvio import csv_row_format
from exo_codmp.errors import ExoCodmpError
from exo_codmp.runtime.recorder import SessionRecorder, session_json_text

__all__ = ["SessionStream", "StreamWriteError", "TrialStream", "begin_session"]


class StreamWriteError(ExoCodmpError):
    """The disk refused the recording (full, read-only, removed...): ``str`` is one line."""


class _SyncWriter(threading.Thread):
    """Append byte chunks to a file descriptor and fsync after each, off the loop's thread."""

    def __init__(self, fd: int, source: str, queue_chunks: int) -> None:
        super().__init__(name=f"exo-codmp stream {source}", daemon=True)
        self.fd = fd
        self.source = source
        self.queue: queue.Queue[bytes | None] = queue.Queue(maxsize=queue_chunks)
        self.error: OSError | None = None
        self.bytes_written = 0

    def offer(self, data: bytes) -> bool:
        """Queue ``data`` without waiting; False if the queue is full (try again later)."""
        try:
            self.queue.put_nowait(data)
        except queue.Full:
            return False
        return True

    def run(self) -> None:
        while True:
            data = self.queue.get()
            try:
                if data is None:
                    return
                if self.error is None:  # after an error: drain, so the loop never blocks
                    self._write(data)
            finally:
                self.queue.task_done()

    def _write(self, data: bytes) -> None:
        try:
            view = memoryview(data)
            while view:
                n = os.write(self.fd, view)
                view = view[n:]
            os.fsync(self.fd)
            self.bytes_written += len(data)
        except OSError as err:
            self.error = err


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
    handoff_s:
        Loop time between hand-offs to the writer thread (default 0.25 s: with its fsync, a
        SIGKILL loses at most about this much plus the formatting lag).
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
        handoff_s: float = 0.25,
        rows_per_call: int = 2,
        float_format: str = "%.10g",
        queue_chunks: int = 8,
    ) -> None:
        if not (math.isfinite(handoff_s) and 0.0 <= handoff_s <= 1.0):
            raise ValueError(f"handoff_s must be in [0, 1] (a crash may lose it), got "
                             f"{handoff_s!r}")
        if rows_per_call < 1:
            raise ValueError(f"rows_per_call must be >= 1, got {rows_per_call!r}")
        self.recorder = recorder
        self.path = Path(path)
        self.columns = tuple(columns)
        self._idx = [recorder.index[c] for c in self.columns]
        self._all_columns = self._idx == list(range(len(recorder.columns)))
        self._fmt = csv_row_format(self.columns, float_format) + "\n"
        self._ready = ready
        self.handoff_s = float(handoff_s)
        self.rows_per_call = int(rows_per_call)
        self._pending: list[str] = []
        self._formatted = 0
        self._handed = 0
        self._pending_rows = 0
        self._last_handoff = -math.inf
        self._closed = False
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        self._writer = _SyncWriter(self._fd, str(self.path), queue_chunks)
        self._writer.start()

    @property
    def rows_formatted(self) -> int:
        return self._formatted

    @property
    def rows_written(self) -> int:
        """Rows handed to the writer (after :meth:`close`: the data rows in the file)."""
        return self._handed

    def wait_written(self) -> None:
        """Block until every chunk handed over so far is written and fsync'd (for tests and
        tools; the loop never calls it)."""
        self._writer.queue.join()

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

    def _handoff(self) -> bool:
        if self._writer.offer("".join(self._pending).encode("utf-8")):
            self._pending.clear()
            self._handed += self._pending_rows
            self._pending_rows = 0
            return True
        return False

    def pump(self, now_s: float) -> bool:
        """Format up to ``rows_per_call`` ready rows; hand the lines over every
        ``handoff_s``. Returns whether there was a row to format (the loop's idle protocol:
        falsy = nothing left to do)."""
        n = min(self._limit() - self._formatted, self.rows_per_call)
        if n > 0:
            self._format(n)
        if self._pending and now_s - self._last_handoff >= self.handoff_s and self._handoff():
            self._last_handoff = now_s
        return n > 0

    def close(self) -> int:
        """Write every ready row, fsync, close the file; return the data rows written.

        Raises :class:`StreamWriteError` (one line naming the file) if the disk refused.
        """
        if self._closed:
            return self._handed
        self._closed = True
        try:
            left = self._limit() - self._formatted
            if left > 0:
                self._format(left)
            if self._pending:
                data = "".join(self._pending).encode("utf-8")
                self._writer.queue.put(data)  # may wait: the loop is over
                self._pending.clear()
                self._handed += self._pending_rows
                self._pending_rows = 0
            self._writer.queue.put(None)
            self._writer.join()
        finally:
            os.close(self._fd)
        if self._writer.error is not None:
            err = self._writer.error
            raise StreamWriteError(f"{self.path}: recording could not be written: "
                                   f"{err.strerror or err}")
        return self._handed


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
    handoff_s: float = 0.25,
) -> SessionStream:
    """Prepare the session's output folder and start streaming ``recorder`` into it.

    This is where ``run --record`` and ``bench --record`` prepare their output folder
    (``out_dir`` is created if missing; the output contract's check on it runs before): it
    writes ``dataset.toml`` (never over an existing one; participants P1 "wearer" and P2
    "controller", both tied leg "R", by default), creates the trial's CSV with its header
    and the ``[[trials]]`` entry ``status = "recording"`` (format 1.1), and returns the
    stream. Every recorder column is written.
    """
    from exo_codmp.dataset import begin_dataset, begin_trial

    out = Path(out_dir)
    parts = list(participants) if participants is not None else [
        {"id": "wearer", "pair": pair, "role": "P1", "tied_leg": "R"},
        {"id": "controller", "pair": pair, "role": "P2", "tied_leg": "R"},
    ]
    begin_dataset(out, name=name, participants=parts)
    _, path = begin_trial(out, pair=pair, trial=trial, columns=recorder.columns,
                          comments=comments)
    stream = TrialStream(recorder, path, recorder.columns, handoff_s=handoff_s)
    return SessionStream(out, stream, pair, trial)
