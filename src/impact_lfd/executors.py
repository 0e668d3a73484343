"""The executors every parallel command submits its jobs to: spawned local processes or a dask cluster.

``impact-lfd sweep``, ``reproduce`` and the seed sweep (:func:`impact_lfd.pipeline.seed_sweep`,
``scripts/seed_sweep.py``) all submit their jobs to a :class:`Backend`: a
:class:`concurrent.futures.Executor` and how to hand it a model.

* :func:`local_backend`: ``workers`` spawned processes (:func:`make_pool`; no fork, so nothing is
  inherited but the environment), each with one BLAS thread (:func:`worker_init`).
* :func:`dask_backend`: the workers of an existing ``dask.distributed`` scheduler (the ``cluster``
  extra); a job pins BLAS itself (:func:`pin_blas`: dask runs no initializer of ours).
* :func:`local_cluster`: a ``dask.distributed.LocalCluster`` on this machine whose workers run with
  :data:`DASK_COMPUTE_CONFIG` (dask's periodic housekeeping slowed down for jobs that hold the GIL);
  :func:`dask_compute_env` gives the same settings as environment variables for ``dask worker``.

A job carries a learned model as a :class:`ModelBlob` (the file's bytes and their SHA-256), never a
path that only one machine has; a worker loads each model once (:func:`load_blob`).

This module imports neither numpy nor anything that does (a spawned worker imports it under the
pinned BLAS environment).
"""

from __future__ import annotations

import hashlib
import os
import socket
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from impact_lfd.errors import InputError

#: schemes a dask.distributed address may have
DASK_SCHEMES = ("tcp", "tls", "inproc", "ucx", "ws", "wss")

#: dask settings for workers that run compute-bound jobs of a few hundred milliseconds holding the GIL
#: (a sweep's runs). With dask's defaults each worker process wakes about 160 times a second for its
#: own housekeeping, and on a machine with as many workers as cores each wake-up takes the core (and
#: the GIL) from a run, so that a run takes longer there than in a local process (measured beside
#: these settings by ``scripts/bench_sweep.py``: README *Runs per minute*). Each setting keeps its
#: feature, less often (the dashboard's task profiles are off); none changes a result.
DASK_COMPUTE_CONFIG: dict[str, Any] = {
    # the statistical profiler: samples the task thread's stack every 10 ms (a GIL hand-over each time)
    "distributed.worker.profile.enabled": False,
    # the event loop's latency tick: default every 20 ms
    "distributed.admin.tick.interval": "1s",
    # the memory monitor (psutil): default every 100 ms
    "distributed.worker.memory.monitor-interval": "1s",
    # the CPU / memory / network monitor (psutil): default every 500 ms
    "distributed.admin.system-monitor.interval": "5s",
}


def dask_compute_env() -> dict[str, str]:
    """:data:`DASK_COMPUTE_CONFIG` as the environment variables ``dask worker`` reads
    (``DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False``, ...)."""
    return {"DASK_" + k.upper().replace(".", "__").replace("-", "_"): str(v)
            for k, v in DASK_COMPUTE_CONFIG.items()}


# --------------------------------------------------------------------------
# the model travels as bytes, cached by content hash


@dataclass(frozen=True)
class ModelBlob:
    """A model file's bytes and their SHA-256: what a job carries instead of a path."""

    sha256: str
    data: bytes

    @classmethod
    def from_path(cls, path) -> ModelBlob:
        path = Path(path)
        if not path.is_file():
            raise InputError(f"model file {path} does not exist")
        data = path.read_bytes()
        return cls(hashlib.sha256(data).hexdigest(), data)


def cache_dir() -> Path:
    """The default cache: ``$IMPACT_LFD_CACHE``, else ``~/.cache/impact-lfd`` (content-addressed files only:
    model files by their hash, timing calibrations, and the demonstrations and learned models of
    :mod:`impact_lfd.cache`)."""
    return Path(os.environ.get("IMPACT_LFD_CACHE") or Path.home() / ".cache" / "impact-lfd")


_MODELS: dict[str, Any] = {}
_MODELS_MAX = 4


