"""Scenario definitions: scene geometry and the designed motion.

Each `build_<name>(rng)` returns (scene, designer, mount_height, sway).
Dimensions are in metres, angles in radians; see docs/simulator.md.
"""

from __future__ import annotations

import math

import numpy as np

from .geometry import Scene
from .trajectory import DEG, Designer, rounded_polyline

# reflectivities (0..255, Velodyne-style calibrated reflectivity: <= 100 diffuse)
R_WALL = 75.0
R_FLOOR = 35.0
R_CEIL = 80.0
R_WOOD = 45.0
R_METAL = 90.0
R_DOOR = 55.0
R_RETRO = 230.0


def _room_walls(sc: Scene, x0, y0, x1, y1, h, t=0.15, refl=R_WALL, gaps=None):
    """Four walls around [x0,x1]x[y0,y1] (inner faces on the rectangle).
    gaps: dict side -> list of (s0, s1, z0, z1) openings along that side
    (side in 'S','N','W','E'; s measured along +x for S/N and +y for W/E)."""
    gaps = gaps or {}
    sides = {
        "S": (x0, y0 - t / 2, x1, y0 - t / 2, "x"),
        "N": (x0, y1 + t / 2, x1, y1 + t / 2, "x"),
        "W": (x0 - t / 2, y0, x0 - t / 2, y1, "y"),
        "E": (x1 + t / 2, y0, x1 + t / 2, y1, "y"),
    }
    for side, (ax, ay, bx, by, axis) in sides.items():
        s_lo = ax if axis == "x" else ay
        s_hi = bx if axis == "x" else by
        ext = t if axis == "x" else 0.0  # close the corners on the S/N walls
        cuts = sorted(gaps.get(side, []))
        pieces = []
        cur = s_lo - ext
        for (g0, g1, gz0, gz1) in cuts:
            pieces.append((cur, g0, 0.0, h))
            if gz0 > 0:
                pieces.append((g0, g1, 0.0, gz0))
            if gz1 < h:
                pieces.append((g0, g1, gz1, h))
            cur = g1
        pieces.append((cur, s_hi + ext, 0.0, h))
        for (p0, p1, z0, z1) in pieces:
            if p1 - p0 < 1e-3:
                continue
            if axis == "x":
                sc.box_between(z0 - (0.3 if z0 == 0 else 0), z1, p0, ay, p1, ay, t, refl=refl,
                               label=f"wall{side}")
            else:
                sc.box_between(z0 - (0.3 if z0 == 0 else 0), z1, ax, p0, ax, p1, t, refl=refl,
                               label=f"wall{side}")


def _desk(sc, x, y, yaw, refl=R_WOOD, monitor=True, rng=None):
    c, s = math.cos(yaw), math.sin(yaw)

    def at(dx, dy):
        return x + c * dx - s * dy, y + s * dx + c * dy

    sc.box([x, y, 0.735], [1.6, 0.8, 0.03], yaw=yaw, refl=refl, label="desk")
    for sx in (-0.77, 0.77):
        px, py = at(sx, 0)
        sc.box([px, py, 0.36], [0.03, 0.75, 0.72], yaw=yaw, refl=refl, label="desk")
    # local frame: -y = wall side, +y = aisle side (chair)
    px, py = at(0, -0.38)
    sc.box([px, py, 0.45], [1.5, 0.02, 0.5], yaw=yaw, refl=refl, label="desk")  # modesty panel
    if monitor:
        px, py = at(0.1, -0.2)
        sc.box([px, py, 0.75 + 0.25], [0.6, 0.05, 0.36], yaw=yaw, refl=25.0, label="monitor")
    # chair in front of the desk
    px, py = at(0.0 + (rng.uniform(-0.2, 0.2) if rng is not None else 0), 0.7)
    cyaw = yaw + (rng.uniform(-0.4, 0.4) if rng is not None else 0)
    sc.box([px, py, 0.45], [0.5, 0.5, 0.08], yaw=cyaw, refl=30.0, label="chair")
    qx, qy = px - math.sin(cyaw) * 0.25, py + math.cos(cyaw) * 0.25
    sc.box([qx, qy, 0.8], [0.45, 0.06, 0.55], yaw=cyaw, refl=30.0, label="chair")
    sc.cylinder(px, py, 0.05, 0.41, 0.03, refl=80.0, label="chair")


