"""The Seaglider sample dives replayed on the seaglider preset (mmauv_jax.sim.replay): logged vs
simulated per dive, the steady glides (logged, simulated, the flight model) and the pitch
response after each battery move. Nothing is fitted: each glider's keys come from its log
(mmauv_jax.output.seaglider.glider_overrides), the rest are the preset's."""
import math

import jax
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from mmauv_jax.config import replay as rpl  # noqa: E402
from mmauv_jax.model import glider  # noqa: E402
from mmauv_jax.output import plotting  # noqa: E402
from mmauv_jax.output import seaglider as sg  # noqa: E402
from mmauv_jax.sim.replay import REPLAY_METRICS, run_replays  # noqa: E402

DT = 0.05  # s: the largest step of the schema
SETTLE_S = 20.0  # s: a steady glide starts this long after its controls last moved
RESPONSE_S = 30.0  # s: the pitch response is read this long after a battery move


def steady_segments(df):
    """(t_start, t_end, rows) of the straight, unpowered glides of a dive: GC_phase 6 (no motor
    moving), below 3 m, the battery unrolled (|roll| < 5 deg), the controls constant; from
    SETTLE_S after the group's first row, at least 2 rows."""
    ok = (df["gc_phase"] == 6) & (df["z"] > 3.0) & (df["battery_roll_deg"].abs() < 5.0)
    ctl = df[["battery_x_cm", "battery_roll_deg", "vbd_cc"]].to_numpy()
    same = np.r_[False, np.all(ctl[1:] == ctl[:-1], axis=1)]
    out, start = [], None
    for i in range(len(df) + 1):
        run = i < len(df) and ok.iloc[i] and (start is None or same[i])
        if run and start is None:
            start = i
        elif not run and start is not None:
            seg = df.iloc[start:i]
            seg = seg[seg["t"] >= seg["t"].iloc[0] + SETTLE_S]
            if len(seg) >= 2:
                out.append((float(seg["t"].iloc[0]), float(seg["t"].iloc[-1]), seg))
            start = i if (i < len(df) and ok.iloc[i]) else None
    return out


def battery_moves(df):
    """Rows (index) where the battery moved by more than 0.2 cm since the row before, in water."""
    d = df["battery_x_cm"].diff().abs()
    return [i for i in range(1, len(df)) if d.iloc[i] > 0.2 and df["z"].iloc[i] > 1.0]


def at(t, ts, values):
    return float(np.interp(t, ts, values))


