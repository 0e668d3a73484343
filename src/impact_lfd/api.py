"""The public Python API: the pipeline in five calls.

::

    import impact_lfd as il

    demos = il.generate_demos(n=5, seed=0, plant="mujoco", params=None)   # DemoSet
    model = il.learn(demos, params=None)                                   # LearnedModel
    log, metrics = il.execute(model, scenario="nominal", controller="rs", plant="mujoco")
    il.save(demos, "demos.npz"); demos = il.load("demos.npz")
    df = log.to_dataframe()                                                # pandas, named columns

Every object saves to ``.npz`` with a JSON header (no pickle) and loads back
through :func:`load`, which reads the header to know what it holds. The names of
scenarios, controllers, plants and detectors are those of the registries
(:mod:`impact_lfd.registry`); ``params=None`` means the defaults
(:class:`~impact_lfd.params.Params`, the smallest departures from the thesis).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from impact_lfd.errors import DataFileError, InputError, ParameterError
from impact_lfd.log import RolloutLog
from impact_lfd.params import Params

__all__ = ["DemoSet", "generate_demos", "learn", "execute", "save", "load"]


class DemoSet(list):
    """A list of demonstration :class:`~impact_lfd.log.RolloutLog` with what made them.

    Attributes:
        params: the parameters of the demonstrations.
        seed: their seed (None for imported data).
        plant: the plant they ran on (``"mujoco"``, ``"ode"``, or ``"imported"``).
    """

    def __init__(self, logs=(), params: Params | None = None, seed: int | None = None, plant: str = "mujoco"):
        super().__init__(logs)
        self.params = params or Params()
        self.seed = seed
        self.plant = plant

    @property
    def n_success(self) -> int:
        return int(sum(bool(lg.success) for lg in self))

    def __repr__(self) -> str:
        return (f"DemoSet({len(self)} demonstrations, {self.n_success} succeeded, seed={self.seed}, "
                f"plant={self.plant!r})")


def generate_demos(n: int = 5, seed: int = 0, plant: str = "mujoco", params: Params | None = None, *,
                   detector: str = "contact", progress: bool = False) -> DemoSet:
    """``n`` noisy demonstrations (section 4-4, Appendix C) of ``seed`` on ``plant``."""
    from impact_lfd.demos import generate_demos as _generate
    from impact_lfd.registry import PLANTS

    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InputError(f"n = {n!r}: give the number of demonstrations, an integer >= 1")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"seed = {seed!r}: give a non-negative integer")
    PLANTS.get(plant)                                  # an unknown name lists the valid ones
    params = params or Params()
    logs = _generate(n, seed, params, plant, progress=progress, detector=detector)
    return DemoSet(logs, params, seed, plant)


def learn(demos, params: Params | None = None):
    """Segment, extend and fit one ProMP per mode (chapter 3), and the classical baseline's ProMP.

    ``demos``: a :class:`DemoSet` or a list of demonstration logs. ``params``
    defaults to the demonstrations' own (``DemoSet.params``), else the defaults.
    Returns a :class:`~impact_lfd.learning.LearnedModel` that :func:`execute` runs.
    """
    from impact_lfd.demos import task_statistics
    from impact_lfd.learning import fit_classical
    from impact_lfd.learning import learn as _learn

    logs = list(demos)
    if not logs or not all(isinstance(lg, RolloutLog) for lg in logs):
        raise InputError("learn: give a DemoSet or a non-empty list of RolloutLog demonstrations")
    params = params or getattr(demos, "params", None) or Params()
    model = _learn(logs, params, provenance={"task": task_statistics(logs, params),
                                             "demos_seed": getattr(demos, "seed", None)})
    model.classical = fit_classical(logs, params)
    return model


def execute(model, scenario: str = "nominal", controller: str = "rs", plant: str = "mujoco",
            params: Params | None = None, *, detector: str = "contact", solver: str | None = None
            ) -> tuple[RolloutLog, dict[str, Any]]:
    """One execution of ``model`` (section 4-6); returns ``(log, metrics)`` (metrics documented in the README)."""
    from impact_lfd.execution import run_execution

    return run_execution(model, scenario, controller, plant, params, solver=solver, detector=detector)


def save(obj, path: str | os.PathLike) -> Path:
    """Save a :class:`DemoSet`, a learned model, a :class:`RolloutLog` or a list of logs to ``path`` (.npz)."""
    from impact_lfd.demos import save_demos
    from impact_lfd.learning import LearnedModel
    from impact_lfd.log import save_rollouts

    path = Path(path)
    if path.suffix != ".npz":
        raise InputError(f"save: {path} must end in .npz")
    if isinstance(obj, DemoSet):
        return save_demos(path, list(obj), obj.params, obj.seed, obj.plant)[0]
    if isinstance(obj, LearnedModel):
        return obj.save(path)
    if isinstance(obj, RolloutLog):
        return save_rollouts(path, [obj], kind=EXECUTION_KIND)
    if isinstance(obj, list) and obj and all(isinstance(x, RolloutLog) for x in obj):
        return save_rollouts(path, obj, kind=EXECUTION_KIND)
    raise InputError(f"save: cannot save a {type(obj).__name__}; give a DemoSet, a LearnedModel or RolloutLogs")


#: the file kind of saved executions (``impact-lfd execute`` writes the same)
EXECUTION_KIND = "execution"


def load(path: str | os.PathLike):
    """Load what :func:`save` (or the command line) wrote: a DemoSet, a LearnedModel or a RolloutLog.

    A file of several executions loads as a list of logs.
    """
    from impact_lfd.io import read_header
    from impact_lfd.learning import MODEL_KIND, load_model
    from impact_lfd.log import DEMOS_KIND, load_rollouts

    path = Path(path)
    kind = read_header(path).get("kind")
    if kind == MODEL_KIND:
        return load_model(path)
    if kind == DEMOS_KIND:
        logs, header = load_rollouts(path)
        try:
            params = Params.from_dict(header["params"]) if header.get("params") else Params()
            seed = header.get("seed")
            seed = None if seed is None else int(seed)
        except (ParameterError, TypeError, ValueError, AttributeError) as e:
            raise DataFileError(path, f"header 'params' or 'seed' is invalid ({e})") from None
        return DemoSet(logs, params, seed, str(header.get("plant", "mujoco")))
    if kind == EXECUTION_KIND:
        logs, _ = load_rollouts(path, kind=EXECUTION_KIND)
        return logs[0] if len(logs) == 1 else logs
    raise DataFileError(path, f"holds a {kind!r}; impact-lfd loads {MODEL_KIND!r}, {DEMOS_KIND!r} and "
                              f"{EXECUTION_KIND!r} files")
