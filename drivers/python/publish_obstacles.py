#!/usr/bin/env python3
"""Publishes obstacles into a running stack on its obstacle input service
(docs/obstacle-input.md): what a perception process would do, from the command line.

    python3 drivers/python/publish_obstacles.py --run 0000000000a1 \\
        --disk 1 0.5 1.3 0.08 0.3 --velocity 1 0 -0.25 [--box 2 X Y W H LAYER] \\
        [--rate 50] [--lifetime 0.1] [--duration 5] [--quiet-after 2]

A spatial run takes spheres, `--sphere ID X Y Z RADIUS SOI`, and a velocity of three
components, `--velocity ID VX VY VZ`.

Each obstacle starts where its --disk or --box puts it and moves at its --velocity; every
1/rate seconds the publisher sends all of them as one ObstacleInput, stamped with this
machine's CLOCK_MONOTONIC, each sighting good for --lifetime seconds. The run's scenario
must declare the ids in its [obstacle_input]; the supervisor refuses (and counts) any
set it cannot trust. --quiet-after stops publishing but stays up, as a perception process
that hangs would: the run's scenario decides what then happens (by default it aborts,
the arm braked). Ends after --duration, on Ctrl-C, or when --count sets are sent.

Also a module: `Publisher(run).send(obstacles)` sends one set of `Obstacle`s.
"""

import argparse
import signal
import sys
import time

import ccs_ports
import ccs_wire as w

NODE_NAME = "obstacle-input-py"  # ipc_types: input publishers' nodes start "obstacle-input"


class Obstacle:
    """One obstacle of a set: a disk or a sphere (centre, radius, SOI radius; on the wire
    both are DISK, a sphere with its z) or a box (lower corner, sides, boundary layer),
    with its velocity and its sighting's lifetime."""

    def __init__(self, id, kind, position, velocity=(0.0, 0.0), size=(0.0, 0.0), radius=0.0, soi=0.0,
                 lifetime_s=0.1):
        self.id, self.kind = id, kind
        self.position, self.velocity, self.size = tuple(position), tuple(velocity), tuple(size)
        self.radius, self.soi, self.lifetime_s = radius, soi, lifetime_s

    @staticmethod
    def disk(id, centre, radius, soi, velocity=(0.0, 0.0), lifetime_s=0.1):
        return Obstacle(id, w.DISK, centre, velocity, radius=radius, soi=soi, lifetime_s=lifetime_s)

    @staticmethod
    def box(id, corner, size, layer, velocity=(0.0, 0.0), lifetime_s=0.1):
        return Obstacle(id, w.BOX, corner, velocity, size=size, soi=layer, lifetime_s=lifetime_s)

    def moved(self, dt):
        """This obstacle dt seconds later."""
        p = tuple(x + v * dt for x, v in zip(self.position, self.velocity))
        return Obstacle(self.id, self.kind, p, self.velocity, self.size, self.radius, self.soi, self.lifetime_s)


def in_space(v):
    """x, y or x, y, z as the wire's SPACE_DIM coordinates (a missing z is 0)."""
    if not 1 <= len(v) <= w.SPACE_DIM:
        raise ValueError(f"{len(v)} coordinates; an obstacle has at most {w.SPACE_DIM}")
    return tuple(v) + (0.0,) * (w.SPACE_DIM - len(v))


class Publisher:
    """A publisher on run `run`'s obstacle input (up to INPUT_PUBLISHERS at once)."""

    def __init__(self, run):
        self.run = run
        self.node = ccs_ports.node(run, NODE_NAME)
        service = ccs_ports.topic(self.node, run, w.OBSTACLE_INPUT, w.ObstacleInput)
        self.out = service.publisher_builder().max_loaned_samples(2).create()
        self.seq = 0

    def send(self, obstacles, stamp_ns=None):
        """Sends `obstacles` (at most MAX_OBSTACLES) as one set, seen at `stamp_ns`
        (default: now)."""
        if len(obstacles) > w.MAX_OBSTACLES:
            raise ValueError(f"{len(obstacles)} obstacles; a set holds at most {w.MAX_OBSTACLES}")
        self.seq += 1
        m = w.ObstacleInput()
        m.seq = self.seq
        m.stamp_ns = time.monotonic_ns() if stamp_ns is None else stamp_ns
        m.count = len(obstacles)
        for slot, o in zip(m.obstacles, obstacles):
            slot.id, slot.kind = o.id, o.kind
            # Planar obstacles are given in x, y: z is 0 on the wire.
            slot.position[:] = in_space(o.position)
            slot.velocity[:] = in_space(o.velocity)
            slot.size[:] = in_space(o.size)
            slot.radius, slot.soi, slot.lifetime_s = o.radius, o.soi, o.lifetime_s
        self.out.send_copy(m)


