"""Scalar contact laws: Hertz–Mindlin (no slip), rolling friction, SJKR cohesion.

One contact is evaluated by :func:`hertz_mindlin`, shared by particle–particle and
particle–wall contacts, in the LIGGGHTS order normal → cohesion → tangential →
rolling. Conventions (all SI):

* ``n`` is the unit normal pointing from the partner (particle j or wall) to
  particle i; ``delta > 0`` is the overlap [m].
* ``v`` is the velocity of i's contact point minus the partner's [m/s];
  ``w`` is ``ω_i - ω_partner`` [rad/s] (a moving wall's own angular velocity).
* Energy books: ``e`` is the full-step estimate of the relative velocity of the
  contact points without the particles' spins (``v_i - v_j``; against a wall
  ``v_i`` minus the wall's velocity there) and ``q`` the part of the relative
  spin the caller knows exactly (``-ω_wall``; 0 between particles). The
  particles' own spins change too fast to estimate (a light grain under a heavy
  ball reverses its spin every step under CDT rolling friction), so the work of
  the torques on them is booked after the step, with the true full-step spins
  (:func:`spin_torque_parts`, :func:`book_spin_work`).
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

from ._jit import njit, sqrt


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


@njit(forceinline=True)
def contact_law(geo, vel, ang, vel_full, ang_full, inertia, par, hist_row, coh_area,
                rolling_model, flags, dt):  # fmt: skip
    """The Hertz–Mindlin contact law as a pure function of scalars.

    Written without data-dependent branches (selects only), so that a loop
    over a block of contacts can run in SIMD lanes. The arguments are those of
    :func:`hertz_mindlin` grouped in tuples: ``geo = (delta, nx, ny, nz, R_eff)``,
    the half-step and full-step relative velocities ``vel``, ``ang``,
    ``vel_full``, ``ang_full`` (3-tuples; the energy books' parts, see the
    module docstring), ``inertia = (1/m*, inv_I_sum)``, the pair parameters
    ``par`` (``materials.P_*`` order) and the history row ``hist_row`` (11
    values). Returns the forces, the new history row (11 values), the
    dissipated energies and, as one 7-tuple, the books' split of the torques:
    the tangential dashpot force ``g`` [N], whether the contact slides (1.0 or
    0.0) and the spring part of the rolling torque [N m] (EPSD while elastic).
    """
    delta, nx, ny, nz, R_eff = geo
    vx, vy, vz = vel
    wx, wy, wz = ang
    ex, ey, ez = vel_full
    qx, qy, qz = ang_full
    inv_m_sum, inv_I_sum = inertia
    E_eff, G_eff, damp, mu_s, mu_r, k_coh, eta_r, t_ratio = par
    rolling = rolling_model if mu_r > 0.0 else 0  # no rolling friction for this pair
    s0, s1, s2, r0, r1, r2, u_t_old, u_r_old, a0, a1, a2 = hist_row
    m_eff = 1.0 / inv_m_sum
    # --- normal: Hertz spring + Tsuji-type dashpot
    vn = vx * nx + vy * ny + vz * nz
    sqrtval = sqrt(R_eff * delta)
    kn = (4.0 / 3.0) * E_eff * sqrtval
    fn_el = kn * delta
    gamma_n = damp * sqrt(2.0 * E_eff * sqrtval * m_eff)
    fn = fn_el - gamma_n * vn
    # --- cohesion (SJKR): attractive, not part of the Coulomb limit
    fnet = fn - k_coh * coh_area
    # --- tangential: Mindlin spring with history, dashpot, Coulomb cap
    vtx = vx - vn * nx
    vty = vy - vn * ny
    vtz = vz - vn * nz
    on = s0 * nx + s1 * ny + s2 * nz
    sx = s0 - on * nx + vtx * dt
    sy = s1 - on * ny + vty * dt
    sz = s2 - on * nz + vtz * dt
    kt = 8.0 * G_eff * sqrtval
    ft2 = kt * kt * (sx * sx + sy * sy + sz * sz)
    ft_max = mu_s * abs(fn)
    sliding = ft2 > ft_max * ft_max
    ratio = ft_max / sqrt(ft2) if sliding else 1.0
    sx *= ratio
    sy *= ratio
    sz *= ratio
    gamma_t = gamma_n * t_ratio if (flags & 1) != 0 and not sliding else 0.0
    ftx = -kt * sx - gamma_t * vtx
    fty = -kt * sy - gamma_t * vty
    ftz = -kt * sz - gamma_t * vtz
    u_t = 0.5 * kt * (sx * sx + sy * sy + sz * sz)
    # --- rolling resistance: the rolling part of the relative spin (torsion removed)
    wn = wx * nx + wy * ny + wz * nz
    wsx = wx - wn * nx
    wsy = wy - wn * ny
    wsz = wz - wn * nz
    ws = sqrt(wx * wx + wy * wy + wz * wz)  # CDT: directed by the full relative spin
    mx = 0.0
    my = 0.0
    mz = 0.0
    msx = 0.0
    msy = 0.0
    msz = 0.0
    c_r = 0.0
    u_r = 0.0
    plastic = False
    if rolling == 1:
        # μ_r F_n R* along ω/|ω|, then the torsion part removed (LIGGGHTS cdt; the
        # rolling part of EDEM's standard torque)
        m_mag = mu_r * fn_el * R_eff / ws if ws > 0.0 else 0.0
        mx = -m_mag * wsx
        my = -m_mag * wsy
        mz = -m_mag * wsz
    elif rolling == 2:
        kr = 2.25 * kn * mu_r * mu_r * R_eff * R_eff
        kr_safe = kr if kr > 0.0 else 1.0
        rn = r0 * nx + r1 * ny + r2 * nz
        r0 = r0 - rn * nx - kr * wsx * dt
        r1 = r1 - rn * ny - kr * wsy * dt
        r2 = r2 - rn * nz - kr * wsz * dt
        r_mag = sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        m_max = mu_r * abs(fn) * R_eff
        plastic = r_mag > m_max
        ratio = m_max / r_mag if plastic else 1.0
        r0 *= ratio
        r1 *= ratio
        r2 *= ratio
        c_r = 0.0 if plastic else eta_r * 2.0 * sqrt(3.5 / inv_I_sum * kr)
        mx = r0 - c_r * wsx
        my = r1 - c_r * wsy
        mz = r2 - c_r * wsz
        msx = 0.0 if plastic else r0
        msy = 0.0 if plastic else r1
        msz = 0.0 if plastic else r2
        u_r = 0.5 * (r0 * r0 + r1 * r1 + r2 * r2) / kr_safe
    fx = fnet * nx + ftx
    fy = fnet * ny + fty
    fz = fnet * nz + ftz
    d_nd = 0.0
    d_td = 0.0
    d_sl = 0.0
    d_rl = 0.0
    d_rel = 0.0
    if (flags & 2) != 0:
        # energy books, the parts without the particles' spins: the full-step
        # estimate e was made with last step's accelerations; swap in this
        # contact's own new share
        b0 = fx * inv_m_sum
        b1 = fy * inv_m_sum
        b2 = fz * inv_m_sum
        h = 0.5 * dt
        ex += h * (b0 - a0)
        ey += h * (b1 - a1)
        ez += h * (b2 - a2)
        a0, a1, a2 = b0, b1, b2
        en = ex * nx + ey * ny + ez * nz
        etx = ex - en * nx
        ety = ey - en * ny
        etz = ez - en * nz
        d_nd = gamma_n * vn * en * dt
        d_td = gamma_t * (vtx * etx + vty * ety + vtz * etz) * dt
        # work of the tangential force, less damping, less what the spring stores
        rest = -(ftx * etx + fty * ety + ftz * etz) * dt - d_td - (u_t - u_t_old)
        d_sl = rest if sliding else 0.0
        d_rel = 0.0 if sliding else rest
        qn = qx * nx + qy * ny + qz * nz
        w_r = -(mx * (qx - qn * nx) + my * (qy - qn * ny) + mz * (qz - qn * nz)) * dt
        if rolling == 1:
            d_rl = w_r
        elif rolling == 2:
            d_rd = (
                c_r
                * (wsx * (qx - qn * nx) + wsy * (qy - qn * ny) + wsz * (qz - qn * nz))
                * dt
            )
            rest_r = w_r - d_rd - (u_r - u_r_old)
            d_rl = rest_r if plastic else d_rd
            d_rel += 0.0 if plastic else rest_r
    # the books' split of the torques, nested: a flat tuple this long would
    # not compile
    split = (-gamma_t * vtx, -gamma_t * vty, -gamma_t * vtz, 1.0 if sliding else 0.0,
             msx, msy, msz)  # fmt: skip
    return (
        fx, fy, fz, ftx, fty, ftz, mx, my, mz,
        sx, sy, sz, r0, r1, r2, u_t, u_r, a0, a1, a2,
        d_nd, d_td, d_sl, d_rl, d_rel, split,
    )  # fmt: skip


@njit(forceinline=True)
def hertz_mindlin(
    delta, nx, ny, nz, vx, vy, vz, wx, wy, wz, ex, ey, ez, qx, qy, qz,
    R_eff, inv_m_sum, inv_I_sum, pp, ma, mb, coh_area, hist, k,
    rolling_model, flags, dt,
):  # fmt: skip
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
        For the energy books: the full-step estimate (``v + ½ dt a`` with the
        last accelerations) of the relative velocity without the particles'
        spins, and the part of the relative spin that is not the particles'
        (see the module docstring). With the spin work booked by
        :func:`book_spin_work` the books match the integrator's kinetic energy
        to second order in ``dt``.
    R_eff : float
        Effective radius [m].
    inv_m_sum : float
        ``1/m_i + 1/m_j`` (wall: ``1/m_i``) [1/kg] = 1/m*.
    inv_I_sum : float
        ``1/I_i + 1/I_j`` (wall: ``1/I_i``) [1/(kg m²)]: sets the EPSD rolling
        inertia ``3.5 / inv_I_sum`` (= 1.4 m R² against a wall).
    pp : ndarray, shape (M, M, N_PAIR_SLOTS)
        Mixed pair parameters (see ``materials.P_*``).
    ma, mb : int
        Material ids of i and of the partner.
    coh_area : float
        SJKR contact area [m²] (ignored when the cohesion energy density is 0).
    hist : ndarray, shape (P, 12)
        Contact history, row ``k`` read and written: the tangential spring
        displacement [m] in columns 0–2, the EPSD spring torque [N m] in 3–5,
        the energy [J] those two springs hold in 6 and 7, and the relative
        acceleration of the centres [m/s²] the contact caused at the last step
        in 8–10. Column 11 (1 while the contact lasts) belongs to the caller.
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
        ``(fx, fy, fz, ftx, fty, ftz, mx, my, mz, d_nd, d_td, d_sl, d_rl, d_rel,
        gx, gy, gz, slide, msx, msy, msz)``: the total force on i [N], its
        tangential part [N], the rolling torque on i [N m], and the energy [J]
        dissipated this step by normal damping, tangential damping, sliding and
        rolling, plus ``d_rel``: the part of the work of the springs that they
        do not store, because their stiffness follows the overlap
        (``S_t ∝ sqrt(δ)``) and they are turned with the contact plane. It is
        lost to the particles and booked as dissipation. The ``d_*`` leave out
        the work of the torques on the particles' spins; the last seven values
        (see :func:`contact_law`) let :func:`spin_torque_parts` book it.
    """
    par = (pp[ma, mb, 0], pp[ma, mb, 1], pp[ma, mb, 2], pp[ma, mb, 3], pp[ma, mb, 4],
           pp[ma, mb, 5], pp[ma, mb, 6], pp[ma, mb, 7])  # fmt: skip
    row = (hist[k, 0], hist[k, 1], hist[k, 2], hist[k, 3], hist[k, 4], hist[k, 5],
           hist[k, 6], hist[k, 7], hist[k, 8], hist[k, 9], hist[k, 10])  # fmt: skip
    (fx, fy, fz, ftx, fty, ftz, mx, my, mz, s0, s1, s2, r0, r1, r2, u_t, u_r,
     a0, a1, a2, d_nd, d_td, d_sl, d_rl, d_rel, split) = contact_law(
        (delta, nx, ny, nz, R_eff), (vx, vy, vz), (wx, wy, wz), (ex, ey, ez),
        (qx, qy, qz), (inv_m_sum, inv_I_sum), par, row, coh_area,
        rolling_model, flags, dt,
    )  # fmt: skip
    hist[k, 0] = s0
    hist[k, 1] = s1
    hist[k, 2] = s2
    hist[k, 3] = r0
    hist[k, 4] = r1
    hist[k, 5] = r2
    hist[k, 6] = u_t
    hist[k, 7] = u_r
    hist[k, 8] = a0
    hist[k, 9] = a1
    hist[k, 10] = a2
    gx, gy, gz, slide, msx, msy, msz = split
    return (fx, fy, fz, ftx, fty, ftz, mx, my, mz, d_nd, d_td, d_sl, d_rl, d_rel,
            gx, gy, gz, slide, msx, msy, msz)  # fmt: skip


