"""A meshcat server that listens on 127.0.0.1 only, and its lifetime from the client side.

meshcat 0.3.2's ``ZMQWebSocketBridge`` binds its ZeroMQ socket to
``tcp://127.0.0.1:<port>`` (its ``host`` default) but starts the web server
with ``tornado.web.Application.listen(port)``, whose address defaults to ""
= every interface: the viewer (and the websocket that drives it) would be
reachable from the network. This module runs the bridge with ``listen``
pinned to 127.0.0.1. Run as a module it is the server process::

    python -m retargetkit_meshcat.server --parent-pid PID

The server runs in its own session (like meshcat's), so it does not get the
terminal's Ctrl-C and outlives a killed parent: :class:`LocalMeshcatServer`
stops it by PID, and the server itself exits when its parent process is gone
(checked twice a second), so not even ``kill -9`` of the parent leaves it behind.
"""

from __future__ import annotations

import atexit
import contextlib
import io
import os
import queue
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from retargetkit.errors import RetargetkitError

HOST = "127.0.0.1"
#: meshcat's defaults; the bridge tries the next port while one is taken
DEFAULT_WEB_PORT = 7000
DEFAULT_ZMQ_PORT = 6000


# -- the server process ------------------------------------------------------------------
def _make_bridge(web_port: int | None = None):
    from meshcat.servers import zmqserver

    class LocalBridge(zmqserver.ZMQWebSocketBridge):
        def make_app(self):
            app = super().make_app()
            listen = app.listen

            def listen_local(port, address=None, **kwargs):  # meshcat passes no address: pin it
                return listen(port, address=HOST, **kwargs)

            app.listen = listen_local
            return app

    return LocalBridge(host=HOST, port=web_port)


def serve(parent_pid: int | None = None, web_port: int | None = None) -> None:
    """Run the bridge until killed or until ``parent_pid`` has exited."""
    import tornado.ioloop

    bridge = _make_bridge(web_port)
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    if parent_pid:
        def check_parent() -> None:
            if os.getppid() != parent_pid or not _pid_alive(parent_pid):
                bridge.ioloop.stop()

        tornado.ioloop.PeriodicCallback(check_parent, 500).start()
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def main(argv=None) -> int:
    import argparse

    p = argparse.ArgumentParser(description="meshcat server bound to 127.0.0.1")
    p.add_argument("--parent-pid", type=int, default=None)
    p.add_argument("--web-port", type=int, default=None)
    a = p.parse_args(argv)
    serve(a.parent_pid, a.web_port)
    return 0


# -- listening sockets of a process (for --port-check and the tests) ----------------------------
def _proc_net(kind: str) -> dict[str, tuple[str, int]]:
    """inode -> (address, port) of LISTEN sockets in /proc/net/<kind>."""
    out: dict[str, tuple[str, int]] = {}
    try:
        lines = Path(f"/proc/net/{kind}").read_text().splitlines()[1:]
    except OSError:
        return out
    for line in lines:
        f = line.split()
        if len(f) < 10 or f[3] != "0A":  # 0A = LISTEN
            continue
        addr_hex, port_hex = f[1].split(":")
        raw = bytes.fromhex(addr_hex)
        if kind == "tcp":
            addr = socket.inet_ntop(socket.AF_INET, raw[::-1])
        else:  # four little-endian 32-bit words
            addr = socket.inet_ntop(socket.AF_INET6, b"".join(raw[i:i + 4][::-1] for i in range(0, 16, 4)))
        out[f[9]] = (addr, int(port_hex, 16))
    return out


def listening_sockets(pid: int) -> list[tuple[str, int]]:
    """``(address, port)`` of every TCP socket process ``pid`` listens on (Linux /proc, else psutil)."""
    fd_dir = Path(f"/proc/{pid}/fd")
    if fd_dir.is_dir():
        inodes = set()
        for fd in fd_dir.iterdir():
            with contextlib.suppress(OSError):
                target = os.readlink(fd)
                if target.startswith("socket:["):
                    inodes.add(target[8:-1])
        table = {**_proc_net("tcp"), **_proc_net("tcp6")}
        return sorted({table[i] for i in inodes if i in table})
    try:
        import psutil
    except ImportError:
        raise RetargetkitError("cannot list the meshcat server's sockets (no /proc and no psutil)") from None
    conns = psutil.Process(pid).net_connections(kind="tcp")
    return sorted({(c.laddr.ip, c.laddr.port) for c in conns if c.status == psutil.CONN_LISTEN})