def parse(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", required=True, help="the run id (12 hex digits) the supervisor was started with")
    ap.add_argument("--disk", nargs=5, action="append", default=[], metavar=("ID", "X", "Y", "RADIUS", "SOI"),
                    help="a disk: centre (m), radius and SOI radius (m)")
    ap.add_argument("--box", nargs=6, action="append", default=[], metavar=("ID", "X", "Y", "W", "H", "LAYER"),
                    help="a box: lower-left corner, sides, boundary layer (m)")
    ap.add_argument("--sphere", nargs=6, action="append", default=[],
                    metavar=("ID", "X", "Y", "Z", "RADIUS", "SOI"),
                    help="a sphere, for a spatial run: centre (m), radius and SOI radius (m)")
    ap.add_argument("--velocity", nargs="+", action="append", default=[], metavar="ID VX VY [VZ]",
                    help="obstacle ID moves at (VX, VY) m/s, or (VX, VY, VZ) (default: still)")
    ap.add_argument("--rate", type=float, default=50.0, help="sets per second (default 50)")
    ap.add_argument("--lifetime", type=float, default=0.1, help="each sighting is good this long, s (default 0.1)")
    ap.add_argument("--duration", type=float, help="end after this long, s (default: on Ctrl-C)")
    ap.add_argument("--count", type=int, help="end after this many sets")
    ap.add_argument("--quiet-after", type=float, help="stop publishing after this long, s, but stay up")
    args = ap.parse_args(argv)
    if any(len(v) not in (3, 4) for v in args.velocity):
        ap.error("--velocity takes an id and two or three components")
    velocities = {int(v[0]): tuple(float(c) for c in v[1:]) for v in args.velocity}
    obstacles = []
    for i, x, y, z, r, soi in args.sphere:
        v = velocities.pop(int(i), (0.0, 0.0, 0.0))
        centre = (float(x), float(y), float(z))
        obstacles.append(Obstacle.disk(int(i), centre, float(r), float(soi), v, args.lifetime))
    for i, x, y, r, soi in args.disk:
        v = velocities.pop(int(i), (0.0, 0.0))
        obstacles.append(Obstacle.disk(int(i), (float(x), float(y)), float(r), float(soi), v, args.lifetime))
    for i, x, y, wd, h, layer in args.box:
        v = velocities.pop(int(i), (0.0, 0.0))
        obstacles.append(Obstacle.box(int(i), (float(x), float(y)), (float(wd), float(h)), float(layer), v,
                                      args.lifetime))
    if velocities:
        ap.error(f"--velocity for ids that are neither a --disk, a --sphere nor a --box: {sorted(velocities)}")
    if not obstacles:
        ap.error("nothing to publish: give at least one --disk, --sphere or --box")
    if not args.rate > 0:
        ap.error("--rate must be positive")
    return args, obstacles


def main(argv=None):
    args, obstacles = parse(sys.argv[1:] if argv is None else argv)
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    publisher = Publisher(args.run)
    period_ns = int(1e9 / args.rate)
    start = time.monotonic_ns()
    end = None if args.duration is None else start + int(args.duration * 1e9)
    quiet = None if args.quiet_after is None else start + int(args.quiet_after * 1e9)
    where = w.service_name(args.run, w.OBSTACLE_INPUT)
    print(f"publish_obstacles: {len(obstacles)} obstacles at {args.rate:g} Hz on {where}", file=sys.stderr)
    next_ns = start
    while not stop and (end is None or next_ns < end) and (args.count is None or publisher.seq < args.count):
        now = time.monotonic_ns()
        if next_ns > now:
            time.sleep((next_ns - now) / 1e9)
            continue
        next_ns += period_ns
        if quiet is not None and now >= quiet:
            continue
        dt = (now - start) / 1e9
        publisher.send([o.moved(dt) for o in obstacles], stamp_ns=now)
    print(f"publish_obstacles: sent {publisher.seq} sets", file=sys.stderr)
    del publisher
    ccs_ports.remove_leftovers(args.run)
    return 0


if __name__ == "__main__":
    sys.exit(main())
