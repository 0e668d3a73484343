"""The pipeline's process pool: spawned workers (macOS and Windows have no fork), which see the
parent's environment but none of its module state."""

from __future__ import annotations

from impact_lfd import pipeline


def _global_seen_by_worker():
    from impact_lfd import pipeline as p

    return getattr(p, "_TEST_GLOBAL", None)


def test_the_pool_spawns_its_workers(monkeypatch):
    # set before the first submit, which starts the worker: a forked one would see it
    monkeypatch.setattr(pipeline, "_TEST_GLOBAL", "set in the parent", raising=False)
    with pipeline.make_pool(1) as pool:
        assert pool._mp_context.get_start_method() == "spawn"
        assert pool.submit(_global_seen_by_worker).result() is None
