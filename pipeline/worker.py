"""The warm worker: a fork server that has imported the stage libraries once.

Started by the client (pipeline.client), like ``python -P -m pipeline.worker --key KEY``. It
takes the lock of its key (another server for the same code: exit 3), listens on the
key's socket at once (clients queue meanwhile), preloads numpy, scipy, pandas, pyarrow,
matplotlib (Agg), jinja2, rosbags, numba's compiled model kernels and every module of the
pipeline and model packages, then forks one child per request. A child takes the client's
descriptors, cwd, umask, niceness and environment, runs ``pipeline.cli.main`` and sends its status;
it stops when the client's connection closes (SIGINT first, so that partial outputs are
removed; then ``os._exit``). The server starts no threads (forking after threads is
unsafe) and exits after ``RECONFLAB_WORKER_IDLE_S`` idle seconds, on SIGTERM, or as soon
as the project's files no longer match its key (the clients then find no server under
the new key and start a fresh one).
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import gc
import importlib
import io
import marshal
import os
import pkgutil
import selectors
import signal
import socket
import sys
import threading
import time
import traceback
from collections.abc import Callable

from pipeline import client

PRELOAD = (  # in the order the stages of a clean build need them
    "numpy", "pandas", "pyarrow", "pyarrow.parquet", "pandas.io.parquet", "rosbags.highlevel",
    "rosbags.typesys", "pipeline.cli", "pipeline.ingest.dispatch", "scipy.signal",
    "pipeline.filter.filtering", "scipy.optimize", "scipy.stats", "scipy.integrate",
    "scipy.interpolate", "scipy.linalg", "numba", "model.simulation", "pipeline.runsim.simulate",
    "matplotlib", "matplotlib.figure", "matplotlib.backends.backend_agg",
    "matplotlib.backends.backend_pdf", "matplotlib.backends.backend_svg", "jinja2",
)
PRELOAD_VARIABLE = "RECONFLAB_WORKER_PRELOAD"
"""``0``: the server imports nothing ahead (its children import what they use; tests)."""
SKIP_MODULES = ("pipeline.worker", "pipeline.client")
STALE_CHECK_S = 1.0
KILL_GRACE_S = 2.0
LOG_LIMIT = 1 << 20


def log(message: str) -> None:
    """One line to the server's log (its stdout)."""
    print(f"{time.strftime('%H:%M:%S')} [{os.getpid()}] {message}", flush=True)


def preload(between: Callable[[], None] = lambda: None) -> None:
    """Import the heavy libraries and the project's modules; load the compiled kernels.

    ``between`` runs after each module (the server serves requests that came meanwhile:
    their children import the rest themselves)."""
    for name in PRELOAD:
        if name == "matplotlib":
            import matplotlib

            matplotlib.use("Agg")  # the environment (part of the key) is left alone
        with contextlib.suppress(ImportError):
            importlib.import_module(name)
        between()
    import model
    import pipeline

    for package in (pipeline, model):
        for info in pkgutil.walk_packages(package.__path__, f"{package.__name__}."):
            if info.name not in SKIP_MODULES and not info.name.endswith("__main__"):
                try:
                    importlib.import_module(info.name)
                except Exception as err:  # a broken module fails in its child, not here
                    log(f"preload {info.name}: {type(err).__name__}: {err}")
                between()
    _warm_kernels()
    gc.collect()
    gc.freeze()  # the preloaded objects stay shared with the children (copy-on-write)


def _warm_kernels() -> None:
    """Run a short simulation, so numba's cached machine code is loaded once, here."""
    from pathlib import Path

    import model

    scenario = Path(model.__file__).parent / "scenarios" / "hydrostatic.toml"
    try:
        model.simulate(model.load_scenario(scenario), duration=0.2)
    except Exception as err:
        log(f"kernel warm-up: {type(err).__name__}: {err}")


def _stdio(fd: int, mode: str, like: io.TextIOWrapper | None) -> io.TextIOWrapper:
    raw = io.FileIO(fd, mode, closefd=False)
    interactive = raw.isatty()
    buffered = io.BufferedWriter(raw) if mode == "w" else io.BufferedReader(raw)
    return io.TextIOWrapper(buffered, encoding=getattr(like, "encoding", None) or "utf-8",
                            errors=getattr(like, "errors", None) or "strict",
                            line_buffering=interactive, write_through=fd == 2)


