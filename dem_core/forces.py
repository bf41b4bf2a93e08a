"""Loop kernels: particle–particle and particle–wall contact forces, stored energy.

Forces are scattered serially into ``force``/``torque`` in pair order, so a run is
bit-reproducible. Dissipated energy is accumulated into ``diss``:
``diss[0]`` normal damping, ``diss[1]`` tangential damping, ``diss[2]`` sliding,
``diss[3]`` rolling, ``diss[4]`` spring release (see ``contact.hertz_mindlin``)
[J]; the work done by each wall on the particles is added to
``wall_work`` [J].
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit
from .contact import (
    add_spin_parts,
    contact_stored_energy,
    hertz_mindlin,
    sjkr_area_sphere,
    sjkr_area_wall,
    sjkr_energy_sphere,
    sjkr_energy_wall,
    spin_torque_parts,
)
from .walls import wall_distance, wall_velocity

# status bits (see errors.Status)
_OVERLAP_TOO_LARGE = 8

#: history column that is 1 while a contact lasts (0: no contact yet / parted)
LIVE = 11

#: impact statistics: columns of one class row (count, summed normal impact
#: energy [J], summed approach speed [m/s], then a histogram of the energy in
#: IMPACT_BINS_PER_DECADE bins per decade from IMPACT_E_MIN; the first and last
#: bins also take the impacts below and above the range)
IMPACT_E_MIN = 1e-12
IMPACT_BINS_PER_DECADE = 4
IMPACT_N_BINS = 13 * IMPACT_BINS_PER_DECADE
IMPACT_COLS = 3 + IMPACT_N_BINS


@njit
def _min_image(dx, dy, dz, periodic_axis, period_len):
    if periodic_axis == 0:
        dx -= period_len * math.floor(dx / period_len + 0.5)
    elif periodic_axis == 1:
        dy -= period_len * math.floor(dy / period_len + 0.5)
    elif periodic_axis == 2:
        dz -= period_len * math.floor(dz / period_len + 0.5)
    return dx, dy, dz


@njit(inline="always")
def log_impact(stats, c, approach, m_eff):
    """Book the start of a contact of class ``c`` (approach speed [m/s], m* [kg])."""
    if approach < 0.0:
        approach = 0.0
    e = 0.5 * m_eff * approach * approach
    stats[c, 0] += 1.0
    stats[c, 1] += e
    stats[c, 2] += approach
    b = 0
    if e > IMPACT_E_MIN:
        b = int(math.log10(e / IMPACT_E_MIN) * IMPACT_BINS_PER_DECADE)  # >= 0
        if b >= IMPACT_N_BINS:
            b = IMPACT_N_BINS - 1
    stats[c, 3 + b] += 1.0


@njit(inline="always")
def separation(pos, i, j, periodic_axis, period_len):
    """Centre of ``i`` minus centre of ``j`` [m], the nearest periodic image."""
    return _min_image(
        pos[i, 0] - pos[j, 0],
        pos[i, 1] - pos[j, 1],
        pos[i, 2] - pos[j, 2],
        periodic_axis,
        period_len,
    )


@njit(inline="always")
def within_reach(pos, radius, pair_i, pair_j, k, reach, periodic_axis, period_len):
    """Particles ``(i, j)`` of pair ``k`` (uint64) and whether their gap is under
    ``reach`` [m]."""
    i = np.uint64(pair_i[k])
    j = np.uint64(pair_j[k])
    dx, dy, dz = separation(pos, i, j, periodic_axis, period_len)
    cut = radius[i] + radius[j] + reach
    return i, j, dx * dx + dy * dy + dz * dz < cut * cut


@njit
def near_pairs(
    pos, radius, pair_i, pair_j, n_pairs, hist, near_skin, periodic_axis, period_len,
    near,
):  # fmt: skip
    """List (out: near) the pairs whose gap is under ``near_skin`` [m], and those
    whose contact still holds history; return how many, in increasing order.

    Row ``q`` of ``near`` (int32, shape (P, 3)) holds the pair's index ``k`` in
    the pair list and its two particles, so that the force loop reads them
    together instead of one through the other.

    The pair list reaches a whole skin beyond contact so that it lasts many
    steps; most of its pairs are not touching. The force loop visits only
    this shorter list, which stays valid while no particle has moved more than
    ``near_skin / 2`` since it was made.
    """
    m = 0
    for k in range(n_pairs):
        i, j, close = within_reach(
            pos, radius, pair_i, pair_j, k, near_skin, periodic_axis, period_len
        )
        keep = close | (hist[k, LIVE] != 0.0)
        near[m, 0] = k
        near[m, 1] = i
        near[m, 2] = j
        m += keep
    return m


@njit(inline="always")
def _relative_velocity(vel, omega, i, j, ci, cj, nx, ny, nz):
    """Velocity of i's contact point minus j's [m/s] and ``ω_i - ω_j`` [rad/s];
    ``c`` are the lever arms [m] and ``n`` the unit normal from j to i."""
    sx = ci * omega[i, 0] + cj * omega[j, 0]
    sy = ci * omega[i, 1] + cj * omega[j, 1]
    sz = ci * omega[i, 2] + cj * omega[j, 2]
    return (
        vel[i, 0] - vel[j, 0] - (sy * nz - sz * ny),
        vel[i, 1] - vel[j, 1] - (sz * nx - sx * nz),
        vel[i, 2] - vel[j, 2] - (sx * ny - sy * nx),
        omega[i, 0] - omega[j, 0],
        omega[i, 1] - omega[j, 1],
        omega[i, 2] - omega[j, 2],
    )


@njit
def pair_forces(
    pos,
    vel,
    omega,
    vel_est,
    spin_books,
    radius,
    inv_mass,
    inv_inertia,
    mat_id,
    near,
    n_near,
    hist,
    pp,
    rolling_model,
    cohesion_model,
    flags,
    periodic_axis,
    period_len,
    overlap_limit,
    dt,
    force,
    torque,
    diss,
    impact_class,
    impact_stats,
):
    """Add all particle–particle contact forces (out: force, torque, hist, diss,
    spin_books).

    With the energy books (``flags`` bit 1), each contact's torques are added to
    both particles' rows of ``spin_books`` (see ``contact.add_spin_parts``).
    Only the pairs ``near[:n_near, 0]`` of the pair list are visited (see
    :func:`near_pairs`), in increasing order, so the forces are summed in pair
    order as over the whole list.

    A contact that starts this step is booked in ``impact_stats`` (see
    :func:`log_impact`) under class ``impact_class[mat_i, mat_j]`` when that is >= 0.

    Returns
    -------
    (status, particle) : (int, int)
        ``status`` has the OVERLAP_TOO_LARGE bit set when an overlap exceeds
        ``overlap_limit`` times the smaller radius, ``particle`` is then its index.
    """
    status = 0
    bad = -1
    d_nd = 0.0
    d_td = 0.0
    d_sl = 0.0
    d_rl = 0.0
    d_rel = 0.0
    d_sep = 0.0
    for q in range(n_near):
        # unsigned indices: no negative-index wraparound on every array access
        k = np.uint64(near[q, 0])
        i = np.uint64(near[q, 1])
        j = np.uint64(near[q, 2])
        dx, dy, dz = separation(pos, i, j, periodic_axis, period_len)
        r2 = dx * dx + dy * dy + dz * dz
        rs = radius[i] + radius[j]
        if r2 >= rs * rs:
            if hist[k, LIVE] != 0.0:
                d_sep += hist[k, 6] + hist[k, 7]
                for c in range(hist.shape[1]):
                    hist[k, c] = 0.0
            continue
        r2 = dx * dx + dy * dy + dz * dz
        ri = radius[i]
        rj = radius[j]
        rs = ri + rj
        r = math.sqrt(r2)
        inv_r = 1.0 / r
        nx = dx * inv_r
        ny = dy * inv_r
        nz = dz * inv_r
        delta = rs - r
        if delta > overlap_limit * min(ri, rj):
            status |= _OVERLAP_TOO_LARGE
            bad = np.int64(i)
        R_eff = ri * rj / rs
        ci = ri - 0.5 * delta
        cj = rj - 0.5 * delta
        Ii = inv_inertia[i]
        Ij = inv_inertia[j]
        vx, vy, vz, wx, wy, wz = _relative_velocity(
            vel, omega, i, j, ci, cj, nx, ny, nz
        )
        ex = vel_est[i, 0] - vel_est[j, 0]
        ey = vel_est[i, 1] - vel_est[j, 1]
        ez = vel_est[i, 2] - vel_est[j, 2]
        if hist[k, LIVE] == 0.0:
            hist[k, LIVE] = 1.0
            c = impact_class[mat_id[i], mat_id[j]]
            if c >= 0:
                log_impact(
                    impact_stats, c, -(ex * nx + ey * ny + ez * nz),
                    1.0 / (inv_mass[i] + inv_mass[j]),
                )  # fmt: skip
        area = sjkr_area_sphere(r, ri, rj) if cohesion_model == 1 else 0.0
        (fx, fy, fz, ftx, fty, ftz, mx, my, mz, e_nd, e_td, e_sl, e_rl, e_rel,
         gx, gy, gz, slide, msx, msy, msz) = hertz_mindlin(
            delta, nx, ny, nz, vx, vy, vz, wx, wy, wz, ex, ey, ez, 0.0, 0.0, 0.0,
            R_eff, inv_mass[i] + inv_mass[j], Ii + Ij,
            pp, np.uint64(mat_id[i]), np.uint64(mat_id[j]), area, hist, k, rolling_model,
            flags, dt,
        )  # fmt: skip
        if (flags & 2) != 0:
            parts = spin_torque_parts(ci, nx, ny, nz, ftx, fty, ftz, mx, my, mz, gx,
                                      gy, gz, slide, msx, msy, msz)  # fmt: skip
            add_spin_parts(spin_books, i, parts, 1.0, 1.0)
            add_spin_parts(spin_books, j, parts, cj / ci, -1.0)
        d_nd += e_nd
        d_td += e_td
        d_sl += e_sl
        d_rl += e_rl
        d_rel += e_rel
        force[i, 0] += fx
        force[i, 1] += fy
        force[i, 2] += fz
        force[j, 0] -= fx
        force[j, 1] -= fy
        force[j, 2] -= fz
        # torque of the tangential force: -c (n × F_t) on both spheres
        cx = ny * ftz - nz * fty
        cy = nz * ftx - nx * ftz
        cz = nx * fty - ny * ftx
        torque[i, 0] += mx - ci * cx
        torque[i, 1] += my - ci * cy
        torque[i, 2] += mz - ci * cz
        torque[j, 0] += -mx - cj * cx
        torque[j, 1] += -my - cj * cy
        torque[j, 2] += -mz - cj * cz
    diss[0] += d_nd
    diss[1] += d_td
    diss[2] += d_sl
    diss[3] += d_rl
    diss[4] += d_rel
    diss[4] += d_sep  # springs released as pairs part, summed apart
    return status, bad


@njit(inline="always")
def _wall_contact(
    i, w, pos, vel, omega, vel_est, spin_books, radius, mass, inv_inertia, mat_id, wall_kind, wall_geom,
    wall_frame, wall_mat, wall_hist, k, pp, rolling_model, cohesion_model,
    flags, overlap_limit, dt, force, torque, wall_work, diss, impact_class, impact_stats,
):  # fmt: skip
    """One particle–wall contact, its history in row ``k`` of ``wall_hist``;
    returns the OVERLAP_TOO_LARGE bit or 0."""
    xi = pos[i, 0]
    yi = pos[i, 1]
    zi = pos[i, 2]
    ri = radius[i]
    d, nx, ny, nz, inside = wall_distance(
        wall_kind, wall_geom, wall_frame, w, xi, yi, zi
    )
    delta = ri - d
    if not inside or delta <= 0.0 or d <= -ri:
        if wall_hist[k, LIVE] != 0.0:
            diss[4] += (
                wall_hist[k, 6] + wall_hist[k, 7]
            )  # springs released at separation
            for c in range(wall_hist.shape[1]):
                wall_hist[k, c] = 0.0
        return 0
    status = _OVERLAP_TOO_LARGE if delta > overlap_limit * ri else 0
    c_arm = ri - 0.5 * delta
    uwx, uwy, uwz = wall_velocity(
        wall_frame, w, xi - c_arm * nx, yi - c_arm * ny, zi - c_arm * nz
    )
    ox = omega[i, 0]
    oy = omega[i, 1]
    oz = omega[i, 2]
    vx = vel[i, 0] - c_arm * (oy * nz - oz * ny) - uwx
    vy = vel[i, 1] - c_arm * (oz * nx - ox * nz) - uwy
    vz = vel[i, 2] - c_arm * (ox * ny - oy * nx) - uwz
    swx = wall_frame[w, 12]
    swy = wall_frame[w, 13]
    swz = wall_frame[w, 14]
    ex = vel_est[i, 0] - uwx
    ey = vel_est[i, 1] - uwy
    ez = vel_est[i, 2] - uwz
    if wall_hist[k, LIVE] == 0.0:
        wall_hist[k, LIVE] = 1.0
        c = impact_class[mat_id[i], wall_mat[w]]
        if c >= 0:
            log_impact(impact_stats, c, -(ex * nx + ey * ny + ez * nz), mass[i])
    area = sjkr_area_wall(d, ri) if cohesion_model == 1 else 0.0
    (fx, fy, fz, ftx, fty, ftz, mx, my, mz, e_nd, e_td, e_sl, e_rl, e_rel,
     gx, gy, gz, slide, msx, msy, msz) = hertz_mindlin(
        delta, nx, ny, nz, vx, vy, vz, ox - swx, oy - swy, oz - swz, ex, ey, ez,
        -swx, -swy, -swz, ri, 1.0 / mass[i], inv_inertia[i], pp, mat_id[i],
        wall_mat[w], area, wall_hist, k, rolling_model, flags, dt,
    )  # fmt: skip
    if (flags & 2) != 0:
        parts = spin_torque_parts(c_arm, nx, ny, nz, ftx, fty, ftz, mx, my, mz, gx, gy,
                                  gz, slide, msx, msy, msz)  # fmt: skip
        add_spin_parts(spin_books, i, parts, 1.0, 1.0)
    diss[0] += e_nd
    diss[1] += e_td
    diss[2] += e_sl
    diss[3] += e_rl
    diss[4] += e_rel
    force[i, 0] += fx
    force[i, 1] += fy
    force[i, 2] += fz
    torque[i, 0] += mx - c_arm * (ny * ftz - nz * fty)
    torque[i, 1] += my - c_arm * (nz * ftx - nx * ftz)
    torque[i, 2] += mz - c_arm * (nx * fty - ny * ftx)
    wall_work[w] += (
        fx * uwx + fy * uwy + fz * uwz + mx * swx + my * swy + mz * swz
    ) * dt
    return status


@njit
def wall_candidates(
    pos, radius, skin, wall_kind, wall_geom, wall_frame, wall_static, wall_hist,
    cand_i, cand_w,
):  # fmt: skip
    """List (out: cand_i, cand_w) the particles within ``radius + skin`` of each wall
    whose geometry does not change as it moves, and those whose contact with it
    still holds history (so that it is reset when they part); return how many."""
    n_walls = wall_kind.shape[0]
    count = 0
    for i in range(pos.shape[0]):
        reach = radius[i] + skin
        for w in range(n_walls):
            if not wall_static[w]:
                continue
            d, _, _, _, _ = wall_distance(
                wall_kind, wall_geom, wall_frame, w, pos[i, 0], pos[i, 1], pos[i, 2]
            )
            k = i * n_walls + w
            if -reach < d < reach or wall_hist[k, LIVE] != 0.0:
                cand_i[count] = i
                cand_w[count] = w
                count += 1
    return count


@njit
def gather_candidate_history(cand_i, cand_w, n_cand, n_walls, wall_hist, cand_hist):
    """Copy the wall history of each candidate into consecutive rows (out: cand_hist).

    The full table holds a row for every particle and wall; the candidates'
    rows lie scattered through it. Kept consecutive while the list is in use,
    they are read in one stream instead of one cache miss each.
    """
    for q in range(n_cand):
        k = cand_i[q] * n_walls + cand_w[q]
        for c in range(wall_hist.shape[1]):
            cand_hist[q, c] = wall_hist[k, c]


@njit
def scatter_candidate_history(cand_i, cand_w, n_cand, n_walls, cand_hist, wall_hist):
    """Write the candidates' history rows back into the full table (out: wall_hist)."""
    for q in range(n_cand):
        k = cand_i[q] * n_walls + cand_w[q]
        for c in range(wall_hist.shape[1]):
            wall_hist[k, c] = cand_hist[q, c]


