"""Study checks as data: a thesis claim tested on a sweep's summary, with a computed verdict.

A study config lists its checks as `[[study.checks]]` tables (nothing in them is executed)::

    [[study.checks]]
    claim = "fig5_2_divergence_time"    # a key of CLAIMS: the thesis's quote, section, figure
    metric = "t_diverged"               # a column of the summary (sim.metrics.METRICS)
    where = { "control.u_ref" = 10.0 }  # optional: which runs (axis value or list of values)
    agg = "first"                       # AGGREGATES below
    op = "~"                            # "~" (close to), "<", ">"
    value = 75.0                        # the thesis's value, in the metric's unit
    tol = 15.0                          # Agrees within tol of value (or on the right side)
    partly = 40.0                       # Partly within this band (default: tol, no Partly zone)

Instead of `value` a check may name `than = { ... }`: a second set of runs (a `where`),
aggregated the same way, that the measured value is compared with (e.g. combined vs dp).
`relative_to = { ... }` makes the measured value a difference: the selected runs' aggregate minus
that of a second set of runs (e.g. the thrust saved by a stroke of 0.25 m over none).
For op "<" and ">", tol is a slack on the claimed side's bound; a negative tol demands a margin.
`nonzero_reference = true`: the reference (`value` or `than`'s aggregate) must be nonzero, else
the verdict is Untested (e.g. "fewer divergences than" runs that never diverge tests nothing).
`kind = "consistency"` marks a check that holds by the model's construction (its own formula,
breakpoints or a force that is zero by definition) rather than against a result the thesis
prints; the report counts these apart (KINDS).
`ok = { op = "<", value = 11.0 }` first turns the metric into a per-run yes/no; the aggregates
`fraction`, `min_of`, `max_of` and `abs_extent_of` (with `of = "<axis key>"`) then read it.
Every key is validated before any compute (ConfigError naming it).
"""
from __future__ import annotations

import math
import warnings
from typing import Any, Mapping, NamedTuple

import numpy as np

from mmauv_jax.config.errors import ConfigError


class Claim(NamedTuple):
    section: str  # the thesis section the quote is from
    figure: str  # the thesis figure(s) it describes
    quote: str  # as printed (shortened with ... only)


