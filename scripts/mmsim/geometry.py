"""Analytic scene primitives and a numba ray caster.

A scene is
  * a list of oriented boxes (centre, rotation, half extents),
  * a list of vertical cylinders (centre xy, z range, radius, optional top cap),
  * a ground height field on a regular xy grid (two triangles per cell), and
  * a uniform 2-D acceleration grid over the boxes and cylinders.

Every primitive has a base reflectivity (0..255) and a texture amplitude; the
reflectivity of a hit is modulated by a deterministic spatial hash of the hit
point (see `surface_reflectivity`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np
from numba import njit, prange

BOX = 0
CYL = 1


def rot_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


@dataclass
class Scene:
    name: str
    # primitives (python lists while building)
    kinds: list = field(default_factory=list)
    centers: list = field(default_factory=list)
    rots: list = field(default_factory=list)
    halves: list = field(default_factory=list)
    radii: list = field(default_factory=list)
    refl: list = field(default_factory=list)
    tex: list = field(default_factory=list)
    labels: list = field(default_factory=list)
    walls: list = field(default_factory=list)  # indices of boxes usable as known planes
    # ground
    ground_x0: float = 0.0
    ground_y0: float = 0.0
    ground_cell: float = 0.5
    ground_h: np.ndarray | None = None  # (nx+1, ny+1)
    ground_refl: float = 60.0
    ground_tex: float = 0.4
    # drawing helpers
    bounds: tuple = (0.0, 0.0, 1.0, 1.0)
    description: dict = field(default_factory=dict)

    # ------------------------------------------------------------ builders
    def box(self, center, size, yaw=0.0, refl=120.0, tex=0.3, label="box", wall=False,
            roll=0.0, pitch=0.0):
        self.kinds.append(BOX)
        self.centers.append(np.asarray(center, float))
        self.rots.append(rot_rpy(roll, pitch, yaw))
        self.halves.append(np.asarray(size, float) / 2.0)
        self.radii.append(0.0)
        self.refl.append(float(refl))
        self.tex.append(float(tex))
        self.labels.append(label)
        if wall:
            self.walls.append(len(self.kinds) - 1)
        return len(self.kinds) - 1

    def box_between(self, z0, z1, x0, y0, x1, y1, thickness, refl=120.0, tex=0.3,
                    label="wall", wall=True, offset=0.0):
        """A slab from (x0,y0) to (x1,y1), z0..z1, thickness t. `offset` shifts it
        sideways (to the left of the direction of travel)."""
        dx, dy = x1 - x0, y1 - y0
        length = math.hypot(dx, dy)
        yaw = math.atan2(dy, dx)
        nx, ny = -dy / length, dx / length
        cx = (x0 + x1) / 2 + nx * offset
        cy = (y0 + y1) / 2 + ny * offset
        return self.box([cx, cy, (z0 + z1) / 2], [length, thickness, z1 - z0], yaw=yaw,
                        refl=refl, tex=tex, label=label, wall=wall)

    def cylinder(self, cx, cy, z0, z1, r, refl=100.0, tex=0.2, label="pole"):
        self.kinds.append(CYL)
        self.centers.append(np.array([cx, cy, (z0 + z1) / 2.0]))
        self.rots.append(np.eye(3))
        self.halves.append(np.array([r, r, (z1 - z0) / 2.0]))
        self.radii.append(float(r))
        self.refl.append(float(refl))
        self.tex.append(float(tex))
        self.labels.append(label)
        return len(self.kinds) - 1

    def set_ground(self, x0, y0, x1, y1, cell, height_fn, refl=60.0, tex=0.4,
                   noise_sigma=0.0, rng=None):
        nx = int(math.ceil((x1 - x0) / cell))
        ny = int(math.ceil((y1 - y0) / cell))
        xs = x0 + cell * np.arange(nx + 1)
        ys = y0 + cell * np.arange(ny + 1)
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        H = height_fn(X, Y).astype(float)
        if noise_sigma > 0:
            H = H + rng.normal(0.0, noise_sigma, H.shape)
        self.ground_x0, self.ground_y0, self.ground_cell = x0, y0, cell
        self.ground_h = H
        self.ground_refl, self.ground_tex = refl, tex
        self._height_fn = height_fn

    def smooth_ground_height(self, x, y):
        """Height of the smooth (noise-free) ground model, used for trajectories."""
        return self._height_fn(np.asarray(x, float), np.asarray(y, float))

    def ground_height(self, x, y):
        """Exact height of the triangulated ground (incl. texture) at x, y."""
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        H = self.ground_h
        c = self.ground_cell
        fx = np.clip((x - self.ground_x0) / c, 0, H.shape[0] - 1 - 1e-9)
        fy = np.clip((y - self.ground_y0) / c, 0, H.shape[1] - 1 - 1e-9)
        i = np.floor(fx).astype(int)
        j = np.floor(fy).astype(int)
        u = fx - i
        v = fy - j
        h00 = H[i, j]
        h10 = H[i + 1, j]
        h01 = H[i, j + 1]
        h11 = H[i + 1, j + 1]
        # triangles (00,10,11) for u>=v and (00,11,01) for u<v
        lower = h00 + u * (h10 - h00) + v * (h11 - h10)
        upper = h00 + v * (h01 - h00) + u * (h11 - h01)
        return np.where(u >= v, lower, upper)

    # ------------------------------------------------------------ finalize
    def finalize(self, accel_cell=2.0):
        n = len(self.kinds)
        self.a_kind = np.array(self.kinds, np.int32)
        self.a_center = np.array(self.centers, float).reshape(n, 3)
        self.a_rot = np.array(self.rots, float).reshape(n, 3, 3)
        self.a_half = np.array(self.halves, float).reshape(n, 3)
        self.a_rad = np.array(self.radii, float)
        self.a_refl = np.append(np.array(self.refl, float), self.ground_refl)
        self.a_tex = np.append(np.array(self.tex, float), self.ground_tex)
        # xy bounding boxes
        lo = np.zeros((n, 2))
        hi = np.zeros((n, 2))
        for k in range(n):
            if self.a_kind[k] == BOX:
                ext = np.abs(self.a_rot[k][:2, :]) @ self.a_half[k]
            else:
                ext = np.array([self.a_rad[k], self.a_rad[k]])
            lo[k] = self.a_center[k, :2] - ext
            hi[k] = self.a_center[k, :2] + ext
        gx0, gy0 = lo.min(0) - 1.0
        gx1, gy1 = hi.max(0) + 1.0
        nxc = max(1, int(math.ceil((gx1 - gx0) / accel_cell)))
        nyc = max(1, int(math.ceil((gy1 - gy0) / accel_cell)))
        cells = [[] for _ in range(nxc * nyc)]
        for k in range(n):
            i0 = int((lo[k, 0] - gx0) // accel_cell)
            i1 = int((hi[k, 0] - gx0) // accel_cell)
            j0 = int((lo[k, 1] - gy0) // accel_cell)
            j1 = int((hi[k, 1] - gy0) // accel_cell)
            for i in range(max(0, i0), min(nxc - 1, i1) + 1):
                for j in range(max(0, j0), min(nyc - 1, j1) + 1):
                    # for rotated boxes, a cheap exact-enough test: cell centre distance
                    cells[i * nyc + j].append(k)
        start = np.zeros(nxc * nyc + 1, np.int64)
        for c in range(nxc * nyc):
            start[c + 1] = start[c] + len(cells[c])
        items = np.array([k for c in cells for k in c], np.int32)
        self.accel = (float(gx0), float(gy0), float(accel_cell), nxc, nyc, start, items)
        self.n_prims = n
        self.ground_id = n
        return self

    def raycast(self, origins, dirs, tmax):
        gx0, gy0, gc, gnx, gny, start, items = self.accel
        H = self.ground_h
        t, hid, nrm = _raycast(
            np.ascontiguousarray(origins, dtype=np.float64),
            np.ascontiguousarray(dirs, dtype=np.float64),
            float(tmax),
            self.a_kind, self.a_center, self.a_rot, self.a_half, self.a_rad,
            gx0, gy0, gc, gnx, gny, start, items,
            float(self.ground_x0), float(self.ground_y0), float(self.ground_cell),
            H.shape[0] - 1, H.shape[1] - 1, H, float(H.max()), float(H.min()),
        )
        return t, hid, nrm

    def surface_reflectivity(self, hid, pts):
        """Base reflectivity of the hit primitive modulated by a spatial hash texture
        (0.25 m cells) and a finer 5 cm hash; returns values in 0..255."""
        base = self.a_refl[hid]
        amp = self.a_tex[hid]
        q = np.floor(pts / 0.25).astype(np.int64)
        h1 = _hash01(q[:, 0], q[:, 1], q[:, 2], hid)
        q2 = np.floor(pts / 0.05).astype(np.int64)
        h2 = _hash01(q2[:, 0], q2[:, 1], q2[:, 2], hid + 7919)
        r = base * (1.0 + amp * (2.0 * h1 - 1.0) + 0.25 * amp * (2.0 * h2 - 1.0))
        return np.clip(r, 1.0, 255.0)


def _hash01(a, b, c, d):
    a = a.astype(np.uint64)
    b = b.astype(np.uint64)
    c = c.astype(np.uint64)
    d = np.asarray(d).astype(np.uint64)
    with np.errstate(over="ignore"):
        h = (a * np.uint64(73856093)) ^ (b * np.uint64(19349663)) ^ (c * np.uint64(83492791)) ^ (
            d * np.uint64(2654435761))
        h ^= h >> np.uint64(33)
        h *= np.uint64(0xFF51AFD7ED558CCD)
        h ^= h >> np.uint64(33)
        h *= np.uint64(0xC4CEB9FE1A85EC53)
        h ^= h >> np.uint64(33)
    return (h >> np.uint64(11)).astype(np.float64) / float(1 << 53)


# ---------------------------------------------------------------- numba kernels
@njit(cache=True, inline="always")
def _slab(lo, ld, h, tn, tf, axis, sgn, a):
    if abs(ld) < 1e-12:
        if lo < -h or lo > h:
            return 1e30, -1e30, axis, sgn
        return tn, tf, axis, sgn
    inv = 1.0 / ld
    t1 = (-h - lo) * inv
    t2 = (h - lo) * inv
    s = -1.0
    if t1 > t2:
        t1, t2 = t2, t1
        s = 1.0
    if t1 > tn:
        tn = t1
        axis = a
        sgn = s
    if t2 < tf:
        tf = t2
    return tn, tf, axis, sgn


@njit(cache=True, inline="always")
def _hit_box(ox, oy, oz, dx, dy, dz, c, R, h):
    px = ox - c[0]
    py = oy - c[1]
    pz = oz - c[2]
    l0 = R[0, 0] * px + R[1, 0] * py + R[2, 0] * pz
    l1 = R[0, 1] * px + R[1, 1] * py + R[2, 1] * pz
    l2 = R[0, 2] * px + R[1, 2] * py + R[2, 2] * pz
    d0 = R[0, 0] * dx + R[1, 0] * dy + R[2, 0] * dz
    d1 = R[0, 1] * dx + R[1, 1] * dy + R[2, 1] * dz
    d2 = R[0, 2] * dx + R[1, 2] * dy + R[2, 2] * dz
    tn = -1e30
    tf = 1e30
    axis = -1
    sgn = 0.0
    tn, tf, axis, sgn = _slab(l0, d0, h[0], tn, tf, axis, sgn, 0)
    tn, tf, axis, sgn = _slab(l1, d1, h[1], tn, tf, axis, sgn, 1)
    tn, tf, axis, sgn = _slab(l2, d2, h[2], tn, tf, axis, sgn, 2)
    if tn > tf or tn <= 1e-6 or axis < 0:
        return 1e30, 0.0, 0.0, 0.0
    return tn, R[0, axis] * sgn, R[1, axis] * sgn, R[2, axis] * sgn


@njit(cache=True, inline="always")
def _hit_cyl(ox, oy, oz, dx, dy, dz, c, h, r):
    px = ox - c[0]
    py = oy - c[1]
    z0 = c[2] - h[2]
    z1 = c[2] + h[2]
    best = 1e30
    nx = 0.0
    ny = 0.0
    nz = 0.0
    a = dx * dx + dy * dy
    if a > 1e-12:
        b = px * dx + py * dy
        cc = px * px + py * py - r * r
        disc = b * b - a * cc
        if disc >= 0.0 and cc > 0.0:
            t = (-b - math.sqrt(disc)) / a
            if t > 1e-6:
                z = oz + t * dz
                if z >= z0 and z <= z1:
                    best = t
                    nx = (px + t * dx) / r
                    ny = (py + t * dy) / r
                    nz = 0.0
    # top cap
    if dz < -1e-12 and oz > z1:
        t = (z1 - oz) / dz
        if t > 1e-6 and t < best:
            qx = px + t * dx
            qy = py + t * dy
            if qx * qx + qy * qy <= r * r:
                best = t
                nx = 0.0
                ny = 0.0
                nz = 1.0
    return best, nx, ny, nz


@njit(cache=True, inline="always")
def _tri(ox, oy, oz, dx, dy, dz, ax, ay, az, bx, by, bz, cx, cy, cz):
    e1x = bx - ax
    e1y = by - ay
    e1z = bz - az
    e2x = cx - ax
    e2y = cy - ay
    e2z = cz - az
    px = dy * e2z - dz * e2y
    py = dz * e2x - dx * e2z
    pz = dx * e2y - dy * e2x
    det = e1x * px + e1y * py + e1z * pz
    if abs(det) < 1e-14:
        return 1e30
    inv = 1.0 / det
    tx = ox - ax
    ty = oy - ay
    tz = oz - az
    u = (tx * px + ty * py + tz * pz) * inv
    if u < -1e-9 or u > 1.0 + 1e-9:
        return 1e30
    qx = ty * e1z - tz * e1y
    qy = tz * e1x - tx * e1z
    qz = tx * e1y - ty * e1x
    v = (dx * qx + dy * qy + dz * qz) * inv
    if v < -1e-9 or u + v > 1.0 + 1e-9:
        return 1e30
    t = (e2x * qx + e2y * qy + e2z * qz) * inv
    if t <= 1e-6:
        return 1e30
    return t


@njit(cache=True, parallel=True)
def _raycast(O, D, tmax, kind, cen, rot, half, rad,
             gx0, gy0, gc, gnx, gny, start, items,
             hx0, hy0, hc, hnx, hny, H, hmax, hmin):
    n = O.shape[0]
    T = np.full(n, np.inf)
    ID = np.full(n, -1, np.int32)
    NRM = np.zeros((n, 3))
    ground_id = kind.shape[0]
    for r in prange(n):
        ox = O[r, 0]
        oy = O[r, 1]
        oz = O[r, 2]
        dx = D[r, 0]
        dy = D[r, 1]
        dz = D[r, 2]
        best = tmax
        bid = -1
        bnx = 0.0
        bny = 0.0
        bnz = 0.0
        # ---------------- objects via 2-D DDA over the acceleration grid
        gx1 = gx0 + gnx * gc
        gy1 = gy0 + gny * gc
        t0 = 0.0
        t1 = best
        ok = True
        if abs(dx) > 1e-12:
            ta = (gx0 - ox) / dx
            tb = (gx1 - ox) / dx
            if ta > tb:
                ta, tb = tb, ta
            t0 = max(t0, ta)
            t1 = min(t1, tb)
        elif ox < gx0 or ox > gx1:
            ok = False
        if abs(dy) > 1e-12:
            ta = (gy0 - oy) / dy
            tb = (gy1 - oy) / dy
            if ta > tb:
                ta, tb = tb, ta
            t0 = max(t0, ta)
            t1 = min(t1, tb)
        elif oy < gy0 or oy > gy1:
            ok = False
        if ok and t0 <= t1:
            px = ox + t0 * dx
            py = oy + t0 * dy
            ix = int((px - gx0) / gc)
            iy = int((py - gy0) / gc)
            ix = min(max(ix, 0), gnx - 1)
            iy = min(max(iy, 0), gny - 1)
            if dx > 0:
                stx = 1
                tmx = (gx0 + (ix + 1) * gc - ox) / dx
                tdx = gc / dx
            elif dx < 0:
                stx = -1
                tmx = (gx0 + ix * gc - ox) / dx
                tdx = -gc / dx
            else:
                stx = 0
                tmx = 1e30
                tdx = 1e30
            if dy > 0:
                sty = 1
                tmy = (gy0 + (iy + 1) * gc - oy) / dy
                tdy = gc / dy
            elif dy < 0:
                sty = -1
                tmy = (gy0 + iy * gc - oy) / dy
                tdy = -gc / dy
            else:
                sty = 0
                tmy = 1e30
                tdy = 1e30
            while True:
                cidx = ix * gny + iy
                for q in range(start[cidx], start[cidx + 1]):
                    k = items[q]
                    if kind[k] == 0:
                        t, nx, ny, nz = _hit_box(ox, oy, oz, dx, dy, dz, cen[k], rot[k], half[k])
                    else:
                        t, nx, ny, nz = _hit_cyl(ox, oy, oz, dx, dy, dz, cen[k], half[k], rad[k])
                    if t < best:
                        best = t
                        bid = k
                        bnx = nx
                        bny = ny
                        bnz = nz
                tnext = min(tmx, tmy)
                if best <= tnext or tnext > t1:
                    break
                if tmx < tmy:
                    ix += stx
                    tmx += tdx
                else:
                    iy += sty
                    tmy += tdy
                if ix < 0 or ix >= gnx or iy < 0 or iy >= gny:
                    break
        # ---------------- ground height field (2 triangles per cell)
        if not (oz > hmax and dz >= 0.0):
            hx1 = hx0 + hnx * hc
            hy1 = hy0 + hny * hc
            t0 = 0.0
            t1 = best
            ok = True
            if abs(dx) > 1e-12:
                ta = (hx0 - ox) / dx
                tb = (hx1 - ox) / dx
                if ta > tb:
                    ta, tb = tb, ta
                t0 = max(t0, ta)
                t1 = min(t1, tb)
            elif ox < hx0 or ox > hx1:
                ok = False
            if abs(dy) > 1e-12:
                ta = (hy0 - oy) / dy
                tb = (hy1 - oy) / dy
                if ta > tb:
                    ta, tb = tb, ta
                t0 = max(t0, ta)
                t1 = min(t1, tb)
            elif oy < hy0 or oy > hy1:
                ok = False
            if dz > 0.0:
                tz = (hmax - oz) / dz
                if tz < t1:
                    t1 = tz
            if ok and t0 <= t1:
                px = ox + t0 * dx
                py = oy + t0 * dy
                ix = int((px - hx0) / hc)
                iy = int((py - hy0) / hc)
                ix = min(max(ix, 0), hnx - 1)
                iy = min(max(iy, 0), hny - 1)
                if dx > 0:
                    stx = 1
                    tmx = (hx0 + (ix + 1) * hc - ox) / dx
                    tdx = hc / dx
                elif dx < 0:
                    stx = -1
                    tmx = (hx0 + ix * hc - ox) / dx
                    tdx = -hc / dx
                else:
                    stx = 0
                    tmx = 1e30
                    tdx = 1e30
                if dy > 0:
                    sty = 1
                    tmy = (hy0 + (iy + 1) * hc - oy) / dy
                    tdy = hc / dy
                elif dy < 0:
                    sty = -1
                    tmy = (hy0 + iy * hc - oy) / dy
                    tdy = -hc / dy
                else:
                    sty = 0
                    tmy = 1e30
                    tdy = 1e30
                tcell = t0
                while True:
                    # skip cells where the ray is entirely above the local max
                    zin = oz + tcell * dz
                    x0c = hx0 + ix * hc
                    y0c = hy0 + iy * hc
                    h00 = H[ix, iy]
                    h10 = H[ix + 1, iy]
                    h01 = H[ix, iy + 1]
                    h11 = H[ix + 1, iy + 1]
                    tout = min(tmx, tmy)
                    zout = oz + tout * dz
                    cmax = max(max(h00, h10), max(h01, h11))
                    if min(zin, zout) <= cmax + 1e-9:
                        ta = _tri(ox, oy, oz, dx, dy, dz, x0c, y0c, h00, x0c + hc, y0c, h10,
                                  x0c + hc, y0c + hc, h11)
                        tb = _tri(ox, oy, oz, dx, dy, dz, x0c, y0c, h00, x0c + hc, y0c + hc, h11,
                                  x0c, y0c + hc, h01)
                        tt = min(ta, tb)
                        if tt < best:
                            best = tt
                            bid = ground_id
                            if ta <= tb:
                                ux, uy, uz = hc, 0.0, h10 - h00
                                vx, vy, vz = hc, hc, h11 - h00
                            else:
                                ux, uy, uz = hc, hc, h11 - h00
                                vx, vy, vz = 0.0, hc, h01 - h00
                            nx = uy * vz - uz * vy
                            ny = uz * vx - ux * vz
                            nz = ux * vy - uy * vx
                            nn = math.sqrt(nx * nx + ny * ny + nz * nz)
                            bnx = nx / nn
                            bny = ny / nn
                            bnz = nz / nn
                            break
                    if tout > t1 or tout >= best:
                        break
                    tcell = tout
                    if tmx < tmy:
                        ix += stx
                        tmx += tdx
                    else:
                        iy += sty
                        tmy += tdy
                    if ix < 0 or ix >= hnx or iy < 0 or iy >= hny:
                        break
        if bid >= 0:
            T[r] = best
            ID[r] = bid
            NRM[r, 0] = bnx
            NRM[r, 1] = bny
            NRM[r, 2] = bnz
    return T, ID, NRM


def set_threads(n: int) -> None:
    numba.set_num_threads(max(1, min(n, numba.config.NUMBA_NUM_THREADS)))
