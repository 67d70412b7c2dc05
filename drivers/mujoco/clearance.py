"""The run's obstacles in MuJoCo's world, and the arm's clearance as MuJoCo measures it:
a ground truth from outside the stack (drivers/mujoco/README.md, "Ground truth").

Each link carries a capsule geom of the scenario's radius from its joint's origin to the
next joint's (the last to the tip): the capsules the stack's own clearance is computed
for (a planar arm's links are segments: their capsules are PLANAR_RADIUS_M thin). Each of
MAX_OBSTACLES mocap bodies carries a sphere and a box; every cycle the obstacle set the
supervisor published for it moves them and sizes them: a disk is a sphere about its
centre (in the plane z = 0 the same distance as a vertical cylinder's), a rectangle or
box is a box from its corner (an infinite side INFINITE_SIDE_M long; a rectangle
PLANAR_THICKNESS_M thick about the plane). No geom takes part in the dynamics (contype and
conaffinity 0): the obstacles are measured, not felt, so the arm moves as the Rust plant's
does and a penetration is how far into an obstacle the arm went.

Per measured cycle, mj_geomDistance gives every (link, obstacle) pair's signed distance,
surface to surface: a negative one is a contact, its depth a penetration. The last link's
part that an obstacle exempts (tip_exempt_m) is its own capsule, not measured against that
obstacle, as the stack does not constrain it.
"""

import ctypes
import json
import math
import os
import sys

import mujoco
import numpy as np

import ccs_wire as w

# A planar arm's links are segments; MuJoCo's capsules need a radius. 1 um shifts every
# distance by 1 um, a thousandth of the 1 mm the comparison allows.
PLANAR_RADIUS_M = 1e-6
# A box side the scenario gives as infinite (a quadrant), and a rectangle's thickness
# about the plane: far beyond any arm's reach, small enough to keep distances exact.
INFINITE_SIDE_M = 100.0
PLANAR_THICKNESS_M = 2.0
# Distances beyond this are "far" (mj_geomDistance's distmax).
FAR_M = 10.0
# A cycle with no set of its own is measured against the newest earlier set moved along
# its velocities, as the realtime controller does, for at most this many cycles.
EXTRAPOLATE_CYCLES = 10
# The supervisor publishes sets at most 192 cycles ahead (lockstep); one further ahead
# than this is refused, so no publisher can make the sets kept grow without bound.
MAX_AHEAD_CYCLES = 1000

SET_PTR = ctypes.POINTER(w.ObstacleSet)


def tip_exemptions(scenario):
    """Every tip_exempt_m the scenario gives (its obstacles' exempt tip lengths)."""
    found = set()

    def walk(v):
        if isinstance(v, dict):
            for key, x in v.items():
                if key == "tip_exempt_m" and isinstance(x, (int, float)) and x > 0:
                    found.add(float(x))
                else:
                    walk(x)
        elif isinstance(v, list):
            for x in v:
                walk(x)

    walk(scenario)
    return sorted(found)


class Capsule:
    """One measured piece of a link: link index, arc length from the joint, its geom."""

    def __init__(self, link, start, end, length, geom):
        self.link, self.start, self.end, self.length, self.geom = link, start, end, length, geom

    def exempt(self, tip_exempt, last):
        """Whether an obstacle that exempts `tip_exempt` of the last link exempts this."""
        return last and tip_exempt > 0 and self.start >= self.length - tip_exempt - 1e-12