#: columns of a particle's row in the spin books (see add_spin_parts): the
#: torques on it [N m] of the tangential dashpots, of the sliding tangential
#: forces, of the springs (tangential while sticking, EPSD while elastic) and
#: the dissipative rolling torques, 3 columns each
SPIN_TD, SPIN_SL, SPIN_REL, SPIN_RL = 0, 3, 6, 9
SPIN_COLS = 12


@njit(forceinline=True)
def spin_torque_parts(
    c, nx, ny, nz, ftx, fty, ftz, mx, my, mz, gx, gy, gz, slide, msx, msy, msz
):  # fmt: skip
    """One contact's torques on particle i, by what they dissipate [N m].

    ``c`` is i's lever arm [m] and ``n`` the normal from the partner to i;
    ``ft``, ``m``, ``g``, ``slide``, ``ms`` are as returned by
    :func:`hertz_mindlin`. Returns 15 values, 3 each: the torque of the
    tangential dashpot, of the sliding tangential force, of the tangential
    spring while sticking, the dissipative rolling torque and the rolling
    spring's torque (see :func:`add_spin_parts`).
    """
    # the dashpot's torque, then that of the rest of the tangential force
    dx = -c * (ny * gz - nz * gy)
    dy = -c * (nz * gx - nx * gz)
    dz = -c * (nx * gy - ny * gx)
    px = ftx - gx
    py = fty - gy
    pz = ftz - gz
    tx = -c * (ny * pz - nz * py)
    ty = -c * (nz * px - nx * pz)
    tz = -c * (nx * py - ny * px)
    stick = 1.0 - slide
    return (
        dx, dy, dz, slide * tx, slide * ty, slide * tz, stick * tx, stick * ty,
        stick * tz, mx - msx, my - msy, mz - msz, msx, msy, msz,
    )  # fmt: skip


