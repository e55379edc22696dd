"""Batch tasks on Ray (``retargetkit batch --ray [ADDRESS]``).

* **Which Ray.** ``--ray ADDRESS``: that cluster. ``--ray`` alone: the cluster named by ``RAY_ADDRESS``
  (Ray's own convention) when it is set, else a local Ray of the batch's own, started explicitly as
  local (``ray.init(address="local", num_cpus=N)``) whatever address file an earlier ``ray start``
  left behind. Resources are asked for only when starting a local Ray (a cluster has its own).
* **A Ray that does not answer** is refused in one line within seconds: the address is probed (a
  TCP connection and the HTTP/2 handshake every gRPC server, Ray's GCS and Ray Client included,
  answers) before ``ray.init``, which itself retries for minutes.
* **Actors.** N single-CPU actors, one task at a time each. An actor that dies mid-task is restarted
  by Ray and the task retried once (Ray's ``max_task_retries``), then reported through ``on_crash``. On a local Ray each actor
  also watches the driver and exits when it dies (:func:`retargetkit.pipeline.workers.start_watchdog`).
"""

from __future__ import annotations

import os
import socket
from collections import deque
from typing import Any, Callable, Iterable, Iterator

from retargetkit.errors import RetargetkitError
from retargetkit.pipeline.workers import reply, start_watchdog, unwrap

#: seconds to wait for an address to answer before refusing it
PROBE_TIMEOUT_S = 5.0
_H2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"  # + an empty SETTINGS
_H2_SETTINGS = 0x4


def resolve_address(address: str | None) -> tuple[str | None, str]:
    """The cluster to connect to (None: start a local Ray) and how the user named it, for messages.
    ``address`` None is ``--ray`` alone: ``RAY_ADDRESS`` when set, else local."""
    if address:
        return address, f"--ray {address}"
    env = os.environ.get("RAY_ADDRESS", "").strip()
    if env:
        return env, f"--ray: RAY_ADDRESS={env}"
    return None, "--ray"


def _host_port(address: str) -> tuple[str, int] | None:
    """``host:port`` or ``ray://host:port`` split; None for what Ray resolves itself (``auto``)."""
    host, sep, port = address.split("://", 1)[-1].rstrip("/").rpartition(":")
    if not sep or not port.isdigit():
        return None
    return host.strip("[]") or "127.0.0.1", int(port)


def probe(address: str, what: str, timeout: float = PROBE_TIMEOUT_S) -> None:
    """Refuse, in one line, an address where no gRPC server answers within ``timeout`` seconds."""
    hp = _host_port(address)
    if hp is None:
        return
    try:
        with socket.create_connection(hp, timeout=timeout) as s:
            if os.environ.get("RAY_USE_TLS", "0").lower() in ("0", "", "false"):
                s.sendall(_H2_PREFACE)
                head = s.recv(9)
                if len(head) < 4 or head[3] != _H2_SETTINGS:
                    raise RetargetkitError(f"{what}: {hp[0]}:{hp[1]} answers, but it is not a Ray cluster "
                                           "(no gRPC server there)")
    except (socket.timeout, TimeoutError):
        raise RetargetkitError(f"{what}: no Ray cluster answers there (no answer within {timeout:g} s)") from None
    except OSError as e:
        raise RetargetkitError(f"{what}: no Ray cluster answers there ({e.strerror or e})") from None


def start(address: str | None, what: str, num_cpus: int) -> bool:
    """Connect to ``address``, or start a local Ray with ``num_cpus`` CPUs (None). False when Ray was
    already initialised by the caller (it is then theirs to shut down), True when this call did it."""
    try:
        import ray
    except ImportError:
        raise RetargetkitError("--ray needs Ray: pip install 'retargetkit[ray]'") from None
    if ray.is_initialized():
        return False
    if address is not None:
        probe(address, what)
    kw: dict[str, Any] = ({"address": address} if address is not None else
                          {"address": "local", "num_cpus": num_cpus, "include_dashboard": False})
    try:
        ray.init(log_to_driver=False, **kw)
    except (Exception, SystemExit) as e:  # Ray exits (SystemExit) when it gives up on a cluster
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise RetargetkitError(f"{what}: Ray did not {'connect' if address else 'start'}: {first}") from None
    return True


class _Actor:
    """One Ray actor: ``init(*init_args)`` once, then ``work(task)`` per call, answered as
    :func:`~retargetkit.pipeline.workers.reply` does (an init error is the answer to every task)."""

    def __init__(self, init: Callable[..., None], init_args: tuple, work: Callable[[Any], Any],
                 driver_pid: int | None):
        if driver_pid is not None:  # a local Ray: go when the driver goes
            start_watchdog(driver_pid)
        self.work = work
        self.started = reply(init, *init_args)

    def run(self, task: Any) -> tuple[str, Any]:
        return self.started if self.started[0] != "ok" else reply(self.work, task)


def run_actors(tasks: Iterable[Any], workers: int, init: Callable[..., None], init_args: tuple,
               work: Callable[[Any], Any], on_crash: Callable[[Any, str], Any], local: bool,
               retries: int = 1) -> Iterator[Any]:
    """``work(task)`` for each task on ``workers`` single-CPU actors, yielded as they finish. An actor that
    dies is restarted by Ray and its task retried ``retries`` times (by Ray: it waits for the restart),
    then ``on_crash(task, reason)`` is yielded for it. ``local``: a Ray this process started on this
    machine, whose actors watch this process (pid) and exit with it."""
    import ray

    queue = deque(tasks)
    actor_class = ray.remote(num_cpus=1, max_restarts=-1, max_task_retries=retries)(_Actor)
    driver = os.getpid() if local else None
    running: dict[Any, tuple[Any, Any]] = {}

    def give(actor: Any) -> None:
        if queue:
            task = queue.popleft()
            running[actor.run.remote(task)] = (actor, task)

    for _ in range(min(workers, len(queue))):
        give(actor_class.remote(init, init_args, work, driver))
    while running:
        [ref], _ = ray.wait(list(running), num_returns=1)
        actor, task = running.pop(ref)
        try:
            answer = ray.get(ref)
        except ray.exceptions.RayError as e:  # its actor died on every try (a crash, the OOM killer)
            yield on_crash(task, f"the Ray actor died while running it, {retries + 1} times "
                                 f"({type(e).__name__}: {_first_sentence(e)})")
        else:
            yield unwrap(answer)
        give(actor)


def _first_sentence(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return text.split(". ", 1)[0].rstrip(".")[:160]


__all__ = ["PROBE_TIMEOUT_S", "probe", "resolve_address", "run_actors", "start"]
