"""Sweep figures on synthetic results (no compute): each auto case and declared kind writes a PNG."""
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mmauv_jax.sweep.figures import auto_spec, make_figures
from mmauv_jax.sweep.run import SweepResult


def fake(tmp_path: Path, axes: dict, mode="grid", variants=("dp", "combined"), traces=True):
    """A result over `axes` (column -> values, full grid) for each variant, with e_z traces."""
    grid = pd.MultiIndex.from_product(list(axes.values()), names=list(axes)).to_frame(index=False) \
        if axes else pd.DataFrame(index=[0])
    rows = []
    for vi, v in enumerate(variants):
        g = grid.copy()
        g["variant"] = vi
        g["control.actuation"] = v
        rows.append(g)
    s = pd.concat(rows, ignore_index=True)
    s.insert(0, "run_id", np.arange(len(s)))
    x = s[list(axes)].sum(axis=1).to_numpy(float) if axes else np.zeros(len(s))
    s["rms_e_z"] = 0.2 + x ** 2 * (1 + s["variant"])
    s["max_abs_e_z"] = 2 * s["rms_e_z"]
    s["diverged"] = x > 0.9 * x.max() if axes else False
    s["t_diverged"] = np.where(s["diverged"], 30.0, np.nan)
    tr = None
    if traces:
        t = np.arange(0.0, 61.0)
        tr = pd.DataFrame({"run_id": np.repeat(s["run_id"].to_numpy(), len(t)),
                           "t": np.tile(t, len(s))})
        tr["e_z"] = np.sin(tr["t"] / 10) * np.repeat(s["rms_e_z"].to_numpy(), len(t))
    meta = {"config": {}, "sweep": {
        "mode": mode,
        "axes": {"control.actuation": {"static": True, "columns": ["control.actuation"]},
                 **{k: {"static": False, "columns": [k]} for k in axes}},
        "variants": [{"index": i, "label": f"actuation={v}"} for i, v in enumerate(variants)]}}
    return SweepResult(s, tr, meta, tmp_path)


@pytest.mark.parametrize("axes, mode, kind", [
    ({"control.u_ref": np.linspace(0, 8, 9)}, "grid", "time_heatmap"),
    ({"control.u_ref": np.linspace(0, 8, 5), "vehicle.m_p": [1.0, 2.0, 4.0]}, "grid", "heatmap"),
    ({"control.u_ref": np.linspace(0, 8, 5), "vehicle.m_p": [1.0, 2.0]}, "random", "scatter"),
    ({}, "grid", "bars"),
])
def test_auto_figures(tmp_path, axes, mode, kind):
    res = fake(tmp_path, axes, mode)
    assert auto_spec(res)["kind"] == kind
    (path,) = make_figures(res)
    assert path == tmp_path / "sweep.png" and path.stat().st_size > 10_000


def test_declared_figures(tmp_path):
    res = fake(tmp_path, {"control.u_ref": np.linspace(0, 8, 9), "vehicle.m_p": [1.0, 2.0]})
    specs = [{"kind": "time_heatmap", "axis": "control.u_ref", "vmax": 1.0, "where": {"vehicle.m_p": 2.0}},
             {"kind": "lines", "x": "vehicle.m_p", "metrics": ["rms_e_z"], "file": "m.png"},
             {"kind": "heatmap", "x": "control.u_ref", "y": "vehicle.m_p", "metric": "max_abs_e_z"}]
    paths = make_figures(res, specs)
    assert [p.name for p in paths] == ["sweep.png", "m.png", "sweep-3.png"]
    assert all(p.stat().st_size > 10_000 for p in paths)


def test_heatmap_of_a_metric_without_values(tmp_path):
    """A heatmap of t_diverged where no run diverged (all NaN) draws an empty grid, not an error."""
    res = fake(tmp_path, {"control.u_ref": np.linspace(0, 8, 3), "vehicle.m_p": [1.0, 2.0]})
    res.summary["diverged"] = False
    res.summary["t_diverged"] = np.nan
    (path,) = make_figures(res, [{"kind": "heatmap", "x": "control.u_ref", "y": "vehicle.m_p",
                                  "metric": "t_diverged"}])
    assert path.stat().st_size > 10_000
