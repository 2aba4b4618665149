"""s5.5 analytic numbers: mmauv_jax.studies.failsafe.thesis_values on the configuration."""
from mmauv_jax import load_config
from mmauv_jax.studies.checks import row
from mmauv_jax.studies.failsafe import thesis_values


def analyse(ctx):
    cfg = load_config(None, [])
    rows = thesis_values(cfg.resolved())
    tab = [[r["equation"], r["quantity"], r["printed"], r["computed"], r["computed_unit_arm"],
            r["reproduced"], r.get("note", "")] for r in rows]
    rep = [r["equation"] for r in rows if r["reproduced"]]
    nrep = [r["equation"] for r in rows if not r["reproduced"]]
    return dict(tables=[("Printed vs computed (this vehicle: r_bdp,x = -l/2; and with |r_bdp,x| = r_max = 1 m)",
                         ["eq", "quantity", "printed", "computed", "computed (unit arm)", "reproduced", "note"], tab)],
                sentences=[f"Reproduced within 1 %: eq {', '.join(rep) or 'none'}; not reproduced: eq {', '.join(nrep) or 'none'}."],
                checks=[row("s5_5_printed_values", f"eq {r['equation']} {r['quantity']} (unit arm)",
                            float(r["computed_unit_arm"]), float(r["printed"]), "~",
                            0.01 * abs(float(r["printed"])), 0.05 * abs(float(r["printed"]))) for r in rows])