def analyse(ctx):
    names = [n for n in sg.SAMPLE_DIVES if not (ctx.quick and n.startswith("sg195_tropics"))]
    dives, cfgs, files = {}, [], []
    for n in names:
        df, meta, _ = sg.import_dive(*sg.sample_dive(n))
        path = ctx.out_dir / f"{n}.parquet"
        sg.write_dive(df, meta, path)
        dives[n] = (df, meta)
        cfgs.append(sg.dive_config(meta, None, {"scenario.dt": DT}))  # its replay: run_replays
        files.append(rpl.read_replay_file(path))
    opts = rpl.options_for(files, cfgs[0].options())
    params = jax.tree_util.tree_map(lambda *a: jnp.stack(a), *[c.params() for c in cfgs])
    trace, log, metrics = run_replays(files, params, opts)
    t = trace["t"][0]

    figures, err_rows, glide_rows, move_rows = [], [], [], []
    for b, n in enumerate(names):
        df, meta = dives[n]
        values = cfgs[b].values
        err_rows.append([n, f"{files[b].duration:.0f}", *[float(metrics[k][b]) for k in REPLAY_METRICS],
                         bool(metrics["diverged"][b])])
        sim = pd.DataFrame({c: trace[c][b] for c in ("t", "z", "theta_deg", "phi_deg", "psi_deg", "zdot")})
        sim = sim[log.valid[b] > 0]
        logged = pd.DataFrame({"t": t, **{c: getattr(log, c)[b] for c in rpl.LOGGED_COLUMNS}})[log.valid[b] > 0]
        p = ctx.out_dir / f"{n}.png"
        plotting.time_series_panels({"logged": logged, "simulated": sim}, p,
                                    title=f"{n}: replayed open loop on the seaglider preset",
                                    panels=plotting.REPLAY_PANELS)
        figures.append((p, f"{n}: logged vs simulated (depth, pitch, roll, heading, vertical speed)"))
        rho, length = values["environment.rho_w"], values["vehicle.length"]
        a, bb, c = values["vehicle.hd_a"], values["vehicle.hd_b"], values["vehicle.hd_c"]
        r_max = values["vehicle.r_max"]
        for t0, t1, seg in steady_segments(df):
            bx = float(np.clip(seg["battery_x_cm"].iloc[0] / 100.0, -r_max, r_max))
            vbd = float(seg["vbd_cc"].iloc[0])
            win = (sim["t"] >= t0) & (sim["t"] <= t1)
            pitch_log, w_log = float(seg["theta_deg"].mean()), float(seg["zdot"].mean())
            pitch_sim, w_sim = float(sim["theta_deg"][win].mean()), float(sim["zdot"][win].mean())
            U, _, gamma, pitch_fm = glider.steady_glide(values, bx, vbd)
            w_fm = U * math.sin(math.radians(gamma))
            w_net = -rho * values["environment.g"] * vbd * 1e-6
            U2, _, gamma2 = glider.flight_model_solve(w_net, pitch_log, rho, length, a, bb, c)
            w_fm_logged_pitch = U2 * math.sin(math.radians(gamma2))
            glide_rows.append([n, f"{t0:.0f}-{t1:.0f}", 100.0 * bx, vbd, pitch_log, pitch_sim, pitch_fm,
                               w_log, w_sim, w_fm, w_fm_logged_pitch])
        ts, th = df["t"].to_numpy(), df["theta_deg"].to_numpy()
        for i in battery_moves(df):
            t_b, t_a = float(ts[i - 1]), float(ts[i]) + RESPONSE_S
            if t_a > ts[-1]:
                continue
            d_log = at(t_a, ts, th) - th[i - 1]
            d_sim = at(t_a, trace["t"][b], trace["theta_deg"][b]) - at(t_b, trace["t"][b], trace["theta_deg"][b])
            move_rows.append([n, f"{ts[i]:.0f}", float(df["battery_x_cm"].iloc[i - 1]),
                              float(df["battery_x_cm"].iloc[i]), d_log, d_sim, d_sim - d_log])

    g = np.array([r[3:] for r in glide_rows], float) if glide_rows else np.zeros((0, 8))
    # magnitudes (dives and climbs together): > 0 the model glides faster / steeper than the log
    dw_sim, dw_fm = np.abs(g[:, 5]) - np.abs(g[:, 4]), np.abs(g[:, 6]) - np.abs(g[:, 4])
    dw_fm_logged = np.abs(g[:, 7]) - np.abs(g[:, 4])
    dth_sim, dth_fm = np.abs(g[:, 2]) - np.abs(g[:, 1]), np.abs(g[:, 3]) - np.abs(g[:, 1])
    fit = np.array([sg.SAMPLE_DIVES[r[0]] == "fit" for r in glide_rows], bool)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.8), layout="constrained")
    for k, (lab, col) in enumerate((("simulated (replay)", 5), ("flight model, preset's pitch", 6),
                                     ("flight model at the logged pitch", 7))):
        ax[0].plot(g[:, 4], g[:, col], "o^s"[k], label=lab)
    lim = [min(g[:, 4].min(), -0.2) if len(g) else -0.2, max(g[:, 4].max(), 0.2) if len(g) else 0.2]
    ax[0].plot(lim, lim, "k:", lw=0.8, label="= logged")
    ax[0].set_xlabel("logged vertical speed w [m/s, down]")
    ax[0].set_ylabel("w [m/s, down]")
    ax[0].legend(fontsize=8)
    ax[0].grid(alpha=0.3)
    ax[1].plot(g[:, 1], g[:, 2], "o", label="simulated (replay)")
    ax[1].plot(g[:, 1], g[:, 3], "^", label="flight model + moment balance (preset)")
    lp = [min(g[:, 1].min(), -30) if len(g) else -30, max(g[:, 1].max(), 30) if len(g) else 30]
    ax[1].plot(lp, lp, "k:", lw=0.8, label="= logged")
    ax[1].set_xlabel("logged pitch [deg]")
    ax[1].set_ylabel("pitch [deg]")
    ax[1].legend(fontsize=8)
    ax[1].grid(alpha=0.3)
    p = ctx.out_dir / "steady_glides.png"
    fig.suptitle("Steady glides of the sample dives: vertical speed and pitch, logged vs simulated and the flight model")
    fig.savefig(p, dpi=110)
    plt.close(fig)
    figures.append((p, "Steady glides: w and pitch, logged vs simulated vs the flight model"))

    def stat(x):
        return (float(np.mean(x)), float(np.sqrt(np.mean(x * x))), float(np.max(np.abs(x)))) if len(x) else (
            math.nan,) * 3

    mv = np.array([r[6] for r in move_rows], float)
    sentences = [
        f"Replayed {len(names)} dives ({', '.join(names)}) open loop at dt = {DT} s with each glider's "
        "log parameters (glider_overrides: mass, hd_a/b/c, rho, CG height from $PITCH_GAIN, stroke, VBD "
        "range; battery 10 kg estimated); no parameter fitted.",
        "Steady glides ({} segments; magnitudes, > 0: the model faster or steeper): |w| simulated - logged: "
        "mean {:+.4f}, rms {:.4f}, max |.| {:.4f} m/s (fit dives: mean {:+.4f}, held out: {:+.4f}); the "
        "flight model with the preset's pitch - logged: mean {:+.4f}, rms {:.4f} m/s; the flight model at "
        "the LOGGED pitch - logged: mean {:+.4f}, rms {:.4f} m/s.".format(
            len(g), *stat(dw_sim), stat(dw_sim[fit])[0], stat(dw_sim[~fit])[0], *stat(dw_fm)[:2],
            *stat(dw_fm_logged)[:2]),
        "Steady-glide |pitch| simulated - logged: mean {:+.2f}, rms {:.2f}, max |.| {:.2f} deg (fit dives: "
        "mean {:+.2f}, held out: {:+.2f}); the preset's moment balance - logged: mean {:+.2f}, rms {:.2f} "
        "deg.".format(*stat(dth_sim), stat(dth_sim[fit])[0], stat(dth_sim[~fit])[0], *stat(dth_fm)[:2]),
        "Pitch response {:.0f} s after a battery move ({} moves): simulated - logged change mean {:+.2f}, "
        "rms {:.2f}, max |.| {:.2f} deg.".format(RESPONSE_S, len(mv), *stat(mv)),
    ]
    tables = [
        ("Replay errors per dive (rms over the dive, simulated - logged)",
         ["dive", "duration [s]", *REPLAY_METRICS, "diverged"], err_rows),
        ("Steady glides (GC_phase 6, battery unrolled, controls constant, from 20 s after they last "
         "moved): pitch and vertical speed",
         ["dive", "t [s]", "battery [cm]", "vbd [cc]", "pitch log", "pitch sim", "pitch FM", "w log",
          "w sim", "w FM", "w FM(logged pitch)"], glide_rows),
        (f"Pitch change {RESPONSE_S:.0f} s after each battery move (deg)",
         ["dive", "t [s]", "battery before [cm]", "after [cm]", "dpitch log", "dpitch sim", "sim - log"],
         move_rows),
    ]
    return dict(figures=figures, tables=tables, sentences=sentences)