def add_world(spec, radii, tip_body, exemptions, planar):
    """Adds the link capsules and the obstacle slots to `spec` (a MuJoCo arm of
    len(radii) hinge joints whose tip is body `tip_body`); returns the compiled model and
    what Clearance needs to find its geoms."""
    # Where each link runs, in its own body's frame: from one compile, at the zero pose.
    m0 = spec.compile()
    d0 = mujoco.MjData(m0)
    mujoco.mj_kinematics(m0, d0)
    n = m0.njnt
    tip = d0.xpos[m0.body(tip_body).id].copy()
    pieces = []
    for k in range(n):
        body = m0.jnt_bodyid[k]
        rot = d0.xmat[body].reshape(3, 3)
        start = rot.T @ (d0.xanchor[k] - d0.xpos[body])
        end = rot.T @ ((d0.xanchor[k + 1] if k + 1 < n else tip) - d0.xpos[body])
        length = float(np.linalg.norm(end - start))
        # The last link is cut where each exemption starts, so each piece is wholly in or
        # out of every obstacle's exempt tip.
        cuts = [0.0] + [length - e for e in exemptions if k == n - 1 and 0 < e < length] + [length]
        cuts = sorted(set(cuts))
        for a, b in zip(cuts, cuts[1:]) if length > 0 else [(0.0, 0.0)]:
            pieces.append((k, m0.body(body).name, start, end, length, a, b))
    for i, (k, body, start, end, length, a, b) in enumerate(pieces):
        geom = spec.body(body).add_geom(name=f"link{k + 1}_piece{i}", contype=0, conaffinity=0)
        geom.size = [float(radii[k]), 0.0, 0.0]
        if b - a <= 0:
            # A link of no length (two joints at one point) is that joint: a sphere.
            geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
            geom.pos = start
        else:
            geom.type = mujoco.mjtGeom.mjGEOM_CAPSULE
            axis = (end - start) / length
            geom.fromto = np.concatenate([start + a * axis, start + b * axis])
    for j in range(w.MAX_OBSTACLES):
        body = spec.worldbody.add_body(name=f"obstacle{j}", mocap=True, pos=[0.0, 0.0, -1e3])
        body.add_geom(name=f"obstacle{j}_sphere", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.1, 0, 0],
                      contype=0, conaffinity=0)
        body.add_geom(name=f"obstacle{j}_box", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.1, 0.1, 0.1],
                      contype=0, conaffinity=0)
    model = spec.compile()
    capsules = [Capsule(k, a, b, length, model.geom(f"link{k + 1}_piece{i}").id)
                for i, (k, _, _, _, length, a, b) in enumerate(pieces)]
    return model, World(model, capsules, n, planar)


class World:
    """The geoms of the arm and the obstacle slots in a compiled model."""

    def __init__(self, model, capsules, links, planar):
        self.capsules, self.links, self.planar = capsules, links, planar
        self.spheres = [model.geom(f"obstacle{j}_sphere").id for j in range(w.MAX_OBSTACLES)]
        self.boxes = [model.geom(f"obstacle{j}_box").id for j in range(w.MAX_OBSTACLES)]
        self.mocap = [model.body(f"obstacle{j}").mocapid[0] for j in range(w.MAX_OBSTACLES)]


def parse_set(s):
    """An obstacle set as [(kind, position, velocity, size, radius, tip_exempt)], or a
    reason it is not one. Every value is checked: a set is untrusted input."""
    if s.count > w.MAX_OBSTACLES:
        return None, f"count {s.count} over {w.MAX_OBSTACLES}"
    out = []
    for j in range(s.count):
        o = s.obstacles[j]
        kind = w.from_wire(w.ObstacleKind, o.kind)
        position, velocity, size = list(o.position), list(o.velocity), list(o.size)
        finite = position + velocity + [o.radius, o.tip_exempt]
        if kind is None:
            return None, f"obstacle {j}: kind {o.kind}"
        if not all(math.isfinite(v) and abs(v) < w.MAX_JOINT_ABS for v in finite):
            return None, f"obstacle {j}: a position, velocity, radius or tip_exempt not finite"
        if o.radius < 0 or o.tip_exempt < 0 or not all(v >= 0 for v in size):
            return None, f"obstacle {j}: a negative radius, size or tip_exempt"
        out.append((kind, position, velocity, size, o.radius, o.tip_exempt))
    return out, None