# ------------------------------------------------------------------ tiny
def build_tiny(rng):
    sc = Scene("tiny")
    # Large enough that a VLP-16 at 1 m sees the floor (beyond ~3.7 m) and the Livox sees more
    # than a near wall: the README example and the pipeline tests need z to be observable.
    W, D, H = 10.0, 7.0, 3.0
    _room_walls(sc, 0, 0, W, D, H, gaps={"S": [(7.2, 8.1, 0.0, 2.05)]})
    sc.box([7.65, -0.25, 1.0], [0.9, 0.04, 2.05], refl=R_DOOR, label="door", wall=False)
    sc.box([W / 2, D / 2, H + 0.1], [W + 0.3, D + 0.3, 0.2], refl=R_CEIL, label="ceiling")
    sc.box([9.55, 0.35, 0.6], [0.8, 0.6, 1.2], refl=R_METAL, label="cabinet")
    sc.box([0.35, 3.5, 0.9], [0.4, 1.8, 1.8], refl=R_WOOD, label="shelf")
    _desk(sc, 4.6, 6.5, math.pi, rng=rng)
    _desk(sc, 7.8, 6.5, math.pi, rng=rng)
    sc.box([1.6, 1.2, 0.3], [0.6, 0.5, 0.6], yaw=0.5, refl=60.0, label="crate")
    sc.cylinder(6.8, 4.6, 0.0, H, 0.18, refl=70.0, label="pillar")
    sc.cylinder(3.2, 1.6, 0.0, H, 0.18, refl=70.0, label="pillar")
    sc.box([5.0, D - 0.02, 1.5], [1.6, 0.03, 1.0], refl=200.0, label="whiteboard")

    def floor(X, Y):
        return 0.008 * np.sin(1.1 * X + 0.3) * np.cos(0.9 * Y) + 0.004 * np.sin(2.7 * X - 1.9 * Y)

    sc.set_ground(-1, -1, W + 1, D + 1, 0.25, floor, refl=R_FLOOR, tex=0.5, noise_sigma=0.002, rng=rng)
    sc.bounds = (-0.5, -0.5, W + 0.5, D + 0.5)
    sc.description = dict(size_m=[W, D, H], notes="room, door recess, two desks, cabinet, shelf, two pillars")
    return sc


def design_tiny(sc, t_static, scale=1.0):
    d = Designer(2.5, 3.3, 0.0, t_static)
    # one smooth out-and-back excursion with a yaw swing: ~1.2 m/s, ~90 deg/s peak
    T = 2.4
    n = int(T / d.dt) + 1
    tau = np.linspace(0, 1, n)
    env = np.sin(math.pi * tau) ** 4
    x = 2.5 + 1.6 * env
    y = 3.3 + 0.45 * np.sin(math.pi * tau) ** 4 * np.sin(2 * math.pi * tau)
    yaw = 0.75 * np.sin(math.pi * tau) ** 2 * np.sin(2 * math.pi * tau)
    t0 = d.state[0]
    d._append(t0 + tau * T, x, y, yaw)
    d.legs.append(("custom", t0, t0 + T, 0))
    return d, 1.0, dict(roll=1.0 * DEG, pitch=0.8 * DEG, bob=0.01, f_step=1.8, v_ref=1.0)


