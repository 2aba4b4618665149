"""Open-loop replay (`scenario.reference = "replay"`): the controls of step k from logged histories.

The histories (`config.replay.ReplayInputs`, on the controller grid t_k = k dt) are read at the
step index: the planes, rudder, thruster and propeller get the logged value as delivered (clipped
to their limits; the servos and lags of the closed loop are bypassed: a log records what they
delivered), the mass is driven by its own PD (eq 3.19) to the logged command, because its position
is a state of the plant, not an input. No law runs: the closed-loop channels of the trace
(z_ref, z_d, theta_d) hold the state itself and e_z is 0.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from mmauv_jax.control import actuators, glide, mma, remus_inputs
from mmauv_jax.model.dynamics import Controls
from mmauv_jax.model.hydrodynamics import dive_plane_pressure
from mmauv_jax.model.kinematics import gravity_direction_body


def at_step(history, k):
    """history[..., k]: the value of a (n,) or (B, n) history at the (unbatched) step index k."""
    return jax.lax.dynamic_index_in_dim(history, k, axis=history.ndim - 1, keepdims=False)


def replay_control_step(t, x, m, cs, params, c, k, opts, sens_next):
    """control_step for a replay: (Controls over [t, t + dt), next controller state, ControlOutput).
    `k` is the run's Gains."""
    from mmauv_jax.control.controller import ControlOutput  # the controller imports this module

    rp = params.replay
    if rp is None:  # raised while tracing, before any compute
        from mmauv_jax.config.errors import ConfigError

        raise ConfigError("scenario.reference = 'replay' needs the histories in Params.replay: it runs "
                          "with mmauv simulate (scenario.replay_file) or the Python API "
                          "(config.replay.with_replay, sim.replay.run_replays); mmauv sweep and tune do "
                          "not replay")
    idx = jnp.round(t / opts.dt).astype(jnp.int32)
    zero = 0.0 * x.z
    r_d = at_step(rp.r_d, idx) + zero
    if opts.glider:  # the Seaglider: battery through its PD, VBD volume and battery roll as logged
        # the logs' zeros (C_PITCH, C_VBD) need not be the rail centre and the neutral point: the
        # offsets vehicle.battery_zero_cm and vbd_neutral_cc (fitted by `mmauv fit`; 0 by default)
        vp = params.vehicle
        r_d = r_d - 0.01 * vp.battery_zero_cm
        vbd = at_step(rp.vbd, idx) - vp.vbd_neutral_cc + zero
        u = glide.glider_controls(r_d, vbd, at_step(rp.battery_roll, idx) + zero,
                                  x, m, c, k.kp_mm, k.kd_mm)
        out = ControlOutput(x.z, x.z, zero, x.theta, k.theta_cap + zero, r_d, zero, None, None)
        return u, cs._replace(sens=sens_next), out
    tau_p = mma.mass_force(r_d, x.r_px, m.vel.v_bp[0], k.kp_mm, k.kd_mm, c.m_p, c.g,
                           gravity_direction_body(m.att))
    if opts.mma_force_limit:
        tau_p = actuators.limit_mass_force(tau_p, k.act, opts.smooth)
    delta = zero if rp.delta is None else jnp.clip(at_step(rp.delta, idx), -k.delta_max, k.delta_max)
    thrust = zero if rp.thrust is None else at_step(rp.thrust, idx) + zero
    delta_r = None
    if rp.delta_rudder is not None:
        delta_r = jnp.clip(at_step(rp.delta_rudder, idx), -k.heading.rudder_max, k.heading.rudder_max)
    rpm = None
    cs_next = cs._replace(delta_prev=delta, sens=sens_next)
    if opts.remus_form is not None:  # the trace shows the REMUS actuator states: the log's, at t + dt
        n = at_step(rp.rpm, idx)
        rpm = jnp.clip(n, -params.vehicle.rpm_max, params.vehicle.rpm_max)
        nxt = jnp.minimum(idx + 1, rp.rpm.shape[-1] - 1)
        cs_next = cs_next._replace(remus=remus_inputs.RemusActState(
            -at_step(rp.delta_rudder, nxt), -at_step(rp.delta, nxt), at_step(rp.rpm, nxt)))
        thrust = zero
    u = Controls(tau_p, thrust, delta, delta_r, rpm)
    out = ControlOutput(x.z, x.z, zero, x.theta, k.theta_cap + zero, r_d,
                        dive_plane_pressure(c, m.flow.U2), None, None)
    return u, cs_next, out


def initial_remus_state(rp):
    """The REMUS actuator states at t = 0 of a replay: the log's first values (our signs negated
    into PVS's, control/remus_inputs.py)."""
    return remus_inputs.RemusActState(-at_step(rp.delta_rudder, 0), -at_step(rp.delta, 0),
                                      at_step(rp.rpm, 0))
