"""``impact-lfd learn``: learn from a demonstrations file and write the model and its diagnostics."""

from __future__ import annotations

from typing import Any

from impact_lfd.errors import DataFileError
from impact_lfd.learning.diagnostics import diagnostics
from impact_lfd.learning.fit import fit_classical, learn
from impact_lfd.learning.segmentation import MODES
from impact_lfd.params import Params

# --------------------------------------------------------------------------
# command


def learn_command(demos_path, out_path, *, force: bool = False, overrides=None,
                  verbose: bool = True) -> dict[str, Any]:
    """Learn from a demonstrations file; write MODEL.npz and MODEL.json (diagnostics).

    The hyper-parameters are those of the file header's ``params`` (else the
    defaults), then ``overrides`` (a callable params -> params, e.g. the
    command line's ``--params`` / ``--set``). Prints the RMS residual of each
    mode and signal (unless not ``verbose``); returns the diagnostics dict. An
    existing ``out_path`` is refused unless ``force``.
    """
    from impact_lfd.errors import ParameterError
    from impact_lfd.io import check_output_file, write_json
    from impact_lfd.log import load_rollouts

    out_path = check_output_file(out_path, suffix=".npz", force=force)
    logs, header = load_rollouts(demos_path)
    try:
        params = Params.from_dict(header["params"]) if header.get("params") else Params()
    except (ParameterError, TypeError, AttributeError) as e:
        raise DataFileError(demos_path, f"header 'params' is invalid: {e}") from None
    if overrides is not None:
        params = overrides(params)
    prov = {"demos": str(demos_path), "demos_header": {k: v for k, v in header.items()
                                                       if k not in ("rollouts", "params")}}
    from impact_lfd.demos import task_statistics

    prov["task"] = task_statistics(logs, params)
    model = learn(logs, params, source=demos_path, provenance=prov)
    model.classical = fit_classical(logs, params, source=demos_path)
    diag = diagnostics(model, logs, source=demos_path)
    model.save(out_path)
    write_json(out_path.with_suffix(".json"), diag)
    if verbose:
        _print_diagnostics(model, diag, len(logs), demos_path, out_path)
    return diag


def _print_diagnostics(model, diag, n_logs: int, demos_path, out_path) -> None:
    print(f"learned from {n_logs} demonstrations in {demos_path}")
    for i in MODES:
        p = model.promps[i]
        print(f"mode {i}: Z = {p.Z}, domain [{p.t_bw}, {p.t_fw}] s; RMS residual on the original samples:")
        for name, s in diag["modes"][str(i)]["signals"].items():
            print(f"  {name:>10s}  {s['rms_residual']:.3e} {s['unit']:<3s} "
                  f"(range {s['range']:.3g} {s['unit']})")
    print("boundary issue ratio (velocity error without / with extension): "
          f"{diag['boundary_issue_ratio']:.3g}")
    print(f"wrote {out_path} and {out_path.with_suffix('.json')}")
