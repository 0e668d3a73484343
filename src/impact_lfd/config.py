"""Parameter files, ``--set`` overrides and the provenance of every output.

A parameter file is TOML with one table per group of :class:`~impact_lfd.params.Params`
(``[model]``, ``[departures]``, ``[sim]``, ``[controller]``, ``[promp]``, ``[demo]``);
any key left out keeps its default::

    [controller]
    kp = 400.0
    kd = 40.0

    [promp]
    Z = [60, 200]

``--set section.key=value`` (repeatable) overrides one field after the file; the value
is read as TOML (``1e-3``, ``[0.5, 2.0]``, ``"grasp"``), or as a bare string. Both are
checked against the dataclasses: an unknown group or key gets a "did you mean", a
wrong type names the field and what it takes, and a value out of range gets the
field's own message (``must be > 0``, the valid choices).

:func:`write_config` writes ``config.toml`` beside each output: the effective
parameters and a ``[provenance]`` table (package, mujoco, numpy, scipy, qpsolvers and
piqp versions, the git commit when there is one, the command line). A ``config.toml``
is itself a valid ``--params`` file (``[provenance]`` is skipped when read).
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import os
import subprocess
import sys
import tomllib
import typing
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from impact_lfd.errors import InputError, ParameterError
from impact_lfd.params import Params

__all__ = ["load_params_file", "apply_overrides", "resolve_params", "to_toml", "write_config", "provenance",
           "CONFIG_NAME"]

#: the file written beside (or inside) every output
CONFIG_NAME = "config.toml"
#: tables of a parameter file that are not parameters
_SKIPPED = ("provenance",)


def _groups(root: type = Params) -> dict[str, type]:
    """The parameter groups of ``root`` (:class:`Params`, or a task's, such as ``DualPandaParams``)."""
    return {f.name: type(f.default_factory()) for f in dataclasses.fields(root)}  # type: ignore[misc]


def _suggest(word: str, choices: Iterable[str]) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.5)
    return f"; did you mean {close[0]!r}?" if close else ""


def _field_types(cls: type) -> dict[str, Any]:
    """The dataclass fields and their types (not the validation lists ``_positive``, ``_nonneg``)."""
    names = {f.name for f in dataclasses.fields(cls)}
    return {k: v for k, v in typing.get_type_hints(cls).items() if k in names}


def _describe(tp: Any, n: int | None = None) -> str:
    origin = typing.get_origin(tp)
    if origin is tuple:
        args = typing.get_args(tp)
        if args and args[-1] is Ellipsis:
            return f"a list of {n} {_describe(args[0])}s" if n else f"a list of {_describe(args[0])}s"
        return f"a list of {len(args)} {_describe(args[0])}s" if args else "a list"
    return {float: "number", int: "integer", str: "string", bool: "boolean"}.get(tp, getattr(tp, "__name__", str(tp)))


def _coerce(where: str, tp: Any, v: Any, default: Any = None) -> Any:
    """``v`` as a value of type ``tp`` (ints widen to floats), or a one-line :class:`InputError`.

    A variable-length tuple field takes as many entries as its default has.
    """
    origin = typing.get_origin(tp)
    if origin is tuple:
        args = typing.get_args(tp)
        if args and args[-1] is Ellipsis:
            n = len(default) if isinstance(default, tuple) else None
            args = (args[0],) * (n if n is not None else len(v) if isinstance(v, (list, tuple)) else 0)
        else:
            n = len(args)
        if not isinstance(v, (list, tuple)) or (n is not None and len(v) != n):
            raise InputError(f"{where} = {v!r}: give {_describe(tp, n)}, e.g. [{', '.join('1' for _ in args)}]")
        return tuple(_coerce(f"{where}[{i}]", a, x) for i, (a, x) in enumerate(zip(args, v, strict=True)))
    ok = {float: isinstance(v, (int, float)) and not isinstance(v, bool),
          int: isinstance(v, int) and not isinstance(v, bool),
          str: isinstance(v, str), bool: isinstance(v, bool)}.get(tp)
    if ok is None:
        return v
    if not ok:
        raise InputError(f"{where} = {v!r}: {where} takes a {_describe(tp)}")
    if tp is float:
        v = float(v)
        if not math.isfinite(v):
            raise InputError(f"{where} = {v!r}: give a finite number")
    return v


