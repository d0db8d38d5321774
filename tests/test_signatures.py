"""Content signatures of the files the make rules read (pipeline.rules.signatures): a
signature changes exactly when its file's bytes do, whatever the file's mtime."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pytest

from pipeline.rules import signatures as sg


@pytest.fixture
def tree(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "raw").mkdir()
    (tmp_path / "raw/a.bag").write_bytes(b"one")
    os.utime(tmp_path / "raw/a.bag", ns=(10**18, 10**18))  # long before "now" below
    return tmp_path


NOW = 2 * 10**18


def sig(path: str) -> str:
    return Path(sg.signature_path("processed", path)).read_text()


def test_a_signature_is_sha256sums_line_and_changes_with_the_bytes_only(tree):
    assert sg.refresh("processed", ["raw/a.bag"], now_ns=NOW) == [
        "processed/.signatures/raw/a.bag.sha256"]
    assert sig("raw/a.bag") == f"{hashlib.sha256(b'one').hexdigest()}  raw/a.bag\n"
    os.utime("raw/a.bag", ns=(10**18 + 5, 10**18 + 5))  # touched, same bytes
    assert sg.refresh("processed", ["raw/a.bag"], now_ns=NOW) == []
    Path("raw/a.bag").write_bytes(b"two")  # same size
    os.utime("raw/a.bag", ns=(10**18 + 5, 10**18 + 5))  # and the mtime it had
    # the memo's (size, mtime) match: trusted, not re-hashed (what make relies on: a change
    # always moves the mtime unless it is restored on purpose)
    assert sg.refresh("processed", ["raw/a.bag"], now_ns=NOW) == []
    os.utime("raw/a.bag", ns=(10**18 + 6, 10**18 + 6))
    assert sg.refresh("processed", ["raw/a.bag"], now_ns=NOW) == [
        "processed/.signatures/raw/a.bag.sha256"]
    assert sig("raw/a.bag").startswith(hashlib.sha256(b"two").hexdigest())


def test_a_hash_taken_in_the_files_clock_tick_is_not_trusted(tree):
    mtime = os.stat("raw/a.bag").st_mtime_ns
    sg.refresh("processed", ["raw/a.bag"], now_ns=mtime + 1)  # hashed right after a write
    Path("raw/a.bag").write_bytes(b"owt")  # rewritten within the same tick: same stat
    os.utime("raw/a.bag", ns=(mtime, mtime))
    assert sg.refresh("processed", ["raw/a.bag"], now_ns=NOW) == [
        "processed/.signatures/raw/a.bag.sha256"]  # hashed again, the change seen
    memo = json.loads(Path("processed/.signatures/stat.json").read_text())
    assert memo["raw/a.bag"][0] == [3, mtime]  # now trusted


def test_a_folder_is_signed_by_its_files_names_and_bytes(tree):
    Path("raw/d").mkdir()
    Path("raw/d/x").write_text("1")
    sg.refresh("processed", ["raw/d"], now_ns=NOW)
    first = sig("raw/d")
    Path("raw/d/y").write_text("")  # a new (empty) file changes it
    assert sg.refresh("processed", ["raw/d"], now_ns=NOW + 1) != []
    assert sig("raw/d") != first


def test_a_missing_file_loses_its_signature_and_check_writes_nothing(tree):
    sg.refresh("processed", ["raw/a.bag"], now_ns=NOW)
    before = {p: p.read_bytes() for p in Path("processed").rglob("*") if p.is_file()}
    os.unlink("raw/a.bag")
    assert sg.main(["processed", "--check", "raw/a.bag"]) == 0
    assert {p: p.read_bytes() for p in Path("processed").rglob("*") if p.is_file()} == before
    assert sg.refresh("processed", ["raw/a.bag"], now_ns=NOW) == [
        "processed/.signatures/raw/a.bag.sha256"]
    assert not Path("processed/.signatures/raw/a.bag.sha256").exists()


def test_the_first_signatures_are_as_old_as_their_files(tree):
    """So that outputs built before signatures existed stay up to date."""
    sg.refresh("processed", ["raw/a.bag"], now_ns=NOW)
    assert os.stat(sg.signature_path("processed", "raw/a.bag")).st_mtime_ns == 10**18
    Path("raw/b").write_text("b")
    os.utime("raw/b", ns=(10**18, 10**18))
    sg.refresh("processed", ["raw/a.bag", "raw/b"], now_ns=NOW)
    # a later new signature is as new as its writing (its consumers were never built)
    assert os.stat(sg.signature_path("processed", "raw/b")).st_mtime_ns > 10**18


def test_signature_names_are_safe_and_distinct_for_hostile_paths():
    import re

    from pipeline.rules.signatures import signature_path

    paths = ["raw/lab/my file $x #1 it's%.csv", "raw/lab/my file $x #1 it_s%.csv",
             "raw/lab/../../etc/passwd", "raw/n\u00f6n-ascii \u00f8/a.bag", "/abs/x y.toml"]
    sigs = [signature_path("processed", p) for p in paths]
    assert len(set(sigs)) == len(sigs)
    for sig in sigs:
        assert sig.startswith("processed/.signatures/") and "/../" not in sig
        for part in sig.split("/"):
            assert re.fullmatch(r"[A-Za-z0-9_.+-]+", part), sig
    assert signature_path("processed", "raw/demo/hydrostatic_1.bag") == \
        "processed/.signatures/raw/demo/hydrostatic_1.bag.sha256"
