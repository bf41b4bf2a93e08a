"""Scalar contact laws: Hertz–Mindlin (no slip), rolling friction, SJKR cohesion.

One contact is evaluated by :func:`hertz_mindlin`, shared by particle–particle and
particle–wall contacts, in the LIGGGHTS order normal → cohesion → tangential →
rolling. Conventions (all SI):

* ``n`` is the unit normal pointing from the partner (particle j or wall) to
  particle i; ``delta > 0`` is the overlap [m].
* ``v`` is the velocity of i's contact point minus the partner's [m/s];
  ``w`` is ``ω_i - ω_partner`` [rad/s] (a moving wall's own angular velocity).
* The returned force and rolling torque act on particle i; the partner gets the
  opposite. The torque of the tangential force is added by the caller, who knows
  the lever arms.

End-of-contact convention: a contact lasts while the spheres overlap
(``delta > 0``); the total normal force (elastic + damping) is *not* clipped at
zero, so it may turn slightly attractive just before separation. Under this
convention the damping ``-2 sqrt(5/6) β sqrt(S_n m*) v_n`` gives a rebound
restitution equal to the requested ``e`` (as in LIGGGHTS, ``limitForce off``).
"""

from __future__ import annotations

import math
from enum import IntEnum

import numpy as np

from ._jit import njit


class RollingModel(IntEnum):
    """Rolling resistance model codes."""

    NONE = 0
    CDT = 1  # constant directional torque (EDEM standard / LIGGGHTS cdt)
    EPSD = 2  # elastic-plastic spring-dashpot (Ai et al. 2011, LIGGGHTS epsd)


class CohesionModel(IntEnum):
    """Cohesion model codes."""

    NONE = 0
    SJKR = 1  # simplified JKR: force = energy density x contact area


@njit
def sjkr_area_sphere(dist: float, r_i: float, r_j: float) -> float:
    """Area [m²] of the intersection disc of two spheres at centre distance ``dist``."""
    s = r_i + r_j
    d = r_i - r_j
    a = (s * s - dist * dist) * (dist * dist - d * d) / (dist * dist)
    return 0.25 * math.pi * a if a > 0.0 else 0.0


@njit
def sjkr_area_wall(dist: float, r_i: float) -> float:
    """Area [m²] of the disc a sphere cuts from a plane at centre distance ``dist``."""
    a = r_i * r_i - dist * dist
    return math.pi * a if a > 0.0 else 0.0