def _check_group(name: str, values: dict[str, Any], source: str, root: type = Params) -> dict[str, Any]:
    groups = _groups(root)
    if name not in groups:
        raise InputError(f"{source}: unknown parameter group {name!r}{_suggest(name, groups)} "
                         f"(groups: {', '.join(groups)})")
    if not isinstance(values, dict):
        raise InputError(f"{source}: [{name}] must be a table of keys, got {values!r}")
    types = _field_types(groups[name])
    defaults = groups[name]()
    out = {}
    for k, v in values.items():
        if k not in types:
            key = f"{name}.{k}" if str(k).isprintable() else f"{name}.{k!r}"
            raise InputError(f"{source}: unknown parameter {key}{_suggest(k, types)} "
                             f"(keys of [{name}]: {', '.join(types)})")
        try:
            out[k] = _coerce(f"{name}.{k}", types[k], v, getattr(defaults, k))
        except InputError as e:
            raise InputError(f"{source}: {e}") from None
    return out


def _merge(params: Params, changes: dict[str, dict[str, Any]], source: str) -> Params:
    """``params`` with the checked ``changes``; a value out of its range is one line naming the field."""
    kw = {}
    for name, vals in changes.items():
        if not vals:
            continue
        try:
            kw[name] = getattr(params, name).replace(**vals)
        except ParameterError as e:
            raise InputError(f"{source}: {e}") from None
    try:
        return params.replace(**kw) if kw else params
    except ParameterError as e:
        raise InputError(f"{source}: {e}") from None


def load_params_file(path: str | os.PathLike, base=None):
    """``base`` (default :class:`Params`; or a task's parameters) updated with the TOML file ``path``
    (see the module docstring)."""
    from impact_lfd.io import read_toml

    base = base if base is not None else Params()
    path = Path(path)
    data = read_toml(path, f"--params {path}")
    changes = {name: _check_group(name, vals, f"--params {path}", type(base))
               for name, vals in data.items() if name not in _SKIPPED}
    return _merge(base, changes, f"--params {path}")


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text                                  # a bare word: a string


def apply_overrides(params, sets: Sequence[str] | None):
    """``params`` (a :class:`Params`, or a task's parameters) with each ``section.key=value`` of ``sets``
    applied in order."""
    for item in sets or ():
        source = f"--set {item}" if item.isprintable() else f"--set {item!r}"
        key, sep, text = item.partition("=")
        name, dot, field = key.strip().partition(".")
        if not sep or not dot or not field:
            raise InputError(f"{source}: write section.key=value, e.g. --set controller.kp=400")
        checked = _check_group(name, {field: _parse_value(text.strip())}, source, type(params))
        params = _merge(params, {name: checked}, source)
    return params


def resolve_params(base, params_file: str | None = None, sets: Sequence[str] | None = None):
    """The effective parameters of a command: ``base``, then the file, then the overrides."""
    p = load_params_file(params_file, base) if params_file else base
    return apply_overrides(p, sets)


# --------------------------------------------------------------------------
# writing


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if v is None:
        return '""'
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def to_toml(params, extra: dict[str, dict[str, Any]] | None = None) -> str:
    """``params`` (and optional extra tables first) as TOML that :func:`load_params_file` reads back."""
    lines: list[str] = []
    tables = params.to_dict() if hasattr(params, "to_dict") else dataclasses.asdict(params)
    for name, table in {**(extra or {}), **tables}.items():
        lines.append(f"[{name}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
        lines.append("")
    return "\n".join(lines)


@functools.lru_cache(maxsize=1)
def _git_commit() -> str | None:
    here = Path(__file__).resolve().parent
    try:
        r = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True,
                           timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() or None if r.returncode == 0 else None


def _version(dist: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(dist)
    except PackageNotFoundError:
        return None


def provenance(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """What produced an output: versions, the git commit (when in a checkout) and the command line."""
    from impact_lfd import __version__

    return {"impact_lfd": __version__, "python": sys.version.split()[0],
            **{k: _version(k) for k in ("mujoco", "numpy", "scipy", "qpsolvers", "piqp")},
            "git_commit": _git_commit() or "", "command": " ".join(sys.argv if argv is None else argv)}


def write_config(where: str | os.PathLike, params: Params, argv: Sequence[str] | None = None) -> Path:
    """Write ``config.toml`` into the folder ``where`` (or beside the file ``where``), atomically."""
    where = Path(where)
    folder = where if where.is_dir() else where.parent
    path = folder / (CONFIG_NAME if where.is_dir() else f"{where.stem}.{CONFIG_NAME}")
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(to_toml(params, {"provenance": provenance(argv)}))
    os.replace(tmp, path)
    return path
