"""The warm worker (pipeline.worker) and its client (pipeline.client, the ``reconflab``
script): what a command sees and returns is the same as in process; children follow their
clients; stale, idle and disabled servers are not used."""

from __future__ import annotations

import marshal
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from worker_servers import FakeServer, alive, stop_servers

from pipeline import __version__

PROJECT_ROOT = Path(__file__).resolve().parent.parent
SCENARIO = PROJECT_ROOT / "model" / "scenarios" / "hydrostatic.toml"


def worker_env(folder: Path, **extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("RECONFLAB_WORKER", None)
    env.update({"RECONFLAB_WORKER_DIR": str(folder), "RECONFLAB_WORKER_IDLE_S": "60",
                "RECONFLAB_WORKER_FIRST": "wait", "PYTHONPATH": str(PROJECT_ROOT)})
    env.update(extra)
    return env


def reconflab(env: dict[str, str], *args: str, cwd: Path | None = None, **kw
              ) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipeline.client", *args], env=env,
                          cwd=cwd, capture_output=True, text=True, timeout=180, **kw)


def spawn(env: dict[str, str], *args: str, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "pipeline.client", *args], env=env,
                            cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def log_text(folder: Path) -> str:
    return "".join(p.read_text() for p in sorted(folder.glob("*.log")))


