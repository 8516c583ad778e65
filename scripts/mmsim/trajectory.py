"""Smooth 6-DoF trajectories.

The body (IMU) pose is six channels q(t) = (x, y, z, yaw, pitch, roll) with
R = Rz(yaw) Ry(pitch) Rx(roll).  Each channel is a degree-5 B-spline (C4) on a
uniform knot grid.  All basis functions that touch the static start interval
[0, t_static] carry exactly the start pose, and all that touch the final still
interval [t_move_end, T] carry exactly the end pose, so the body is *exactly*
still there (zero velocity, acceleration and angular rate).  The free
coefficients are a least-squares fit to a densely sampled "designed" motion
(walking/driving legs with smooth velocity ramps, terrain following and sway).

IMU quantities are analytic derivatives of the spline:
  gyro  = body angular velocity  (from Euler rates)
  accel = R^T (a_world - g_world), g_world = (0, 0, -g)
"""

from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import BSpline

G = 9.80665
DEG = math.pi / 180.0


def rot_from_euler(yaw, pitch, roll):
    """Vectorised R = Rz(yaw) Ry(pitch) Rx(roll), shape (N, 3, 3)."""
    cy, sy = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cr, sr = np.cos(roll), np.sin(roll)
    R = np.empty(np.shape(yaw) + (3, 3))
    R[..., 0, 0] = cy * cp
    R[..., 0, 1] = cy * sp * sr - sy * cr
    R[..., 0, 2] = cy * sp * cr + sy * sr
    R[..., 1, 0] = sy * cp
    R[..., 1, 1] = sy * sp * sr + cy * cr
    R[..., 1, 2] = sy * sp * cr - cy * sr
    R[..., 2, 0] = -sp
    R[..., 2, 1] = cp * sr
    R[..., 2, 2] = cp * cr
    return R


def quat_from_rot(R):
    """(N,3,3) -> (N,4) quaternion x,y,z,w with w >= 0."""
    R = np.asarray(R)
    n = R.shape[0]
    q = np.empty((n, 4))
    tr = R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2]
    for i in range(n):
        m = R[i]
        if tr[i] > 0:
            s = math.sqrt(tr[i] + 1.0) * 2
            w = 0.25 * s
            x = (m[2, 1] - m[1, 2]) / s
            y = (m[0, 2] - m[2, 0]) / s
            z = (m[1, 0] - m[0, 1]) / s
        elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
            s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
            w = (m[2, 1] - m[1, 2]) / s
            x = 0.25 * s
            y = (m[0, 1] + m[1, 0]) / s
            z = (m[0, 2] + m[2, 0]) / s
        elif m[1, 1] > m[2, 2]:
            s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
            w = (m[0, 2] - m[2, 0]) / s
            x = (m[0, 1] + m[1, 0]) / s
            y = 0.25 * s
            z = (m[1, 2] + m[2, 1]) / s
        else:
            s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
            w = (m[1, 0] - m[0, 1]) / s
            x = (m[0, 2] + m[2, 0]) / s
            y = (m[1, 2] + m[2, 1]) / s
            z = 0.25 * s
        q[i] = (x, y, z, w)
    q[q[:, 3] < 0] *= -1
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q


def rot_from_quat(q):
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


# ------------------------------------------------------------------ designer
def _ramp_profile(dist, vmax, t_ramp, dt):
    """Distance s(t) sampled every dt for a move of length `dist` with raised-cosine
    velocity ramps of duration t_ramp (C-infinity within, C1 at the joints; the
    B-spline fit makes the final trajectory C4)."""
    dist = abs(dist)
    if dist < 1e-9:
        return np.zeros(1)
    if dist < vmax * t_ramp:
        vmax = dist / t_ramp
    t_cruise = (dist - vmax * t_ramp) / vmax
    T = 2 * t_ramp + t_cruise
    n = max(2, int(math.ceil(T / dt)) + 1)
    t = np.linspace(0.0, T, n)
    v = np.full(n, vmax)
    up = t < t_ramp
    v[up] = vmax * 0.5 * (1 - np.cos(math.pi * t[up] / t_ramp))
    dn = t > t_ramp + t_cruise
    v[dn] = vmax * 0.5 * (1 + np.cos(math.pi * (t[dn] - t_ramp - t_cruise) / t_ramp))
    s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    return s * (dist / s[-1])