def is_loopback(address: str) -> bool:
    return address.startswith("127.") or address in ("::1", "::ffff:127.0.0.1")


# -- the client side ---------------------------------------------------------------------------
class LocalMeshcatServer:
    """Starts the 127.0.0.1-only server process and a :class:`meshcat.Visualizer` connected to it.

    Use as a context manager, or call :meth:`stop` (idempotent; also run at exit).
    """

    def __init__(self, start_timeout: float = 30.0, web_port: int | None = None):
        self.start_timeout = start_timeout
        self.web_port = web_port
        self.proc: subprocess.Popen | None = None
        self.vis = None
        self.zmq_url = ""
        self.web_url = ""
        self._lines: queue.Queue = queue.Queue()
        self.log: list[str] = []

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc else None

    def start(self) -> "LocalMeshcatServer":
        import meshcat
        import zmq

        cmd = [sys.executable, "-u", "-m", "retargetkit_meshcat.server", "--parent-pid", str(os.getpid())]
        if self.web_port:
            cmd += ["--web-port", str(self.web_port)]
        env = dict(os.environ)
        here = str(Path(__file__).resolve().parent.parent)
        env["PYTHONPATH"] = here + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                                     env=env, start_new_session=True)
        atexit.register(self.stop)
        for stream, tag in ((self.proc.stdout, "out"), (self.proc.stderr, "err")):
            threading.Thread(target=self._drain, args=(stream, tag), daemon=True).start()
        deadline = time.monotonic() + self.start_timeout
        while not (self.zmq_url and self.web_url):
            try:
                tag, line = self._lines.get(timeout=0.1)
            except queue.Empty:
                tag, line = None, ""
            if tag == "out" and line.startswith("zmq_url="):
                self.zmq_url = line.split("=", 1)[1]
            elif tag == "out" and line.startswith("web_url="):
                self.web_url = line.split("=", 1)[1]
            if self.proc.poll() is not None or time.monotonic() > deadline:
                tail = " | ".join(self.log[-3:])
                self.stop()
                raise RetargetkitError(f"the meshcat server did not start ({tail or 'no output'})")
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints its own URL banner
            self.vis = meshcat.Visualizer(zmq_url=self.zmq_url)
        # never block forever on a dead server
        self.vis.window.zmq_socket.setsockopt(zmq.RCVTIMEO, 30000)
        self.vis.window.zmq_socket.setsockopt(zmq.LINGER, 0)
        return self

    def _drain(self, stream, tag: str) -> None:
        for raw in iter(stream.readline, b""):
            line = raw.decode("utf-8", "replace").rstrip()
            self.log.append(line)
            del self.log[:-50]
            self._lines.put((tag, line))

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def listening(self) -> list[tuple[str, int]]:
        if not self.alive():
            return []
        return listening_sockets(self.proc.pid)

    def stop(self) -> None:
        """Close the zmq connection and stop the server process by PID (terminate, then kill)."""
        if self.vis is not None:
            # Visualizer.close() calls ViewerWindow.close(), which meshcat 0.3.2 lacks (AttributeError)
            try:
                self.vis.close()
            except AttributeError:
                with contextlib.suppress(Exception):
                    self.vis.window.zmq_socket.close(linger=0)
            self.vis = None
        proc, self.proc = self.proc, None
        if proc is None:
            return
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)
        else:
            proc.wait()
        for s in (proc.stdout, proc.stderr):
            with contextlib.suppress(Exception):
                s.close()
        with contextlib.suppress(Exception):
            atexit.unregister(self.stop)

    def __enter__(self) -> "LocalMeshcatServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
