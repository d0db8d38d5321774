"""The ``reconflab`` console script: a thin client of the warm worker (pipeline.worker).

Python and the stage libraries take 1.5-2.5 s to import, far longer than most stage calls
compute, so the command is sent to a server that has imported them once: the client
passes argv, cwd, umask, niceness, environment and its stdin/stdout/stderr descriptors over a Unix
socket (SCM_RIGHTS); the server forks a child that runs ``pipeline.cli.main`` on them and
the client exits with the child's status. SIGINT/SIGTERM/SIGHUP are forwarded to the
child, and the child ends when the client goes away.

When no server is running for this code, the client starts one (detached) and runs this
first command in process (``RECONFLAB_WORKER_FIRST=wait``: waits for the server instead).
The socket's name holds a hash of the interpreter, the installed packages and the
project's files (mtimes and sizes), so edited code is never run by an old server.
``RECONFLAB_WORKER=0`` runs every command in process. This module imports only what is
built in: the client costs a bare interpreter start.

The protocol, over one SOCK_STREAM connection per command (integers big-endian):

- client -> server, once: ``RQ``, the payload's length (4 bytes, unsigned), the payload
  (``marshal`` of ``(argv, cwd, umask, niceness, environ)``); the first ``sendmsg``
  carries the client's descriptors 0, 1, 2 (SCM_RIGHTS, exactly three).
- client -> child, any number: ``K`` and one byte, a signal number (SIGINT, SIGTERM or
  SIGHUP) for the child to raise in itself. Anything else ends the child, as does the
  connection closing (the client is gone).
- server or child -> client, 5-byte frames: one kind byte, then a signed 4-byte value.
  ``R 0``: refused (the server's code is stale), sent instead of ``P``. ``P pid``: the
  child has taken the request and is about to run the command. ``S status``: the
  command's exit status (0..255), the last frame; the child sends it, and the server
  again when it reaps the child (the client takes the first; after a crash the server's is
  the only one).

A frame may arrive in pieces: the reader collects until it has a whole one or the
connection ends. Before ``P`` nothing has run, so a refusal, a closed connection or any
malformed reply makes the client run the command in process (its output is the same).
After ``P`` a malformed reply (unknown kind, a status outside 0..255, the connection closed
inside a frame or before ``S``) prints one line ``error: reconflab worker: ...``, closes
the connection (which stops the child, whose writes clean up) and exits with status 1 once
the child is gone (at most ``STOP_WAIT_S``).
"""

from __future__ import annotations

import _socket
import array
import marshal
import os
import signal
import sys
import time

WORKER_VARIABLE = "RECONFLAB_WORKER"
"""``0`` runs every command in process (no server)."""
DIR_VARIABLE = "RECONFLAB_WORKER_DIR"
"""The folder of the sockets, pid and log files (default: a per-user runtime folder)."""
IDLE_VARIABLE = "RECONFLAB_WORKER_IDLE_S"
"""Seconds a server waits without work before it exits (default 120)."""
FIRST_VARIABLE = "RECONFLAB_WORKER_FIRST"
"""``local`` (default): the call that starts a server runs in process; ``wait``: it waits."""

PACKAGES = ("pipeline", "model")
ENV_PREFIXES = ("PYTHON", "NUMBA_", "OPENBLAS_", "OMP_", "MKL_", "MPL", "HOME")
SPAWN_WAIT_S = 10.0
EXIT_LOCKED = 3  # the server's status when another server already serves this code
FORWARDED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
REPLY_BYTES = 5  # a reply frame: its kind byte and a signed 4-byte value
STOP_WAIT_S = 3.0  # the child's grace (pipeline.worker.KILL_GRACE_S) and a margin


class ProtocolError(Exception):
    """A reply that breaks the protocol (the module docstring), in words for the user."""


class Fallback(Exception):
    """The command was not started by a server: run it in process."""


