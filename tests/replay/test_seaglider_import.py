"""`mmauv import seaglider`: the .eng/.log pair of a dive into the replay format in SI units, the
log's parameters as metadata; every bad input exits 2 naming the file, the line and the column."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from mmauv_jax.cli.main import main
from mmauv_jax.config import replay as rpl
from mmauv_jax.output import io
from mmauv_jax.output import seaglider as sg

ENG, LOG = sg.sample_dive("sg175_colvos_d013")


def test_import_converts_to_si_and_keeps_the_log_as_metadata(tmp_path, capsys):
    out = tmp_path / "d13.parquet"
    assert main(["import", "seaglider", str(ENG), str(LOG), "--out", str(out)]) == 0
    said = capsys.readouterr().out
    assert "C_VBD = 2701 AD" in said and "C_PITCH = 2961 AD" in said and "50.52 L" in said  # 51.682 kg / 1023
    df = pd.read_parquet(out)
    raw = np.loadtxt(ENG, comments="%")  # elaps_t depth head pitchAng rollAng pitchCtl rollCtl vbdCC GC_phase
    assert df["t"].iloc[0] == 0.0 and df["t"].iloc[-1] == pytest.approx(raw[-1, 0] - raw[0, 0])
    assert np.allclose(df["z"], raw[:, 1] / 100.0) and df["z"].max() == pytest.approx(44.45)
    assert np.array_equal(df["battery_x_cm"], -raw[:, 5])  # pitchCtl < 0: battery forward, nose down
    assert np.array_equal(df["vbd_cc"], raw[:, 7]) and np.array_equal(df["theta_deg"], raw[:, 3])
    assert np.array_equal(df["battery_roll_deg"], raw[:, 6]) and np.array_equal(df["phi_deg"], raw[:, 4])
    assert np.array_equal(df["psi_deg"], raw[:, 2]) and np.array_equal(df["gc_phase"], raw[:, 8])
    # the surface position is forward and nose down; the climb's is aft and nose up
    assert df["battery_x_cm"].iloc[0] > 8.0 and df["theta_deg"].iloc[0] < -60.0
    assert df["battery_x_cm"].iloc[-1] < 0.0 and df["theta_deg"].iloc[-1] > 10.0
    zdot = np.gradient(raw[:, 1] / 100.0, raw[:, 0])
    assert np.allclose(df["zdot"], zdot)
    meta = io.read_parquet_metadata(out)
    log = meta["seaglider"]["log"]
    assert log["MASS"] == 51682 and log["HD_A"] == 0.003 and len(log["GC"]) == 9
    assert log["GC"][0]["st_secs"] == 14 and meta["t0_elaps_s"] == raw[0, 0]
    # a replay file as it stands, and its CSV twin carries the same metadata
    f = rpl.read_replay_file(out)
    assert f.metadata["seaglider"]["mass_kg"] == pytest.approx(51.682)
    csv = tmp_path / "d13.csv"
    assert main(["import", "seaglider", str(ENG), str(LOG), "--out", str(csv)]) == 0
    g = rpl.read_replay_file(csv)
    assert g.metadata == f.metadata and np.array_equal(g.columns["z"], f.columns["z"])


def test_glider_overrides_follow_the_log():
    _, meta, _ = sg.import_dive(ENG, LOG)
    over = sg.glider_overrides(meta)
    assert over["vehicle.m_v"] + over["vehicle.m_p"] == pytest.approx(51.682)
    assert over["vehicle.r_max"] == pytest.approx((2961 - 146) * 0.003125763 / 100.0)
    hd = (over["vehicle.hd_a"], over["vehicle.hd_b"], over["vehicle.hd_c"])
    assert hd == (0.003, 0.0099999998, 9.9999997e-06)  # $HD_A/B/C as logged
    assert over["environment.rho_w"] == 1023.0  # $RHO 1.023 g/cc
    # $VBD_MIN/MAX about $C_VBD = 2701 AD at $VBD_CNV = -0.2512 cc/AD: the most pumped is VBD_MIN
    assert over["vehicle.vbd_min_cc"] == pytest.approx((3960 - 2701) * -0.25119999)
    assert over["vehicle.vbd_max_cc"] == pytest.approx((465 - 2701) * -0.25119999)
    # the static pitch per cm of battery of the preset's moment balance equals $PITCH_GAIN (30 deg/cm)
    m_p, zg, e = over["vehicle.m_p"], over["vehicle.r_bg"][2], 0.01
    assert np.degrees(m_p / (over["vehicle.m_v"] * zg + m_p * e)) / 100.0 == pytest.approx(30.0)


def _eng(tmp_path, rows, columns="elaps_t,depth,head,pitchAng,rollAng,pitchCtl,rollCtl,vbdCC,GC_phase"):
    p = tmp_path / "bad.eng"
    p.write_text("%glider: 1\n%columns: " + columns + "\n%data:\n" + "\n".join(rows) + "\n")
    return p


GOOD = ["0.0 100 10 -20 0 -0.8 0 -150 6", "5.0 150 10 -20 0 -0.8 0 -150 6", "10.0 200 10 -20 0 -0.8 0 -150 6"]


@pytest.mark.parametrize("change, message", [
    (lambda r: r[:1] + ["5.0 150 10 -20 0 abc 0 -150 6"] + r[2:], "line 5: column 'pitchCtl': 'abc' is not a number"),
    (lambda r: r[:2] + ["4.0 200 10 -20 0 -0.8 0 -150 6"], "line 6: column 'elaps_t' is not increasing"),
    (lambda r: r[:2] + ["10.0 200 10 -20 0 -0.8 0 -150"], "line 6: 8 values for 9 columns"),
    (lambda r: r[:1] + ["5.0 150 10 -20 0 -0.8 0 NaN 6"] + r[2:], "line 5: column 'vbdCC' is not finite"),
    (lambda r: r[:1], "1 data row(s): a dive needs at least 2"),
])
def test_bad_eng_rows_exit_2_naming_file_line_and_column(change, message, tmp_path, capsys):
    p = _eng(tmp_path, change(list(GOOD)))
    assert main(["import", "seaglider", str(p), str(LOG), "--out", str(tmp_path / "o.parquet")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mmauv import: error: ") and str(p) in err and message in err, err
    assert not (tmp_path / "o.parquet").exists()


def test_bad_headers_and_logs_exit_2(tmp_path, capsys):
    def run(eng, log):
        rc = main(["import", "seaglider", str(eng), str(log), "--out", str(tmp_path / "o.parquet")])
        return rc, capsys.readouterr().err

    p = _eng(tmp_path, GOOD, columns="elaps_t,depth,head,pitchAng,rollAng,pitchCtl,rollCtl,GC_phase")
    rc, err = run(p, LOG)
    assert rc == 2 and "line 2: column 'vbdCC' missing from %columns" in err
    p.write_text("%glider: 1\n" + "\n".join(GOOD))
    rc, err = run(p, LOG)
    assert rc == 2 and "no '%columns:' header line" in err
    good = _eng(tmp_path, GOOD)
    log = tmp_path / "bad.log"
    log.write_text("".join(line + "\n" for line in LOG.read_text().splitlines() if not line.startswith("$MASS")))
    rc, err = run(good, log)
    assert rc == 2 and f"{log}: no $MASS line" in err
    log.write_text(LOG.read_text().replace("$RHO,1.023", "$RHO,dense"))
    rc, err = run(good, log)
    assert rc == 2 and "$RHO = 'dense' is not a number" in err and "line " in err
    rc, err = run(tmp_path / "none.eng", LOG)
    assert rc == 2 and "none.eng: file not found" in err
    rc, err = run(good, LOG)  # the good pair works, into a path that says its format
    assert rc == 0
    assert main(["import", "seaglider", str(good), str(LOG), "--out", str(tmp_path / "o.txt")]) == 2
    assert "allowed a .parquet or .csv file" in capsys.readouterr().err


def test_a_sample_dive_replays_on_the_seaglider(tmp_path, capsys):
    out = tmp_path / "d13.parquet"
    df, meta, _ = sg.import_dive(ENG, LOG)
    sg.write_dive(df, meta, out)
    cfg = sg.dive_config(meta, out, {"scenario.dt": 0.05, "scenario.t_end": 300.0})
    assert cfg.options().reference == "replay" and cfg.options().t_end == 300.0
    from mmauv_jax.sim.single import run_single

    trace, metrics = run_single(cfg)
    assert not metrics["diverged"]
    # the battery goes forward at the surface and back to 0.785 cm: the replayed glider follows it
    assert trace["battery_x_cm"].iloc[0] == pytest.approx(df["battery_x_cm"].iloc[0])
    assert trace["battery_x_cm"].iloc[-1] == pytest.approx(0.785, abs=0.03)  # the PD tracks it within 0.3 mm
    assert trace["vbd_cc"].iloc[-1] == pytest.approx(np.interp(300.0, df["t"], df["vbd_cc"]))
    # pitch within 8 deg of the log in the dive's first steady glide (t = 150 ... 300 s)
    win = (trace["t"] > 150) & (trace["t"] < 300)
    logged = np.interp(trace["t"][win], df["t"], df["theta_deg"])
    assert np.abs(trace["theta_deg"][win] - logged).mean() < 8.0