def load_blob(blob: ModelBlob, disk: bool = True, loader=None):
    """The learned model of ``blob``, loaded once per process (kept in memory by its hash).

    ``disk``: the file is kept in :func:`cache_dir` ``/models/HASH.npz`` (written atomically); without,
    it goes to a private temporary file, removed once loaded (``--no-cache``). ``loader``: path -> model
    (default the planar :func:`impact_lfd.learning.load_model`; another task's model file has its own).
    """
    if loader is None:
        from impact_lfd.learning import load_model as loader
    load_model = loader

    m = _MODELS.get(blob.sha256)
    if m is not None:
        return m
    if hashlib.sha256(blob.data).hexdigest() != blob.sha256:
        raise InputError("the model bytes do not match their hash (corrupted in transit)")
    if disk:
        d = cache_dir() / "models"
        d.mkdir(parents=True, exist_ok=True)
        p = d / f"{blob.sha256}.npz"
        if not p.exists():
            tmp = d / f".{blob.sha256}.{os.getpid()}.tmp"
            tmp.write_bytes(blob.data)
            os.replace(tmp, p)
        m = load_model(p)
    else:
        fd, name = tempfile.mkstemp(suffix=".npz", prefix="impact-lfd-model-")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(blob.data)
            m = load_model(name)
        finally:
            os.unlink(name)
    if len(_MODELS) >= _MODELS_MAX:
        _MODELS.pop(next(iter(_MODELS)))
    _MODELS[blob.sha256] = m
    return m


# --------------------------------------------------------------------------
# the workers

_PINNED = None


def pin_blas() -> None:
    """One BLAS thread in this process (dask workers run no initializer of ours); a job calls it first."""
    global _PINNED
    if _PINNED is None:
        from impact_lfd import _blas

        _blas.pin_env()
        _PINNED = _blas.limited()