@njit(inline="always")
def hertz_mindlin(
    delta: float,
    nx: float,
    ny: float,
    nz: float,
    vx: float,
    vy: float,
    vz: float,
    wx: float,
    wy: float,
    wz: float,
    R_eff: float,
    m_eff: float,
    inv_I_sum: float,
    pp: np.ndarray,
    ma: int,
    mb: int,
    coh_area: float,
    hist: np.ndarray,
    k: int,
    rolling_model: int,
    tangential_damping: bool,
    dt: float,
):
    """Evaluate one Hertz–Mindlin contact and update its history in place.

    Parameters
    ----------
    delta : float
        Normal overlap [m], > 0.
    nx, ny, nz : float
        Unit contact normal (partner → i).
    vx, vy, vz : float
        Relative velocity of the contact points (i minus partner) [m/s].
    wx, wy, wz : float
        Relative angular velocity (i minus partner) [rad/s].
    R_eff, m_eff : float
        Effective radius [m] and mass [kg].
    inv_I_sum : float
        ``1/I_i + 1/I_j`` (wall: ``1/I_i``) [1/(kg m²)]; sets the EPSD rolling
        inertia ``3.5 / inv_I_sum`` (= 1.4 m R² against a wall).

    Notes
    -----
    Velocities reaching a force kernel are the half-step ones of velocity
    Verlet. The energy a force removes is booked against the step-averaged
    velocity ``v + ½ dt a_c``, with ``a_c`` the relative acceleration this contact
    alone causes (``F/m*`` normal, ``3.5 F/m*`` tangential for solid spheres,
    ``M · inv_I_sum`` rolling), which makes the balance exact for an isolated
    contact and removes the O(dt) bias otherwise.
    pp : ndarray, shape (M, M, N_PAIR_SLOTS)
        Mixed pair parameters (see ``materials.P_*``).
    ma, mb : int
        Material ids of i and of the partner.
    coh_area : float
        SJKR contact area [m²] (ignored when the cohesion energy density is 0).
    hist : ndarray, shape (P, 8)
        Contact history, row ``k`` read and written: the tangential spring
        displacement [m] in columns 0–2, the EPSD spring torque [N m] in 3–5,
        and the energy [J] those two springs held after the last step in 6 and 7.
    rolling_model : int
        A :class:`RollingModel` code.
    tangential_damping : bool
        Whether the sticking tangential force carries the Mindlin dashpot.
    dt : float
        Time step [s].

    Returns
    -------
    tuple
        ``(fx, fy, fz, ftx, fty, ftz, mx, my, mz, d_nd, d_td, d_sl, d_rl, d_rel)``:
        the total force on i [N], its tangential part [N], the rolling torque on
        i [N m], and the energy [J] dissipated this step by normal damping,
        tangential damping, sliding and rolling, plus ``d_rel``, the spring
        energy released because the tangential and rolling stiffnesses follow the
        overlap (``S_t ∝ sqrt(δ)``) and the springs are turned with the contact
        plane; it is lost to the particles, so it is booked as dissipation.
    """
    E_eff = pp[ma, mb, 0]
    G_eff = pp[ma, mb, 1]
    damp = pp[ma, mb, 2]
    mu_s = pp[ma, mb, 3]
    mu_r = pp[ma, mb, 4]
    k_coh = pp[ma, mb, 5]
    # --- normal: Hertz spring + Tsuji-type dashpot
    vn = vx * nx + vy * ny + vz * nz
    sqrtval = math.sqrt(R_eff * delta)
    kn = (4.0 / 3.0) * E_eff * sqrtval
    fn_el = kn * delta
    gamma_n = damp * math.sqrt(2.0 * E_eff * sqrtval * m_eff)
    fn = fn_el - gamma_n * vn
    # --- cohesion (SJKR): attractive, not part of the Coulomb limit
    f_coh = k_coh * coh_area
    vn_avg = vn + 0.5 * dt * (fn - f_coh) / m_eff
    d_nd = gamma_n * vn * vn_avg * dt
    # --- tangential: Mindlin spring with history, dashpot, Coulomb cap
    vtx = vx - vn * nx
    vty = vy - vn * ny
    vtz = vz - vn * nz
    ox = hist[k, 0]
    oy = hist[k, 1]
    oz = hist[k, 2]
    s_old2 = ox * ox + oy * oy + oz * oz
    on = ox * nx + oy * ny + oz * nz
    ox -= on * nx
    oy -= on * ny
    oz -= on * nz
    o2 = ox * ox + oy * oy + oz * oz
    sx = ox + vtx * dt
    sy = oy + vty * dt
    sz = oz + vtz * dt
    kt = 8.0 * G_eff * sqrtval
    # spring energy released by turning the spring into the tangent plane, and
    # (below, trapezoidal in time) by the stiffness following the overlap
    kt_old = 2.0 * hist[k, 6] / s_old2 if s_old2 > 0.0 else kt
    d_rel = hist[k, 6] - 0.5 * kt_old * o2
    kt_mid = 0.5 * (kt_old + kt)
    ftx = -kt * sx
    fty = -kt * sy
    ftz = -kt * sz
    ft2 = ftx * ftx + fty * fty + ftz * ftz
    ft_max = mu_s * abs(fn)
    d_td = 0.0
    d_sl = 0.0
    if ft2 > ft_max * ft_max:
        ft_mag = math.sqrt(ft2)
        ratio = ft_max / ft_mag
        ftx *= ratio
        fty *= ratio
        ftz *= ratio
        sx *= ratio
        sy *= ratio
        sz *= ratio
        # work absorbed by the friction force minus the change of spring energy
        c_t = 1.75 * dt / m_eff
        w_in = (
            -(
                ftx * (vtx + c_t * ftx)
                + fty * (vty + c_t * fty)
                + ftz * (vtz + c_t * ftz)
            )
            * dt
        )
        d_sl = w_in - 0.5 * kt_mid * (sx * sx + sy * sy + sz * sz - o2)
    elif tangential_damping:
        gamma_t = gamma_n * pp[ma, mb, 7]
        ftx -= gamma_t * vtx
        fty -= gamma_t * vty
        ftz -= gamma_t * vtz
        c_t = 1.75 * dt / m_eff
        d_td = (
            gamma_t
            * (
                vtx * (vtx + c_t * ftx)
                + vty * (vty + c_t * fty)
                + vtz * (vtz + c_t * ftz)
            )
            * dt
        )
    hist[k, 0] = sx
    hist[k, 1] = sy
    hist[k, 2] = sz
    s_new2 = sx * sx + sy * sy + sz * sz
    d_rel += 0.25 * (kt_old - kt) * (o2 + s_new2)
    hist[k, 6] = 0.5 * kt * s_new2
    # --- rolling resistance
    mx = 0.0
    my = 0.0
    mz = 0.0
    d_rl = 0.0
    if rolling_model != 0 and mu_r > 0.0:
        wn = wx * nx + wy * ny + wz * nz
        wsx = wx - wn * nx
        wsy = wy - wn * ny
        wsz = wz - wn * nz
        ws = math.sqrt(wsx * wsx + wsy * wsy + wsz * wsz)
        if rolling_model == 1:
            if ws > 0.0:
                m_mag = mu_r * fn_el * R_eff
                mx = -m_mag * wsx / ws
                my = -m_mag * wsy / ws
                mz = -m_mag * wsz / ws
                c_w = 0.5 * dt * inv_I_sum
                d_rl = (
                    -(
                        mx * (wsx + c_w * mx)
                        + my * (wsy + c_w * my)
                        + mz * (wsz + c_w * mz)
                    )
                    * dt
                )
        else:
            kr = 2.25 * kn * mu_r * mu_r * R_eff * R_eff
            qx = hist[k, 3]
            qy = hist[k, 4]
            qz = hist[k, 5]
            qn = qx * nx + qy * ny + qz * nz
            qx -= qn * nx
            qy -= qn * ny
            qz -= qn * nz
            rx = qx - kr * wsx * dt
            ry = qy - kr * wsy * dt
            rz = qz - kr * wsz * dt
            c_w = 0.5 * dt * inv_I_sum
            d_rel += hist[k, 7] - 0.5 * (qx * qx + qy * qy + qz * qz) / kr
            r_mag = math.sqrt(rx * rx + ry * ry + rz * rz)
            m_max = mu_r * abs(fn) * R_eff
            if r_mag > m_max:
                ratio = m_max / r_mag
                rx *= ratio
                ry *= ratio
                rz *= ratio
                mx = rx
                my = ry
                mz = rz
                w_in = (
                    -(
                        mx * (wsx + c_w * mx)
                        + my * (wsy + c_w * my)
                        + mz * (wsz + c_w * mz)
                    )
                    * dt
                )
                d_rl = (
                    w_in
                    - 0.5
                    * (rx * rx + ry * ry + rz * rz - qx * qx - qy * qy - qz * qz)
                    / kr
                )
            else:
                c_r = pp[ma, mb, 6] * 2.0 * math.sqrt(3.5 / inv_I_sum * kr)
                mx = rx - c_r * wsx
                my = ry - c_r * wsy
                mz = rz - c_r * wsz
                d_rl = (
                    c_r
                    * (
                        wsx * (wsx + c_w * mx)
                        + wsy * (wsy + c_w * my)
                        + wsz * (wsz + c_w * mz)
                    )
                    * dt
                )
            hist[k, 3] = rx
            hist[k, 4] = ry
            hist[k, 5] = rz
            hist[k, 7] = 0.5 * (rx * rx + ry * ry + rz * rz) / kr
    fnet = fn - f_coh
    return (
        fnet * nx + ftx,
        fnet * ny + fty,
        fnet * nz + ftz,
        ftx,
        fty,
        ftz,
        mx,
        my,
        mz,
        d_nd,
        d_td,
        d_sl,
        d_rl,
        d_rel,
    )