@njit(_nrt=False)  # no reference counts: inlined per-contact code would pay them
def wall_forces(
    pos, vel, omega, vel_est, spin_books, radius, mass, inv_inertia, mat_id, wall_kind, wall_geom,
    wall_frame, wall_mat, wall_static, cand_i, cand_w, n_cand, cand_hist, wall_hist, pp,
    rolling_model, cohesion_model, flags, overlap_limit, dt,
    force, torque, diss, wall_work, impact_class, impact_stats,
):  # fmt: skip
    """Add all particle–wall contact forces (out: force, torque, wall_hist, diss,
    wall_work, spin_books).

    Walls whose geometry is unchanged by their motion (``wall_static``: fixed
    walls, a drum turning about its own axis) are checked only for the
    candidates ``cand_i, cand_w`` listed at the last neighbour rebuild, whose
    history is row ``q`` of ``cand_hist`` for candidate ``q`` (see
    :func:`gather_candidate_history`); the other walls (a revolving planetary
    bowl) against every particle. ``wall_hist`` has shape (N * W, HIST_COLS):
    row ``i * W + w`` is the history of particle ``i`` against wall ``w``.
    Rolling friction uses ``ω_i - ω_wall``.

    Returns (status, particle) as :func:`pair_forces`.
    """
    status = 0
    bad = -1
    for q in range(n_cand):
        i = cand_i[q]
        st = _wall_contact(
            i, cand_w[q], pos, vel, omega, vel_est, spin_books, radius, mass, inv_inertia, mat_id, wall_kind,
            wall_geom, wall_frame, wall_mat, cand_hist, q, pp, rolling_model,
            cohesion_model, flags, overlap_limit, dt, force, torque,
            wall_work, diss, impact_class, impact_stats,
        )  # fmt: skip
        if st:
            status |= st
            bad = i
    n_walls = wall_kind.shape[0]
    for w in range(n_walls):
        if wall_static[w]:
            continue
        for i in range(pos.shape[0]):
            st = _wall_contact(
                i, w, pos, vel, omega, vel_est, spin_books, radius, mass, inv_inertia, mat_id, wall_kind,
                wall_geom, wall_frame, wall_mat, wall_hist, i * n_walls + w, pp, rolling_model,
                cohesion_model, flags, overlap_limit, dt, force, torque,
                wall_work, diss, impact_class, impact_stats,
            )  # fmt: skip
            if st:
                status |= st
                bad = i
    return status, bad


