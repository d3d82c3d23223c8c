"""SCARA equations of motion against MuJoCo, energy balance, end stops and optional effects."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sim_scara import ArmDynamics, HOME_POSE, ScaraArm, ScaraParams, kinetic_energy
from sim_scara.integration import rk4_zero_order_hold

SAMPLE_TIME = 0.01
ENCODER_COUNT = 2.0 * math.pi / 2**17


def mjcf_two_link_arm(params: ScaraParams, viscous: bool) -> str:
    """MJCF of the same arm: two hinge links about z, payload welded at the tip, no gravity.

    The reflected rotor inertias are MuJoCo joint ``armature`` (added to the diagonal of the
    joint-space inertia matrix), the viscous friction is joint ``damping``.
    """
    (l1, l2), (m1, m2), (c1, c2) = params.link_lengths, params.link_masses, params.link_com
    (i1, i2), (jr1, jr2) = params.link_inertias, params.reflected_rotor_inertias
    b1, b2 = params.viscous_friction if viscous else (0.0, 0.0)
    ip = params.payload_inertia  # a planar check: only the z inertia matters; x, y balance it
    return f"""
<mujoco model="scara_check">
  <option timestep="0.0005" integrator="RK4" gravity="0 0 0"/>
  <worldbody>
    <body name="link1">
      <joint name="joint1" type="hinge" axis="0 0 1" armature="{jr1!r}" damping="{b1!r}"/>
      <inertial pos="{c1!r} 0 0" mass="{m1!r}" diaginertia="{i1 / 2!r} {i1 / 2!r} {i1!r}"/>
      <body name="link2" pos="{l1!r} 0 0">
        <joint name="joint2" type="hinge" axis="0 0 1" armature="{jr2!r}" damping="{b2!r}"/>
        <inertial pos="{c2!r} 0 0" mass="{m2!r}" diaginertia="{i2 / 2!r} {i2 / 2!r} {i2!r}"/>
        <body name="syringe" pos="{l2!r} 0 0">
          <inertial pos="0 0 0" mass="{params.payload_mass!r}"
                    diaginertia="{ip / 2!r} {ip / 2!r} {ip!r}"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="joint1" gear="1"/>
    <motor joint="joint2" gear="1"/>
  </actuator>
</mujoco>
"""


def mujoco_trajectory(params: ScaraParams, torques: np.ndarray, viscous: bool) -> np.ndarray:
    """Joint angles after each zero-order-held torque sample, simulated by MuJoCo."""
    model = mujoco.MjModel.from_xml_string(mjcf_two_link_arm(params, viscous))
    data = mujoco.MjData(model)
    data.qpos[:] = HOME_POSE
    steps_per_sample = round(SAMPLE_TIME / model.opt.timestep)
    angles = []
    for torque in torques:
        data.ctrl[:] = torque
        mujoco.mj_step(model, data, nstep=steps_per_sample)
        angles.append(data.qpos.copy())
    return np.array(angles)


def smooth_random_torques(n_samples: int, scale: tuple[float, float], seed: int) -> np.ndarray:
    """A band-limited random torque sequence (sum of a few sines with random phases)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_samples) * SAMPLE_TIME
    freqs = rng.uniform(0.3, 3.0, size=(4, 2))
    phases = rng.uniform(0.0, 2.0 * math.pi, size=(4, 2))
    waves = np.sin(2.0 * math.pi * freqs[None] * t[:, None, None] + phases[None]).sum(axis=1)
    return waves / 4.0 * np.asarray(scale)


@pytest.mark.parametrize("viscous", [False, True], ids=["frictionless", "viscous"])
def test_rigid_dynamics_match_mujoco(viscous: bool) -> None:
    """Same masses, inertias, rotor armature and torques: MuJoCo and the model agree over 1 s."""
    params = ScaraParams(coulomb_friction=(0.0, 0.0),
                         viscous_friction=ScaraParams().viscous_friction if viscous else (0.0, 0.0))
    torques = smooth_random_torques(100, scale=(8.0, 2.0), seed=7)
    ours = ScaraArm(params, sample_time=SAMPLE_TIME, noise_std=0.0).simulate(torques)[1:, :2]
    theirs = mujoco_trajectory(params, torques, viscous)
    moved = np.ptp(ours, axis=0)
    assert np.all(moved > 0.3), f"the test motion is too small to be a check: {moved}"
    inside = (ours > params.joint_lower) & (ours < params.joint_upper)
    assert inside.all(), "the check must not touch the end stops"
    assert np.max(np.abs(ours - theirs)) < 1e-3 * ENCODER_COUNT


