"""Saving and loading arrays with a JSON header (``.npz``, no pickle).

Every file holds the arrays of one object plus ``__header__``, a JSON string
with ``kind``, ``schema_version``, ``package_version`` and whatever the caller
adds (params, seed, ...). Loading checks kind and schema version and raises
:class:`~impact_lfd.errors.DataFileError` naming the file and the problem.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from impact_lfd.errors import DataFileError, InputError

HEADER_KEY = "__header__"


def package_version() -> str:
    from impact_lfd import __version__

    return __version__


def save_npz(path: str | os.PathLike, arrays: dict[str, np.ndarray], *, kind: str,
             schema_version: int, header: dict[str, Any] | None = None) -> Path:
    """Write ``arrays`` and a JSON header to ``path`` atomically (tmp file + rename)."""
    path = Path(path)
    from impact_lfd.config import provenance

    h = {"kind": kind, "schema_version": schema_version, "package_version": package_version()}
    h.update(header or {})
    # what produced it: the versions, the git commit, the command line (as config.toml's [provenance])
    h.setdefault("provenance", provenance())
    payload = {k: np.asarray(v) for k, v in arrays.items()}
    for k, v in payload.items():
        if v.dtype == object:
            raise TypeError(f"array {k!r} has dtype object; only plain arrays are saved (no pickle)")
    payload[HEADER_KEY] = np.array(json.dumps(h, default=_json_default))
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, **payload)
    os.replace(tmp, path)
    return path


def load_npz(path: str | os.PathLike, *, kind: str,
             schema_version: int) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read a file written by :func:`save_npz`; check its kind and schema version."""
    path = Path(path)
    _check_archive(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise DataFileError(path, f"not a readable .npz file ({e.__class__.__name__}: {e})") from None
    if HEADER_KEY not in arrays:
        raise DataFileError(path, "no JSON header; not written by impact-lfd")
    try:
        header = json.loads(str(arrays.pop(HEADER_KEY)))
    except json.JSONDecodeError as e:
        raise DataFileError(path, f"corrupted JSON header ({e})") from None
    if header.get("kind") != kind:
        raise DataFileError(path, f"holds a {header.get('kind')!r}, expected a {kind!r}")
    if header.get("schema_version") != schema_version:
        raise DataFileError(path, f"schema version {header.get('schema_version')!r}, this impact-lfd "
                                  f"reads version {schema_version}; regenerate the file")
    return arrays, header


def _check_archive(path: Path) -> None:
    """A file that exists and is a zip archive (what ``np.savez`` writes); DataFileError otherwise."""
    if not path.exists():
        raise DataFileError(path, "no such file")
    if path.is_dir():
        raise DataFileError(path, "is a directory, not an .npz file")
    if not zipfile.is_zipfile(path):
        raise DataFileError(path, "not a readable .npz file (not a zip archive: truncated, or not written by "
                                  "impact-lfd)")


def read_header(path: str | os.PathLike) -> dict[str, Any]:
    """The JSON header of a file written by :func:`save_npz`, without loading its arrays."""
    path = Path(path)
    _check_archive(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            if HEADER_KEY not in z.files:
                raise DataFileError(path, "no JSON header; not written by impact-lfd")
            text = str(z[HEADER_KEY])
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise DataFileError(path, f"not a readable .npz file ({e.__class__.__name__}: {e})") from None
    try:
        header = json.loads(text)
    except json.JSONDecodeError as e:
        raise DataFileError(path, f"corrupted JSON header ({e})") from None
    if not isinstance(header, dict):
        raise DataFileError(path, "the JSON header is not an object")
    return header


def read_toml(path: str | os.PathLike, what: str, missing: str = "no such file") -> dict[str, Any]:
    """The TOML file ``path`` as a dict; :class:`InputError` ``"{what}: ..."`` when missing or not TOML."""
    import tomllib

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{what}: {missing}")
    try:
        return tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise InputError(f"{what}: not valid TOML ({e})") from None


def write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write ``obj`` as indented JSON atomically; NaN becomes null."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(_nan_to_none(obj), indent=2, default=_json_default, allow_nan=False) + "\n")
    os.replace(tmp, path)
    return path


def check_output_file(path: str | os.PathLike, *, suffix: str | None = None, force: bool = False) -> Path:
    """Check that ``path`` can be written as a file (its parent folders are created); raise
    :class:`InputError` otherwise. An existing file is refused unless ``force``."""
    path = Path(path)
    if suffix and path.suffix != suffix:
        raise InputError(f"output file {path} must end in {suffix}")
    if path.is_dir():
        raise InputError(f"output path {path} is a directory; give a file name")
    if path.exists() and not force:
        raise InputError(f"{path} exists; choose another --out or pass --force to overwrite it")
    parent = path.parent if str(path.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot create output directory {parent}: {e.strerror}") from None
    if not os.access(parent, os.W_OK):
        raise InputError(f"output directory {parent} is not writable")
    return path


def check_output_dir(path: str | os.PathLike, *, force: bool = False, marker: str | None = None) -> Path:
    """Check that ``path`` can be used as an output directory (created if missing).

    An existing regular file is refused. An existing directory that already
    holds ``marker`` (a previous run) is refused unless ``force``.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"output path {path} exists and is a file; give a directory")
    if marker and (path / marker).exists() and not force:
        raise InputError(f"{path} already holds a previous run ({marker}); "
                         "choose another --out or pass --force to overwrite it")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot create output directory {path}: {e.strerror}") from None
    if not os.access(path, os.W_OK):
        raise InputError(f"output directory {path} is not writable")
    return path


def _nan_to_none(o: Any) -> Any:
    if isinstance(o, float):
        return None if not np.isfinite(o) else o
    if isinstance(o, dict):
        return {str(k): _nan_to_none(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_nan_to_none(v) for v in o]
    if isinstance(o, np.ndarray):
        return _nan_to_none(o.tolist())
    if isinstance(o, np.generic):
        return _nan_to_none(o.item())
    return o


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