# The thesis's claims, as printed (Løvdal 2021); the study configs refer to them by key.
CLAIMS: dict[str, Claim] = {
    "fig3_1_drop_at_largest_pitch": Claim(
        "3.5", "3.1", "at the greatest pitch angles, the descending/ascending rate drops slightly"),
    "fig4_3_tuned_p": Claim(
        "4.2.1", "4.2, 4.3", "provides oscillations in z. These can be mitigated by tuning the K_p,z "
        "gain, for example to K_p,z = 0.1"),
    "fig4_5_saturation": Claim(
        "4.2.2", "4.5", "Simulating with K_p,z = 3 ... the vehicle reaches the saturation limit of "
        "both the MMA and the dive-planes during decent"),
    "fig4_13_course": Claim(
        "4.2.7", "4.13", "a similar integrator can be determined for the depth control system "
        "(eq 4.38) ... Integrator based on Course autopilot LOS guidance"),
    "fig4_8_los_offset": Claim(
        "4.3", "4.8", "the LOS law leaves a stationary depth offset (no integral action)"),
    "fig4_11_preload": Claim(
        "4.4", "4.11", "pre-loading the integrator (eq 4.32) reduces the transient of z_int"),
    "fig4_14_saturation": Claim(
        "4.5", "4.14", "higher orders approach the hard clip; the derivative stays continuous"),
    "fig5_1_follow": Claim(
        "5.1", "5.1", "all three cases manages to follow the depth reference"),
    "fig5_1_mma_quicker": Claim(
        "5.1", "5.1", "the MMA case even descends and ascend quicker than the DP only case"),
    "fig5_2_destabilises": Claim(
        "5.2", "5.2", "simulating a holding maneuver for z_ref = 0 with u_ref = 10 shows (Fig. 5.2) "
        "that the motion destabilizes"),
    "fig5_2_divergence_time": Claim(
        "5.2", "5.2", "an exponentially growing omega_theta until t ~ 75 [s], at which the "
        "oscillations in the pitch channel fully destabilize the system"),
    "fig5_3_unstable_larger_u": Claim(
        "5.2", "5.3, 5.4", "the performance is examined using u_ref in [0, 8] ... As we can see, "
        "both methods are unstable for larger u_ref (and stable at 5, Figs 5.18/5.19)"),
    "fig5_18_stable_at_5": Claim(
        "5.6.2", "5.18, 5.19", "the simulated result based on u_ref = 5 provided in Figures 5.18 and "
        "5.19 (a dive and rise that follows the reference)"),
    "fig5_5_combined_smaller": Claim(
        "5.2.1", "5.5-5.8", "the pitch error is generally smaller for combined actuation than "
        "dive-planes only, especially at small u_ref"),
    "fig5_13_pd_sufficient": Claim(
        "5.3", "5.13", "changing the dive-planes to use conventional PD control provided "
        "sufficient controllability"),
    "s5_3_current_error": Claim(
        "5.3, 5.8", "5.9", "adding even a small ocean current of 0.05 m/s to the simulation created "
        "a significant stationary error in depth"),
    "s5_8_open_loop_currents": Claim(
        "5.8", "5.9-5.12", "implementing this open-loop control law is not effective when currents "
        "are present ... pitch feed-back should therefore be implemented"),
    "fig5_14_tolerance": Claim(
        "5.5.2", "5.14", "the MMA is sufficient to act as a redundancy for a significant region of "
        "delta_dp,f, approximately ranging from delta_dp,f in +-20 [deg]"),
    "fig5_15_mma_less_drag": Claim(
        "5.6", "5.15, 5.16", "the drag induced by the dive-planes in the dive-plane only case affects "
        "the main thruster significantly compared to using just MMA or the combined control law"),
    "fig5_18_less_drag_at_5": Claim(
        "5.6.2", "5.18, 5.19", "the drag is reduced when significantly increasing the surge velocity "
        "reference u_ref, as demonstrated by the simulated result based on u_ref = 5"),
    "fig5_20_stroke": Claim(
        "5.7", "5.20-5.22", "r_bp,x,max = 0.25 can be used to get a significant portion of the drag "
        "reduction ... reduce the drag from the dive planes, and in turn, the main thruster force by "
        "approximately 5 [N]"),
    "s5_4_alloc_fewer_divergences": Claim(
        "5.4", "5.3 (new law)", "the MMA does not provide any control torque for theta_d larger than "
        "this, and this is left over for the dive-planes ... the control authority of the combined "
        "pitch controller is limited once theta_d hits theta_max"),
    "fig5_9_limiter_error": Claim(
        "5.3", "5.9, 5.10", "Adds significant stationary error in both pitch and depth ... The "
        "integrator does not manage to remove this stationary error due to the integrator limiter"),
    "fig5_11_pitch_error": Claim(
        "5.3", "5.11", "If the integrator limiter is removed, the depth control system manages to "
        "follow the reference trajectory ... However, the pitch error is still severe, with "
        "e_theta ~ 30 [deg]"),
    "s5_5_printed_values": Claim(
        "5.5", "eq 5.7-5.17", "the printed values of eq 5.7, 5.8, 5.10, 5.12, 5.17"),
    "eq5_1_theta_max": Claim(
        "5.2.1", "eq 5.1", "theta_max = atan(-sigma_p r_max / r_bg,z) grows with the mass ratio"),
    "s5_2_stability_boundary": Claim(
        "5.2", "5.2", "the system destabilises only at high surge speed; u_ref in [0, 8] is "
        "examined and the 5 m/s runs of Figs 5.18/5.19 are stable"),
    "eq5_11_failsafe_boundary": Claim(
        "5.5", "eq 5.11, 5.15", "the mass holds the stuck planes while |delta_f| < r_max / "
        "(2.033 u^2) (eq 5.11 with theta_d = 0)"),
    "fig5_5_pitch_at_zero_speed": Claim(
        "5.2.1", "5.5-5.8", "the combined actuation performs significantly better than the dive-plane-only "
        "case at small u_ref, even managing to provide significant pitching at zero surge velocity. However, "
        "due to saturation of the MMA, the pitch providable by the control system is limited (eq 5.1)"),
    "figA4_lift_curve": Claim(
        "2.5.1", "A.4", "C_Cl(alpha_stall) = Cl_max (eq 2.54), C_Cl(alpha_max) = 0 (eq 2.55) ... Which "
        "results in similar lift and drag coefficient as discussed by Tangler and Kocurek"),
}