@njit
def contact_stored_energy(
    delta: float,
    R_eff: float,
    pp: np.ndarray,
    ma: int,
    mb: int,
    hist: np.ndarray,
    k: int,
    rolling_model: int,
) -> float:
    """Elastic energy [J] stored in one contact: Hertz, tangential and EPSD springs."""
    E_eff = pp[ma, mb, 0]
    sqrtval = math.sqrt(R_eff * delta)
    kn = (4.0 / 3.0) * E_eff * sqrtval
    u = 0.4 * kn * delta * delta
    kt = 8.0 * pp[ma, mb, 1] * sqrtval
    u += 0.5 * kt * (hist[k, 0] ** 2 + hist[k, 1] ** 2 + hist[k, 2] ** 2)
    if rolling_model == 2 and pp[ma, mb, 4] > 0.0:
        kr = 2.25 * kn * pp[ma, mb, 4] * pp[ma, mb, 4] * R_eff * R_eff
        u += 0.5 * (hist[k, 3] ** 2 + hist[k, 4] ** 2 + hist[k, 5] ** 2) / kr
    return u


@njit
def sjkr_energy_sphere(dist: float, r_i: float, r_j: float, k_coh: float) -> float:
    """Cohesive potential energy [J] (negative) of two overlapping spheres."""
    s = r_i + r_j
    d = r_i - r_j
    r = dist
    integral = (
        0.25
        * math.pi
        * (
            (s * s + d * d) * (s - r)
            - (s**3 - r**3) / 3.0
            + s * s * d * d * (1.0 / s - 1.0 / r)
        )
    )
    return -k_coh * integral


@njit
def sjkr_energy_wall(dist: float, r_i: float, k_coh: float) -> float:
    """Cohesive potential energy [J] (negative) of a sphere overlapping a plane."""
    r = dist
    return -k_coh * math.pi * (r_i * r_i * (r_i - r) - (r_i**3 - r**3) / 3.0)
