#!/usr/bin/env python3
"""A driver on MuJoCo: the arm of a scenario simulated by a physics engine written
elsewhere, behind the same driver contract as the Rust plant (docs/driver-guide.md).

    python3 drivers/mujoco/mujoco_driver.py --scenario FILE.toml [--run ID]
        [--mode realtime|lockstep] [--wait sleep|hybrid|spin] [--core N] [--fifo PRIO] [--mlock]
        [--out DIR]

The contract's duties (pacing on absolute deadlines, the torque guard, the watchdog's hold
and safe stop, heartbeats, the orphan rule) are the Python driver's (sim_driver.drive);
what this file brings is the arm. From the scenario's links it writes an MJCF: one body
per link on a hinge about z at the end of the previous link, the link a thin uniform rod
(its mass at mid-length, m l^2 / 12 about its centre, nothing about its own axis) as the
Rust plant takes it, the link's friction as the joint's damping, no gravity (the arm
moves in a horizontal plane), no contacts. Each period is one MuJoCo step of the run's
period with the RK4 integrator, the applied torque held over it as generalized force:
the Rust plant's method (plant/src/simulator.rs), so the two agree to rounding.

A spatial scenario's arm is its URDF as MuJoCo compiles it (MujocoSpatialArm): the
scenario's friction as joint damping (MuJoCo ignores the URDF's), no hard joint stops,
no contacts, the scenario's gravity, and the driver's gravity compensation from MuJoCo's
own bias force, each joint's torque limit its URDF effort capped by torque_limit_nm.

Both arms carry the run's obstacles and capsules on their links, which MuJoCo measures
every cycle and never feels (clearance.py): with --out DIR the driver writes the contacts,
the deepest penetration and the smallest distance it found to DIR/mujoco.json.
"""

import math
import os
import sys
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))
import sim_driver  # noqa: E402

import clearance  # noqa: E402

sim_driver.NAME = "mujoco_driver"

# A thin rod has no inertia about its own axis; MuJoCo wants a positive one. Rotation is
# about z only, so this value never enters the motion.
AXIAL_INERTIA = 1e-9


def planar_mjcf(links):
    """The MJCF of a planar arm of thin uniform rods (length_m, mass_kg, friction_nms),
    its tip a body at the end of the last link."""
    body = f'<body name="tip" pos="{float(links[-1]["length_m"])!r} 0 0"/>'
    for i, link in reversed(list(enumerate(links))):
        length, mass, friction = float(link["length_m"]), float(link["mass_kg"]), float(link["friction_nms"])
        at = 0.0 if i == 0 else float(links[i - 1]["length_m"])
        rod = mass * length * length / 12.0
        body = (
            f'<body name="link{i + 1}" pos="{at!r} 0 0">'
            f'<joint name="joint{i + 1}" type="hinge" axis="0 0 1" damping="{friction!r}"/>'
            f'<inertial pos="{length / 2.0!r} 0 0" mass="{mass!r}" diaginertia="{AXIAL_INERTIA} {rod!r} {rod!r}"/>'
            f"{body}</body>"
        )
    return (
        '<mujoco model="planar-arm"><compiler angle="radian" inertiafromgeom="false"/>'
        '<option gravity="0 0 0" integrator="RK4" timestep="0.001"/>'
        f"<worldbody>{body}</worldbody></mujoco>"
    )


def step(m, d, q, qd, tau, dt):
    """One MuJoCo step of `dt` from the published state (q, qd), `tau` held as generalized
    force: the engine's state is the state the controller saw, so nothing drifts."""
    m.opt.timestep = dt
    d.qpos[:] = q
    d.qvel[:] = qd
    d.qfrc_applied[:] = tau
    mujoco.mj_step(m, d)
    return d.qpos.tolist(), d.qvel.tolist()


def planned_cycles(scenario):
    """The cycles the scenario asks for (its duration over its period)."""
    return round(float(scenario["duration_s"]) / float(scenario.get("period_s", 0.001)))