def _watch(conn: socket.socket, main_thread: int, state: dict[str, bool]) -> None:
    """The child's watcher: forward the client's signals; stop when the client is gone."""
    pending = b""
    while True:
        try:
            data = conn.recv(64)
        except OSError:
            data = b""
        if not data:
            break
        pending += data
        while len(pending) >= 2 and pending[:1] == b"K" and pending[1] in client.FORWARDED:
            if not state["done"]:
                os.kill(os.getpid(), pending[1])
            pending = pending[2:]
        if pending and (pending[:1] != b"K" or len(pending) > 1):
            log(f"stopped: a frame from the client that is not a signal ({pending[:8]!r})")
            break  # not the protocol: stop as if the client were gone
    if state["done"]:
        return
    signal.pthread_kill(main_thread, signal.SIGINT)  # KeyboardInterrupt: outputs cleaned
    time.sleep(KILL_GRACE_S)
    with contextlib.suppress(Exception):  # still in a write: no temporary is left behind
        sys.modules["pipeline.core.io"].remove_own_temporaries()
    os._exit(128 + signal.SIGINT)


def _exit_code(code: object) -> int:
    if code is None:
        return 0
    if isinstance(code, int):
        return code & 0xFF
    print(code, file=sys.stderr)
    return 1


def run_child(conn: socket.socket, request: tuple, fds: list[int]) -> None:
    """In the forked child: become the client's process, run the CLI, report, exit."""
    argv, cwd, umask, nice, env = request
    code = 1
    state = {"done": False}
    try:
        for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGCHLD):
            signal.signal(sig, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.set_wakeup_fd(-1)
        for target, fd in enumerate(fds):
            os.dup2(fd, target)
            os.close(fd)
        sys.stdin = _stdio(0, "r", sys.__stdin__)
        sys.stdout = _stdio(1, "w", sys.__stdout__)
        sys.stderr = _stdio(2, "w", sys.__stderr__)
        os.chdir(cwd)
        os.umask(umask)
        if nice > os.nice(0):
            os.nice(nice - os.nice(0))  # `nice make` is nice in the worker too
        os.environ.clear()
        os.environ.update(env)
        sys.argv = ["reconflab", *argv]
        conn.sendall(b"P" + os.getpid().to_bytes(4, "big", signed=True))
        threading.Thread(target=_watch, args=(conn, threading.get_ident(), state),
                         daemon=True).start()
        from pipeline.cli import main

        try:
            code = _exit_code(main(argv))
        except SystemExit as err:
            code = _exit_code(err.code)
        except KeyboardInterrupt:
            code = 128 + signal.SIGINT
        except BaseException:
            traceback.print_exc()
            code = 1
        state["done"] = True
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        conn.sendall(b"S" + code.to_bytes(4, "big", signed=True))
    except BaseException:
        state["done"] = True
    finally:
        os._exit(code)


class Server:
    """The accept loop: one forked child per request; statuses of crashed children."""

    def __init__(self, files: dict[str, str], key: str, idle_s: float) -> None:
        self.files, self.key, self.idle_s = files, key, idle_s
        self.children: dict[int, socket.socket] = {}
        self.listener: socket.socket | None = None
        self.last_work = time.monotonic()
        self.stopping = False

    def bind(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.files["sock"])
        self.listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.listener.bind(self.files["sock"])
        self.listener.listen(128)
        with open(self.files["pid"], "w") as fh:
            fh.write(f"{os.getpid()}\n")

    def close(self, why: str) -> None:
        """Stop taking requests (running children still report)."""
        if self.listener is None:
            return
        log(f"closing: {why}")
        for name in ("sock", "pid"):
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.files[name])
        self.listener.close()
        self.listener = None

    def stale(self) -> bool:
        return client.code_key() != self.key

    def handle(self, conn: socket.socket) -> None:
        conn.settimeout(10)
        fds: list[int] = []
        try:
            msg, fds, _, _ = socket.recv_fds(conn, 1 << 16, 3)
            if len(fds) != 3:
                raise ValueError(f"{len(fds)} descriptors, not 3")
            data = bytearray(msg)
            while len(data) < 6 or len(data) < 6 + int.from_bytes(data[2:6], "big"):
                if not b"RQ".startswith(bytes(data[:2])):
                    raise ValueError("not a request frame")
                chunk = conn.recv(1 << 16)
                if not chunk:
                    raise ValueError(f"short request ({len(data)} bytes)")
                data += chunk
            if data[:2] != b"RQ":
                raise ValueError("not a request frame")
            n = int.from_bytes(data[2:6], "big")
            if len(data) != 6 + n:
                raise ValueError("bytes after the request")
            request = marshal.loads(bytes(data[6:]))
        except (OSError, ValueError, EOFError, TypeError) as err:
            log(f"request dropped: {err}")
            conn.close()
            for fd in fds:
                os.close(fd)
            return
        conn.settimeout(None)
        if self.stale():
            self.close("the project's files changed")
            with contextlib.suppress(OSError):
                conn.sendall(b"R" + (0).to_bytes(4, "big"))
            conn.close()
            for fd in fds:
                os.close(fd)
            return
        pid = os.fork()
        if pid == 0:
            log(f"run {' '.join(request[0])!r} in {request[1]}")
            if self.listener is not None:
                self.listener.close()
            for other in self.children.values():
                other.close()
            run_child(conn, request, fds)
        for fd in fds:
            os.close(fd)
        self.children[pid] = conn
        self.last_work = time.monotonic()

    def reap(self) -> None:
        while self.children:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                return
            if pid == 0:
                return
            conn = self.children.pop(pid, None)
            if conn is None:
                continue
            code = os.waitstatus_to_exitcode(status)
            code = 128 - code if code < 0 else code
            with contextlib.suppress(OSError):  # the child's own status usually came first
                conn.sendall(b"S" + code.to_bytes(4, "big", signed=True))
            conn.close()
            self.last_work = time.monotonic()

    def start(self) -> None:
        """Listen for requests and for SIGCHLD/SIGTERM."""
        wake_r, wake_w = socket.socketpair()
        wake_r.setblocking(False)
        wake_w.setblocking(False)
        self.wake = (wake_r, wake_w)
        signal.set_wakeup_fd(wake_w.fileno(), warn_on_full_buffer=False)
        signal.signal(signal.SIGCHLD, lambda *_: None)
        signal.signal(signal.SIGTERM, self._stop)
        signal.signal(signal.SIGINT, self._stop)
        self.sel = selectors.DefaultSelector()
        self.sel.register(wake_r, selectors.EVENT_READ)
        assert self.listener is not None
        self.sel.register(self.listener, selectors.EVENT_READ)
        self.last_check = time.monotonic()

    def step(self, timeout: float) -> None:
        """Serve what is pending (waiting at most ``timeout`` s); reap; stop when due."""
        for k, _ in self.sel.select(timeout):
            if k.fileobj is self.wake[0]:
                with contextlib.suppress(BlockingIOError):
                    self.wake[0].recv(4096)
            elif self.listener is not None:
                with contextlib.suppress(BlockingIOError, InterruptedError):
                    conn, _ = self.listener.accept()
                    self.handle(conn)
        self.reap()
        now = time.monotonic()
        if self.listener is not None:
            if self.stopping:
                self._unregister(self.sel, "SIGTERM")
            elif not self.children and now - self.last_work > self.idle_s:
                self._unregister(self.sel, f"idle for {self.idle_s:g} s")
            elif now - self.last_check >= STALE_CHECK_S:
                self.last_check = now
                if self.stale():
                    self._unregister(self.sel, "the project's files changed")

    def serve(self) -> None:
        while self.listener is not None or self.children:
            self.step(STALE_CHECK_S)

    def _unregister(self, sel: selectors.BaseSelector, why: str) -> None:
        if self.listener is not None:
            sel.unregister(self.listener)
        self.close(why)

    def _stop(self, signum: int, frame: object) -> None:
        self.stopping = True