def runtime_dir() -> str | None:
    """The private folder of the sockets (mode 0700, ours), or None when unusable."""
    path = os.environ.get(DIR_VARIABLE) or os.path.join(
        os.environ.get("XDG_RUNTIME_DIR") or "/tmp", f"reconflab-{os.getuid()}")
    try:
        os.makedirs(path, mode=0o700, exist_ok=True)
        st = os.stat(path)
    except OSError:
        return None
    if st.st_uid != os.getuid() or st.st_mode & 0o077:
        return None
    return path


def code_key() -> str:
    """A hash of what a server has loaded: interpreter, site-packages (directory mtimes),
    import-time environment variables and every file of the project's packages."""
    try:
        from _blake2 import blake2b
    except ImportError:  # pragma: no cover - an interpreter without the builtin module
        from hashlib import blake2b
    h = blake2b(digest_size=8)
    parts = [sys.executable, sys.version]
    for p in sys.path:
        if p.endswith("-packages") and os.path.isdir(p):
            parts.append(f"{p}:{os.stat(p).st_mtime_ns}")
    parts += sorted(f"{k}={v}" for k, v in os.environ.items() if k.startswith(ENV_PREFIXES))
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    stack = [os.path.join(root, name) for name in PACKAGES]
    while stack:
        folder = stack.pop()
        try:
            entries = sorted(os.scandir(folder), key=lambda e: e.name)
        except OSError:
            continue
        for e in entries:
            if e.name == "__pycache__" or e.name.startswith("."):
                continue
            if e.is_dir():
                stack.append(e.path)
            else:
                st = e.stat()
                parts.append(f"{e.path}:{st.st_mtime_ns}:{st.st_size}")
    h.update("\0".join(parts).encode())
    return h.hexdigest()


def server_files(folder: str, key: str) -> dict[str, str]:
    """The socket, lock, pid and log file of the server for ``key``."""
    base = os.path.join(folder, f"w-{key}")
    return {s: f"{base}.{s}" for s in ("sock", "lock", "pid", "log")}


def _connect(path: str) -> _socket.socket | None:
    s = _socket.socket(_socket.AF_UNIX, _socket.SOCK_STREAM)
    try:
        s.connect(path)
    except OSError:
        s.close()
        return None
    return s


def _spawn(files: dict[str, str], key: str) -> int:
    """Start a server for ``key`` in its own session (stdout/stderr to its log); its pid."""
    null = os.open(os.devnull, os.O_RDONLY)
    log = os.open(files["log"], os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600)
    try:
        actions = [(os.POSIX_SPAWN_DUP2, null, 0), (os.POSIX_SPAWN_DUP2, log, 1),
                   (os.POSIX_SPAWN_DUP2, log, 2)]
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        code = (f"import sys; sys.path.insert(0, {root!r}); from pipeline.worker import main; "
                "sys.exit(main())")  # the package this client came from, not the cwd's
        argv = [sys.executable, "-P", "-c", code, "--key", key]
        return os.posix_spawn(sys.executable, argv, dict(os.environ), file_actions=actions,
                              setsid=True)
    finally:
        os.close(null)
        os.close(log)


def _wait_for_server(files: dict[str, str], pid: int) -> _socket.socket | None:
    """Connect to the server just started (or to the one that won the race to start)."""
    deadline = time.monotonic() + SPAWN_WAIT_S
    alive = True
    while time.monotonic() < deadline:
        s = _connect(files["sock"])
        if s is not None:
            return s
        if alive:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                alive = False
                if os.waitstatus_to_exitcode(status) != EXIT_LOCKED:
                    return None
        time.sleep(0.02)
    return None


def _std_fds() -> list[int]:
    """Descriptors 0, 1, 2 (a closed one is replaced by /dev/null)."""
    fds = []
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            fd = os.open(os.devnull, os.O_RDWR)
        fds.append(fd)
    return fds


