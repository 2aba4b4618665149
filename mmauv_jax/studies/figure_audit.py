"""Every figure of the thesis's ch. 3-5 and appendix A against the studies of `mmauv report`:
which study draws it (from each study's `thesis_figures`), and the verdicts of the checks of the
claims about it (from each claim's figure field). Nothing here is typed per study."""

from __future__ import annotations

import re
from typing import Iterable, Mapping

from mmauv_jax.studies.checks import CLAIMS, VERDICTS

# The figures of ch. 3-5 and appendix A, with the thesis's captions (shortened).
THESIS_FIGURES: dict[str, str] = {
    "3.1": "descent rate over pitch angle",
    "4.1": "saturated P controller",
    "4.2": "basic P controller",
    "4.3": "tuned basic P controller (K_p,z = 0.1)",
    "4.4": "linear approximation for the theta_d law",
    "4.5": "linear approximation, K_p,z = 3",
    "4.6": "linear versus quadratic approximation",
    "4.7": "K_p,z = 0.2 and nonlinear saturation",
    "4.8": "LOS guidance law for theta_d",
    "4.9": "ILOS guidance law for theta_d",
    "4.10": "ILOS with the integration limit on dz_ref/dt",
    "4.11": "z_int with and without pre-loading",
    "4.12": "ILOS with the pre-loaded integrator",
    "4.13": "integrator after the course autopilot (eq 4.38)",
    "4.14": "orders of the saturation function eq 4.39",
    "4.15": "integrator limiter of eq 4.63",
    "5.1": "dive-planes only, MMA only, combined",
    "5.2": "body velocities at u_ref = 10, dive-planes only",
    "5.3": "depth control over u_ref, |e_z| < 10",
    "5.4": "depth control over u_ref, |e_z| saturated lower",
    "5.5": "pitch following a sine over u_ref, with the reference",
    "5.6": "pitch following a sine over u_ref, with the reference",
    "5.7": "pitch following a sine over u_ref",
    "5.8": "pitch following a sine over u_ref",
    "5.9": "initial simulation with current",
    "5.10": "integrator limiter with current",
    "5.11": "current, integrator limiter removed",
    "5.12": "current 0.1 m/s",
    "5.13": "PD dive-plane law, current 0.1 m/s",
    "5.14": "dive and rise over a stuck dive-plane angle",
    "5.15": "dive-planes, MMA, combined at u_ref = 1 m/s",
    "5.16": "thrust and dive-plane drag at u_ref = 1 m/s",
    "5.17": "theta_d against phi_theta, explicit plane law",
    "5.18": "dynamics at u_ref = 5 m/s",
    "5.19": "thrust and dive-plane drag at u_ref = 5 m/s",
    "5.20": "depth control over the MMA limit",
    "5.21": "thrust and drag over the MMA limit (drag before 40 s removed)",
    "5.22": "thrust and drag over the MMA limit",
    "A.1": "dive-planes only (ch. 5)",
    "A.2": "MMA only (ch. 5)",
    "A.3": "combined actuation (ch. 5)",
    "A.4": "lift and drag coefficients (S809 data of Tangler and Kocurek)",
}

_NUM = r"(?<![A-Za-z\d.])(?:[3-5]|A)\.\d+"  # not a section ("s5.3") or an eq part


def _key(fig: str) -> tuple:
    ch, n = fig.split(".")
    return ("9" if ch == "A" else ch, int(n))


def parse_figures(text: str) -> tuple[set[str], bool]:
    """(figures, new) named by a study's `thesis_figures` or a claim's figure field: "4.1-4.10, 4.13",
    "A.1-A.3"; eq numbers ("eq 5.1") are not figures; new = the text marks a new analysis."""
    text = re.sub(r"eq\.? ?" + _NUM + r"(?:\s*[-,]\s*" + _NUM + r")*", "", text)
    figs: set[str] = set()
    order = sorted(THESIS_FIGURES, key=_key)
    for a, b in re.findall(r"(" + _NUM + r")(?:\s*-\s*(" + _NUM + r"))?", text):
        if a not in THESIS_FIGURES:
            continue
        if not b:
            figs.add(a)
        elif b in THESIS_FIGURES:
            figs.update(order[order.index(a) : order.index(b) + 1])
    return figs, "new" in text


def audit(studies: Mapping[str, Mapping], checks: Iterable[tuple[str, Mapping]] = ()) -> list[list]:
    """Rows [figure, caption, studies drawing it, studies using it for a new analysis, verdicts of its
    claims' checks, the claims that Disagree] for every thesis figure; `studies` maps a study name
    to its [study] table, `checks` are (study name, evaluated check) pairs of the run."""
    draws: dict[str, list[str]] = {f: [] for f in THESIS_FIGURES}
    new: dict[str, list[str]] = {f: [] for f in THESIS_FIGURES}
    for name, st in studies.items():
        figs, is_new = parse_figures(str(st.get("thesis_figures", "")))
        for f in figs:
            (new if is_new else draws)[f].append(name)
    verdicts: dict[str, dict[str, int]] = {f: {v: 0 for v in VERDICTS} for f in THESIS_FIGURES}
    consistency = {f: 0 for f in THESIS_FIGURES}  # checks true by construction: counted apart
    against: dict[str, list[str]] = {f: [] for f in THESIS_FIGURES}
    for name, c in checks:
        for f in parse_figures(CLAIMS[c["claim"]].figure)[0]:
            if c.get("kind", "claim") == "consistency":
                consistency[f] += 1
            else:
                verdicts[f][c["verdict"]] += 1
            if c["verdict"] != "Agrees" and f"{c['claim']} ({name})" not in against[f]:
                against[f].append(f"{c['claim']} ({name})")
    rows = []
    for f, cap in THESIS_FIGURES.items():
        v = verdicts[f]
        vtxt = ", ".join(f"{n} {k}" for k, n in v.items() if n) or "no claim checked"
        if consistency[f]:
            vtxt += f" ({consistency[f]} consistency)"
        rows.append(
            [
                f"Fig {f}",
                cap,
                ", ".join(draws[f]) or "NONE",
                ", ".join(new[f]) or "–",
                vtxt,
                ", ".join(against[f]) or "–",
            ]
        )
    return rows