# ------------------------------------------------------------------ office
def build_office(rng):
    sc = Scene("office")
    L, W, H = 12.0, 3.7, 2.8
    win = [(1.5 + 2.6 * k, 2.7 + 2.6 * k, 0.9, 2.3) for k in range(4)]
    _room_walls(sc, 0, 0, L, W, H, gaps={"S": [(10.4, 11.3, 0.0, 2.1)], "N": win})
    # door leaf recessed behind the S wall, windows: panes recessed 0.25 m (glass is
    # mostly transparent for the LiDAR: panes only on two windows, others open)
    sc.box([10.85, -0.32, 1.05], [0.9, 0.04, 2.1], refl=R_DOOR, label="door")
    for k, (a, b, z0, z1) in enumerate(win):
        sc.box([(a + b) / 2, W + 0.16, z0 - 0.02], [b - a, 0.32, 0.04], refl=90.0, label="sill")
        if k % 2 == 0:
            sc.box([(a + b) / 2, W + 0.3, (z0 + z1) / 2], [b - a, 0.02, z1 - z0], refl=12.0,
                   label="pane")
    sc.box([6.0, 25.0, 6.0], [40.0, 1.0, 12.0], refl=60.0, label="facade_outside")
    sc.box([L / 2, W / 2, H + 0.1], [L + 0.4, W + 0.4, 0.2], refl=R_CEIL, label="ceiling")
    for k in range(5):
        sc.box([1.6 + 2.2 * k, W / 2, H - 0.04], [1.2, 0.3, 0.06], refl=160.0, label="lamp")
    # pillar protruding from the N wall
    sc.box([6.05, W - 0.2, H / 2], [0.45, 0.4, H], refl=R_WALL, label="pillar")
    # desks along both long walls (aisle in the middle)
    for k, x in enumerate([1.4, 3.2, 5.0, 7.5, 9.3]):
        _desk(sc, x, 0.5, 0.0, rng=rng, monitor=True)
    for k, x in enumerate([1.6, 3.5, 8.0, 9.8]):
        _desk(sc, x, W - 0.5, math.pi, rng=rng)
    # cabinets, shelves, whiteboard, printer, plants, bins
    sc.box([0.3, 1.85, 1.0], [0.45, 1.6, 2.0], refl=R_WOOD, label="bookshelf")
    sc.box([11.75, 1.2, 0.6], [0.45, 0.8, 1.2], refl=R_METAL, label="cabinet")
    sc.box([11.75, 2.4, 0.6], [0.45, 0.8, 1.2], refl=R_METAL, label="cabinet")
    sc.box([11.98, 1.85, 1.6], [0.03, 1.8, 1.1], refl=210.0, label="whiteboard")
    sc.box([6.2, 0.45, 0.55], [0.6, 0.55, 1.1], refl=110.0, label="printer")
    sc.cylinder(11.6, 0.35, 0.0, 0.9, 0.22, refl=40.0, label="plant")
    sc.cylinder(11.6, 0.35, 0.9, 1.5, 0.4, refl=30.0, label="plant")
    sc.cylinder(0.35, 0.4, 0.0, 0.35, 0.17, refl=50.0, label="bin")
    sc.box([6.6, W - 0.35, 0.5], [0.8, 0.5, 1.0], yaw=0.2, refl=70.0, label="cabinet")
    # cable duct across the floor and a floor mat
    sc.box([4.1, W / 2, 0.012], [0.12, 1.7, 0.025], refl=20.0, label="cable_duct")

    def floor(X, Y):
        return (0.006 * np.sin(0.9 * X + 0.3) * np.cos(0.7 * Y) + 0.004 * np.sin(2.3 * X + 1.1 * Y)
                + 0.01 * np.clip((X - 7.0) / 2.0, 0, 1) * np.clip((9.5 - X) / 0.5, 0, 1))

    sc.set_ground(-1, -1, L + 1, W + 1, 0.25, floor, refl=R_FLOOR, tex=0.5, noise_sigma=0.002, rng=rng)
    sc.bounds = (-0.6, -0.8, L + 0.6, W + 0.8)
    sc.description = dict(size_m=[L, W, H], notes="open office, two desk rows, aisle 1.9 m, door "
                          "recess, 4 windows (2 with panes), pillar, cabinets, whiteboard")
    return sc