@njit(inline="always")
def add_spin_parts(books, i, parts, lever, sign):
    """Add a contact's torques (:func:`spin_torque_parts`) to row ``i`` of the
    spin books (out: books).

    For the contact's particle i: ``lever`` 1, ``sign`` +1. For its partner j:
    ``lever = c_j / c_i`` (the tangential force's torque ``-c (n × F_t)`` has the
    same sign on both, scaled by the lever arm) and ``sign`` -1 (the rolling
    torque is opposite).
    """
    (td0, td1, td2, sl0, sl1, sl2, st0, st1, st2, rl0, rl1, rl2, ms0, ms1,
     ms2) = parts  # fmt: skip
    books[i, SPIN_TD] += lever * td0
    books[i, SPIN_TD + 1] += lever * td1
    books[i, SPIN_TD + 2] += lever * td2
    books[i, SPIN_SL] += lever * sl0
    books[i, SPIN_SL + 1] += lever * sl1
    books[i, SPIN_SL + 2] += lever * sl2
    books[i, SPIN_REL] += lever * st0 + sign * ms0
    books[i, SPIN_REL + 1] += lever * st1 + sign * ms1
    books[i, SPIN_REL + 2] += lever * st2 + sign * ms2
    books[i, SPIN_RL] += sign * rl0
    books[i, SPIN_RL + 1] += sign * rl1
    books[i, SPIN_RL + 2] += sign * rl2


