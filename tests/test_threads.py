"""The ordered, bounded thread map of the ingest stage."""

from __future__ import annotations

import threading
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.core.errors import PipelineError
from pipeline.core.threads import ordered_map, usable_cpus


@settings(max_examples=30, deadline=None)
@given(delays=st.lists(st.integers(0, 3), max_size=12), workers=st.integers(1, 4))
def test_results_come_in_input_order(delays: list[int], workers: int) -> None:
    def slow(i: int) -> int:
        time.sleep(delays[i] / 1000)  # later items may finish first
        return i * i

    assert list(ordered_map(slow, range(len(delays)), workers)) == [i * i for i in range(len(delays))]


def test_at_most_workers_items_are_drawn_ahead() -> None:
    drawn: list[int] = []

    def items():
        for i in range(20):
            drawn.append(i)
            yield i

    results = ordered_map(lambda i: i, items(), workers=3)
    for k, value in enumerate(results):
        assert value == k
        assert len(drawn) <= k + 1 + 3  # the consumed ones, the next, and 3 in flight


def test_an_error_is_raised_where_its_result_is_due() -> None:
    def fail_at_3(i: int) -> int:
        if i == 3:
            raise ValueError("item 3")
        return i

    got = []
    with pytest.raises(ValueError, match="item 3"):
        for value in ordered_map(fail_at_3, range(10), workers=2):
            got.append(value)
    assert got == [0, 1, 2]


def test_one_worker_runs_in_the_callers_thread() -> None:
    names = list(ordered_map(lambda _: threading.current_thread().name, range(3), workers=1))
    assert names == [threading.current_thread().name] * 3


def test_closing_early_leaves_no_threads() -> None:
    before = threading.active_count()
    results = ordered_map(lambda i: time.sleep(0.002) or i, range(50), workers=3)
    assert next(results) == 0
    results.close()  # pending work cancelled, the pool shut down
    assert threading.active_count() == before


def test_usable_cpus_is_positive() -> None:
    assert usable_cpus() >= 1


def test_the_environment_caps_the_threads(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("RECONFLAB_THREADS", "1")
    assert usable_cpus() == 1
    names = list(ordered_map(lambda _: threading.current_thread().name, range(3)))
    assert names == [threading.current_thread().name] * 3
    monkeypatch.setenv("RECONFLAB_THREADS", "999")
    assert usable_cpus() >= 1


@pytest.mark.parametrize("value", ["0", "two", "-1", "1.5"])
def test_a_bad_thread_cap_is_named(monkeypatch: pytest.MonkeyPatch, value: str) -> None:
    monkeypatch.setenv("RECONFLAB_THREADS", value)
    with pytest.raises(PipelineError, match=r"RECONFLAB_THREADS: must be a whole number >= 1"):
        usable_cpus()