def design_office(sc, t_static, scale=1.0):
    d = Designer(1.2, 1.85, 0.0, t_static)
    turn = 120 * DEG
    for lap in range(2):
        yl = 1.85 + (0.25 if lap == 1 else 0.0)
        d.line_to(10.8, yl, 1.0, t_ramp=1.2, rate_max=turn, lateral_weave=0.12 * (lap + 1),
                  weave_period=3.0)
        d.turn_by(math.pi if lap == 0 else -math.pi, rate_max=turn, t_ramp=0.5)
        d.line_to(1.2, 1.85 - (0.25 if lap == 1 else 0.0), 1.0, t_ramp=1.2, rate_max=turn,
                  lateral_weave=0.12, weave_period=3.0)
        if lap == 0:
            d.turn_by(-math.pi, rate_max=turn, t_ramp=0.5)
    # back to the exact start pose (sidestep 0.25 m, then face +x again)
    d.line_to(1.2, 1.85, 0.3, t_ramp=0.5, turn_first=False, heading_offset=math.pi / 2)
    d.turn_to(0.0, rate_max=turn)
    return d, 1.15, dict(roll=1.5 * DEG, pitch=1.0 * DEG, bob=0.012, f_step=1.8, v_ref=1.0)


# ------------------------------------------------------------------ corridor
def build_corridor(rng):
    sc = Scene("corridor")
    L, W, H = 60.0, 2.4, 2.6
    gaps_s, gaps_n = [], []
    doors = []
    for k in range(10):
        xs = 3.0 + 6.0 * k + rng.uniform(-0.4, 0.4)
        xn = 6.0 + 6.0 * k + rng.uniform(-0.4, 0.4)
        if xs + 0.9 < L - 0.5:
            gaps_s.append((xs, xs + 0.9, 0.0, 2.1))
            doors.append(("S", xs))
        if xn + 0.9 < L - 0.5:
            gaps_n.append((xn, xn + 0.9, 0.0, 2.1))
            doors.append(("N", xn))
    _room_walls(sc, 0, 0, L, W, H, gaps={"S": gaps_s, "N": gaps_n})
    for i, (side, x) in enumerate(doors):
        y = -0.33 if side == "S" else W + 0.33
        if i % 5 == 3:  # open door: a room behind it
            yr = -3.5 if side == "S" else W + 3.5
            sc.box([x + 0.45, yr, H / 2], [4.0, 0.15, H], refl=R_WALL, label="room")
            for xx in (x - 1.5, x + 2.4):
                sc.box([xx, (y + yr) / 2, H / 2], [0.15, abs(yr - y) + 0.4, H], refl=R_WALL,
                       label="room")
            continue
        sc.box([x + 0.45, y, 1.05], [0.9, 0.04, 2.1], refl=R_DOOR, label="door")
    # end walls are part of _room_walls; radiators, extinguishers, notice boards, lights
    for k in range(9):
        x = 5.0 + 6.3 * k + rng.uniform(-0.5, 0.5)
        side = k % 2
        y = 0.06 if side == 0 else W - 0.06
        ok = all(abs(x - (g[0] + 0.45)) > 1.1 for g in (gaps_s if side == 0 else gaps_n))
        if ok:
            sc.box([x, y, 0.45], [1.0, 0.1, 0.6], refl=R_METAL, label="radiator")
    for k in range(4):
        x = 8.0 + 14.0 * k
        sc.cylinder(x, W - 0.12, 0.3, 0.9, 0.08, refl=180.0, label="extinguisher")
    for k in range(12):
        sc.box([2.5 + 5.0 * k, W / 2, H - 0.03], [1.2, 0.25, 0.06], refl=160.0, label="lamp")
    sc.box([L / 2, W / 2, H + 0.1], [L + 0.4, W + 0.4, 0.2], refl=R_CEIL, label="ceiling")

    def floor(X, Y):
        return 0.008 * np.sin(0.37 * X) * np.cos(1.3 * Y) + 0.005 * np.sin(1.9 * X + 0.7) + 0.0008 * X

    sc.set_ground(-1, -5, L + 1, W + 5, 0.5, floor, refl=R_FLOOR, tex=0.5, noise_sigma=0.002, rng=rng)
    sc.bounds = (-1, -4, L + 1, W + 4)
    sc.description = dict(size_m=[L, W, H], notes="straight corridor, recessed doors every ~6 m "
                          "on alternating sides (2 open into rooms), radiators, extinguishers; "
                          "degenerate along x")
    return sc