def serve(key: str) -> int:
    """Run the server for ``key``; returns its exit status."""
    os.closerange(3, 1 << 16)  # descriptors inherited from make (jobserver) or the client
    folder = client.runtime_dir()
    if folder is None:
        log("no usable runtime folder")
        return 1
    files = client.server_files(folder, key)
    lock = open(files["lock"], "w")  # noqa: SIM115 - held for the server's life
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return client.EXIT_LOCKED
    with contextlib.suppress(OSError):
        if os.fstat(1).st_size > LOG_LIMIT:
            os.ftruncate(1, 0)  # the log is appended to by every server of this key
    if client.code_key() != key:
        log("the project's files changed before the server started")
        return 1
    idle_s = float(os.environ.get(client.IDLE_VARIABLE, "") or 120)
    server = Server(files, key, idle_s)
    server.bind()
    server.start()
    t0 = time.perf_counter()
    if os.environ.get(PRELOAD_VARIABLE, "1").strip() != "0":
        preload(lambda: server.step(0) if server.listener is not None else None)
    threads = len(os.listdir("/proc/self/task")) if os.path.isdir("/proc/self/task") else -1
    log(f"ready in {time.perf_counter() - t0:.2f} s; {threads} OS threads; idle {idle_s:g} s")
    try:
        server.serve()
    finally:
        server.close("exit")
    log("exit")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pipeline.worker",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--key", required=True, help="the code key (pipeline.client.code_key)")
    return serve(parser.parse_args(argv).key)


if __name__ == "__main__":
    sys.exit(main())
