"""The learned model: one ProMP per mode (thesis 3-2-3), its provenance, and its file."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from impact_lfd.errors import DataFileError, LearningError
from impact_lfd.learning.references import ClassicalReference, LearnedReference
from impact_lfd.learning.segmentation import MODE_SIGNALS, MODES, Signal
from impact_lfd.log import EVENTS
from impact_lfd.params import ProMPParams
from impact_lfd.promp import ProMP

MODEL_KIND = "learned_model"
MODEL_SCHEMA = 1

# --------------------------------------------------------------------------
# the learned model


@dataclass(eq=False)
class LearnedModel:
    """One ProMP per mode plus what is needed to reproduce and diagnose it.

    Attributes:
        promps: (mode 0, mode 1) ProMPs; ``promps[i].weights`` holds w^d.
        promp_params: the hyper-parameters used.
        params: the full ``Params.to_dict()`` if a Params was given, else None.
        events: (D, 4) event times per demonstration, order of ``log.EVENTS`` [s].
        counts: (D, 2, 2) int, ``counts[d, i] = (E_bw, E_fw)``.
        bounds: (D, 2, 2), ``bounds[d, i] = (s_0, s_L)`` of the original data [s].
        dts: (D,) sampling steps [s].
        provenance: JSON-able origin (source file, seeds, ...).
    """

    promps: tuple[ProMP, ProMP]
    promp_params: ProMPParams
    events: np.ndarray
    counts: np.ndarray
    bounds: np.ndarray
    dts: np.ndarray
    params: dict | None = None
    provenance: dict = field(default_factory=dict)
    #: the classical baseline fit on the same demonstrations (optional, saved with the model)
    classical: ClassicalReference | None = None

    @property
    def D(self) -> int:
        return int(self.events.shape[0])

    def signals(self, i: int) -> tuple[Signal, ...]:
        return MODE_SIGNALS[i]

    def domain(self, i: int) -> tuple[float, float]:
        """The ProMP domain ``[t_bw[i], t_fw[i]]`` of mode i [s]."""
        return self.promps[i].domain

    def expected_domain(self, i: int) -> tuple[float, float]:
        """Where the demonstrations were in mode i: mode 0 ``[min_d s_0, max_d t_0^1|d]``,
        mode 1 ``[min_d t_grasp|d, max_d t_first_shelf|d]`` [s]."""
        ev = {n: self.events[:, k] for k, n in enumerate(EVENTS)}
        if i == 0:
            return float(self.bounds[:, 0, 0].min()), float(ev["first_ee_contact"].max())
        if i == 1:
            return float(ev["grasp_complete"].min()), float(ev["first_shelf_contact"].max())
        raise LearningError(f"mode i = {i!r}; the model has modes 0 and 1")

    def reference(self) -> LearnedReference:
        """The mean references (3-9) of both modes."""
        return LearnedReference(self.promps)

    def sample_reference(self, rng: np.random.Generator) -> LearnedReference:
        """References from one weight draw per mode, w^i ~ N(mu_w^i, Sigma_w^i)."""
        return LearnedReference([p.with_mean(p.sample_weights(rng, 1)[0]) for p in self.promps])

    # -- files ---------------------------------------------------------------

    def save(self, path) -> Path:
        """Write a ``.npz`` (kind ``learned_model``, schema 1) that :meth:`load` reads back exactly."""
        from impact_lfd.io import save_npz

        arrays: dict[str, np.ndarray] = {"events": self.events, "counts": self.counts,
                                         "bounds": self.bounds, "dts": self.dts}
        modes = {}
        for i, p in enumerate(self.promps):
            a, info = p.to_arrays(prefix=f"m{i}_")
            arrays.update(a)
            info["signals"] = [asdict(s) for s in MODE_SIGNALS[i]]
            modes[str(i)] = info
        header = {"params": self.params, "promp_params": asdict(self.promp_params),
                  "provenance": self.provenance, "modes": modes, "event_names": list(EVENTS)}
        if self.classical is not None:
            a, info = self.classical.promp.to_arrays(prefix="classical_")
            arrays.update(a)
            header["classical"] = info
        return save_npz(path, arrays, kind=MODEL_KIND, schema_version=MODEL_SCHEMA, header=header)

    @classmethod
    def load(cls, path) -> LearnedModel:
        from impact_lfd.io import load_npz

        arrays, header = load_npz(path, kind=MODEL_KIND, schema_version=MODEL_SCHEMA)
        try:
            pp_d = header["promp_params"]
            pp = ProMPParams(**{k: tuple(v) if isinstance(v, list) else v for k, v in pp_d.items()})
            promps = tuple(ProMP.from_arrays(arrays, header["modes"][str(i)], prefix=f"m{i}_") for i in MODES)
            classical = (ClassicalReference(ProMP.from_arrays(arrays, header["classical"], prefix="classical_"))
                         if "classical" in header else None)
            return cls(promps, pp, arrays["events"], arrays["counts"], arrays["bounds"], arrays["dts"],
                       header.get("params"), dict(header.get("provenance") or {}), classical)
        except (KeyError, TypeError, ValueError, LearningError) as e:
            raise DataFileError(path, "incomplete or inconsistent learned model "
                                      f"({type(e).__name__}: {e})") from None


def load_model(path) -> LearnedModel:
    return LearnedModel.load(path)