@njit
def stored_energy(
    pos,
    radius,
    mat_id,
    pair_i,
    pair_j,
    n_pairs,
    hist,
    wall_kind,
    wall_geom,
    wall_frame,
    wall_mat,
    wall_hist,
    pp,
    rolling_model,
    cohesion_model,
    periodic_axis,
    period_len,
):
    """Return (elastic, cohesive) energy [J] stored in all contacts."""
    u_el = 0.0
    u_coh = 0.0
    for k in range(n_pairs):
        i = pair_i[k]
        j = pair_j[k]
        dx, dy, dz = separation(pos, i, j, periodic_axis, period_len)
        r = math.sqrt(dx * dx + dy * dy + dz * dz)
        rs = radius[i] + radius[j]
        if r >= rs:
            continue
        ma = mat_id[i]
        mb = mat_id[j]
        u_el += contact_stored_energy(
            rs - r, radius[i] * radius[j] / rs, pp, ma, mb, hist, k, rolling_model
        )
        if cohesion_model == 1 and pp[ma, mb, 5] > 0.0:
            u_coh += sjkr_energy_sphere(r, radius[i], radius[j], pp[ma, mb, 5])
    n_walls = wall_kind.shape[0]
    for i in range(pos.shape[0]):
        for w in range(n_walls):
            d, _nx, _ny, _nz, inside = wall_distance(
                wall_kind, wall_geom, wall_frame, w, pos[i, 0], pos[i, 1], pos[i, 2]
            )
            ri = radius[i]
            if not inside or d >= ri or d <= -ri:
                continue
            ma = mat_id[i]
            mb = wall_mat[w]
            u_el += contact_stored_energy(
                ri - d, ri, pp, ma, mb, wall_hist, i * n_walls + w, rolling_model
            )
            if cohesion_model == 1 and pp[ma, mb, 5] > 0.0:
                u_coh += sjkr_energy_wall(d, ri, pp[ma, mb, 5])
    return u_el, u_coh