AGGREGATES = ("mean", "median", "min", "max", "first", "fraction", "argmax", "argmin",
              "min_of", "max_of", "abs_extent_of")
NEEDS_OF = ("argmax", "argmin", "min_of", "max_of", "abs_extent_of")
OPS = ("~", "<", ">")
VERDICTS = ("Agrees", "Partly", "Disagrees", "Untested")
KINDS = ("claim", "consistency")  # against the thesis's printed results | true by construction
_KEYS = {"claim", "metric", "where", "agg", "op", "value", "than", "relative_to", "tol", "partly", "ok", "of",
         "abs", "unit", "note", "kind", "nonzero_reference"}


def _is_config_key(key: str) -> bool:
    from mmauv_jax.config import schema

    base = key.split("[", 1)[0]
    return key in schema.FIELD_BY_KEY or key in schema.ALIASES or base in schema.FIELD_BY_KEY


def validate_check(chk: Mapping[str, Any], where: str) -> None:
    """ConfigError (naming `where`, e.g. 'fig5_2_u10.toml [[study.checks]] 1') for a bad check."""
    from mmauv_jax.sim.metrics import METRICS

    if not isinstance(chk, Mapping):
        raise ConfigError(f"{where}: a check is a table, got {chk!r}")
    bad = sorted(set(chk) - _KEYS)
    if bad:
        raise ConfigError(f"{where}: unknown check key {bad[0]!r} (allowed: {', '.join(sorted(_KEYS))})")
    claim = chk.get("claim")
    if claim not in CLAIMS:
        raise ConfigError(f"{where}: unknown claim key {claim!r} (known: {', '.join(CLAIMS)})")
    metric = chk.get("metric")
    if metric not in METRICS:
        raise ConfigError(f"{where}: unknown check metric {metric!r} (allowed: {', '.join(METRICS)})")
    agg = chk.get("agg", "mean")
    if agg not in AGGREGATES:
        raise ConfigError(f"{where}: agg = {agg!r} is not one of {', '.join(AGGREGATES)}")
    if agg in NEEDS_OF and not (isinstance(chk.get("of"), str) and _is_config_key(chk["of"])):
        raise ConfigError(f"{where}: agg = {agg!r} needs of = \"<axis key>\", got {chk.get('of')!r}")
    if chk.get("kind", "claim") not in KINDS:
        raise ConfigError(f"{where}: kind = {chk.get('kind')!r} is not one of {', '.join(KINDS)}")
    if not isinstance(chk.get("nonzero_reference", False), bool):
        raise ConfigError(f"{where}: nonzero_reference must be true or false, got {chk['nonzero_reference']!r}")
    if chk.get("op", "~") not in OPS:
        raise ConfigError(f"{where}: op = {chk.get('op')!r} is not one of {', '.join(OPS)}")
    if ("value" in chk) == ("than" in chk):
        raise ConfigError(f"{where}: a check needs exactly one of value = <thesis value> or than = {{...}}")
    if "value" in chk and not isinstance(chk["value"], (int, float)):
        raise ConfigError(f"{where}: value must be a number, got {chk['value']!r}")
    for k in ("tol", "partly"):
        if k in chk and not (isinstance(chk[k], (int, float)) and (chk[k] >= 0 or chk.get("op", "~") != "~")):
            raise ConfigError(f"{where}: {k} must be a number (>= 0 for op = \"~\"), got {chk[k]!r}")
    if "ok" in chk:
        ok = chk["ok"]
        if not (isinstance(ok, Mapping) and ok.get("op") in ("<", ">") and isinstance(ok.get("value"), (int, float))):
            raise ConfigError(f"{where}: ok must be {{ op = \"<\" or \">\", value = <number> }}, got {ok!r}")
    for sel_name in ("where", "than", "relative_to"):
        sel = chk.get(sel_name, {})
        if not isinstance(sel, Mapping):
            raise ConfigError(f"{where}: {sel_name} must be a table of axis key = value(s)")
        for k in sel:
            if not _is_config_key(k):
                raise ConfigError(f"{where}: {sel_name} names {k!r}, not a config key")