def _request(argv: list[str]) -> bytes:
    """argv, cwd, umask, niceness and environment, framed for the server."""
    umask = os.umask(0)
    os.umask(umask)
    try:
        cwd = os.getcwd()
    except OSError:  # the folder was removed: nothing a server could chdir to
        raise Fallback from None
    payload = marshal.dumps((argv, cwd, umask, os.nice(0), dict(os.environ)))
    return b"RQ" + len(payload).to_bytes(4, "big") + payload


def _run_remote(s: _socket.socket, argv: list[str]) -> int:
    """Send the command; relay signals until the status comes back."""
    fds = array.array("i", _std_fds()).tobytes()
    try:
        data = _request(argv)
        sent = s.sendmsg([data], [(_socket.SOL_SOCKET, _socket.SCM_RIGHTS, fds)])
        if sent < len(data):
            s.sendall(data[sent:])
    except OSError:
        raise Fallback from None

    def forward(signum: int, frame: object) -> None:
        try:
            s.sendall(b"K" + bytes([signum]))
        except OSError:
            os._exit(128 + signum)

    for sig in FORWARDED:
        signal.signal(sig, forward)
    buf = bytearray()
    pid = None
    try:
        while True:
            kind, value = _read_reply(s, buf, pid is not None)
            if pid is None:
                if kind != b"P" or value <= 0:
                    raise Fallback  # nothing has run: the command runs in process
                pid = value
            elif kind == b"S" and 0 <= value <= 255:
                return value
            else:
                raise ProtocolError(f"unexpected reply {kind!r} {value} "
                                    f"(expected a status S 0..255)")
    except ProtocolError as err:
        if pid is None:
            raise Fallback from None
        print(f"error: reconflab worker: {err}; the command was stopped", file=sys.stderr)
        s.close()  # the child ends when its connection closes
        _wait_gone(pid, STOP_WAIT_S)
        return 1


def _read_reply(s: _socket.socket, buf: bytearray, started: bool) -> tuple[bytes, int]:
    """The next whole reply frame (kind, value), read in as many pieces as it comes.

    Raises Fallback when the connection ends before the command started (no frame yet)
    and ProtocolError when it ends inside a frame or, once started, without a status."""
    while len(buf) < REPLY_BYTES:
        try:
            chunk = s.recv(64)
        except ConnectionResetError:
            chunk = b""
        if not chunk:
            if buf:
                raise ProtocolError(f"the connection closed inside a reply frame "
                                    f"({len(buf)} of {REPLY_BYTES} bytes)")
            if not started:
                raise Fallback
            raise ProtocolError("the command ended without a status")
        buf += chunk
    kind, value = bytes(buf[:1]), int.from_bytes(buf[1:REPLY_BYTES], "big", signed=True)
    del buf[:REPLY_BYTES]
    return kind, value


def _wait_gone(pid: int, timeout_s: float) -> None:
    """Wait until process ``pid`` has ended (at most ``timeout_s``)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except (ProcessLookupError, PermissionError):
            return
        time.sleep(0.02)


def _run_local(argv: list[str]) -> int:
    from pipeline.cli import main as cli_main

    return cli_main(argv)


def main() -> int:
    """The console script: run ``reconflab ARGS`` through the worker, else in process."""
    argv = sys.argv[1:]
    folder = None if os.environ.get(WORKER_VARIABLE, "1").strip() == "0" else runtime_dir()
    if folder is None or not hasattr(os, "posix_spawn"):
        return _run_local(argv)
    key = code_key()
    files = server_files(folder, key)
    s = _connect(files["sock"])
    if s is None:
        pid = _spawn(files, key)
        if os.environ.get(FIRST_VARIABLE, "local") != "wait":
            return _run_local(argv)
        s = _wait_for_server(files, pid)
        if s is None:
            return _run_local(argv)
    try:
        return _run_remote(s, argv)
    except Fallback:
        for sig in FORWARDED:
            signal.signal(sig, signal.default_int_handler if sig == signal.SIGINT
                          else signal.SIG_DFL)
        return _run_local(argv)
    finally:
        s.close()


if __name__ == "__main__":
    sys.exit(main())
