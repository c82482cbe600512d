"""A small process pool for campaign runs that survives a dying or hanging run.

``concurrent.futures`` marks every pending task broken when one worker process dies (a simulator
segfault), so a campaign would lose all of them. Here each worker process takes one task at a time
over its own pipe; a worker that dies, or overruns its task's wall-time limit, is replaced and only
its task is reported as failed. Results come back in completion order; the caller sorts them.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any

__all__ = ["PoolTask", "ProgressBar", "run_pool"]


@dataclass(frozen=True)
class PoolTask:
    """One unit of work.

    Attributes:
        key: Identifies the task in the results.
        payload: The argument of the worker function (picklable).
        timeout_s: Wall-time limit [s]; the worker is killed past it.
    """

    key: Any
    payload: Any
    timeout_s: float


def _worker(conn: Connection, function: Callable[[Any], Any], env: dict[str, str]) -> None:
    os.environ.update(env)
    while True:
        try:
            payload = conn.recv()
        except EOFError:
            return
        if payload is None:
            return
        try:
            conn.send(("ok", function(payload)))
        except Exception as error:  # noqa: BLE001 - any failure of one run is that run's result
            conn.send(("error", f"{type(error).__name__}: {error}\n{traceback.format_exc(limit=6)}"))


class _Slot:
    """One worker process and the task it holds."""

    def __init__(self, ctx: Any, function: Callable[[Any], Any], env: dict[str, str]) -> None:
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_worker, args=(child, function, env), daemon=True)
        self.process.start()
        child.close()
        self.task: PoolTask | None = None
        self.deadline = math.inf

    def give(self, task: PoolTask) -> None:
        self.task = task
        self.deadline = time.monotonic() + task.timeout_s
        self.conn.send(task.payload)

    def stop(self, kill: bool = False) -> None:
        if kill:
            self.process.kill()
        else:
            try:
                self.conn.send(None)
            except (BrokenPipeError, OSError):
                pass
        self.process.join(timeout=5.0)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(timeout=5.0)
        self.conn.close()


def run_pool(function: Callable[[Any], Any], tasks: Sequence[PoolTask], jobs: int,
             envs: Sequence[dict[str, str]] | None = None) -> Iterator[tuple[Any, str, Any]]:
    """Run ``function(task.payload)`` for every task in ``jobs`` worker processes.

    Args:
        function: A module-level function (it is pickled by reference).
        tasks: The work.
        jobs: Number of worker processes (>= 1).
        envs: Environment additions per worker slot (e.g. its ROS_DOMAIN_ID); a replacement worker
            gets the same as the one it replaces.

    Yields:
        ``(key, status, value)`` in completion order: status ``ok`` (value = the result),
        ``error`` (value = the exception text), ``crashed`` (the worker process died) or
        ``timeout`` (it overran ``timeout_s`` and was killed).
    """
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    ctx = multiprocessing.get_context("spawn")  # a fresh interpreter: no simulator state inherited
    envs = list(envs or [{} for _ in range(jobs)])
    pending = list(tasks)[::-1]
    slots = [_Slot(ctx, function, envs[i]) for i in range(min(jobs, len(pending)))]
    try:
        for slot in slots:
            if pending:
                slot.give(pending.pop())
        while any(slot.task is not None for slot in slots):
            busy = [s for s in slots if s.task is not None]
            timeout = max(0.0, min(s.deadline for s in busy) - time.monotonic())
            ready = wait([s.conn for s in busy] + [s.process.sentinel for s in busy], timeout=min(timeout, 1.0))
            for index, slot in enumerate(slots):
                task = slot.task
                if task is None:
                    continue
                result: tuple[str, Any] | None = None
                if slot.conn in ready:
                    try:
                        result = slot.conn.recv()
                    except (EOFError, OSError):  # the pipe closes before the exit code is known
                        slot.process.join(timeout=1.0)
                        result = ("crashed", f"worker process died (exit code {slot.process.exitcode})")
                elif slot.process.sentinel in ready or not slot.process.is_alive():
                    slot.process.join(timeout=1.0)
                    result = ("crashed", f"worker process died (exit code {slot.process.exitcode})")
                elif time.monotonic() > slot.deadline:
                    result = ("timeout", f"run exceeded its wall-time limit of {task.timeout_s:.0f} s")
                if result is None:
                    continue
                yield task.key, result[0], result[1]
                slot.task = None
                if result[0] in ("crashed", "timeout"):
                    slot.stop(kill=True)
                    slots[index] = slot = _Slot(ctx, function, envs[index])
                if pending:
                    slot.give(pending.pop())
    finally:
        for slot in slots:
            slot.stop(kill=slot.task is not None)


class ProgressBar:
    """A one-line text progress bar on stderr (a line per tenth when stderr is not a terminal)."""

    def __init__(self, total: int, label: str = "", stream: Any = None, width: int = 30) -> None:
        self.total = max(int(total), 0)
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self.done = 0
        self.failed = 0
        self.started = time.monotonic()
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last_tenth = -1

    def update(self, failed: bool = False) -> None:
        """One more task finished (``failed``: it crashed or errored)."""
        self.done += 1
        self.failed += int(failed)
        fraction = self.done / self.total if self.total else 1.0
        elapsed = time.monotonic() - self.started
        eta = elapsed / fraction - elapsed if fraction > 0 else math.nan
        filled = int(round(self.width * fraction))
        text = (f"{self.label}[{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.total} runs"
                f"{f', {self.failed} failed to run' if self.failed else ''}, {elapsed:.0f} s, eta {eta:.0f} s")
        if self._tty:
            self.stream.write("\r" + text + ("\n" if self.done >= self.total else ""))
            self.stream.flush()
        else:
            tenth = int(10 * fraction)
            if tenth != self._last_tenth or self.done >= self.total:
                self._last_tenth = tenth
                self.stream.write(text + "\n")
                self.stream.flush()