def design_corridor(sc, t_static, scale=1.0):
    d = Designer(2.0, 1.2, 0.0, t_static)
    turn = 100 * DEG
    d.line_to(57.0, 1.2, 1.3, t_ramp=1.5, lateral_weave=0.25, weave_period=8.0)
    d.turn_by(math.pi, rate_max=turn, t_ramp=0.6)
    d.line_to(2.0, 1.2, 1.3, t_ramp=1.5, rate_max=turn, lateral_weave=0.25, weave_period=8.0)
    d.turn_by(-math.pi, rate_max=turn, t_ramp=0.6)
    return d, 1.15, dict(roll=1.5 * DEG, pitch=1.0 * DEG, bob=0.012, f_step=1.8, v_ref=1.3)


# ------------------------------------------------------------------ hall
def build_hall(rng):
    sc = Scene("hall")
    L, W, H = 100.0, 35.0, 10.0
    yc = 17.5
    _room_walls(sc, 0, 0, L, W, H, t=0.3, refl=70.0,
                gaps={"W": [(yc - 1.25, yc + 1.25, 0.0, 3.0)],
                      "N": [(20.0, 26.0, 0.0, 5.0)]})
    sc.box([23.0, W + 1.0, 2.5], [6.0, 0.2, 5.0], refl=60.0, label="gate")  # closed gate, recessed
    # vestibule: narrow 2.5 m passage, 10 m long, 3 m high
    sc.box_between(-0.3, 3.0, -11.0, yc - 1.25 - 0.1, 0.0, yc - 1.25 - 0.1, 0.2, refl=R_WALL)
    sc.box_between(-0.3, 3.0, -11.0, yc + 1.25 + 0.1, 0.0, yc + 1.25 + 0.1, 0.2, refl=R_WALL)
    sc.box([-11.1, yc, 1.5], [0.2, 2.9, 3.3], refl=R_WALL, label="wallV", wall=True)
    sc.box([-5.5, yc, 3.1], [11.2, 2.9, 0.2], refl=R_CEIL, label="ceiling")
    sc.box([-6.0, yc + 1.12, 1.0], [0.8, 0.25, 2.0], refl=R_METAL, label="locker")
    sc.box([-3.0, yc - 1.15, 0.9], [0.5, 0.2, 1.2], refl=200.0, label="sign")
    # roof and trusses
    sc.box([L / 2, W / 2, H + 0.15], [L + 1, W + 1, 0.3], refl=50.0, label="roof")
    for k in range(10):
        sc.box([5.0 + 10.0 * k, W / 2, H - 0.4], [0.4, W, 0.6], refl=60.0, label="truss")
    # pillars: two rows
    for k in range(6):
        for y in (11.0, 24.0):
            sc.box([12.0 + 15.0 * k, y, H / 2], [0.6, 0.6, H], refl=90.0, label="pillar")
    # shelving racks along the south wall, machines, crates, containers
    for k in range(5):
        sc.box([20.0 + 13.0 * k, 2.2, 2.0], [9.0, 1.2, 4.0], refl=65.0, label="rack")
    for k in range(7):
        x = rng.uniform(8, 92)
        y = rng.choice([rng.uniform(27.5, 32.5), rng.uniform(13.5, 21.5)])
        if 88 < x and 14 < y < 24:
            continue
        s = rng.uniform(0.8, 2.0)
        sc.box([x, y, s / 2], [s, s * rng.uniform(0.8, 1.5), s], yaw=rng.uniform(0, math.pi),
               refl=rng.uniform(30, 120), label="crate")
    sc.box([45.0, 31.0, 1.5], [6.0, 2.4, 3.0], refl=80.0, label="machine")
    sc.box([70.0, 31.5, 1.3], [12.0, 2.4, 2.6], refl=55.0, label="container")
    sc.cylinder(60.0, 31.0, 0.0, 4.0, 1.2, refl=70.0, label="tank")

    def floor(X, Y):
        ramp = 0.35 * np.clip((X - 40.0) / 15.0, 0, 1) * np.clip((12.0 - Y) / 3.0, 0, 1)
        return (ramp + 0.02 * np.sin(0.21 * X + 0.4) * np.cos(0.17 * Y) + 0.006 * np.sin(1.3 * X - 0.9 * Y))

    sc.set_ground(-12, -1, L + 1, W + 2, 0.5, floor, refl=40.0, tex=0.5, noise_sigma=0.003, rng=rng)
    sc.bounds = (-12, -1.5, L + 1.5, W + 2)
    sc.description = dict(size_m=[L, W, H], notes="industrial hall with a 10 m x 2.5 m entrance "
                          "passage, 12 pillars, racks, crates, machines, a 0.35 m floor ramp; "
                          "U-turn 2.2 m in front of the east wall")
    return sc