def test_inertia_matrix_matches_mujoco() -> None:
    params = ScaraParams()
    model = mujoco.MjModel.from_xml_string(mjcf_two_link_arm(params, viscous=False))
    data = mujoco.MjData(model)
    dynamics = ArmDynamics(params)
    for beta in np.linspace(-2.4, 2.4, 7):
        data.qpos[:] = (0.3, beta)
        mujoco.mj_forward(model, data)
        full = np.zeros((2, 2))
        mujoco.mj_fullM(model, data, full)
        m11, m12, m22, _ = dynamics.inertia_terms(beta)
        np.testing.assert_allclose([[m11, m12], [m12, m22]], full, rtol=1e-9)


def mujoco_with_coulomb(params: ScaraParams, torques: np.ndarray, timestep: float) -> np.ndarray:
    """MuJoCo run with ``-tau_c tanh(qdot / v_s)`` as ``qfrc_applied``, held over each step."""
    model = mujoco.MjModel.from_xml_string(mjcf_two_link_arm(params, viscous=True))
    model.opt.timestep = timestep
    data = mujoco.MjData(model)
    data.qpos[:] = HOME_POSE
    coulomb = np.asarray(params.coulomb_friction)
    angles = []
    for torque in torques:
        data.ctrl[:] = torque
        for _ in range(round(SAMPLE_TIME / timestep)):
            data.qfrc_applied[:] = -coulomb * np.tanh(data.qvel / params.friction_velocity)
            mujoco.mj_step(model, data)
        angles.append(data.qpos.copy())
    return np.array(angles)


def test_coulomb_friction_matches_mujoco_with_the_same_friction_law() -> None:
    """Coulomb friction enters where MuJoCo puts an applied joint torque (sign and coupling).

    MuJoCo has no smooth Coulomb law, so the test applies it as ``qfrc_applied`` refreshed every
    MuJoCo step. Holding it over a step is first-order accurate, so two step sizes are
    Richardson-extrapolated to remove that error.
    """
    params = ScaraParams()
    # Joint 2 sticks and slips under this sequence: the friction law's steep part is exercised.
    torques = smooth_random_torques(50, scale=(30.0, 8.0), seed=1)
    theirs = 2.0 * mujoco_with_coulomb(params, torques, 2e-5) - mujoco_with_coulomb(params, torques, 4e-5)
    ours = ScaraArm(params, sample_time=SAMPLE_TIME, noise_std=0.0).simulate(torques)[1:, :2]
    assert np.all(np.ptp(ours, axis=0) > 0.2)
    assert np.max(np.abs(ours - theirs)) < 0.01 * ENCODER_COUNT


def free_motion(params: ScaraParams, velocity: tuple[float, float], n_samples: int) -> np.ndarray:
    """Full-state trajectory from the home pose with an initial velocity and zero input."""
    dynamics = ArmDynamics(params)
    z = dynamics.full_state(np.array([*HOME_POSE, *velocity])).tolist()
    arm = ScaraArm(params)
    states = [z]
    for _ in range(n_samples):
        states.append(rk4_zero_order_hold(dynamics.derivative, states[-1], 0.0, 0.0,
                                          SAMPLE_TIME, arm.substeps))
    return np.array(states)


FRICTIONLESS = dict(coulomb_friction=(0.0, 0.0), viscous_friction=(0.0, 0.0))


def test_energy_is_conserved_without_friction_and_input() -> None:
    params = ScaraParams(**FRICTIONLESS)
    states = free_motion(params, (1.5, -2.0), 100)
    energy = kinetic_energy(states, params)
    assert np.all(states[:, 1] > params.joint_lower[1]) and np.all(states[:, 0] < params.joint_upper[0])
    assert np.ptp(states[:, 1]) > 1.0, "the motion must exercise the configuration dependence"
    assert np.max(np.abs(energy - energy[0])) < 1e-9 * energy[0]


@pytest.mark.parametrize(("option", "tolerance"), [
    # The dead zone's kinks at every gear contact lower RK4's order there.
    (dict(backlash=0.002, gear_damping=0.0), 2e-5),
    (dict(elastic_payload=True, payload_damping_ratio=0.0), 1e-7)], ids=["backlash", "elastic_payload"])
def test_total_energy_is_conserved_with_lossless_optional_effects(option: dict, tolerance: float) -> None:
    params = ScaraParams(**FRICTIONLESS, **option)
    dynamics = ArmDynamics(params)
    states = free_motion(params, (1.5, -2.0), 100)
    energy = dynamics.kinetic_energy(states) + dynamics.potential_energy(states)
    assert np.max(dynamics.potential_energy(states)) > 1e-6, "the spring must be exercised"
    assert np.max(np.abs(energy - energy[0])) < tolerance * energy[0]


