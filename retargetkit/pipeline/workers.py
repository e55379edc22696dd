"""Worker processes that die with their parent, and a local pool that replaces a worker that dies.

* **Parent death.** :func:`die_with_parent` makes a worker exit when the process that started it
  dies, even by ``kill -9`` (an OOM killer, a pre-empted cluster job): Linux's parent-death signal
  (``prctl(PR_SET_PDEATHSIG, SIGKILL)``, which also stops a worker busy in native code) and, on every
  platform, a watchdog thread that polls the parent every :data:`POLL_S` seconds.
* **Crashes.** :func:`run_pool` runs tasks on spawned worker processes, one task at a time each. A
  worker that dies mid-task (a segfault, the OOM killer) is replaced; its task is retried once, then
  reported through ``on_crash``. The other workers go on with theirs.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os
import signal
import sys
import threading
import time
import traceback
from collections import Counter, deque
from typing import Any, Callable, Iterable, Iterator

from retargetkit.errors import RetargetkitError

log = logging.getLogger("retargetkit.batch")

#: how often the watchdog looks at the parent (seconds)
POLL_S = 0.2
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


class WorkerError(RetargetkitError):
    """A worker could not start or a task raised: the one-line reason, from the worker."""


# -- dying with the parent ------------------------------------------------------------------
def set_parent_death_signal(sig: int = getattr(signal, "SIGKILL", 9)) -> bool:
    """Linux: the kernel sends ``sig`` to this process when its parent dies. False elsewhere."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):  # no libc or no prctl: the watchdog still works
        return False


def process_alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped, counts as dead where /proc tells)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: it exists
        return True
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            return f.read().rsplit(b")", 1)[1].split()[0] != b"Z"
    except (OSError, IndexError):  # no /proc (macOS): os.kill said it exists
        return True


def start_watchdog(pid: int, interval: float = POLL_S) -> threading.Thread:
    """A daemon thread that ends this process (``os._exit``) once ``pid`` is gone.

    When ``pid`` is this process's parent, "gone" is the parent changing (the orphan is adopted by
    init or a subreaper), which no reuse of the pid can fool; otherwise it is :func:`process_alive`."""
    is_parent = os.getppid() == pid

    def alive() -> bool:
        return os.getppid() == pid if is_parent else process_alive(pid)

    def watch() -> None:
        while alive():
            time.sleep(interval)
        os._exit(1)

    if not alive():
        os._exit(1)
    t = threading.Thread(target=watch, name=f"watchdog-{pid}", daemon=True)
    t.start()
    return t


def die_with_parent(parent_pid: int) -> None:
    """Exit when the parent dies: the parent-death signal (Linux) and a watchdog (everywhere), which
    also catches a parent that died before the signal was set."""
    set_parent_death_signal()
    start_watchdog(parent_pid)


# -- a task's reply -------------------------------------------------------------------------
def one_line(e: BaseException) -> str:
    """An exception as one line: the message of a RetargetkitError, else its type, message and file."""
    text = " ".join(str(e).split())
    if isinstance(e, RetargetkitError):
        return text
    tb = traceback.extract_tb(e.__traceback__)
    where = f" ({tb[-1].filename.split('/')[-1]}:{tb[-1].lineno})" if tb else ""
    return f"{type(e).__name__}: {text}{where}"


def reply(fn: Callable[..., Any], *args: Any) -> tuple[str, Any]:
    """``fn(*args)`` as ``("ok", value)``, or ``("error", one line)`` if it raised."""
    try:
        return "ok", fn(*args)
    except Exception as e:
        return "error", one_line(e)


def unwrap(answer: tuple[str, Any]) -> Any:
    """The value of a :func:`reply`; a :class:`WorkerError` for an error."""
    kind, value = answer
    if kind != "ok":
        raise WorkerError(value)
    return value


def death_reason(exitcode: int | None) -> str:
    """How a worker process ended, in words."""
    if exitcode is not None and exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        return f"killed by {name}" + ("; out of memory?" if -exitcode == getattr(signal, "SIGKILL", 9) else "")
    return f"exit status {exitcode}"