def wait_for(predicate, timeout: float = 60.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


def child_pid(folder: Path, marker: str) -> int:
    """The pid of the child that logged ``run '...marker...'``."""
    assert wait_for(lambda: marker in log_text(folder))
    line = next(ln for ln in log_text(folder).splitlines() if "run '" in ln and marker in ln)
    return int(line.split("[", 1)[1].split("]", 1)[0])


@pytest.fixture
def folder():
    path = Path(tempfile.mkdtemp(prefix="rw", dir="/tmp"))  # short: socket paths <= 107 bytes
    yield path
    stop_servers(path)
    shutil.rmtree(path, ignore_errors=True)


@pytest.fixture(scope="module")
def warm():
    """A preloaded server shared by this module's tests: (environment, folder)."""
    path = Path(tempfile.mkdtemp(prefix="rw", dir="/tmp"))
    env = worker_env(path)
    r = reconflab(env, "--version")
    assert r.returncode == 0, r.stderr
    # preloaded: a child is then in its command a moment after it starts (the signal tests)
    assert wait_for(lambda: "ready in" in log_text(path), 180)
    yield env, path
    stop_servers(path)
    shutil.rmtree(path, ignore_errors=True)


def test_round_trip_status_and_bytes(warm):
    env, path = warm
    r = reconflab(env, "--version")
    assert (r.returncode, r.stdout, r.stderr) == (0, f"reconflab {__version__}\n", "")
    assert "run '--version'" in log_text(path)
    r = reconflab(env, "no-such-command")
    assert r.returncode == 2 and "invalid choice" in r.stderr and r.stdout == ""


def test_bad_input_line_and_cwd(warm, tmp_path):
    env, path = warm
    r = reconflab(env, "ingest", "mocap", "missing.bag", "--body", "A=/a", "--out", "o.parquet",
                  cwd=tmp_path)
    assert (r.returncode, r.stdout, r.stderr) == (2, "", "error: missing.bag: file not found\n")
    assert f"in {tmp_path}" in log_text(path)


def test_stdin_and_environment(warm, tmp_path):
    env, _ = warm
    r = reconflab(env, "ingest", "loadcell", "/dev/stdin", "--out", "lc.csv", cwd=tmp_path,
                  input="t,pwm,zzz\n0,1500,0\n")
    assert r.returncode == 2 and "(the file has: t, pwm, zzz)" in r.stderr
    from pipeline.ingest.bag_write import PoseStream, write_bag

    stamp = 10**18 + np.arange(50) * 4_000_000
    pos, quat = np.zeros((50, 3)), np.tile([1.0, 0, 0, 0], (50, 1))
    write_bag(tmp_path / "p.bag", "ros1", [PoseStream("/a", stamp, pos, quat, stamp)])
    args = ("ingest", "mocap", "p.bag", "--body", "A=/a", "--out", "p.parquet")
    r = reconflab({**env, "RECONFLAB_THREADS": "zero"}, *args, cwd=tmp_path)
    assert r.returncode == 2 and "RECONFLAB_THREADS: must be a whole number" in r.stderr
    r = reconflab(env, *args, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "p.parquet").exists()


def test_concurrent_clients(warm, tmp_path):
    env, _ = warm
    procs = [spawn(env, "ingest", "mocap", f"m{i}.bag", "--body", "A=/a", "--out", "o.parquet",
                   cwd=tmp_path) for i in range(6)]
    procs += [spawn(env, "simulate", str(SCENARIO), "--duration", "2", "--out", f"s{i}.csv",
                    cwd=tmp_path) for i in range(2)]
    results = [(*p.communicate(timeout=180), p.returncode) for p in procs]
    for i, (out, err, code) in enumerate(results[:6]):
        assert (code, out, err) == (2, "", f"error: m{i}.bag: file not found\n")
    assert [code for _, _, code in results[6:]] == [0, 0], results[6:]
    assert (tmp_path / "s0.csv").read_bytes() == (tmp_path / "s1.csv").read_bytes()


def test_killed_client_kills_child(warm, tmp_path):
    env, path = warm
    p = spawn(env, "simulate", str(SCENARIO), "--duration", "500000", "--rate", "0.1", "--out",
              "long.csv", cwd=tmp_path)
    pid = child_pid(path, str(tmp_path))
    time.sleep(0.2)  # computing (for seconds), not yet writing
    p.kill()
    p.wait()
    assert wait_for(lambda: not alive(pid), 15)
    time.sleep(0.5)
    assert not (tmp_path / "long.csv").exists()
    assert list(tmp_path.iterdir()) == []  # no partial output either


def test_sigint_is_forwarded(warm, tmp_path):
    env, path = warm
    p = spawn(env, "simulate", str(SCENARIO), "--duration", "500000", "--rate", "0.1", "--out",
              "long.csv", cwd=tmp_path)
    pid = child_pid(path, str(tmp_path))
    time.sleep(0.2)  # computing (for seconds), not yet writing
    p.send_signal(signal.SIGINT)
    _out, err = p.communicate(timeout=60)
    assert p.returncode == 130 and "error: interrupted" in err
    assert wait_for(lambda: not alive(pid), 15)
    assert not (tmp_path / "long.csv").exists()


def test_children_have_working_blas_and_threads():
    """After the preload the server forks; a child's BLAS and thread pools must work."""
    code = """
import os, sys
import numpy as np
from pipeline.worker import preload
from pipeline.core.threads import ordered_map
preload()
pid = os.fork()
if pid == 0:
    a = np.random.default_rng(0).standard_normal((400, 400))
    ok = np.allclose(np.linalg.solve(a, a @ np.ones(400)), 1.0)
    ok = ok and list(ordered_map(lambda x: (x * np.ones((300, 300)) @ np.ones(300)).sum(),
                                 range(6), workers=3)) == [x * 90000.0 for x in range(6)]
    os._exit(0 if ok else 1)
_, status = os.waitpid(pid, 0)
sys.exit(os.waitstatus_to_exitcode(status))
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300, cwd=PROJECT_ROOT)
    assert r.returncode == 0, r.stderr[-2000:]


def test_stale_code_is_not_used(folder, tmp_path):
    src = tmp_path / "src"
    for name in ("pipeline", "model"):
        shutil.copytree(PROJECT_ROOT / name, src / name,
                        ignore=shutil.ignore_patterns("__pycache__"))
    env = worker_env(folder, PYTHONPATH=str(src), RECONFLAB_WORKER_PRELOAD="0")
    assert reconflab(env, "--version", cwd=tmp_path).returncode == 0
    (first,) = folder.glob("*.pid")
    old_log = first.with_suffix(".log")
    assert "run '--version'" in old_log.read_text()
    later = time.time() + 5
    os.utime(src / "pipeline" / "core" / "manifest.py", (later, later))
    r = reconflab(env, "--version", cwd=tmp_path)
    assert r.returncode == 0 and r.stdout == f"reconflab {__version__}\n"
    assert old_log.read_text().count("run '--version'") == 1  # the old server was not used
    assert wait_for(lambda: not first.exists(), 15)  # and it went away by itself
    logs = [p for p in folder.glob("*.log") if p != old_log]
    assert len(logs) == 1 and "run '--version'" in logs[0].read_text()


def test_worker_off_runs_in_process(folder):
    r = reconflab(worker_env(folder, RECONFLAB_WORKER="0"), "--version")
    assert r.returncode == 0 and r.stdout == f"reconflab {__version__}\n"
    assert list(folder.iterdir()) == []


def test_first_call_runs_in_process_and_starts_a_server(folder):
    env = worker_env(folder, RECONFLAB_WORKER_FIRST="local", RECONFLAB_WORKER_PRELOAD="0")
    assert reconflab(env, "--version").returncode == 0
    assert wait_for(lambda: any(folder.glob("*.sock")), 30)
    assert "run '--version'" not in log_text(folder)
    assert reconflab(env, "--version").returncode == 0
    assert "run '--version'" in log_text(folder)


def test_idle_server_exits(folder):
    env = worker_env(folder, RECONFLAB_WORKER_IDLE_S="0.3", RECONFLAB_WORKER_PRELOAD="0")
    assert reconflab(env, "--version").returncode == 0
    (pid_file,) = folder.glob("*.pid")
    pid = int(pid_file.read_text())
    assert wait_for(lambda: not alive(pid), 30)
    assert not any(folder.glob("*.sock")) and not pid_file.exists()


# --- The protocol (pipeline.client's docstring) against fake servers and by hand ---------

def frame(kind: bytes, value: int) -> bytes:
    return kind + value.to_bytes(4, "big", signed=True)


def dead_pid() -> int:
    """The pid of a process that has ended (the client waits for a stopped child's pid)."""
    p = subprocess.Popen(["true"])
    p.wait()
    return p.pid


@pytest.fixture
def fake(folder):
    """Start a FakeServer with the given replies where the client looks for its server."""
    servers = []
    env = worker_env(folder)

    def start(replies: list[bytes]) -> dict[str, str]:
        code = ("import sys; from pipeline.client import code_key, runtime_dir, server_files; "
                "print(server_files(runtime_dir(), code_key())['sock'])")
        sock = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                              text=True, check=True).stdout.strip()
        servers.append(FakeServer(sock, replies))
        return env

    yield start
    for server in servers:
        server.close()
    assert all(server.requests for server in servers)  # the client did talk to it


SIMULATE = ("simulate", str(SCENARIO), "--duration", "0.5", "--out", "s.csv")


@pytest.mark.parametrize("replies", [
    [b"P\x00\x00"],  # died inside the first frame
    [b"HTTP/1.1 400 Bad Request\r\n\r\n"],  # not this protocol
    [frame(b"R", 0)],  # refused
    [],  # closed at once
], ids=["mid-frame", "garbage", "refused", "closed"])
def test_before_start_the_command_runs_in_process(fake, tmp_path, replies):
    env = fake(replies)
    r = reconflab(env, *SIMULATE, cwd=tmp_path)
    assert (r.returncode, r.stderr) == (0, "")
    local = reconflab({**env, "RECONFLAB_WORKER": "0"}, *SIMULATE[:-1], "local.csv",
                      cwd=tmp_path)
    assert local.returncode == 0
    assert (tmp_path / "s.csv").read_bytes() == (tmp_path / "local.csv").read_bytes()


@pytest.mark.parametrize(("replies", "what"), [
    ([b"S\x00\x00"], "the connection closed inside a reply frame (3 of 5 bytes)"),
    ([b"S\x00\x00", frame(b"S", 0)], "unexpected reply b'S' 21248 (expected a status S 0..255)"),
    ([b"hello, world\n"], "unexpected reply b'h' 1701604463 (expected a status S 0..255)"),
    ([frame(b"S", 300)], "unexpected reply b'S' 300 (expected a status S 0..255)"),
    ([], "the command ended without a status"),
], ids=["mid-frame", "short-frame", "garbage", "status-range", "no-status"])
def test_after_start_one_error_and_nothing_written(fake, tmp_path, replies, what):
    env = fake([frame(b"P", dead_pid()), *replies])
    r = reconflab(env, *SIMULATE, cwd=tmp_path)
    assert (r.returncode, r.stdout) == (1, "")
    assert r.stderr == f"error: reconflab worker: {what}; the command was stopped\n"
    assert list(tmp_path.iterdir()) == []


def test_frames_in_pieces_are_joined(fake, tmp_path):
    p, s = frame(b"P", dead_pid()), frame(b"S", 7)
    env = fake([p[:1], p[1:3], p[3:] + s[:2], s[2:]])
    r = reconflab(env, *SIMULATE, cwd=tmp_path)
    assert (r.returncode, r.stdout, r.stderr) == (7, "", "")


def test_make_falls_back_or_fails_cleanly(fake, tmp_path):
    """make over the client: a server that breaks before the start is not noticed (the
    command runs in process); one that breaks after it fails the rule, and no target is
    left."""
    (tmp_path / "Makefile").write_text(
        ".DELETE_ON_ERROR:\n"
        f"s.csv:\n\t{sys.executable} -m pipeline.client {' '.join(SIMULATE[:-1])} $@\n")
    env = fake([frame(b"P", dead_pid()), b"S\x00"])
    env = {k: v for k, v in env.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    r = subprocess.run(["make", "--no-print-directory"], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 2 and r.stderr.startswith(
        "error: reconflab worker: the connection closed inside a reply frame (2 of 5 bytes)")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["Makefile"]


def raw_request(sock_path: Path, argv: list[str], cwd: Path, env: dict[str, str],
                first: int) -> tuple[socket.socket, int, int]:
    """Connect by hand and send a request whose first ``first`` bytes go alone; the
    connection and the read ends of the command's stdout and stderr."""
    out_r, out_w = os.pipe()
    err_r, err_w = os.pipe()
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(60)  # a frame the worker misread would leave the child running
    s.connect(str(sock_path))
    payload = marshal.dumps((argv, str(cwd), 0o022, os.nice(0), env))
    data = b"RQ" + len(payload).to_bytes(4, "big") + payload
    socket.send_fds(s, [data[:first]], [os.open(os.devnull, os.O_RDONLY), out_w, err_w])
    time.sleep(0.05)
    s.sendall(data[first:])
    os.close(out_w)
    os.close(err_w)
    return s, out_r, err_r


def read_replies(s: socket.socket) -> list[tuple[bytes, int]]:
    data = b""
    while chunk := s.recv(64):
        data += chunk
    return [(data[i:i + 1], int.from_bytes(data[i + 1:i + 5], "big", signed=True))
            for i in range(0, len(data), 5)]


def warm_socket(env: dict[str, str], path: Path) -> Path:
    """The warm server's socket, the server started again if it has idled out since."""
    assert reconflab(env, "--version").returncode == 0
    assert wait_for(lambda: any(path.glob("*.sock")), 60)
    (sock,) = path.glob("*.sock")
    return sock


def test_worker_reads_a_request_in_pieces(warm, tmp_path):
    env, path = warm
    sock = warm_socket(env, path)
    s, out_r, err_r = raw_request(sock, ["--version"], tmp_path, env, first=1)
    with s:
        replies = read_replies(s)
    assert [k for k, _ in replies[:2]] == [b"P", b"S"] and replies[1][1] == 0
    assert os.read(out_r, 1000) == f"reconflab {__version__}\n".encode()
    os.close(out_r)
    os.close(err_r)


@pytest.mark.parametrize("pieces", [
    [b"K", bytes([signal.SIGINT])],  # one signal frame in two reads
    [b"Zz"],  # not the protocol: the child stops as if its client were gone
], ids=["split", "garbage"])
def test_worker_signal_frames(warm, tmp_path, pieces):
    env, path = warm
    sock = warm_socket(env, path)
    argv = ["simulate", str(SCENARIO), "--duration", "500000", "--rate", "0.1", "--out",
            "long.csv"]
    s, out_r, err_r = raw_request(sock, argv, tmp_path, env, first=1 << 20)  # whole
    with s:
        data = s.recv(5)
        assert data[:1] == b"P"
        pid = int.from_bytes(data[1:5], "big", signed=True)
        time.sleep(0.2)  # computing (for seconds), not yet writing
        for piece in pieces:
            s.sendall(piece)
            time.sleep(0.05)
        assert read_replies(s)[0] == (b"S", 130)
    assert wait_for(lambda: not alive(pid), 15)
    assert "error: interrupted" in os.read(err_r, 10000).decode()
    os.close(out_r)
    os.close(err_r)
    assert not (tmp_path / "long.csv").exists()
