"""Demonstrations and learned models cached by a content hash of everything that determines them.

``reproduce`` and the seed sweep generate a seed's demonstrations and learn its model once; a rerun,
another output folder or another sweep over the same seeds loads them from the cache instead.

**The key** of a demonstration set is the SHA-256 of (as canonical JSON): the cache's format, the
parameters as serialized (:meth:`impact_lfd.params.Params.to_dict`, which holds the sensor noise of
the detectors), the seed, the number of demonstrations, the plant, the impact detector, the package's
version and :func:`source_hash` (every file of the installed ``impact_lfd`` package and of its MJCF
assets, so that any code or model change invalidates every entry), and the versions of the
libraries whose numbers the runs depend on (:data:`LIBRARIES`, and Python's). A learned model's
key is the hash of its demonstrations' key: the learning reads the same parameters from the
demonstrations file and runs the same code.

**The entries**, in ``ROOT/demos/KEY/`` (``demos.npz``, ``demos.json``) and ``ROOT/models/KEY/``
(``model.npz``, ``model.json``), each with a ``manifest.json`` naming the key's inputs and the SHA-256 of
every file. An entry is written into ``ROOT/tmp/`` and renamed into place in one step, so a killed run
leaves no entry at all; a lookup checks every file against the manifest (and that the archive loads),
and an entry that fails is removed and regenerated (the lookup's status says ``corrupt``).

**The root**: ``--cache DIR``, else ``$IMPACT_LFD_CACHE``, else ``~/.cache/impact-lfd``
(:func:`impact_lfd.executors.cache_dir`; the sweep keeps its model files and timing calibrations there
too). ``--no-cache`` neither reads nor writes it.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from impact_lfd.errors import InputError

#: bump when an entry's layout or meaning changes
CACHE_FORMAT = 1
#: distributions whose versions are part of every key (the numbers of a run depend on them)
LIBRARIES = ("numpy", "scipy", "mujoco", "qpsolvers", "daqp", "piqp")
MANIFEST = "manifest.json"
DEMOS_FILES = ("demos.npz", "demos.json")
MODEL_FILES = ("model.npz", "model.json")

_SOURCE_HASH: str | None = None


def source_hash() -> str:
    """SHA-256 over the relative path and bytes of every file of the ``impact_lfd`` package and of the
    MJCF assets folder it loads (:func:`impact_lfd.model.assets_dir`: inside the package when installed,
    the checkout's ``assets/`` otherwise); bytecode caches excluded; computed once per process."""
    global _SOURCE_HASH
    if _SOURCE_HASH is None:
        from impact_lfd.model import assets_dir

        h = hashlib.sha256()
        for tag, root in (("package", Path(__file__).resolve().parent), ("assets", assets_dir().resolve())):
            for p in sorted(root.rglob("*")):
                if p.is_file() and "__pycache__" not in p.parts and p.suffix not in (".pyc", ".pyo"):
                    h.update(f"{tag}/{p.relative_to(root).as_posix()}".encode() + b"\0")
                    h.update(hashlib.sha256(p.read_bytes()).digest())
        _SOURCE_HASH = h.hexdigest()
    return _SOURCE_HASH


def library_versions() -> dict[str, str | None]:
    from importlib.metadata import PackageNotFoundError, version

    from impact_lfd.io import package_version

    out: dict[str, str | None] = {"impact_lfd": package_version(),
                                  "python": ".".join(map(str, sys.version_info[:3]))}
    for name in LIBRARIES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def _digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def demos_inputs(params, seed: int, n: int, plant: str, detector: str) -> dict[str, Any]:
    """Everything that determines a demonstration set (what its key hashes)."""
    return {"format": CACHE_FORMAT, "kind": "demos", "params": params.to_dict(), "seed": int(seed), "n": int(n),
            "plant": str(plant), "detector": str(detector), "source_sha256": source_hash(),
            "versions": library_versions()}


def demos_key(params, seed: int, n: int, plant: str, detector: str) -> str:
    return _digest(demos_inputs(params, seed, n, plant, detector))


def model_inputs(demos_key_: str) -> dict[str, Any]:
    return {"format": CACHE_FORMAT, "kind": "model", "demos_key": demos_key_}


def model_key(demos_key_: str) -> str:
    return _digest(model_inputs(demos_key_))


def _file_sha256(p: Path) -> str:
    h = hashlib.sha256()
    with open(p, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@dataclass
class Hit:
    """A cache lookup: the entry's folder, and ``status`` ``hit``, ``miss`` (generated now) or ``corrupt``
    (an entry failed its check, was removed and regenerated)."""

    path: Path
    status: str
    key: str


class Cache:
    """A cache root (see the module docstring)."""

    def __init__(self, root):
        self.root = Path(root).expanduser()
        try:
            (self.root / "tmp").mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise InputError(f"--cache {self.root}: cannot create the cache folder ({e.strerror}); "
                             "give a writable --cache DIR or pass --no-cache") from None

    def __repr__(self) -> str:
        return f"Cache({str(self.root)!r})"

    def entry(self, kind: str, key: str) -> Path:
        return self.root / kind / key

    # -- entries -----------------------------------------------------------------------------------
    def check(self, kind: str, key: str, files) -> str:
        """``hit`` (every file matches the manifest), ``miss`` (no entry) or ``corrupt`` (removed now)."""
        d = self.entry(kind, key)
        if not d.exists():
            return "miss"
        try:
            man = json.loads((d / MANIFEST).read_text())
            ok = man.get("key") == key and all(_file_sha256(d / f) == man["files"][f] for f in files)
        except (OSError, ValueError, KeyError, TypeError):
            ok = False
        if ok:
            return "hit"
        self.remove(kind, key)
        return "corrupt"

    def remove(self, kind: str, key: str) -> None:
        """Take the entry out of place in one rename, then delete it."""
        d = self.entry(kind, key)
        trash = self.root / "tmp" / f"removed-{key}-{uuid.uuid4().hex}"
        try:
            os.rename(d, trash)
        except FileNotFoundError:
            return
        shutil.rmtree(trash, ignore_errors=True)

    def store(self, kind: str, key: str, inputs: dict[str, Any], write) -> Path:
        """``write(folder)`` writes the entry's files into a fresh temporary folder; the folder gets its
        manifest and is renamed into place (another process that stored the same key first wins: its
        entry holds the same bytes)."""
        tmp = self.root / "tmp" / f"{kind}-{key}-{os.getpid()}-{uuid.uuid4().hex}"
        tmp.mkdir(parents=True)
        try:
            write(tmp)
            files = sorted(p.name for p in tmp.iterdir() if p.is_file())
            man = {"key": key, "kind": kind, "inputs": inputs, "files": {f: _file_sha256(tmp / f) for f in files}}
            (tmp / MANIFEST).write_text(json.dumps(man, indent=1, sort_keys=True) + "\n")
            dest = self.entry(kind, key)
            dest.parent.mkdir(parents=True, exist_ok=True)
            try:
                os.rename(tmp, dest)
            except OSError:
                if not dest.exists():
                    raise
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
        return self.entry(kind, key)

    # -- demonstrations and models -----------------------------------------------------------------
    def demos(self, params, seed: int, n: int, plant: str = "mujoco", detector: str = "contact",
              progress: bool = False) -> tuple[list, Hit]:
        """The ``n`` demonstrations of ``seed`` (:func:`impact_lfd.demos.generate_demos`), from the cache or
        generated and stored. Returns (logs, :class:`Hit`)."""
        from impact_lfd.demos import generate_demos, save_demos
        from impact_lfd.errors import DataFileError
        from impact_lfd.log import load_rollouts

        key = demos_key(params, seed, n, plant, detector)
        status = self.check("demos", key, DEMOS_FILES)
        if status == "hit":
            try:
                logs, _ = load_rollouts(self.entry("demos", key) / "demos.npz")
                if len(logs) == n:
                    return logs, Hit(self.entry("demos", key), "hit", key)
            except DataFileError:
                pass
            self.remove("demos", key)
            status = "corrupt"
        logs = generate_demos(n, seed, params, plant, progress=progress, detector=detector)
        path = self.store("demos", key, demos_inputs(params, seed, n, plant, detector),
                          lambda d: save_demos(d / "demos.npz", logs, params, seed, plant))
        return logs, Hit(path, status, key)

    def model(self, demos: Hit) -> Hit:
        """The model learned from the cached demonstrations ``demos`` (:func:`impact_lfd.learning.learn_command`
        on the entry's ``demos.npz``), from the cache or learned and stored."""
        from impact_lfd.errors import DataFileError
        from impact_lfd.learning import learn_command, load_model

        key = model_key(demos.key)
        status = self.check("models", key, MODEL_FILES)
        if status == "hit":
            try:
                load_model(self.entry("models", key) / "model.npz")
                return Hit(self.entry("models", key), "hit", key)
            except DataFileError:
                self.remove("models", key)
                status = "corrupt"
        path = self.store("models", key, model_inputs(demos.key),
                          lambda d: learn_command(demos.path / "demos.npz", d / "model.npz", verbose=False))
        return Hit(path, status, key)


def open_cache(cache) -> Cache | None:
    """``cache``: a :class:`Cache`, a folder, ``True``/``"default"`` (:func:`impact_lfd.executors.cache_dir`),
    or ``None``/``False`` (no cache)."""
    from impact_lfd.executors import cache_dir

    if cache is None or cache is False:
        return None
    if isinstance(cache, Cache):
        return cache
    if cache is True or cache == "default":
        return Cache(cache_dir())
    return Cache(cache)


def copy_entry(hit: Hit, files, out: Path) -> None:
    """Copy an entry's ``files`` into ``out`` (each through a temporary file and a rename)."""
    for f in files:
        tmp = out / f".{f}.{os.getpid()}.tmp"
        shutil.copyfile(hit.path / f, tmp)
        os.replace(tmp, out / f)


__all__ = ["Cache", "Hit", "open_cache", "copy_entry", "demos_key", "model_key", "source_hash", "CACHE_FORMAT"]
