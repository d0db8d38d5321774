"""Stopping the warm-worker servers that tests started (conftest and tests/test_worker.py)."""

from __future__ import annotations

from pathlib import Path


def stop_servers(folder: Path, timeout: float = 10.0) -> None:
    """SIGTERM every server with a pid file in ``folder``; SIGKILL the ones still there."""
    import os
    import signal
    import time

    pids = []
    for pid_file in folder.glob("*.pid"):
        try:
            pids.append(int(pid_file.read_text()))
            os.kill(pids[-1], signal.SIGTERM)
        except (OSError, ValueError):
            continue
    deadline = time.monotonic() + timeout
    for pid in pids:
        while time.monotonic() < deadline and alive(pid):
            time.sleep(0.05)
        if alive(pid):
            os.kill(pid, signal.SIGKILL)


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie of ours is reaped and counts as gone)."""
    import os

    try:
        done, _ = os.waitpid(pid, os.WNOHANG)
        if done:
            return False
    except ChildProcessError:
        pass
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(") ")[-1][:1] != "Z"
    except OSError:
        return False


class FakeServer:
    """A stand-in for the warm worker on ``socket_path``: it takes each request (three
    descriptors and the framed payload, as pipeline.client sends them), answers with
    ``replies`` one piece at a time (a short pause between pieces, so that the client reads
    them separately) and closes the connection. It runs nothing."""

    def __init__(self, socket_path: str, replies: list[bytes]) -> None:
        import socket
        import threading

        self.replies = replies
        self.requests: list[bytes] = []
        self.listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.listener.bind(socket_path)
        self.listener.listen(8)
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        import os
        import socket
        import time

        while True:
            try:
                conn, _ = self.listener.accept()
            except OSError:
                return  # closed
            with conn:
                msg, fds, _, _ = socket.recv_fds(conn, 1 << 16, 3)
                for fd in fds:
                    os.close(fd)
                self.requests.append(msg)
                for piece in self.replies:
                    conn.sendall(piece)
                    time.sleep(0.05)

    def close(self) -> None:
        import contextlib
        import socket

        with contextlib.suppress(OSError):
            self.listener.shutdown(socket.SHUT_RDWR)
        self.listener.close()
        self.thread.join(5)