class MujocoArm:
    """A planar scenario's arm in MuJoCo, stepped one period at a time."""

    def __init__(self, scenario):
        links = scenario["arm"]["links"]
        spec = mujoco.MjSpec.from_string(planar_mjcf(links))
        radii = [clearance.PLANAR_RADIUS_M] * len(links)
        self.model, world = clearance.add_world(spec, radii, "tip", clearance.tip_exemptions(scenario), planar=True)
        self.data = mujoco.MjData(self.model)
        self.n = self.model.nv
        self.onlooker = clearance.Clearance(self.model, world, planned_cycles(scenario))

    def step(self, q, qd, tau, dt):
        """One period of `dt` from (q, qd) with `tau` held over it."""
        return step(self.model, self.data, q, qd, tau, dt)


class MujocoSpatialArm:
    """A spatial scenario's arm in MuJoCo, compiled from its URDF as it is: the URDF's
    joint damping (which MuJoCo ignores) is the scenario's friction, its joint ranges are
    not hard stops (the controller keeps them as constraints, as with the Rust plant),
    nothing touches anything, gravity is the scenario's. When the scenario says the
    driver compensates gravity, MuJoCo's own bias force at the state (qfrc_bias at rest)
    is added to the torque over the period, as the Rust plant adds its g(q)."""

    def __init__(self, scenario, path):
        arm = scenario["arm"]
        urdf = os.path.join(os.path.dirname(os.path.abspath(path)), arm["urdf"])
        spec = mujoco.MjSpec.from_file(urdf)
        # The URDF's fixed links stay bodies, so the tip is one (the dynamics are the same).
        spec.compiler.fusestatic = False
        # The capsules and obstacles touch nothing, which a URDF's compile takes for visual
        # geoms and drops unless told not to.
        spec.compiler.discardvisual = False
        spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
        radii = [float(r) for r in arm["radii_m"]]
        self.model, world = clearance.add_world(spec, radii, arm["tip"], clearance.tip_exemptions(scenario),
                                                planar=False)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.n = m.nv
        m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        m.opt.gravity[:] = [float(g) for g in arm.get("gravity_m_s2", [0.0, 0.0, -9.81])]
        m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
        m.dof_damping[:] = [float(c) for c in arm["friction_nms"]]
        m.jnt_limited[:] = 0
        self.compensate = bool(arm.get("gravity_compensation", True))
        # Each joint's limit: its URDF effort, capped by the scenario's torque_limit_nm.
        efforts = urdf_efforts(urdf)
        cap = float(arm["torque_limit_nm"])
        self.torque_limits = [min(efforts.get(m.joint(j).name, math.inf), cap) for j in range(m.njnt)]
        self.onlooker = clearance.Clearance(self.model, world, planned_cycles(scenario))

    def gravity(self, q):
        """The joint torques that hold the arm still against gravity at `q`."""
        m, d = self.model, self.data
        d.qpos[:] = q
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        return d.qfrc_bias.copy()

    def step(self, q, qd, tau, dt):
        """One period of `dt` from (q, qd) with `tau` (and the gravity at q) held over it."""
        drive = np.asarray(tau, dtype=float) + (self.gravity(q) if self.compensate else 0.0)
        return step(self.model, self.data, q, qd, drive, dt)


def urdf_efforts(urdf):
    """Each joint's `effort` limit in the URDF, by name (an effort of 0 is none given)."""
    efforts = {}
    for joint in ET.parse(urdf).getroot().iter("joint"):
        limit = joint.find("limit")
        effort = float(limit.get("effort", "0")) if limit is not None else 0.0
        efforts[joint.get("name")] = effort if effort > 0.0 else math.inf
    return efforts


def mujoco_arm(scenario, path):
    """The MuJoCo arm of a scenario: from its links (planar) or its URDF (spatial)."""
    if "urdf" in scenario.get("arm", {}):
        return MujocoSpatialArm(scenario, path)
    return MujocoArm(scenario)


def arguments(ap):
    ap.add_argument("--out", help="write what MuJoCo measured of the clearance to DIR/mujoco.json when the "
                                  "driver leaves (the supervisor's --out, beside the run's files)")


if __name__ == "__main__":
    sys.exit(sim_driver.main(mujoco_arm, __doc__.splitlines()[0], arguments))
