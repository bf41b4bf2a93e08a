"""Scalar contact laws: Hertz–Mindlin (no slip), rolling friction, SJKR cohesion.

One contact is evaluated by :func:`hertz_mindlin`, shared by particle–particle and
particle–wall contacts, in the LIGGGHTS order normal → cohesion → tangential →
rolling. Conventions (all SI):

* ``n`` is the unit normal pointing from the partner (particle j or wall) to
  particle i; ``delta > 0`` is the overlap [m].
* ``v`` is the velocity of i's contact point minus the partner's [m/s];
  ``w`` is ``ω_i - ω_partner`` [rad/s] (a moving wall's own angular velocity);
  ``e`` and ``q`` are the same at the full step, for the energy books.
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
    ex: float,
    ey: float,
    ez: float,
    qx: float,
    qy: float,
    qz: float,
    R_eff: float,
    inv_m_sum: float,
    inv_I_sum: float,
    c2I: float,
    cI_diff: float,
    pp: np.ndarray,
    ma: int,
    mb: int,
    coh_area: float,
    hist: np.ndarray,
    k: int,
    rolling_model: int,
    flags: int,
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
        Relative velocity of the contact points (i minus partner) [m/s], from
        the half-step velocities of velocity Verlet: it sets the damping.
    wx, wy, wz : float
        Relative angular velocity (i minus partner) [rad/s], half-step.
    ex, ey, ez, qx, qy, qz : float
        The same two relative velocities estimated at the full step
        (``v + ½ dt a`` with the last accelerations); they book the work of the
        contact forces, so that the energy books match the integrator's kinetic
        energy to second order in ``dt``.
    R_eff : float
        Effective radius [m].
    inv_m_sum : float
        ``1/m_i + 1/m_j`` (wall: ``1/m_i``) [1/kg] = 1/m*.
    inv_I_sum : float
        ``1/I_i + 1/I_j`` (wall: ``1/I_i``) [1/(kg m²)]; also sets the EPSD rolling
        inertia ``3.5 / inv_I_sum`` (= 1.4 m R² against a wall).
    c2I, cI_diff : float
        ``c_i²/I_i + c_j²/I_j`` [1/kg] and ``c_i/I_i - c_j/I_j`` [1/(kg m)] with the
        lever arms ``c`` (wall: the ``i`` terms only): they give the relative
        acceleration this contact causes, for the energy books.
    pp : ndarray, shape (M, M, N_PAIR_SLOTS)
        Mixed pair parameters (see ``materials.P_*``).
    ma, mb : int
        Material ids of i and of the partner.
    coh_area : float
        SJKR contact area [m²] (ignored when the cohesion energy density is 0).
    hist : ndarray, shape (P, 14)
        Contact history, row ``k`` read and written: the tangential spring
        displacement [m] in columns 0–2, the EPSD spring torque [N m] in 3–5,
        the energy [J] those two springs hold in 6 and 7, and the relative
        linear [m/s²] and angular [rad/s²] accelerations the contact caused at
        the last step in 8–13.
    rolling_model : int
        A :class:`RollingModel` code.
    flags : int
        Bit 0: the sticking tangential force carries the Mindlin dashpot.
        Bit 1: book the energy dissipated (otherwise the ``d_*`` are 0).
    dt : float
        Time step [s].

    Returns
    -------
    tuple
        ``(fx, fy, fz, ftx, fty, ftz, mx, my, mz, d_nd, d_td, d_sl, d_rl, d_rel)``:
        the total force on i [N], its tangential part [N], the rolling torque on
        i [N m], and the energy [J] dissipated this step by normal damping,
        tangential damping, sliding and rolling, plus ``d_rel``: the part of
        the work of the springs that they do not store, because their stiffness
        follows the overlap (``S_t ∝ sqrt(δ)``) and they are turned with the
        contact plane. It is lost to the particles and booked as dissipation.
    """
    E_eff = pp[ma, mb, 0]
    G_eff = pp[ma, mb, 1]
    damp = pp[ma, mb, 2]
    mu_s = pp[ma, mb, 3]
    mu_r = pp[ma, mb, 4]
    k_coh = pp[ma, mb, 5]
    m_eff = 1.0 / inv_m_sum
    # --- normal: Hertz spring + Tsuji-type dashpot
    vn = vx * nx + vy * ny + vz * nz
    sqrtval = math.sqrt(R_eff * delta)
    kn = (4.0 / 3.0) * E_eff * sqrtval
    fn_el = kn * delta
    gamma_n = damp * math.sqrt(2.0 * E_eff * sqrtval * m_eff)
    fn = fn_el - gamma_n * vn
    # --- cohesion (SJKR): attractive, not part of the Coulomb limit
    f_coh = k_coh * coh_area
    fnet = fn - f_coh
    # --- tangential: Mindlin spring with history, dashpot, Coulomb cap
    vtx = vx - vn * nx
    vty = vy - vn * ny
    vtz = vz - vn * nz
    ox = hist[k, 0]
    oy = hist[k, 1]
    oz = hist[k, 2]
    on = ox * nx + oy * ny + oz * nz
    sx = ox - on * nx + vtx * dt
    sy = oy - on * ny + vty * dt
    sz = oz - on * nz + vtz * dt
    kt = 8.0 * G_eff * sqrtval
    ftx = -kt * sx
    fty = -kt * sy
    ftz = -kt * sz
    ft2 = ftx * ftx + fty * fty + ftz * ftz
    ft_max = mu_s * abs(fn)
    gamma_t = 0.0
    sliding = ft2 > ft_max * ft_max
    if sliding:
        ratio = ft_max / math.sqrt(ft2)
        ftx *= ratio
        fty *= ratio
        ftz *= ratio
        sx *= ratio
        sy *= ratio
        sz *= ratio
    elif flags & 1:
        gamma_t = gamma_n * pp[ma, mb, 7]
        ftx -= gamma_t * vtx
        fty -= gamma_t * vty
        ftz -= gamma_t * vtz
    u_t = 0.5 * kt * (sx * sx + sy * sy + sz * sz)
    # --- rolling resistance
    mx = 0.0
    my = 0.0
    mz = 0.0
    wsx = 0.0
    wsy = 0.0
    wsz = 0.0
    c_r = 0.0
    u_r = 0.0
    u_r_old = 0.0
    plastic = False
    rolling = rolling_model != 0 and mu_r > 0.0
    if rolling:
        wn = wx * nx + wy * ny + wz * nz
        wsx = wx - wn * nx
        wsy = wy - wn * ny
        wsz = wz - wn * nz
        ws = math.sqrt(wsx * wsx + wsy * wsy + wsz * wsz)
        if rolling_model == 1:
            if ws > 0.0:
                m_mag = mu_r * fn_el * R_eff / ws
                mx = -m_mag * wsx
                my = -m_mag * wsy
                mz = -m_mag * wsz
        else:
            kr = 2.25 * kn * mu_r * mu_r * R_eff * R_eff
            rx = hist[k, 3]
            ry = hist[k, 4]
            rz = hist[k, 5]
            rn = rx * nx + ry * ny + rz * nz
            rx = rx - rn * nx - kr * wsx * dt
            ry = ry - rn * ny - kr * wsy * dt
            rz = rz - rn * nz - kr * wsz * dt
            r_mag = math.sqrt(rx * rx + ry * ry + rz * rz)
            m_max = mu_r * abs(fn) * R_eff
            plastic = r_mag > m_max
            if plastic:
                ratio = m_max / r_mag
                rx *= ratio
                ry *= ratio
                rz *= ratio
                mx = rx
                my = ry
                mz = rz
            else:
                c_r = pp[ma, mb, 6] * 2.0 * math.sqrt(3.5 / inv_I_sum * kr)
                mx = rx - c_r * wsx
                my = ry - c_r * wsy
                mz = rz - c_r * wsz
            u_r = 0.5 * (rx * rx + ry * ry + rz * rz) / kr
            u_r_old = hist[k, 7]
            hist[k, 7] = u_r
            hist[k, 3] = rx
            hist[k, 4] = ry
            hist[k, 5] = rz
    hist[k, 0] = sx
    hist[k, 1] = sy
    hist[k, 2] = sz
    u_t_old = hist[k, 6]
    hist[k, 6] = u_t  # also marks a live spring for the reset at separation
    fx = fnet * nx + ftx
    fy = fnet * ny + fty
    fz = fnet * nz + ftz
    d_nd = 0.0
    d_td = 0.0
    d_sl = 0.0
    d_rl = 0.0
    d_rel = 0.0
    if flags & 2:
        # --- energy books. The full-step relative velocities (e, q) were estimated
        # with last step's accelerations; swap in this contact's own new share.
        mnx = my * nz - mz * ny
        mny = mz * nx - mx * nz
        mnz = mx * ny - my * nx
        nfx = ny * ftz - nz * fty
        nfy = nz * ftx - nx * ftz
        nfz = nx * fty - ny * ftx
        ax = fx * inv_m_sum + c2I * ftx - cI_diff * mnx
        ay = fy * inv_m_sum + c2I * fty - cI_diff * mny
        az = fz * inv_m_sum + c2I * ftz - cI_diff * mnz
        bx = inv_I_sum * mx - cI_diff * nfx
        by = inv_I_sum * my - cI_diff * nfy
        bz = inv_I_sum * mz - cI_diff * nfz
        h = 0.5 * dt
        ex += h * (ax - hist[k, 8])
        ey += h * (ay - hist[k, 9])
        ez += h * (az - hist[k, 10])
        qx += h * (bx - hist[k, 11])
        qy += h * (by - hist[k, 12])
        qz += h * (bz - hist[k, 13])
        hist[k, 8] = ax
        hist[k, 9] = ay
        hist[k, 10] = az
        hist[k, 11] = bx
        hist[k, 12] = by
        hist[k, 13] = bz
        en = ex * nx + ey * ny + ez * nz
        etx = ex - en * nx
        ety = ey - en * ny
        etz = ez - en * nz
        d_nd = gamma_n * vn * en * dt
        d_td = gamma_t * (vtx * etx + vty * ety + vtz * etz) * dt
        # work absorbed by the tangential force, less damping, less what the spring stores
        rest = -(ftx * etx + fty * ety + ftz * etz) * dt - d_td - (u_t - u_t_old)
        d_sl = rest if sliding else 0.0
        d_rel = 0.0 if sliding else rest
        if rolling:
            qn = qx * nx + qy * ny + qz * nz
            qsx = qx - qn * nx
            qsy = qy - qn * ny
            qsz = qz - qn * nz
            w_r = -(mx * qsx + my * qsy + mz * qsz) * dt
            if rolling_model == 1:
                d_rl = w_r
            else:
                d_rd = c_r * (wsx * qsx + wsy * qsy + wsz * qsz) * dt
                rest = w_r - d_rd - (u_r - u_r_old)
                if plastic:
                    d_rl = rest
                else:
                    d_rl = d_rd
                    d_rel += rest
    return (
        fx,
        fy,
        fz,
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