def rounded_polyline(points, radius, closed=False, step=0.05):
    """Dense samples of a polyline whose corners are replaced by circular arcs."""
    P = [np.asarray(p, float) for p in points]
    if closed:
        P = P + [P[0], P[1]]
    out = [P[0]] if not closed else []
    for i in range(1, len(P) - 1):
        a, b, c = P[i - 1], P[i], P[i + 1]
        u = (b - a) / np.linalg.norm(b - a)
        w = (c - b) / np.linalg.norm(c - b)
        cross = u[0] * w[1] - u[1] * w[0]
        ang = math.acos(np.clip(np.dot(u, w), -1, 1))
        r = radius
        d = r * math.tan(ang / 2) if ang > 1e-6 else 0.0
        d = min(d, 0.49 * np.linalg.norm(b - a), 0.49 * np.linalg.norm(c - b))
        r = d / math.tan(ang / 2) if ang > 1e-6 else 0.0
        p_in = b - u * d
        p_out = b + w * d
        out.append(p_in)
        if ang > 1e-6:
            nrm = np.array([-u[1], u[0]]) * (1 if cross > 0 else -1)
            ctr = p_in + nrm * r
            a0 = math.atan2(p_in[1] - ctr[1], p_in[0] - ctr[0])
            sweep = ang * (1 if cross > 0 else -1)
            m = max(2, int(abs(sweep) * r / step))
            for k in range(1, m):
                aa = a0 + sweep * k / m
                out.append(ctr + r * np.array([math.cos(aa), math.sin(aa)]))
        out.append(p_out)
    if not closed:
        out.append(P[-1])
    else:
        out.append(out[0])
    # resample uniformly
    Q = np.array(out)
    seg = np.linalg.norm(np.diff(Q, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-9])
    Q = Q[keep]
    s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(Q, axis=0), axis=1))])
    n = max(2, int(s[-1] / step))
    ss = np.linspace(0, s[-1], n)
    return np.stack([np.interp(ss, s, Q[:, 0]), np.interp(ss, s, Q[:, 1])], 1)


class Designer:
    """Builds a densely sampled planar motion (t, x, y, yaw) out of legs."""

    def __init__(self, x, y, yaw, t_static, dt=0.01):
        self.dt = dt
        self.T = [0.0, t_static]
        self.X = [x, x]
        self.Y = [y, y]
        self.YAW = [yaw, yaw]
        self.t_static = t_static
        self.legs = []

    @property
    def state(self):
        return self.T[-1], self.X[-1], self.Y[-1], self.YAW[-1]

    def _append(self, t, x, y, yaw):
        self.T.extend(list(t[1:]))
        self.X.extend(list(x[1:]))
        self.Y.extend(list(y[1:]))
        self.YAW.extend(list(yaw[1:]))

    def wait(self, dur):
        t0, x, y, yaw = self.state
        n = max(2, int(round(dur / self.dt)) + 1)
        t = t0 + np.linspace(0, dur, n)
        self._append(t, np.full(n, x), np.full(n, y), np.full(n, yaw))

    def turn_to(self, yaw_target, rate_max=90 * DEG, t_ramp=0.6, shortest=True):
        t0, x, y, yaw = self.state
        d = yaw_target - yaw
        if shortest:
            d = (d + math.pi) % (2 * math.pi) - math.pi
        self.turn_by(d, rate_max, t_ramp)

    def turn_by(self, dyaw, rate_max=90 * DEG, t_ramp=0.6):
        t0, x, y, yaw = self.state
        s = _ramp_profile(dyaw, rate_max, t_ramp, self.dt)
        n = len(s)
        t = t0 + self.dt * np.arange(n)
        # _ramp_profile returns uniformly spaced samples (linspace) -> rescale time
        T_leg = (n - 1) * self.dt
        t = t0 + np.linspace(0, T_leg, n)
        self._append(t, np.full(n, x), np.full(n, y), yaw + math.copysign(1, dyaw) * s)
        self.legs.append(("turn", t0, t[-1], dyaw))

    def follow(self, curve, v, t_ramp=1.5, heading_offset=0.0, lateral_weave=0.0,
               weave_period=6.0, turn_rate=90 * DEG):
        """Drive along a dense curve (N,2) starting at the current position with
        yaw = tangent direction + heading_offset.  Stops at the end."""
        t0, x, y, yaw = self.state
        C = np.asarray(curve, float)
        if np.hypot(C[0, 0] - x, C[0, 1] - y) > 1e-6:
            C = np.vstack([[x, y], C])
        seg = np.linalg.norm(np.diff(C, axis=0), axis=1)
        s_c = np.concatenate([[0], np.cumsum(seg)])
        L = s_c[-1]
        tang = np.diff(C, axis=0)
        head = np.unwrap(np.arctan2(tang[:, 1], tang[:, 0]))
        head = np.concatenate([head, head[-1:]])
        # start heading continuous with the current yaw; turn in place first if needed
        k = np.round((yaw - (head[0] + heading_offset)) / (2 * math.pi))
        head = head + 2 * math.pi * k
        if abs(head[0] + heading_offset - yaw) > 2 * DEG:
            self.turn_by(head[0] + heading_offset - yaw, rate_max=turn_rate)
            t0, x, y, yaw = self.state
        s = _ramp_profile(L, v, t_ramp, self.dt)
        n = len(s)
        T_leg = (n - 1) * self.dt
        n = max(2, int(round(T_leg / self.dt)) + 1)
        s = np.interp(np.linspace(0, 1, n), np.linspace(0, 1, len(s)), s)
        t = t0 + np.linspace(0, T_leg, n)
        px = np.interp(s, s_c, C[:, 0])
        py = np.interp(s, s_c, C[:, 1])
        hh = np.interp(s, s_c, head) + heading_offset
        if lateral_weave > 0:
            env = np.sin(math.pi * s / L) ** 2
            off = lateral_weave * env * np.sin(2 * math.pi * s / (weave_period * v))
            px = px - np.sin(hh) * off
            py = py + np.cos(hh) * off
        self._append(t, px, py, hh)
        self.legs.append(("drive", t0, t[-1], L))

    def line_to(self, x1, y1, v, t_ramp=1.5, turn_first=True, rate_max=90 * DEG, **kw):
        t0, x, y, yaw = self.state
        if turn_first:
            self.turn_to(math.atan2(y1 - y, x1 - x), rate_max=rate_max)
        C = np.stack([np.linspace(x, x1, 200), np.linspace(y, y1, 200)], 1)
        self.follow(C, v, t_ramp=t_ramp, turn_rate=rate_max, **kw)

    def arrays(self):
        return (np.array(self.T), np.array(self.X), np.array(self.Y), np.array(self.YAW))


