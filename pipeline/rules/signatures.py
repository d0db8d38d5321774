"""Content signatures of the files the make rules read from outside processed/ (raw files,
scenarios, module and vehicle parameter files, thrust-fit documents), so that make rebuilds
by content, not by time stamp.

Each such file ``F`` has a signature ``processed/.signatures/F.sha256`` (sha256sum's format,
``<hex>  F``); the rules make ``F``'s consumers depend on the signature instead of on ``F``.
The Makefile runs this script once as it reads the rules (one process, standard library
only, so it starts in ~20 ms)::

    python3 -I -S pipeline/rules/signatures.py processed            # refresh
    python3 -I -S pipeline/rules/signatures.py processed --check    # print the stale ones

A signature is rewritten only when the file's SHA-256 changed, so a touched but unchanged
file rebuilds nothing. A file is hashed again only when its (size, mtime in ns) differ from
those recorded at its last hash (``processed/.signatures/stat.json``) or when that hash was
taken less than :data:`RACY_NS` after the file's mtime (a write in the same clock tick would
not change the mtime). The first signatures of a tree (no stat.json yet) take their files'
own mtimes, so that outputs built before signatures existed stay up to date; later a new
signature is as new as its writing. A missing or unreadable file loses its
signature, so that its consumers run and report it. ``--check`` (for ``make -n``/``-q``)
writes nothing and prints the signatures that a refresh would rewrite or remove.

The list of signed files, one path per line, is ``processed/.signatures/files``, written by
``reconflab rules``. raw/ is only read.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Iterable

# hashlib, tempfile and contextlib are imported where used: a make with nothing to do only
# stats the files, and this process's start is part of every make's time.

SIGNATURES_DIR = ".signatures"
LIST_NAME = "files"
MEMO_NAME = "stat.json"
SUFFIX = ".sha256"
#: A hash taken less than this after the file's mtime is not trusted for the next make.
RACY_NS = 2_000_000_000
BLOCK = 1 << 20


_SAFE_CHARS = frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_.+-")


def _safe_part(part: str) -> bool:
    return part not in ("", ".", "..") and all(c in _SAFE_CHARS for c in part)


def signature_path(processed: str, path: str) -> str:
    """The signature file of ``path`` (relative to the project root, or absolute).

    It mirrors the path below processed/.signatures when every name in it is safe on disk
    and in make (letters, digits, ``_ . + -``); otherwise each name has its other characters
    replaced by ``_`` (``..`` by ``_up``) and the file's name ends in a hash of the whole
    path, so that two paths never share a signature and nothing leaves the folder."""
    rel = path if not path.startswith("/") else "_abs" + path
    parts = rel.split("/")
    if all(_safe_part(p) for p in parts):
        return f"{processed}/{SIGNATURES_DIR}/{rel}{SUFFIX}"
    import hashlib

    safe = ["_up" if p == ".." else "".join(c if c in _SAFE_CHARS else "_" for c in p)
            for p in parts if p not in ("", ".")]
    safe[-1] += "-" + hashlib.sha256(path.encode()).hexdigest()[:16]
    return f"{processed}/{SIGNATURES_DIR}/{'/'.join(safe)}{SUFFIX}"


def list_path(processed: str) -> str:
    """The list of signed files, written by ``reconflab rules``."""
    return f"{processed}/{SIGNATURES_DIR}/{LIST_NAME}"


def _files_below(folder: str) -> list[str]:
    found = []
    for top, dirs, names in os.walk(folder):
        dirs.sort()
        found += [os.path.join(top, n) for n in sorted(names)]
    return found


def stat_key(path: str) -> list[object] | None:
    """What says a file may have changed: [size, mtime_ns] (for a folder, those of every file
    below it with its name, and the folder's own mtime); None when it cannot be read."""
    try:
        st = os.stat(path)
        if not os.path.isdir(path):
            return [st.st_size, st.st_mtime_ns]
        key: list[object] = [st.st_mtime_ns]
        for f in _files_below(path):
            s = os.stat(f)
            key.append([os.path.relpath(f, path), s.st_size, s.st_mtime_ns])
        return key
    except OSError:
        return None


def _newest_ns(key: list[object]) -> int:
    first, *rest = key
    if len(rest) == 1 and isinstance(first, int) and isinstance(rest[0], int):
        return rest[0]  # a file: [size, mtime_ns]
    # a folder: [mtime_ns, [name, size, mtime_ns], ...]
    times = [first, *(k[2] for k in rest if isinstance(k, list))]
    return max(t for t in times if isinstance(t, int))


def _file_digest(path: str) -> str:
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(BLOCK):
            h.update(block)
    return h.hexdigest()


def digest(path: str) -> str:
    """SHA-256 of a file's bytes; for a folder, of the names and digests of its files."""
    if not os.path.isdir(path):
        return _file_digest(path)
    import hashlib

    h = hashlib.sha256()
    for f in _files_below(path):
        h.update(f"{os.path.relpath(f, path)}\0{_file_digest(f)}\n".encode())
    return h.hexdigest()


def _read(path: str) -> str | None:
    try:
        with open(path, encoding="utf-8") as fh:
            return fh.read()
    except (OSError, UnicodeDecodeError):
        return None


def _write_atomic(path: str, text: str) -> None:
    """Write ``text`` to ``path`` through a hidden temporary file renamed into place (the
    naming of pipeline.core.io's atomic writes)."""
    import contextlib
    import tempfile

    folder, name = os.path.split(path)
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{name}.{os.getpid()}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def listed_files(processed: str) -> list[str]:
    """The signed files as ``reconflab rules`` last listed them (none before that)."""
    text = _read(list_path(processed))
    return [line for line in (text or "").splitlines() if line]


def refresh(processed: str, files: Iterable[str], write: bool = True,
            now_ns: int | None = None) -> list[str]:
    """Bring the signatures of ``files`` up to date with their content.

    Returns:
        the signature files rewritten or removed (with ``write=False``: that would be).
    """
    memo_file = f"{processed}/{SIGNATURES_DIR}/{MEMO_NAME}"
    memo_text = _read(memo_file)
    try:
        memo = json.loads(memo_text or "{}")
        if not isinstance(memo, dict):
            memo = {}
    except ValueError:
        memo = {}
    new_memo = dict(memo)
    changed: list[str] = []
    for path in files:
        sig = signature_path(processed, path)
        key = stat_key(path)
        old = _read(sig)
        entry = memo.get(path)
        if key is None:  # missing or unreadable: its consumers run and say so
            new_memo.pop(path, None)
            if old is not None or os.path.lexists(sig):
                changed.append(sig)
                if write:
                    os.unlink(sig)
            continue
        if (isinstance(entry, list) and len(entry) == 3 and entry[0] == key
                and old == f"{entry[1]}  {path}\n"):
            continue  # unchanged since a trusted hash
        stamp = now_ns if now_ns is not None else time.time_ns()
        try:
            text = f"{digest(path)}  {path}\n"
        except OSError:
            new_memo.pop(path, None)
            if old is not None:
                changed.append(sig)
                if write:
                    os.unlink(sig)
            continue
        trusted = _newest_ns(key) < stamp - RACY_NS
        new_memo[path] = [key, text.split()[0], stamp] if trusted else [None, None, stamp]
        if old == text:
            continue
        changed.append(sig)
        if write:
            _write_atomic(sig, text)
            if memo_text is None:  # the first signatures: as old as their files (docstring)
                mtime = _newest_ns(key)
                os.utime(sig, ns=(mtime, mtime))
    if write and new_memo != memo:
        _write_atomic(memo_file, json.dumps(new_memo, sort_keys=True) + "\n")
    return changed


def _make_word(path: str) -> str:
    return path.replace("$", "$$").replace(" ", "\\ ").replace(":", "\\:").replace("#", "\\#")


def main(argv: list[str]) -> int:
    """``signatures.py PROCESSED [--check] [FILE ...]`` (no FILE: the listed ones)."""
    args = [a for a in argv if a != "--check"]
    if not args:
        print("usage: signatures.py PROCESSED [--check] [FILE ...]", file=sys.stderr)
        return 2
    processed, files = args[0], args[1:] or listed_files(args[0])
    check = "--check" in argv
    stale = refresh(processed, files, write=not check)
    if check:
        print(" ".join(_make_word(s) for s in stale))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