# -- the local pool -------------------------------------------------------------------------
def _serve(conn, parent_pid: int, init: Callable[..., None], init_args: tuple, work: Callable[[Any], Any]) -> None:
    """A worker's life: die with the parent, ``init(*init_args)``, then answer tasks until told to stop.
    Ctrl-C is the parent's to handle (it stops the workers)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent_pid)
    started = reply(init, *init_args)
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):  # the parent is gone
            return
        if task is None:
            return
        conn.send(started if started[0] != "ok" else reply(work, task))


class _Worker:
    """One spawned worker process, its end of the pipe and the task it runs (None: idle)."""

    def __init__(self, ctx, init: Callable[..., None], init_args: tuple, work: Callable[[Any], Any]):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_serve, args=(child, os.getpid(), init, init_args, work), daemon=True)
        self.proc.start()
        child.close()
        self.task: Any = None

    def give(self, task: Any) -> None:
        self.task = task
        try:
            self.conn.send(task)
        except (BrokenPipeError, ConnectionResetError, EOFError):  # already dead: seen through its sentinel
            pass

    def stop(self, timeout: float = 5.0) -> None:
        """Ask it to finish, then kill it if it does not; idempotent."""
        if self.proc.is_alive():
            try:
                self.conn.send(None)
            except OSError:
                pass
            self.proc.join(timeout)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self.conn.close()


def run_pool(tasks: Iterable[Any], workers: int, init: Callable[..., None], init_args: tuple,
             work: Callable[[Any], Any], on_crash: Callable[[Any, str], Any], retries: int = 1) -> Iterator[Any]:
    """``work(task)`` for each task on ``workers`` spawned processes (``init(*init_args)`` once in each),
    yielded as they finish. A task whose worker dies is retried ``retries`` times on a fresh worker,
    then ``on_crash(task, reason)`` is yielded for it. A raised error stops the pool: :class:`WorkerError`."""
    import multiprocessing as mp
    from multiprocessing.connection import wait

    ctx = mp.get_context("spawn")
    queue = deque(tasks)
    deaths: Counter = Counter()
    pool = [_Worker(ctx, init, init_args, work) for _ in range(min(workers, len(queue)))]
    try:
        for w in pool:
            w.give(queue.popleft())
        while any(w.task is not None for w in pool):
            busy = [w for w in pool if w.task is not None]
            ready = set(wait([w.conn for w in busy] + [w.proc.sentinel for w in busy]))
            for i, w in enumerate(pool):
                if w.task is None or not (w.conn in ready or w.proc.sentinel in ready):
                    continue
                task, answer, w.task = w.task, _answer(w), None
                if answer is None:  # it died mid-task
                    w.stop()
                    deaths[task] += 1
                    reason = death_reason(w.proc.exitcode)
                    if deaths[task] <= retries:
                        log.warning("the worker running %s died (%s); retrying it", task, reason)
                        queue.appendleft(task)
                    else:
                        yield on_crash(task, f"the worker process died while running it ({reason}), "
                                             f"{deaths[task]} times")
                else:
                    yield unwrap(answer)
                if queue:
                    if not w.proc.is_alive():  # died (or answered, then died): a fresh one in its place
                        w.stop()
                        pool[i] = w = _Worker(ctx, init, init_args, work)
                    w.give(queue.popleft())
    finally:
        for w in pool:
            w.stop(timeout=5.0 if sys.exc_info()[0] is None else 0.0)


def _answer(w: _Worker) -> tuple[str, Any] | None:
    """The worker's reply if it sent one, None if it died without."""
    try:
        if w.conn.poll():
            return w.conn.recv()
    except (EOFError, OSError):
        pass
    return None


__all__ = ["POLL_S", "WorkerError", "death_reason", "die_with_parent", "one_line", "process_alive", "reply",
           "run_pool", "set_parent_death_signal", "start_watchdog", "unwrap"]
