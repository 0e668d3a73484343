"""reproduce and the seed sweep on the executors of impact_lfd.executors (the sweep's)."""

from __future__ import annotations

from pathlib import Path

import pytest

from impact_lfd.errors import InputError
from impact_lfd.executors import Backend, ModelBlob, load_blob
from impact_lfd.params import Params


class _Recorder:
    """An executor that records what is submitted and runs nothing."""

    def __init__(self):
        self.calls = []

    def submit(self, fn, *args):
        from concurrent.futures import Future

        self.calls.append((fn, args))
        return Future()


def _paths(obj) -> list:
    if isinstance(obj, Path):
        return [obj]
    if isinstance(obj, (list, tuple)):
        return [p for x in obj for p in _paths(x)]
    if isinstance(obj, dict):
        return [p for x in obj.values() for p in _paths(x)]
    return []


def test_reproduce_executions_carry_the_models_bytes_not_a_path(model_file, tmp_path):
    from impact_lfd.pipeline import _execution_job, _Run

    r = _Run(tmp_path, 0, Params(), False)
    ex = _Recorder()
    r.backend, r.model_blob = Backend(ex, "recorder", 1), ModelBlob.from_path(model_file)
    plan = [("nominal", "rs", "mujoco"), ("nominal", "classical", "ode")]
    futs = r._submit_executions(ex, plan)
    assert len(futs) == 2 and {fn for fn, _ in ex.calls} == {_execution_job}
    for _, args in ex.calls:
        assert isinstance(args[0], ModelBlob) and args[0].data == Path(model_file).read_bytes()
        assert not _paths(args), args                       # nothing that names a file on this machine


def test_reproduce_refuses_a_backend_without_this_machines_files(tmp_path):
    from impact_lfd.pipeline import reproduce

    with pytest.raises(InputError, match="do not share this machine's files"):
        reproduce(tmp_path / "r", backend=Backend(_Recorder(), "dask", 2, shared_fs=False))
    assert not (tmp_path / "r").exists()


def test_load_blob_without_the_disk_cache_writes_nothing_there(model_file, tmp_path, monkeypatch):
    import impact_lfd.executors as ex

    monkeypatch.setenv("IMPACT_LFD_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(ex, "_MODELS", {})
    blob = ModelBlob.from_path(model_file)
    m = load_blob(blob, disk=False)
    assert m.promps and not (tmp_path / "cache").exists()
    assert load_blob(blob) is m                              # once per process, by hash
    bad = ModelBlob("0" * 64, blob.data)
    with pytest.raises(InputError, match="do not match their hash"):
        load_blob(bad, disk=False)


def test_backend_for_checks_workers_and_dask_together():
    from impact_lfd.executors import backend_for

    with pytest.raises(InputError, match="--workers must be an integer >= 1"):
        backend_for(0)
    with pytest.raises(InputError, match="with --dask the cluster's workers"):
        backend_for(2, "tcp://127.0.0.1:1")