def worker_init() -> None:
    """Initializer of the local pool: one BLAS thread; Ctrl-C is the parent's to handle (the
    workers finish their job and exit when the pool shuts down)."""
    import signal

    from impact_lfd._blas import worker_init as blas_init

    blas_init()
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def make_pool(workers: int, initializer=None):
    """A process pool of ``workers`` spawned processes (no fork: macOS and Windows have none,
    and nothing is inherited but the environment), each with one BLAS thread.

    ``initializer`` (a top-level function) replaces :func:`impact_lfd._blas.worker_init`; it
    must call it."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from impact_lfd._blas import worker_init as blas_init

    return ProcessPoolExecutor(max_workers=max(1, workers), mp_context=mp.get_context("spawn"),
                               initializer=initializer or blas_init)


# --------------------------------------------------------------------------
# executors


@dataclass
class Backend:
    """An executor and how to hand it the model.

    Attributes:
        executor: a :class:`concurrent.futures.Executor`.
        kind: ``"processes"`` or ``"dask"`` (or a caller's label).
        workers: how many jobs run at once.
        put: model blob -> what the jobs receive (the blob, or a dask future of it).
        close: shuts everything down (cancelling what has not run).
        shared_fs: the workers see this machine's files (local processes): jobs that write into an output
            folder (``reproduce``'s figures and cross-validation) need it.
        note: a line for the user about these workers (dask workers on dask's default housekeeping), or None.
    """

    executor: Any
    kind: str
    workers: int
    put: Any = None
    close: Any = None
    shared_fs: bool = True
    note: str | None = None

    def ref(self, blob: ModelBlob):
        return self.put(blob) if self.put else blob

    def shutdown(self) -> None:
        if self.close:
            self.close()

    def __enter__(self) -> Backend:
        return self

    def __exit__(self, *exc) -> None:
        self.shutdown()


def _shutdown(executor) -> None:
    try:
        executor.shutdown(wait=False, cancel_futures=True)
    except TypeError:  # dask's ClientExecutor: wait=False cancels
        executor.shutdown(wait=False)


def default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


def local_backend(workers: int | None = None) -> Backend:
    """``workers`` spawned processes (default: every core this process may use), one BLAS thread each."""
    n = workers or default_workers()
    pool = make_pool(n, initializer=worker_init)
    return Backend(pool, "processes", n, close=lambda: _shutdown(pool))


def check_dask_address(address: str) -> str:
    """``--dask``: ``SCHEME://HOST:PORT`` with a dask.distributed scheme, or ``HOST:PORT`` (tcp)."""
    a = (address or "").strip()
    if "://" in a:
        scheme, rest = a.split("://", 1)
        if scheme not in DASK_SCHEMES:
            raise InputError(f"--dask {address!r}: {scheme!r} is not a dask.distributed scheme; give "
                             f"tcp://HOST:PORT (or {', '.join(s + '://' for s in DASK_SCHEMES[1:])})")
    else:
        scheme, rest = "tcp", a
    if scheme != "inproc":
        host, _, port = rest.rpartition(":")
        if not host or not port.isdigit():
            raise InputError(f"--dask {address!r}: give the scheduler as tcp://HOST:PORT, e.g. tcp://127.0.0.1:8786")
    return f"{scheme}://{rest}"


def _distributed(what: str):
    """The ``distributed`` module, or InputError saying how to install it (``what`` needs it)."""
    try:
        import distributed
    except ImportError:
        raise InputError(f"{what} needs dask.distributed, which is not installed: pip install -e \".[cluster]\" "
                         "(or pip install \"dask[distributed]\")") from None
    return distributed


def dask_backend(address: str, timeout: float = 10.0) -> Backend:
    """The workers of the ``dask.distributed`` scheduler at ``address``; InputError if it cannot be used."""
    address = check_dask_address(address)
    distributed = _distributed("--dask")
    import logging

    quiet = [logging.getLogger(n) for n in ("distributed", "distributed.comm", "distributed.client")]
    levels = [lg.level for lg in quiet]
    for lg in quiet:
        lg.setLevel(logging.CRITICAL)
    try:
        client = distributed.Client(address, timeout=timeout, set_as_default=False)
    except Exception as e:
        raise InputError(f"--dask {address}: no dask scheduler answered within {timeout:g} s "
                         f"({type(e).__name__})") from None
    finally:
        for lg, lv in zip(quiet, levels, strict=True):
            lg.setLevel(lv)
    info = client.scheduler_info()
    workers = sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values())
    if workers < 1:
        client.close()
        raise InputError(f"--dask {address}: the scheduler has no workers")
    ex = client.get_executor(pure=False)
    try:                                        # advice only: a worker that cannot answer is left out
        note = compute_config_note(client.run(worker_config, on_error="ignore"))
    except Exception:
        note = None

    def close():
        _shutdown(ex)
        client.close()

    return Backend(ex, "dask", workers, put=lambda b: client.scatter(b, broadcast=True), close=close,
                   shared_fs=False, note=note)


def worker_config() -> dict[str, Any]:
    """This process's values of the :data:`DASK_COMPUTE_CONFIG` keys (run on each dask worker)."""
    import dask

    return {k: dask.config.get(k, None) for k in DASK_COMPUTE_CONFIG}


def compute_config_note(configs: dict[str, dict[str, Any]]) -> str | None:
    """The line to print when some dask workers (``{address: worker_config()}``) do not run with
    :data:`DASK_COMPUTE_CONFIG`; None when all do."""
    off = sorted(a for a, c in configs.items() if c != DASK_COMPUTE_CONFIG)
    if not off:
        return None
    return (f"{len(off)} of {len(configs)} dask workers run dask's default housekeeping, which slows GIL-holding "
            "runs; start them with impact_lfd.executors.dask_compute_env() (README, Scaling out)")


def local_cluster(n_workers: int = 2, config: dict[str, Any] | None = None, **kwargs: Any):
    """A ``dask.distributed.LocalCluster`` for :func:`dask_backend`: ``n_workers`` processes of one thread,
    on the loopback interface only, no dashboard, the workers started under ``config`` (default
    :data:`DASK_COMPUTE_CONFIG`; ``{}`` for dask's defaults). ``kwargs`` go to ``LocalCluster``.
    Close it (or use it as a context manager) when done."""
    distributed = _distributed("a LocalCluster")
    import dask

    opts = dict(n_workers=n_workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                dashboard_address=None)
    opts.update(kwargs)
    # the nannies copy the configuration in force when they are created into their workers
    with dask.config.set(DASK_COMPUTE_CONFIG if config is None else config):
        return distributed.LocalCluster(**opts)


def backend_for(workers: int | None = None, dask: str | None = None, dask_timeout: float = 10.0) -> Backend:
    """``--workers K`` local processes, or the ``--dask ADDRESS`` scheduler's workers (not both)."""
    if workers is not None and (not isinstance(workers, int) or isinstance(workers, bool) or workers < 1):
        raise InputError(f"--workers must be an integer >= 1, got {workers!r}")
    if workers is not None and dask:
        raise InputError("--workers sets local processes; with --dask the cluster's workers run the jobs")
    return dask_backend(dask, dask_timeout) if dask else local_backend(workers)


__all__ = ["ModelBlob", "Backend", "cache_dir", "load_blob", "pin_blas", "worker_init", "make_pool",
           "local_backend", "dask_backend", "backend_for", "check_dask_address", "default_workers",
           "DASK_COMPUTE_CONFIG", "dask_compute_env", "local_cluster", "worker_config", "compute_config_note"]
