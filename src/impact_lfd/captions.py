"""Captions of the report's figures: what the thesis's figure shows, what this one shows, whether they agree.

:func:`caption` maps a figure's file stem (``fig4-13_rs_box_force_tracking_mode1_lift_offset``) and the
run's ``summary.json`` dict to one paragraph, or None for a figure without a caption. Where the
agreement depends on the run (how many theta_b signs came out negative, whether a first contact
separated in its impact phase, the smallest normal force) the caption reads it from the summary; the
rest was checked by looking at the seed-0 figures.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

Summary = dict[str, Any]


def _get(d: Any, *keys, default=None):
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return default
        d = d[k]
    return d


def _noisy(std) -> str:
    k = [str(n + 2) for n, s in enumerate(std or ()) if s > 0]
    return " and ".join(k) if k else "none"


def _fig_3_6(stem: str, s: Summary) -> str:
    ratio = _get(s, "learning", "boundary_issue_ratio")
    r = f"{ratio:.3g}" if isinstance(ratio, (int, float)) else "--"
    return ("Fig. 3-6. Thesis: an RBF fit (40 RBFs on 40 points, a toy) is inaccurate near the boundary of its "
            "data, most visibly in the velocity. Here on the data: x_1 of demonstration 0 over the last 50 ms of "
            "mode 0, up to its first contact, fitted on the data truncated at the event (orange) and on the "
            "first-order-hold extended data (blue, the learned fit). Agrees: the truncated fit's velocity bends "
            "away from the logged velocity within one RBF width of the event, the extended fit's does not "
            f"(largest velocity error near the event over the demonstrations, without / with extension: {r}).")


def _fig_4_5(stem: str, s: Summary) -> str:
    k = _noisy(_get(s, "params", "demo", "lift_y_std"))
    return ("Fig. 4-5. Thesis: the references y_b^ref(t, 1) of five demonstrations, four sequential quintics, "
            "Gaussian noise on the third and the last via point. Here the same references with their via points "
            f"(stars), noise on via points {k}. Agrees in construction; the via-point values are this "
            "reproduction's (the thesis gives none, see DemoParams) and via point 1 is the box state measured at "
            "each demonstration's grasp.")


def _fig_4_6(stem: str, s: Summary) -> str:
    return ("Fig. 4-6. Thesis: demonstration data, the end-effector positions in free motion (blue) and the box "
            "position when lifted (red). Here the same, in the x-y plane. Agrees in content.")


def _fig_4_7(stem: str, s: Summary) -> str:
    bw, fw = _get(s, "params", "promp", "t_bw", default=["?"])[0], _get(s, "params", "promp", "t_fw",
                                                                         default=["?"])[0]
    return ("Fig. 4-7. Thesis: the data and the first-order-hold extension of x_1 of one demonstration in the "
            "first mode, backwards to t_0^bw = -0.2 s and forwards to t_0^fw = 0.5 s, one in ten samples. Here "
            f"the same, to {bw} s and {fw} s (ProMPParams). Agrees.")


def _fig_4_8(stem: str, s: Summary) -> str:
    bw, fw = _get(s, "params", "promp", "t_bw", default=["?", "?"])[1], _get(s, "params", "promp", "t_fw",
                                                                             default=["?", "?"])[1]
    return ("Fig. 4-8. Thesis: the data and the zero-order-hold extension of u_1,y of one demonstration, "
            "extended to t^bw = 0 s and t^fw = 2 s, one in forty samples; its caption says 'first mode', its text "
            "extends the lifting mode to t_1^fw = 0.5 s (the thesis is inconsistent here). Here the lifting mode, "
            f"extended to {bw} s and {fw} s (the caption's instants). Agrees with the caption's instants.")


def _fig_4_9(stem: str, s: Summary) -> str:
    return ("Fig. 4-9. Thesis: theta_b data (blue) and extended data (red) of five demonstrations in the lifting "
            "mode with the ProMP mean (black) and variance (grey), Z = 200, h = 1e-4, lambda_reg = 0, one in "
            "forty samples. Here the same, the band is mean +- 2 sigma. Agrees in construction.")


def _fig_4_10(stem: str, s: Summary) -> str:
    return ("Fig. 4-10. Thesis: the numerical derivative of the theta_b data and extended data, with the "
            "derivative of the distribution. Here the same (analytic derivative of the mean, 2-15). Agrees in "
            "construction; the band is widest right after the grasp, where the impacts spread the data.")


def _fig_4_11(stem: str, s: Summary) -> str:
    return ("Fig. 4-11. Thesis: QP tracking of the mean end-effector references and their velocities in free "
            "motion, the system started with an offset (not given). Here scenario 'offset' (end effectors "
            "15-20 mm off). Agrees in set-up: the positions approach the reference before the contact; the "
            "velocities lag it while it accelerates (zero reference acceleration, 4-30).")


def _separations(s: Summary, sc: str, phase: str, what: str) -> str:
    c = _get(s, "executions", sc, "rs", "impact_phase_contact", phase)
    if not c:
        return ""
    if c["separations"] == 0:
        return f" Agrees: the {what} that touched first ({c['contact']}) stays in contact through the phase."
    return (f" Partly: the {what} that touched first ({c['contact']}) separates {c['separations']} time(s) in "
            "the phase "
            f"(longest gap {c['longest_gap_ms']:.0f} ms, in contact {100 * c['contact_fraction']:.0f} % of it), "
            "which the thesis's figure does not show.")


def _fig_4_12(stem: str, s: Summary) -> str:
    return ("Fig. 4-12. Thesis: the indentations delta_1, delta_2 over the first impact phase under RS: both end "
            "effectors establish contact and the learned feedforward keeps it; the phase starts from a "
            "disturbance near the end of free motion. Here scenario 'disturbed' (a push on the box before the "
            "contact), RS and the classical baseline, over RS's impact phase; both end effectors establish "
            "contact under RS." + _separations(s, "disturbed", "first_impact", "end effector"))


def _fig_4_13(stem: str, s: Summary) -> str:
    head = ("Fig. 4-13. Thesis: QP tracking of the mean box position, orientation, their velocities and the "
            "normal-force references in the lifting mode, 'initiated in this mode with an offset' (the offset "
            "is not given); the forces stay above lambda_N^min = 15 N. ")
    if not stem.endswith("lift_offset"):
        return head + "Here the run starts in free motion (no 'lift_offset' run): does not match the thesis's set-up."
    m = _get(s, "executions_figures", "lift_offset", "rs") or {}
    lam = m.get("min_normal_force_N_mode1_after_ramp")
    lam_min = _get(s, "params", "controller", "lambda_N_min", default=15.0)
    forces = ("" if lam is None else
              f"; after the force ramp the smallest normal force is {lam:.1f} N, "
              + ("above" if lam >= lam_min else "**below**") + f" lambda_N^min = {lam_min:g} N")
    placed = " The box is placed." if m.get("success") else f" The run fails ({m.get('failure')})."
    return (head + f"Here scenario 'lift_offset': {m.get('description', 'started in the lifting mode')}. Agrees: "
            "the offset decays in about 0.2 s, then the pose and velocity follow the reference (a lag of a few "
            "mm while the box accelerates, from the zero reference acceleration of 4-30)" + forces + "." + placed)


def _fig_4_14(stem: str, s: Summary) -> str:
    return ("Fig. 4-14. Thesis: the corner indentations delta_3, delta_4 over the second impact phase: the first "
            "corner stays in contact, the second establishes and keeps contact, under the learned feedforward. "
            "Here scenario 'nominal', RS and the classical baseline, over RS's phase."
            + _separations(s, "nominal", "second_impact", "corner"))


def _fig_4_15(stem: str, s: Summary) -> str:
    demos = [d.get("first_corner") for d in s.get("demos") or [] if d.get("first_corner")]
    major = max(("left", "right"), key=demos.count) if demos else None
    first = _get(s, "executions", "reversed", "rs", "first_corner")
    order = ("" if first is None or major is None else
             f" The first corner is {first}, the demonstrated majority {major}: "
             + ("the order is reversed, as in the thesis." if first != major else
                "**not** reversed, unlike the thesis."))
    return ("Fig. 4-15. Thesis: the same as fig. 4-14 when the system is disturbed so that the corners land in "
            "the order opposite to the expected one; contact is still stabilized. Here scenario 'reversed' "
            "(vertical forces on the end effectors tilt the box)." + order
            + _separations(s, "reversed", "second_impact", "corner"))


def _fig_4_16(stem: str, s: Summary) -> str:
    ok = _get(s, "executions", "nominal", "rs", "success")
    return ("Fig. 4-16. Thesis: snapshots of the successful pick-and-place execution with the trajectory "
            "distributions of the free-motion mode (i = 0, blue) and of the lifting mode (i = 1, red). Here the "
            "nominal RS run: box and end effectors at seven instants, floor and shelf, and the mean +- 2 sigma "
            "bands of the mode-0 end-effector and the mode-1 box distributions, in the x-y plane (over the "
            "intervals the demonstrations spent in each mode) and against time (extended domains). Agrees in "
            "content" + ("; the box is placed." if ok else "; **the run is not placed**."))


def _fig_C_1(stem: str, s: Summary) -> str:
    return ("Fig. C-1. Thesis: the end-effector references of the free-motion mode and their via points, noise on "
            "some via points; its caption says four sequential quintics, its text one quintic (two via points) per "
            "coordinate. Here one quintic per coordinate, as the text: the first via points carry the noise of the "
            "initial positions, the last ones sit at the nominal box and differ only in their noisy final velocity. "
            "Agrees with the text, not with the caption's 'four quintics'.")


def _fig_C_2(stem: str, s: Summary) -> str:
    t = sorted(d["events"]["first_ee_contact"] for d in s.get("demos") or []
               if _get(d, "events", "first_ee_contact") is not None)
    spread = f" ({t[0]:.3f} s and {t[-1]:.3f} s)" if len(t) >= 2 else ""
    return ("Fig. C-2. Thesis: the demonstration data (not the references) of two of the five demonstrations, "
            "plotted until their first contacts t_0^1|d, which differ; one in ten samples. Here the "
            f"demonstrations with the earliest and the latest first contact{spread}. Agrees.")


def _fig_C_3(stem: str, s: Summary) -> str:
    f = _get(s, "params", "demo", "force_ref", default="?")
    return ("Fig. C-3. Thesis: the references of x_b, y_b, theta_b and of the normal forces, black lines with "
            "their via points as red stars, noise on some via points. Here the same, every demonstration. Agrees "
            "for the box pose (four quintics, five via points); differs for the forces: the thesis's reference is "
            "'a smooth ramp up to a constant value, equal between the demonstrations', here the ramp starts from "
            "the normal force measured at the grasp (after the impacts; above the plateau in the seed-0 runs, so "
            f"it ramps down) and only its plateau ({f} N) is equal between demonstrations.")


def _fig_C_4(stem: str, s: Summary) -> str:
    signs = [d.get("theta_sign") for d in s.get("demos") or [] if d.get("theta_sign") is not None]
    neg = sum(x < 0 for x in signs)
    here = f"; negative for {neg} of {len(signs)}" if signs else ""
    same = " (as in the thesis)" if signs and (neg, len(signs)) == (4, 5) else ""
    return ("Fig. C-4. Thesis: theta_b^ref(t, 1) of five demonstrations, four quintics, noise on the 4th and 5th "
            "via points, whose sign is negative with probability 0.8; negative for four of its five. Here the same "
            f"construction{here}{same}. Agrees.")


def _fig_C_5(stem: str, s: Summary) -> str:
    return ("Fig. C-5. Thesis: lambda_N,1^ref(t, 1) of five demonstrations and the data of tracking them, one in "
            "forty samples. Here the same. Agrees in what is shown; the ramp differs as in fig. C-3. The data "
            "leaves the plateau by a few newtons during the lift: the force task's weight w_force = 1e-3 is low "
            "against the pose tasks', as in the thesis.")


def _fig_3_2(stem: str, s: Summary) -> str:
    return ("Fig. 3-2. First-order-hold extension of a position (x_1 of demonstration 0) around the grasp: "
            "the data of mode 0 (free motion) is continued past its end along its last velocity, and the data "
            "of mode 1 (lifting) back before its start, so that each mode's ProMP has data on both sides of "
            "the impact. Look for: the crosses (impact-phase samples) are not used by either mode.")


def _fig_3_3(stem: str, s: Summary) -> str:
    return ("Fig. 3-3. Zero-order-hold extension of a force (lambda_N1 of demonstration 0) around the grasp: "
            "each mode's force is held constant beyond its own data. Look for: the mode-0 force stays at zero "
            "up to and past the contact, the mode-1 force is held at its first value before the grasp.")


def _fig_3_7(stem: str, s: Summary) -> str:
    return ("Fig. 3-7. Every demonstration extended to the same instants (the mode's domain, dashed), so that "
            "one ProMP can be fit per mode over a common time axis although the demonstrations reach their "
            "impacts at different times. Look for: filled markers are recorded data, open markers the "
            "extension; the legend gives how many samples were added backwards and forwards per demonstration.")


def _fig_D(stem: str, s: Summary) -> str:
    what = {"figD-1": "the inputs u of mode 0 (free motion)", "figD-2": "the end-effector positions of mode 0",
            "figD-3": "the inputs u of mode 1 (lifting)",
            "figD-4": "the box pose and normal forces of mode 1"}.get(stem[:6], "the learned signals")
    return (f"Fig. {stem[3:6]}. Every learned signal: {what}, the extended data of each demonstration "
            "and the ProMP's mean +- 2 sigma band over the mode's domain. Look for: the band is narrow where "
            "the demonstrations agree and widens near the impacts, where their timing differs.")


def _validate(stem: str, s: Summary) -> str:
    case = stem[len("validate_"):]
    return (f"Cross-validation case '{case}': the same open-loop test simulated in MuJoCo and in the "
            "thesis's ODE model (eq. 4-2). Look for: the two curves lie on top of each other; the table above "
            "gives the relative error of each compared quantity.")


def _peaking(stem: str, s: Summary) -> str:
    sc = stem.split("_vs_classical_")[-1].removesuffix("_zoom") if "_vs_classical_" in stem else "?"
    zoom = " Zoomed on the impacts." if stem.endswith("_zoom") else ""
    return (f"Peaking, scenario '{sc}': RS vs the classical baselines, the norms of the position and velocity "
            "tracking errors and of the input over time (an error is blank where its controller feeds none "
            "back). Look for: the classical errors and input spike near the demonstrated impact times, RS's "
            "do not; event lines are drawn per controller, and a controller that never reached an event is "
            "marked so in the legend." + zoom)


def _ablation(stem: str, s: Summary) -> str:
    a = s.get("ablation") or {}
    seeds = a.get("seeds") or []
    span = f"seeds {seeds[0]}–{seeds[-1]}" if seeds else "its seeds"
    return (f"Ablation of the departures from the thesis model ({span}, every scenario of this run, from "
            "`impact-lfd ablate`): per departure and value, the share of demonstrations and of RS runs that "
            "succeed, and the first impact phase's median length; the default is marked. Look for: the "
            "default is the smallest value at which both succeed throughout.")


#: file-stem prefix -> caption function; a stem matches its prefix exactly or followed by "_"
CAPTIONS: dict[str, Callable[[str, Summary], str]] = {
    "fig3-6": _fig_3_6, "fig4-5": _fig_4_5, "fig4-6": _fig_4_6, "fig4-7": _fig_4_7, "fig4-8": _fig_4_8,
    "fig4-9": _fig_4_9, "fig4-10": _fig_4_10, "fig4-11": _fig_4_11, "fig4-12": _fig_4_12, "fig4-13": _fig_4_13,
    "fig4-14": _fig_4_14, "fig4-15": _fig_4_15, "fig4-16": _fig_4_16, "figC-1": _fig_C_1, "figC-2": _fig_C_2,
    "figC-3": _fig_C_3, "figC-4": _fig_C_4, "figC-5": _fig_C_5, "peaking": _peaking,
    "fig3-2": _fig_3_2, "fig3-3": _fig_3_3, "fig3-7": _fig_3_7, "figD-1": _fig_D, "figD-2": _fig_D,
    "figD-3": _fig_D, "figD-4": _fig_D, "validate": _validate, "ablation": _ablation,
}


def caption(stem: str, summary: Summary) -> str | None:
    """The caption of the figure with file stem ``stem`` in the run ``summary``, or None."""
    for k, f in CAPTIONS.items():
        if stem == k or stem.startswith(k + "_"):
            return f(stem, summary)
    return None