# ------------------------------------------------------------------ trajectory
class Trajectory:
    def __init__(self, spline: BSpline, t_static: float, t_move_end: float, duration: float):
        self.spl = spline
        self.d1 = spline.derivative(1)
        self.d2 = spline.derivative(2)
        self.t_static = t_static
        self.t_move_end = t_move_end
        self.duration = duration

    @classmethod
    def fit(cls, t, Q, t_static, t_end_still, knot_dt=0.1, k=5):
        """Fit channels Q (N,6) sampled at t; the pose is fixed to Q[0] on
        [0, t_static] and to Q[-1] on [T - t_end_still, T]."""
        T = float(t[-1])
        t_move_end = T - t_end_still
        nint = int(math.ceil(T / knot_dt))
        h = T / nint
        knots = h * np.arange(-k, nint + k + 1)
        ncoef = len(knots) - k - 1
        q0 = Q[0]
        q1 = Q[-1]
        fixed0 = knots[:ncoef] < t_static - 1e-9  # support starts before static end
        fixed1 = knots[k + 1:k + 1 + ncoef] > t_move_end + 1e-9
        free = ~(fixed0 | fixed1)
        B = BSpline.design_matrix(t, knots, k).toarray()
        C = np.zeros((ncoef, Q.shape[1]))
        C[fixed0] = q0
        C[fixed1] = q1
        rhs = Q - B[:, ~free] @ C[~free]
        Bf = B[:, free]
        reg = 1e-8 * np.eye(Bf.shape[1])
        C[free] = np.linalg.solve(Bf.T @ Bf + reg, Bf.T @ rhs)
        spl = BSpline(knots, C, k, extrapolate=False)
        tr = cls(spl, t_static, t_move_end, T)
        tr.q_start = q0.copy()
        tr.q_end = q1.copy()
        return tr

    def q(self, t, der=0):
        """Channels (or their derivatives) at t.  On the still intervals the exact start /
        end pose and exact zeros are returned (the spline equals them up to rounding)."""
        t = np.clip(np.asarray(t, float), 0.0, self.duration)
        f = (self.spl, self.d1, self.d2)[der]
        out = f(t)
        s0 = t <= self.t_static
        s1 = t >= self.t_move_end
        if der == 0:
            out[s0] = self.q_start
            out[s1] = self.q_end
        else:
            out[s0] = 0.0
            out[s1] = 0.0
        return out

    def pose(self, t):
        """world_from_body: R (N,3,3), p (N,3)."""
        q = self.q(t)
        return rot_from_euler(q[..., 3], q[..., 4], q[..., 5]), q[..., :3]

    def imu(self, t):
        """True gyro (rad/s, body) and specific force (m/s^2, body)."""
        q = self.q(t)
        dq = self.q(t, 1)
        ddq = self.q(t, 2)
        yaw, pitch, roll = q[:, 3], q[:, 4], q[:, 5]
        dyaw, dpitch, droll = dq[:, 3], dq[:, 4], dq[:, 5]
        sp, cp = np.sin(pitch), np.cos(pitch)
        sr, cr = np.sin(roll), np.cos(roll)
        wx = droll - dyaw * sp
        wy = dpitch * cr + dyaw * cp * sr
        wz = -dpitch * sr + dyaw * cp * cr
        gyro = np.stack([wx, wy, wz], 1)
        R = rot_from_euler(yaw, pitch, roll)
        a_w = ddq[:, :3] + np.array([0.0, 0.0, G])
        acc = np.einsum("nji,nj->ni", R, a_w)
        return gyro, acc

    def velocity(self, t):
        return self.q(t, 1)[..., :3]


