"""The pipeline's engine (pipeline/core/engine.py): the same results in item order in this
process, on forked workers and on a Dask LocalCluster; the first failure in item order with
its type; the shared value inherited by forked workers (it need not pickle) and sent to each
Dask worker once, not once per task; a killed local worker is an error, not a hang."""

from __future__ import annotations

import os
import signal
import time

import pytest

from pipeline.core.engine import DaskEngine, LocalEngine, fork_map
from pipeline.core.errors import CompareError, PipelineError

UNPICKLED = []  # one entry each time a Counted is unpickled (the Dask workers run here)


class Counted:
    """A shared value that counts its unpicklings."""

    def __init__(self, factor: int) -> None:
        self.factor = factor

    def __setstate__(self, state: dict) -> None:
        UNPICKLED.append(1)
        self.__dict__.update(state)


def _scaled(shared, x: int) -> tuple[int, int]:
    return shared.factor * x, os.getpid()


def _lambda_shared(shared, x: int) -> int:
    return shared(x)


def _fail_at_2_and_5(shared, x: int) -> int:
    if x in (2, 5):
        raise CompareError(f"f{x}.json", "broken")
    return x


def _nested(shared, x: int) -> tuple[int, int]:
    with LocalEngine(2).session(Counted(x)) as s:
        return s.workers, sum(v for v, _ in s.map(_scaled, [1, 2]))


def test_forked_workers_inherit_an_unpicklable_shared_value_and_keep_the_order():
    with LocalEngine(2).session(lambda x: 3 * x) as s:
        assert s.workers == 2
        assert s.map(_lambda_shared, list(range(10))) == [3 * x for x in range(10)]
    with LocalEngine(2).session(Counted(2)) as s:
        out = s.map(_scaled, list(range(10)))
        arrived = sorted(i for i, _ in s.unordered(_scaled, list(range(10))))
    assert [v for v, _ in out] == [2 * x for x in range(10)]
    assert os.getpid() not in {pid for _, pid in out}
    assert arrived == list(range(10))


def test_one_worker_or_a_nested_session_runs_in_this_process():
    with LocalEngine(1).session(Counted(1)) as s:
        assert s.workers == 1 and {pid for _, pid in s.map(_scaled, [1, 2])} == {os.getpid()}
    with LocalEngine(2).session(None) as s:
        assert s.map(_nested, [1, 2]) == [(1, 3), (1, 6)]  # in a worker: no second pool


@pytest.mark.parametrize("workers", [1, 2])
def test_the_first_failure_in_item_order_is_raised_with_its_type(workers):
    with LocalEngine(workers).session(None) as s, \
            pytest.raises(CompareError, match=r"^f2\.json: broken$"):
        s.map(_fail_at_2_and_5, list(range(8)))


def test_fork_map_is_a_session_over_the_items():
    assert fork_map(lambda x: x + 1, range(5), workers=2) == [1, 2, 3, 4, 5]
    assert fork_map(lambda x: x, [], workers=2) == []


def test_dask_gives_the_same_results_and_gets_the_shared_value_once_per_worker(dask_cluster):
    local = LocalEngine(1).session(Counted(3))
    with local as s:
        expected = [v for v, _ in s.map(_scaled, list(range(20)))]
    UNPICKLED.clear()
    with DaskEngine(dask_cluster.scheduler_address) as engine, \
            engine.session(Counted(3)) as s:
        assert s.workers == 2
        out = s.map(_scaled, list(range(20)))
        again = s.map(_scaled, list(range(20)))
        with pytest.raises(CompareError, match=r"^f2\.json: broken$"):
            s.map(_fail_at_2_and_5, list(range(8)))
    assert [v for v, _ in out] == [v for v, _ in again] == expected
    assert 1 <= len(UNPICKLED) <= 2, UNPICKLED  # 40 tasks, one copy per worker


def test_a_dask_engine_must_be_opened_first():
    with pytest.raises(RuntimeError, match="open the Dask engine"):
        DaskEngine("tcp://127.0.0.1:9").session(None)


def _killed_at_3(shared, x: int) -> int:
    if x == 3:
        os.kill(os.getpid(), signal.SIGKILL)
    return x


def test_a_local_worker_killed_by_the_system_is_one_error_not_a_hang():
    t0 = time.monotonic()
    with LocalEngine(2).session(None) as s, \
            pytest.raises(PipelineError, match="a worker process of the local engine died"):
        s.map(_killed_at_3, list(range(6)))
    assert time.monotonic() - t0 < 60
    with LocalEngine(2).session(None) as s:  # the next session works
        assert s.map(_killed_at_3, [0, 1, 2]) == [0, 1, 2]
