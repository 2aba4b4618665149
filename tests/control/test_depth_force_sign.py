"""control.depth_force_sign: eq 4.6's tau_z,d = +K_p,z e_z (corrected) or -K_p,z e_z (printed),
in the linear (eq 3.41) and quadratic (eq 3.47) laws only; an unknown sign is an error."""

import jax.numpy as jnp
import pytest

from mmauv_jax.config.options import DepthForceSign, DepthLaw
from mmauv_jax.control import depth
from mmauv_jax.control.depth import DepthInputs


def _inputs(e_z):
    f = jnp.float64
    return DepthInputs(
        e_z=f(e_z),
        zdot=f(0.0),
        zdot_ref=f(0.0),
        z_int=f(0.0),
        theta_max=f(0.7),
        thrust=f(20.0),
        drag=f(5.0),
        lift=f(1.0),
        tau_g=f(2.0),
    )


def test_linear_law_sign_of_eq_4_6():
    """eq 3.41: theta_d = (tau_g - F_lift - tau_z,d) / (F_thrust - F_drag); e_z = z_d - z = 2 m below:
    corrected tau_z,d = +2 gives (2 - 1 - 2) / 15 (nose down, towards z_d), printed (2 - 1 + 2) / 15."""
    inp = _inputs(2.0)
    corrected = depth.pitch_demand(DepthLaw.LINEAR, inp, 1.0, 0.0, 0.0)
    printed = depth.pitch_demand(DepthLaw.LINEAR, inp, 1.0, 0.0, 0.0, DepthForceSign.PRINTED)
    assert float(corrected) == pytest.approx(-1.0 / 15.0, rel=1e-12)
    assert float(printed) == pytest.approx(3.0 / 15.0, rel=1e-12)


@pytest.mark.parametrize("law", [DepthLaw.QUADRATIC, DepthLaw.PI_SAT, DepthLaw.SAT_P])
def test_printed_sign_is_the_corrected_law_with_minus_kp_or_no_change(law):
    inp = _inputs(1.5)
    printed = depth.pitch_demand(law, inp, 0.8, 0.0, 0.1, DepthForceSign.PRINTED)
    expected = depth.pitch_demand(law, inp, -0.8 if law == DepthLaw.QUADRATIC else 0.8, 0.0, 0.1)
    assert float(printed) == float(expected)


def test_unknown_sign_is_an_error():
    with pytest.raises(ValueError, match="unknown control.depth_force_sign 'minus'"):
        depth.pitch_demand(DepthLaw.LINEAR, _inputs(1.0), 1.0, 0.0, 0.0, "minus")


def test_bad_value_exits_2(capsys):
    from mmauv_jax.cli.main import main

    assert main(["simulate", "--check", "--set", "control.depth_force_sign=minus"]) == 2
    err = capsys.readouterr().err
    assert "control.depth_force_sign" in err and "'printed'" in err and "'corrected'" in err