class Clearance:
    """The arm's distance to the run's obstacles, every cycle, as MuJoCo measures it; its
    report is the driver's JSON (report()). It is the MuJoCo arms' onlooker
    (sim_driver.drive): listen, observe, finish."""

    def __init__(self, model, world, planned_cycles):
        self.model, self.world, self.planned = model, world, planned_cycles
        self.data = mujoco.MjData(model)
        self.sets = {}
        self.newest = None
        self.rejected, self.first_rejection = 0, None
        self.measured = self.unmeasured = 0
        self.contacts = self.contact_cycles = 0
        self.first_contact_s = None
        self.deepest = 0.0
        self.closest = None  # (distance, t, link, obstacle)
        self.subscriber = None
        self.cycle = 0

    def listen(self, ports):
        """Subscribes to the run's obstacle sets (read only) on the driver's node."""
        service = ports.topic(ports.run, w.OBSTACLES, w.ObstacleSet)
        self.subscriber = service.subscriber_builder().buffer_size(w.topic_qos(w.OBSTACLES).depth).create()

    def take(self):
        """Every set that came, by seq."""
        while self.subscriber is not None:
            sample = self.subscriber.receive()
            if sample is None:
                return
            s = ctypes.cast(sample.payload_ptr, SET_PTR).contents
            obstacles, why = parse_set(s)
            if obstacles is not None and s.seq > self.cycle + MAX_AHEAD_CYCLES:
                obstacles, why = None, f"{s.seq - self.cycle} cycles ahead of cycle {self.cycle}"
            if obstacles is None:
                self.rejected += 1
                if self.first_rejection is None:
                    self.first_rejection = f"seq {s.seq}: {why}"
                    print(f"mujoco_driver: ignoring an obstacle set: {self.first_rejection}", file=sys.stderr)
                continue
            self.sets[s.seq] = obstacles
            self.newest = s.seq if self.newest is None else max(self.newest, s.seq)

    def obstacles_for(self, k, dt):
        """The set for cycle k: its own, or the newest earlier one moved on to it."""
        if k in self.sets:
            return self.sets[k]
        earlier = [s for s in self.sets if s < k]
        if not earlier or k - max(earlier) > EXTRAPOLATE_CYCLES:
            return None
        seq = max(earlier)
        ahead = (k - seq) * dt
        return [(kind, [p + v * ahead for p, v in zip(pos, vel)], vel, size, r, e)
                for kind, pos, vel, size, r, e in self.sets[seq]]

    def observe(self, k, q, dt):
        """Measures the state q of cycle k against the obstacles of cycle k."""
        self.cycle = k
        self.take()
        if k >= self.planned:
            return
        obstacles = self.obstacles_for(k, dt)
        # Sets for cycles gone are of no more use.
        for s in [s for s in self.sets if s < k - EXTRAPOLATE_CYCLES]:
            del self.sets[s]
        if obstacles is None:
            self.unmeasured += 1
            return
        self.measured += 1
        m, d, wd = self.model, self.data, self.world
        d.qpos[:] = q
        geoms = [self.place(j, o) for j, o in enumerate(obstacles)]
        mujoco.mj_kinematics(m, d)
        t = k * dt
        touching = 0
        for j, (geom, o) in enumerate(zip(geoms, obstacles)):
            for c in wd.capsules:
                if c.exempt(o[5], c.link == wd.links - 1):
                    continue
                dist = mujoco.mj_geomDistance(m, d, c.geom, geom, FAR_M, None)
                if self.closest is None or dist < self.closest[0]:
                    self.closest = (dist, t, c.link + 1, j)
                if dist < 0:
                    touching += 1
                    self.deepest = max(self.deepest, -dist)
        if touching:
            self.contacts += touching
            self.contact_cycles += 1
            if self.first_contact_s is None:
                self.first_contact_s = t

    def place(self, j, obstacle):
        """Moves and sizes slot j's geom for `obstacle`; returns the geom measured."""
        kind, position, _, size, radius, _ = obstacle
        m, d, wd = self.model, self.data, self.world
        if kind == w.DISK:
            geom = wd.spheres[j]
            m.geom_size[geom] = [radius, 0.0, 0.0]
            half = [radius] * 3
            centre = list(position)
        else:
            geom = wd.boxes[j]
            sides = [min(s, INFINITE_SIDE_M) for s in size]
            if wd.planar:
                sides[2] = PLANAR_THICKNESS_M
                position = position[:2] + [-PLANAR_THICKNESS_M / 2]
            half = [s / 2 for s in sides]
            m.geom_size[geom] = half
            centre = [p + h for p, h in zip(position, half)]
        # What MuJoCo's distance tests read besides the size: the bounding sphere and box.
        m.geom_rbound[geom] = math.sqrt(sum(h * h for h in half)) if kind != w.DISK else radius
        m.geom_aabb[geom] = [0.0, 0.0, 0.0] + half
        d.mocap_pos[wd.mocap[j]] = centre
        return geom

    def report(self):
        """What MuJoCo measured, as the driver's JSON gives it."""
        dist, t, link, obstacle = self.closest or (None, None, None, None)
        return {
            "engine": f"MuJoCo {mujoco.__version__}",
            "integrator": "RK4",
            "cycles_measured": self.measured,
            "cycles_unmeasured": self.unmeasured,
            "obstacle_sets_rejected": self.rejected,
            "first_rejection": self.first_rejection,
            "contacts": self.contacts,
            "contact_cycles": self.contact_cycles,
            "first_contact_s": self.first_contact_s,
            "deepest_penetration_m": self.deepest,
            "min_distance_m": dist,
            "min_distance_time_s": t,
            "min_distance_link": link,
            "min_distance_obstacle": obstacle,
        }

    def finish(self, args):
        """As the driver leaves: the report into --out DIR, if given."""
        if args.out is not None:
            self.write(args.out)

    def write(self, out):
        """The report into `out`/mujoco.json, and its gist on stderr."""
        r = self.report()
        path = os.path.join(out, "mujoco.json")
        os.makedirs(out, exist_ok=True)
        with open(path, "w") as f:
            json.dump(r, f, indent=1)
            f.write("\n")
        print(f"mujoco_driver: {r['contacts']} contacts, deepest {r['deepest_penetration_m']:.4f} m, "
              f"min distance {r['min_distance_m']} m over {r['cycles_measured']} cycles -> {path}",
              file=sys.stderr)