@njit(inline="always")
def _dot_row(a, i, col, x, y, z):
    """``(x, y, z) · a[i, col:col + 3]``."""
    return x * a[i, col] + y * a[i, col + 1] + z * a[i, col + 2]


@njit
def book_spin_work(omega, torque, inv_inertia, books, dt, diss):
    """Book the work of the contact torques on the particles' spins (out: diss).

    Called once all forces of a step are summed, when ``omega`` is the
    half-step spin: the full-step spin is then ``ω + ½ dt T / I`` exactly, and
    the work of torque ``K`` over the step is ``dt K · ω_full`` (velocity
    Verlet's two half kicks). The dissipated energy is minus that work, added
    to ``diss[1]`` (tangential damping), ``diss[2]`` (sliding), ``diss[4]``
    (spring release) and ``diss[3]`` (rolling) [J].
    """
    half = 0.5 * dt
    d_td = 0.0
    d_sl = 0.0
    d_rel = 0.0
    d_rl = 0.0
    for i in range(omega.shape[0]):
        ii = inv_inertia[i]
        wx = omega[i, 0] + half * torque[i, 0] * ii
        wy = omega[i, 1] + half * torque[i, 1] * ii
        wz = omega[i, 2] + half * torque[i, 2] * ii
        d_td -= _dot_row(books, i, SPIN_TD, wx, wy, wz)
        d_sl -= _dot_row(books, i, SPIN_SL, wx, wy, wz)
        d_rel -= _dot_row(books, i, SPIN_REL, wx, wy, wz)
        d_rl -= _dot_row(books, i, SPIN_RL, wx, wy, wz)
        for col in range(SPIN_COLS):
            books[i, col] = 0.0
    diss[1] += d_td * dt
    diss[2] += d_sl * dt
    diss[4] += d_rel * dt
    diss[3] += d_rl * dt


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
    sqrtval = sqrt(R_eff * delta)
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