@pytest.mark.parametrize("option", [{}, dict(backlash=0.002), dict(elastic_payload=True)],
                         ids=["rigid", "backlash", "elastic_payload"])
def test_energy_never_increases_with_friction(option: dict) -> None:
    params = ScaraParams(**option)
    dynamics = ArmDynamics(params)
    states = free_motion(params, (2.0, -3.0), 60)
    energy = dynamics.kinetic_energy(states) + dynamics.potential_energy(states)
    assert energy[-1] < 0.05 * energy[0], "friction must bring the arm nearly to rest"
    assert np.all(np.diff(energy) <= 1e-12 * energy[0])


def test_end_stop_holds_the_joint_and_dissipates() -> None:
    """Full torque into the joint-2 stop: it stops within a few mrad and does not bounce away."""
    params = ScaraParams()
    arm = ScaraArm(params, noise_std=0.0)
    u = np.tile([0.0, params.torque_limits[1]], (100, 1))
    beta = arm.simulate(u)[:, 1]
    limit = params.joint_upper[1]
    assert beta.max() > limit, "the stop must be reached"
    # It arrives at about 19 rad/s: the stiff stop still keeps the overshoot near 1 degree.
    assert beta.max() - limit < 0.02
    static = params.torque_limits[1] / params.stop_stiffness
    np.testing.assert_allclose(beta[-20:] - limit, static, rtol=0.1,
                               err_msg="held against the stop, spring balancing the torque")
    frictionless = ScaraParams(**FRICTIONLESS)
    states = free_motion(frictionless, (0.0, 8.0), 60)
    energy = kinetic_energy(states[:, :4], frictionless) + ArmDynamics(frictionless).potential_energy(states)
    assert states[:, 1].max() > frictionless.joint_upper[1], "the free motion must hit the stop"
    assert np.all(np.diff(energy) <= 1e-12 * energy[0]), "Hunt-Crossley damping only dissipates"
    assert energy[-1] < energy[0]


def test_backlash_decouples_motor_and_link_inside_the_gap() -> None:
    gap = 0.01
    params = ScaraParams(**FRICTIONLESS, backlash=gap)
    dynamics = ArmDynamics(params)
    z = dynamics.full_state(np.array([*HOME_POSE, 0.0, 0.0]))
    z[5] = 0.5  # the motor turns at 0.5 rad/s, the link is at rest: contact after 20 ms
    states = [z.tolist()]
    for _ in range(6):
        states.append(rk4_zero_order_hold(dynamics.derivative, states[-1], 0.0, 0.0,
                                          SAMPLE_TIME, 40))
    states = np.array(states)
    assert np.all(states[:2, 1] == HOME_POSE[1]) and np.all(states[:2, 3] == 0.0)
    assert states[-1, 3] > 0.05, "after closing the gap the motor drives the link"


def test_elastic_payload_rings_at_its_frequency() -> None:
    """With the arm nearly rigid against a light load, the payload swings at its mount frequency."""
    params = ScaraParams(**FRICTIONLESS, elastic_payload=True, payload_mass=0.01,
                         payload_damping_ratio=0.0)
    dynamics = ArmDynamics(params)
    z = dynamics.full_state(np.array([*HOME_POSE, 0.0, 0.0]))
    i = dynamics.payload_index
    z[i] += 1e-3  # displace the syringe 1 mm along x
    states = [z.tolist()]
    for _ in range(200):
        states.append(rk4_zero_order_hold(dynamics.derivative, states[-1], 0.0, 0.0,
                                          0.001, 4))
    x = np.array(states)[:, i] - np.array(states)[0, i] + 1e-3
    spectrum = np.abs(np.fft.rfft(x - x.mean(), n=8192))
    peak = np.fft.rfftfreq(8192, 0.001)[np.argmax(spectrum)]
    assert peak == pytest.approx(params.payload_frequency, rel=0.03)


def test_integration_is_converged_far_below_the_encoder_count() -> None:
    torques = smooth_random_torques(100, scale=(15.0, 5.0), seed=11)
    coarse = ScaraArm(noise_std=0.0)
    fine = ScaraArm(noise_std=0.0, substeps=4 * coarse.substeps)
    error = np.abs(coarse.simulate(torques)[:, :2] - fine.simulate(torques)[:, :2]).max()
    assert error < 1e-3 * ENCODER_COUNT