def validate_checks(checks: Any, name: str) -> None:
    if not isinstance(checks, list):
        raise ConfigError(f"{name}: study.checks must be an array of tables ([[study.checks]])")
    for i, c in enumerate(checks):
        validate_check(c, f"{name} [[study.checks]] {i + 1}")


def select(s, sel: Mapping[str, Any]):
    """Rows of summary s whose columns match sel (a value, or a list of values, per key)."""
    for k, v in sel.items():
        if k not in s:
            raise ConfigError(f"check: the summary has no column {k!r} (not a sweep axis of this study)")
        vals = v if isinstance(v, list) else [v]
        col = s[k]
        if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in vals) and col.dtype.kind in "fiu":
            m = np.zeros(len(s), bool)
            for x in vals:
                m |= np.isclose(col.astype(float).to_numpy(), float(x))
        else:
            m = col.isin(vals).to_numpy()
        s = s[m]
    return s


def aggregate(rows, chk: Mapping[str, Any]) -> float:
    """The measured number of a check over the selected rows (NaN: no rows)."""
    agg = chk.get("agg", "mean")
    x = rows[chk["metric"]].astype(float).to_numpy()
    if chk.get("abs"):
        x = np.abs(x)
    if "ok" in chk:
        x = (x < chk["ok"]["value"]) if chk["ok"]["op"] == "<" else (x > chk["ok"]["value"])
    if len(x) == 0:
        return float("nan")
    of = rows[chk["of"]].astype(float).to_numpy() if "of" in chk else None
    if agg in ("mean", "median", "min", "max"):
        with warnings.catch_warnings():  # all-NaN (e.g. never settled): NaN, reported as such
            warnings.simplefilter("ignore", RuntimeWarning)
            return float(getattr(np, "nan" + agg)(x.astype(float)))
    if agg == "first":
        return float(x[0])
    if agg == "fraction":
        return float(np.mean(x.astype(bool)))
    if agg in ("argmax", "argmin"):
        k = int(np.nanargmax(x) if agg == "argmax" else np.nanargmin(x))
        return float(of[k])
    good = of[x.astype(bool)]
    if agg == "min_of":  # smallest axis value of the runs where ok (inf: none)
        return float(good.min()) if len(good) else math.inf
    if agg == "max_of":
        return float(good.max()) if len(good) else -math.inf
    if agg == "abs_extent_of":  # largest A with every run of |of| <= A ok (NaN: not even the smallest)
        a, okk = np.abs(of), x.astype(bool)
        if okk.all():
            return float(a.max())
        below = a[a < a[~okk].min()]
        return float(below.max()) if len(below) else float("nan")
    raise ConfigError(f"check: agg = {agg!r} is not one of {', '.join(AGGREGATES)}")