def build_trajectory(designer: Designer, scene, mount_height, sway, t_end_still=1.0,
                     knot_dt=0.1, rng=None):
    """Terrain following + sway, then the C4 fit.

    sway: dict with amplitudes (rad / m) and frequencies (Hz): roll, pitch, bob,
    f_step; they are scaled by an activity envelope (0 when still)."""
    t, x, y, yaw = designer.arrays()
    # append final still period
    T_end = t[-1] + t_end_still
    n_extra = int(round(t_end_still / designer.dt))
    if n_extra > 0:
        te = t[-1] + designer.dt * np.arange(1, n_extra + 1)
        t = np.concatenate([t, te])
        x = np.concatenate([x, np.full(n_extra, x[-1])])
        y = np.concatenate([y, np.full(n_extra, y[-1])])
        yaw = np.concatenate([yaw, np.full(n_extra, yaw[-1])])
    # drop duplicated times
    keep = np.concatenate([[True], np.diff(t) > 1e-9])
    t, x, y, yaw = t[keep], x[keep], y[keep], yaw[keep]
    zg = scene.smooth_ground_height(x, y)
    e = 0.05
    gx = (scene.smooth_ground_height(x + e, y) - scene.smooth_ground_height(x - e, y)) / (2 * e)
    gy = (scene.smooth_ground_height(x, y + e) - scene.smooth_ground_height(x, y - e)) / (2 * e)
    fwd = gx * np.cos(yaw) + gy * np.sin(yaw)
    left = -gx * np.sin(yaw) + gy * np.cos(yaw)
    pitch = -np.arctan(fwd)
    roll = np.arctan(left)
    # activity envelope from speed and yaw rate (smoothed)
    v = np.hypot(np.gradient(x, t), np.gradient(y, t))
    w = np.abs(np.gradient(yaw, t))
    act = np.clip(np.maximum(v / max(sway.get("v_ref", 1.0), 1e-3), w / (60 * DEG)), 0, 1)
    ker = np.hanning(int(1.0 / designer.dt) | 1)
    ker /= ker.sum()
    act = np.convolve(act, ker, mode="same")
    act[t <= designer.t_static] = 0
    act[t >= t[-1] - t_end_still] = 0
    ph = rng.uniform(0, 2 * math.pi, 4) if rng is not None else np.zeros(4)
    fs = sway.get("f_step", 1.8)
    roll = roll + act * sway.get("roll", 0.0) * np.sin(2 * math.pi * fs / 2 * t + ph[0])
    pitch = pitch + act * sway.get("pitch", 0.0) * np.sin(2 * math.pi * fs * t + ph[1])
    pitch = pitch + act * sway.get("pitch_slow", 0.0) * np.sin(2 * math.pi * 0.13 * t + ph[3])
    z = zg + mount_height + act * sway.get("bob", 0.0) * np.sin(2 * math.pi * fs * t + ph[2])
    Q = np.stack([x, y, z, yaw, pitch, roll], 1)
    # the designed route must come back to the start pose (position, heading mod 2 pi)
    dyaw = (Q[-1, 3] - Q[0, 3] + math.pi) % (2 * math.pi) - math.pi
    if np.hypot(Q[-1, 0] - Q[0, 0], Q[-1, 1] - Q[0, 1]) > 0.01 or abs(dyaw) > 0.5 * DEG:
        raise ValueError(f"designed route does not end at the start pose: {Q[-1, :4]} vs {Q[0, :4]}")
    # the end pose must equal the start pose exactly (same place, heading mod 2 pi)
    Q[-1, :3] = Q[0, :3]
    Q[-1, 4:] = Q[0, 4:]
    Q[-1, 3] = Q[0, 3] + 2 * math.pi * round((Q[-1, 3] - Q[0, 3]) / (2 * math.pi))
    n_last = int(round(t_end_still / designer.dt))
    if n_last > 0:
        Q[-n_last:] = Q[-1]
    traj = Trajectory.fit(t, Q, designer.t_static, t_end_still, knot_dt=knot_dt)
    traj.design = (t, Q)
    return traj