def design_hall(sc, t_static, scale=1.0):
    yc = 17.5
    d = Designer(-8.5, yc, 0.0, t_static)
    v = 1.6
    out = rounded_polyline([(-8.5, yc), (3.0, yc), (15.0, 18.0), (32.0, 28.0), (55.0, 28.0),
                            (80.0, 19.0), (97.8, 19.0)], radius=5.0)
    d.follow(out, v, t_ramp=2.0)
    d.wait(0.5)
    d.turn_by(math.pi, rate_max=60 * DEG, t_ramp=0.8)  # Livox looks at the near wall
    back = rounded_polyline([(97.8, 19.0), (82.0, 15.0), (58.0, 6.5), (30.0, 6.5), (15.0, 17.0),
                             (3.0, yc), (-8.5, yc)], radius=5.0)
    d.follow(back, v, t_ramp=2.0, turn_rate=60 * DEG)
    d.turn_by(math.pi, rate_max=90 * DEG, t_ramp=0.7)
    return d, 1.2, dict(roll=1.0 * DEG, pitch=0.8 * DEG, bob=0.01, f_step=1.6, v_ref=1.6,
                        pitch_slow=0.5 * DEG)


# ------------------------------------------------------------------ street
def build_street(rng):
    sc = Scene("street")
    # road centreline: rounded rectangle (0,0)-(70,30), road half width 4 m,
    # sidewalks 3 m raised by a 0.12 m curb, building facades behind them.
    X0, Y0, X1, Y1 = 0.0, 0.0, 70.0, 30.0
    hw, sw = 4.0, 3.0

    def dist_rect(X, Y):
        # signed distance to the rectangle boundary (positive outside)
        dx = np.maximum(np.maximum(X0 - X, X - X1), 0)
        dy = np.maximum(np.maximum(Y0 - Y, Y - Y1), 0)
        outside = np.hypot(dx, dy)
        inside = np.minimum(np.minimum(X - X0, X1 - X), np.minimum(Y - Y0, Y1 - Y))
        return np.where((dx > 0) | (dy > 0), outside, -inside)

    def ground(X, Y):
        d = np.abs(dist_rect(X, Y))
        base = 0.6 * np.sin(math.pi * X / 70.0) + 0.012 * X + 0.3 * np.sin(2 * math.pi * Y / 60.0)
        camber = -0.06 * np.clip(d / hw, 0, 1) ** 2
        curb = 0.12 * np.clip((d - hw) / 0.2, 0, 1)
        slope_sw = -0.02 * np.clip(d - hw - 0.2, 0, sw) / sw
        return base + camber + curb + slope_sw + 0.004 * np.sin(1.7 * X + 2.3 * Y)

    sc.set_ground(-40, -35, 110, 65, 0.25, ground, refl=18.0, tex=0.6, noise_sigma=0.004, rng=rng)
    # buildings: inner block and outer blocks, facades at hw + sw + setback from the centreline
    def building(x0, y0, x1, y1, h, refl):
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        zb = float(ground(np.array([cx]), np.array([cy]))[0]) - 1.0
        sc.box([cx, cy, zb + (h + 1.0) / 2], [abs(x1 - x0), abs(y1 - y0), h + 1.0], refl=refl,
               label="building", wall=True)

    off = hw + sw
    # inner block, split into buildings with gaps and setbacks
    xs = [X0 + off, 22.0, 24.5, 46.0, 48.0, X1 - off]
    for i in range(0, len(xs) - 1, 2):
        sb = rng.uniform(0.0, 2.0, 2)
        building(xs[i], Y0 + off + sb[0], xs[i + 1], Y1 - off - sb[1], rng.uniform(8, 18),
                 rng.uniform(40, 100))
    # outer rows (south, north), with alleys
    for (ylo, yhi) in ((Y0 - off - 12.0, Y0 - off), (Y1 + off, Y1 + off + 12.0)):
        x = -off - 10.0
        while x < X1 + off + 10.0:
            wdt = rng.uniform(9.0, 18.0)
            sb = rng.uniform(0.0, 2.5)
            y_a, y_b = (ylo, yhi - sb) if ylo < 0 else (ylo + sb, yhi)
            building(x, y_a, min(x + wdt, X1 + off + 10.0), y_b, rng.uniform(6, 22), rng.uniform(35, 110))
            x += wdt + rng.uniform(1.5, 4.0)
    for (xlo, xhi) in ((X0 - off - 12.0, X0 - off), (X1 + off, X1 + off + 12.0)):
        y = Y0 - off
        while y < Y1 + off:
            wdt = rng.uniform(8.0, 14.0)
            sb = rng.uniform(0.0, 2.5)
            x_a, x_b = (xlo, xhi - sb) if xlo < 0 else (xlo + sb, xhi)
            building(x_a, y, x_b, min(y + wdt, Y1 + off), rng.uniform(6, 20), rng.uniform(35, 110))
            y += wdt + rng.uniform(1.5, 4.0)
    # poles, trees, parked cars along the curbs
    cl = rounded_polyline([(X0, Y0), (X1, Y0), (X1, Y1), (X0, Y1)], radius=8.0, closed=True, step=0.5)
    tang = np.gradient(cl, axis=0)
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    nrm = np.stack([-tang[:, 1], tang[:, 0]], 1)  # left of travel (counter-clockwise -> inside)
    s = np.arange(len(cl)) * 0.5
    zg = lambda x, y: float(ground(np.array([x]), np.array([y]))[0])
    k = 0
    for i in range(0, len(cl), 30):  # every 15 m
        for side in (-1, 1):
            p = cl[i] + side * nrm[i] * (hw + 0.6)
            z = zg(*p)
            if (i // 30 + (side > 0)) % 2 == 0:
                sc.cylinder(p[0], p[1], z - 0.5, z + 6.0, 0.09, refl=70.0, label="pole")
                sc.box([p[0] - side * nrm[i][0] * 0.7, p[1] - side * nrm[i][1] * 0.7, z + 5.9],
                       [0.5, 0.5, 0.15], yaw=math.atan2(nrm[i][1], nrm[i][0]), refl=120.0, label="lamp")
            else:
                q = cl[i] + side * nrm[i] * (hw + 2.0)
                z = zg(*q)
                sc.cylinder(q[0], q[1], z - 0.5, z + 2.8, 0.16, refl=35.0, label="tree")
                sc.cylinder(q[0], q[1], z + 2.8, z + 6.0, rng.uniform(1.2, 2.0), refl=25.0, label="tree")
        k += 1
    for i in range(15, len(cl), 38):
        if rng.uniform() < 0.35:
            continue
        side = 1 if rng.uniform() < 0.5 else -1
        p = cl[i] + side * nrm[i] * (hw - 1.1)
        yaw = math.atan2(tang[i][1], tang[i][0])
        z = zg(*p)
        sc.box([p[0], p[1], z + 0.75], [4.4, 1.8, 0.9], yaw=yaw, refl=rng.uniform(20, 120), label="car")
        sc.box([p[0] - 0.2 * tang[i][0], p[1] - 0.2 * tang[i][1], z + 1.45], [2.3, 1.6, 0.5], yaw=yaw,
               refl=15.0, label="car")
        sc.box([p[0] + 2.22 * tang[i][0], p[1] + 2.22 * tang[i][1], z + 0.6], [0.03, 0.5, 0.12], yaw=yaw,
               refl=R_RETRO, label="plate")
    # signs and bollards
    for i in range(10, len(cl), 57):
        p = cl[i] - nrm[i] * (hw + 0.4)
        z = zg(*p)
        sc.cylinder(p[0], p[1], z - 0.3, z + 2.6, 0.04, refl=80.0, label="signpost")
        sc.box([p[0], p[1], z + 2.4], [0.05, 0.6, 0.6], yaw=math.atan2(tang[i][1], tang[i][0]),
               refl=R_RETRO, label="sign")
    sc.bounds = (-25, -25, 95, 55)
    sc.road = cl
    sc.description = dict(size_m=[X1 - X0, Y1 - Y0], notes="block loop 200 m (rounded rectangle "
                          "70 x 30 m, corner radius 8 m), road 8 m, sidewalks 3 m with 0.12 m curbs, "
                          "grade up to ~2 %, camber, buildings with setbacks and alleys, poles, "
                          "trees, parked cars, signs")
    return sc


def design_street(sc, t_static, scale=1.0):
    """The 200 m block loop in the right-hand lane at 3.6 m/s x `scale` (speed only)."""
    cl = rounded_polyline([(0.0, 0.0), (70.0, 0.0), (70.0, 30.0), (0.0, 30.0)], radius=8.0,
                          closed=True, step=0.1)
    # drive in the right-hand lane (counter-clockwise loop -> right = outside)
    tang = np.gradient(cl, axis=0)
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    nrm = np.stack([-tang[:, 1], tang[:, 0]], 1)
    lane = cl - 1.8 * nrm
    start = int(np.argmin(np.hypot(lane[:, 0] - 35.0, lane[:, 1] - (-1.8))))
    lane = np.vstack([lane[start:], lane[1:start + 1]])
    x0, y0 = lane[0]
    yaw0 = math.atan2(lane[1, 1] - lane[0, 1], lane[1, 0] - lane[0, 0])
    d = Designer(float(x0), float(y0), yaw0, t_static)
    v = 3.6 * scale
    d.follow(lane, v, t_ramp=3.0)
    return d, 1.9, dict(roll=0.5 * DEG, pitch=0.4 * DEG, bob=0.006, f_step=1.3, v_ref=v,
                        pitch_slow=0.3 * DEG)


SCENARIOS = {
    "tiny": (build_tiny, design_tiny),
    "office": (build_office, design_office),
    "corridor": (build_corridor, design_corridor),
    "hall": (build_hall, design_hall),
    "street": (build_street, design_street),
}