def verdict(measured: float, reference: float, op: str, tol: float = 0.0, partly: float | None = None) -> str:
    """Agrees / Partly / Disagrees of a measured value against the reference under op."""
    partly = tol if partly is None else max(partly, tol)
    if math.isnan(measured) or math.isnan(reference):
        return "Disagrees"
    if op == "~":
        d = abs(measured - reference) if math.isfinite(measured) else math.inf
        return "Agrees" if d <= tol else "Partly" if d <= partly else "Disagrees"
    sign = 1.0 if op == "<" else -1.0 if op == ">" else None
    if sign is None:
        raise ConfigError(f"check: op = {op!r} is not one of {', '.join(OPS)}")
    d = sign * (measured - reference)  # < 0: on the claimed side
    return "Agrees" if d < tol else "Partly" if d < partly else "Disagrees"


def row(claim: str, measure: str, ours: float, reference: float, op: str, tol: float = 0.0,
        partly: float | None = None, unit: str = "", note: str = "", kind: str = "claim") -> dict:
    """A check computed by an analysis (analysis/*.py) in the form of `evaluate`'s result;
    kind = "consistency" for one that holds by the model's construction (KINDS)."""
    if claim not in CLAIMS:
        raise ConfigError(f"unknown claim key {claim!r} (known: {', '.join(CLAIMS)})")
    if kind not in KINDS:
        raise ConfigError(f"check kind {kind!r} is not one of {', '.join(KINDS)}")
    cl = CLAIMS[claim]
    u = f" {unit}" if unit else ""
    thesis = f"{op} {_fmt(reference)}{u}" + (f" (+-{tol:g})" if op == "~" and tol else "")
    return dict(claim=claim, section=cl.section, figure=cl.figure, quote=cl.quote, measure=measure,
                thesis=thesis, ours=_fmt(ours) + u, verdict=verdict(ours, reference, op, tol, partly), note=note,
                kind=kind)


def untested(check: dict, why: str) -> dict:
    """`check` (a `row` result) for a measurement that did not happen (e.g. no trim found at any
    speed): ours "–", the verdict Untested, and `why` added to its note."""
    note, unit = check.get("note", ""), check["ours"].partition(" ")[2]
    return dict(check, ours=_fmt(math.nan) + (f" {unit}" if unit else ""), verdict="Untested",
                note=(note + " " if note else "") + f"Untested here: {why}.")


def _fmt(v: float) -> str:
    return "–" if isinstance(v, float) and math.isnan(v) else f"{v:.4g}"


def evaluate(summary, chk: Mapping[str, Any]) -> dict:
    """One check on a summary: claim, quote, section, thesis value, ours, verdict (all computed)."""
    cl = CLAIMS[chk["claim"]]
    ours = aggregate(select(summary, chk.get("where", {})), chk)
    if "relative_to" in chk:
        ours -= aggregate(select(summary, chk["relative_to"]), chk)
    op = chk.get("op", "~")
    unit = f" {chk['unit']}" if chk.get("unit") else ""
    if "than" in chk:
        ref = aggregate(select(summary, chk["than"]), chk)
        sel = ", ".join(f"{k.split('.', 1)[-1]}={v}" for k, v in chk["than"].items())
        thesis = f"{op} the runs with {sel} ({_fmt(ref)}{unit})"
    else:
        ref = float(chk["value"])
        thesis = f"{op} {_fmt(ref)}{unit}" + (f" (+-{chk['tol']:g})" if op == "~" and chk.get("tol") else "")
    what = ("change of " if "relative_to" in chk else "") + chk["metric"] + (f" [{chk['agg']}" + (f" of {chk['of']}" if "of" in chk else "") + "]"
                            if chk.get("agg", "mean") != "mean" else "")
    v = verdict(ours, ref, op, float(chk.get("tol", 0.0)), chk.get("partly"))
    note = chk.get("note", "")
    if chk.get("nonzero_reference") and ref == 0:
        v = "Untested"
        note = (note + " " if note else "") + "Untested here: the reference is 0, so the comparison tests nothing."
    return dict(claim=chk["claim"], section=cl.section, figure=cl.figure, quote=cl.quote,
                measure=what, thesis=thesis, ours=_fmt(ours) + unit, verdict=v,
                note=note, kind=chk.get("kind", "claim"))
