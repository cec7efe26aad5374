"""The process-wide result caches are bounded in bytes, whatever the settings tried."""

import numpy as np
from muscle_dashboard import runner

from muscle_core import Chain, simulate


def test_cache_evicts_oldest_entries_beyond_its_byte_budget():
    cache = runner._LRU(100, max_mb=1.0)
    block = 300_000  # bytes per entry: three fit in 1 MiB, four do not
    for k in range(5):
        cache.get(k, lambda: np.zeros(block // 8))
    assert len(cache) == 3 and cache.nbytes == 3 * block
    assert 0 not in cache and 1 not in cache and 4 in cache
    cache.get(2, lambda: None)  # a hit: 2 becomes the newest, 3 the oldest
    cache.get(5, lambda: np.zeros(block // 8))
    assert 3 not in cache and 2 in cache


def test_an_entry_larger_than_the_budget_is_returned_but_not_kept():
    cache = runner._LRU(10, max_mb=0.5)
    value = cache.get("big", lambda: {"a": np.zeros(100_000)})  # 800 kB
    assert value["a"].size == 100_000 and "big" not in cache and cache.nbytes == 0


def test_a_run_is_weighed_by_the_arrays_it_holds():
    run = simulate(Chain(segments=40, t_end=0.5, frames=11))
    expected = run.t.nbytes + run.stretch.nbytes + run.strain_rate.nbytes
    assert expected <= runner._nbytes(run) <= expected + 64 * 40 * 8


def test_a_new_setting_makes_its_linear_coefficients_once_and_reuses_its_muscle(monkeypatch):
    """The report and the spectrum share one linear_coefficients() (most of their cost),
    and a lambda_M move builds no new Muscle (the muscle's settings are unchanged)."""
    from muscle_core import Muscle, stability

    calls = []

    def counted(chain):
        calls.append(chain.lambda_m)
        return stability.linear_coefficients(chain)

    monkeypatch.setattr(runner, "linear_coefficients", counted)
    first = runner.Snapshot.of(1, Muscle(), Chain(lambda_m=1.2345))
    out = runner.compute(first)
    assert out.error is None and calls == [1.2345]
    second = runner.Snapshot.of(2, Muscle(), Chain(lambda_m=1.2346))
    assert second.build().muscle is first.build().muscle
    assert second.build().muscle.chi_bm == Muscle().chi_bm
