"""Run the real service for tests and benchmarks on a free loopback port: in-process (:class:`ServerThread`,
uvicorn in a thread) or as its own process (:class:`ServiceProcess`, ``hybrid-planner serve``), which
shares no interpreter lock with the client driving it."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Mapping
from types import TracebackType

import uvicorn
from fastapi import FastAPI

from server.serve import uvicorn_options
from server.settings import Settings


def free_port(host: str = "127.0.0.1") -> int:
    """A port the OS reports free right now (another process may still take it)."""
    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def port_is_free(port: int, host: str = "127.0.0.1") -> bool:
    """True when nothing listens on ``port`` (a new server could bind it).

    SO_REUSEADDR, as every server sets it: closed connections lingering in TIME_WAIT do not count.
    """
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return False
        return True


class ServerThread:
    """``with ServerThread(app) as srv:`` serves ``app`` on ``srv.port`` until the block ends.

    The listening socket is bound here (port 0: the OS picks), so there is no race for the port.
    uvicorn runs with the options of ``hybrid-planner serve`` for the app's settings
    (:func:`server.serve.uvicorn_options`); ``ws_max_size``, when given, overrides its hard
    WebSocket message limit (bigger messages close with 1009).
    """

    def __init__(
        self, app: FastAPI, *, host: str = "127.0.0.1", ws_max_size: int | None = None, timeout: float = 20.0
    ):
        self.host, self.timeout = host, timeout
        self._sock = socket.socket()
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._sock.bind((host, 0))
        self.port = int(self._sock.getsockname()[1])
        settings = getattr(app.state, "settings", None)
        options = uvicorn_options(settings if isinstance(settings, Settings) else Settings())
        if ws_max_size is not None:
            options["ws_max_size"] = ws_max_size
        config = uvicorn.Config(app, log_level="warning", lifespan="on", **options)
        self.server = uvicorn.Server(config)
        self._thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self._sock]}, daemon=True)

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    @property
    def ws_url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def __enter__(self) -> ServerThread:
        self._thread.start()
        deadline = time.monotonic() + self.timeout
        while not self.server.started:
            if not self._thread.is_alive() or time.monotonic() > deadline:
                raise RuntimeError("uvicorn did not start (see its log above)")
            time.sleep(0.01)
        return self

    def __exit__(
        self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.server.should_exit = True
        self._thread.join(timeout=self.timeout)
        self._sock.close()


class ServiceProcess:
    """``with ServiceProcess(env={...}) as svc:`` runs ``hybrid-planner serve`` on ``svc.url`` until the block ends.

    Args:
        env: extra ``HYBRID_PLANNER_*`` settings (e.g. ``{"HYBRID_PLANNER_DB_STEP_DEG": "8"}``); the
            caller's ``HYBRID_PLANNER_*`` variables are not inherited, except ``HYBRID_PLANNER_DATA_DIR``.
        viewer: start the viewer too (on another free port).
        timeout: seconds to wait for the URLs (a database that is not cached yet is built first).
    """

    def __init__(self, env: Mapping[str, str] | None = None, *, viewer: bool = False, timeout: float = 300.0):
        self.port = free_port()
        self.viewer_port = free_port() if viewer else 0
        self.timeout = timeout
        keep = {"HYBRID_PLANNER_DATA_DIR"}
        self.env = {k: v for k, v in os.environ.items() if not k.startswith("HYBRID_PLANNER_") or k in keep}
        self.env.update({"PYTHONUNBUFFERED": "1", **(env or {})})
        self.output: list[str] = []
        self._proc: subprocess.Popen[str] | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def ws_url(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    def cpu_seconds(self) -> float | None:
        """CPU time (user + system) the service has used so far [s]: its process and every process below it
        (the controller, the planning workers) that is still running (Linux ``/proc``; else None)."""
        if self.pid is None:
            return None
        stats: dict[int, list[str]] = {}
        for entry in os.listdir("/proc"):
            if entry.isdigit():
                try:
                    stats[int(entry)] = open(f"/proc/{entry}/stat").read().rsplit(")", 1)[1].split()
                except (OSError, IndexError):
                    continue
        if self.pid not in stats:
            return None
        tree, frontier = {self.pid}, [self.pid]
        while frontier:
            parent = frontier.pop()
            kids = [p for p, f in stats.items() if int(f[1]) == parent and p not in tree]
            tree.update(kids)
            frontier += kids
        ticks = sum(int(stats[p][11]) + int(stats[p][12]) for p in tree)
        return ticks / os.sysconf("SC_CLK_TCK")

    def __enter__(self) -> ServiceProcess:
        cmd = [sys.executable, "-m", "cli", "serve", "--port", str(self.port)]
        cmd += ["--viewer-port", str(self.viewer_port)]
        self._proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=self.env
        )
        assert self._proc.stdout is not None
        deadline = time.monotonic() + self.timeout
        while not any("hybrid-planner: viewer" in line for line in self.output):
            line = self._proc.stdout.readline()
            if not line and self._proc.poll() is not None:
                raise RuntimeError("hybrid-planner serve exited:\n" + "".join(self.output))
            self.output.append(line)
            if time.monotonic() > deadline:
                self.__exit__(None, None, None)
                raise RuntimeError("hybrid-planner serve did not start in time:\n" + "".join(self.output))
        # Keep draining its output so that a full pipe never blocks it.
        threading.Thread(target=self._drain, daemon=True).start()
        return self

    def _drain(self) -> None:
        assert self._proc is not None and self._proc.stdout is not None
        for line in self._proc.stdout:
            self.output.append(line)

    def __exit__(
        self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._proc is None or self._proc.poll() is not None:
            return
        self._proc.send_signal(signal.SIGINT)
        try:
            self._proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
