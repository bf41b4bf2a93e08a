"""The step loop: velocity Verlet with rotation, neighbour rebuilds, force phases.

``run_chunk`` advances the state by up to ``n_steps`` steps entirely inside
compiled code and returns a small status tuple; the Python driver in
``simulation.py`` handles buffer growth, progress and errors.
"""

from __future__ import annotations

import math

from ._jit import njit
from .contact import book_spin_work
from .drag import gas_drag
from .forces import (
    gather_candidate_history,
    near_pairs,
    scatter_candidate_history,
    wall_candidates,
    wall_forces,
)
from .neighbors import build_pairs, merge_history
from .pair_block import (
    gather_near_history,
    pair_forces_blocked,
    renew_near_list,
    scatter_near_history,
)
from .walls import wall_frames

_PAIR_OVERFLOW = 1
_NONFINITE = 2
_ESCAPED = 4


@njit(inline="always")
def _moved2(ref, i, x, y, z):
    """Squared distance [m²] of (x, y, z) from row ``i`` of ``ref``."""
    ex = x - ref[i, 0]
    ey = y - ref[i, 1]
    ez = z - ref[i, 2]
    return ex * ex + ey * ey + ez * ez


@njit
def body_acceleration(t, gravity, shake_acc, shake_omega):
    """Uniform body acceleration [m/s²] at time t: gravity plus a sinusoidal frame shake."""
    s = math.sin(shake_omega * t)
    return (
        gravity[0] + shake_acc[0] * s,
        gravity[1] + shake_acc[1] * s,
        gravity[2] + shake_acc[2] * s,
    )


@njit
def compute_forces(
    t, dt, pos, vel, omega, vel_est, spin_books, radius, mass, inv_mass, inv_inertia,
    mat_id, gravity,
    shake_acc, shake_omega, gas_density, gas_viscosity,
    near, n_near, near_hist, block_in, block_out, block_lane,
    wall_kind, wall_geom, wall_motion, wall_frame, wall_mat, wall_static,
    cand_i, cand_w, n_cand, cand_hist, wall_hist, pp, rolling_model, cohesion_model, flags,
    periodic_axis, period_len,
    overlap_limit, force, torque, diss, wall_work, impact_class, impact_stats,
):  # fmt: skip
    """Zero and evaluate all forces and torques at time ``t`` (out: force, torque, ...).

    Particle pairs are those of the near list ``near[:n_near]`` (see
    ``forces.near_pairs``), their history in ``near_hist`` (see
    ``pair_block.gather_near_history``), evaluated in blocks through the buffers ``block_*``
    (see ``pair_block.pair_forces_blocked``); the wall candidates' history is read from and
    written to ``cand_hist`` (see ``forces.wall_forces``).

    With ``gas_density > 0`` the drag of a still gas (``drag.gas_drag``) is
    added and its work booked in ``diss[6]``; without, the drag pass is skipped
    as a whole. With the energy books (``flags`` bit 1) the contacts' torques
    gather in ``spin_books`` (zero on entry, zeroed again on return) and their
    work is booked once all forces are summed (``contact.book_spin_work``).
    """
    n = pos.shape[0]
    ax, ay, az = body_acceleration(t, gravity, shake_acc, shake_omega)
    for i in range(n):
        m = mass[i]
        force[i, 0] = m * ax
        force[i, 1] = m * ay
        force[i, 2] = m * az
        torque[i, 0] = 0.0
        torque[i, 1] = 0.0
        torque[i, 2] = 0.0
    wall_frames(t, wall_geom, wall_motion, wall_frame)
    st1, bad1 = pair_forces_blocked(
        pos, vel, omega, vel_est, spin_books, radius, inv_mass, inv_inertia, mat_id,
        near, n_near, near_hist, pp,
        rolling_model, cohesion_model, flags, periodic_axis, period_len,
        overlap_limit, dt, force, torque, diss, impact_class, impact_stats,
        block_in, block_out, block_lane,
    )  # fmt: skip
    st2, bad2 = wall_forces(
        pos, vel, omega, vel_est, spin_books, radius, mass, inv_inertia, mat_id,
        wall_kind, wall_geom,
        wall_frame, wall_mat, wall_static, cand_i, cand_w, n_cand, cand_hist, wall_hist, pp,
        rolling_model, cohesion_model, flags, overlap_limit, dt,
        force, torque, diss, wall_work, impact_class, impact_stats,
    )  # fmt: skip
    if gas_density > 0.0:
        diss[6] += gas_drag(
            vel, vel_est, radius, gas_density, gas_viscosity, (flags & 2) != 0, dt,
            force,
        )  # fmt: skip
    if (flags & 2) != 0:
        book_spin_work(omega, torque, inv_inertia, spin_books, dt, diss)
    if st1 != 0:
        return st1, bad1
    return st2, bad2


@njit(inline="always")
def _kick_drift_pass(
    dt, kick_pending, estimates, pos, vel, omega, vel_est, force, torque, inv_mass,
    inv_inertia,
):  # fmt: skip
    half = 0.5 * dt
    for i in range(inv_mass.shape[0]):
        b = 3 * i
        im = inv_mass[i]
        ii = inv_inertia[i]
        for d in range(3):
            v = _half_kicks(vel[b + d], force[b + d], im, half, kick_pending)
            vel[b + d] = v
            if estimates:
                vel_est[b + d] = v + half * force[b + d] * im
            pos[b + d] = pos[b + d] + dt * v
            omega[b + d] = _half_kicks(
                omega[b + d], torque[b + d], ii, half, kick_pending
            )


@njit(inline="always")
def _half_kicks(x, f, inv, half, kick_pending):
    """``x`` after the pending half kick (if any) and this step's one."""
    if kick_pending:
        x += half * f * inv
    return x + half * f * inv


@njit(inline="always")
def _moved2_flat(ref, b, x, y, z):
    ex = x - ref[b]
    ey = y - ref[b + 1]
    ez = z - ref[b + 2]
    return ex * ex + ey * ey + ez * ez


@njit(_nrt=False)
def kick_drift(
    dt, kick_pending, estimates, pos, vel, omega, vel_est, force, torque, inv_mass,
    inv_inertia, pos_build, pos_near, half_skin2, half_near2, domain_lo, domain_hi,
):  # fmt: skip
    """Half kick (after the previous step's pending one), then drift by ``dt`` [s]
    (out: vel, omega, pos and, with ``estimates``, the full-step estimate
    ``vel_est``).

    The vector arrays are the flat (3 N,) views of the (N, 3) state. Returns
    how many particles have moved more than ``sqrt(half_skin2)`` [m] from
    ``pos_build`` and more than ``sqrt(half_near2)`` from ``pos_near``, how
    many move more than that first distance per step, and how many are not
    finite or left the domain. The update and the checks are separate loops
    over flat arrays without exits (the checks count instead of taking maxima),
    and each flag combination has its own copy of the update: so the compiler
    vectorises both (five times faster than one loop over the rows, timed alone).
    """
    if kick_pending:
        if estimates:
            _kick_drift_pass(dt, True, True, pos, vel, omega, vel_est, force,
                             torque, inv_mass, inv_inertia)  # fmt: skip
        else:
            _kick_drift_pass(dt, True, False, pos, vel, omega, vel_est, force,
                             torque, inv_mass, inv_inertia)  # fmt: skip
    elif estimates:
        _kick_drift_pass(dt, False, True, pos, vel, omega, vel_est, force,
                         torque, inv_mass, inv_inertia)  # fmt: skip
    else:
        _kick_drift_pass(dt, False, False, pos, vel, omega, vel_est, force,
                         torque, inv_mass, inv_inertia)  # fmt: skip
    far = 0
    far_near = 0
    fast = 0
    flawed = 0
    for i in range(inv_mass.shape[0]):
        b = 3 * i
        x = pos[b]
        y = pos[b + 1]
        z = pos[b + 2]
        vx = vel[b]
        vy = vel[b + 1]
        vz = vel[b + 2]
        v2 = vx * vx + vy * vy + vz * vz
        d2 = _moved2_flat(pos_build, b, x, y, z)
        far += d2 > half_skin2
        far_near += _moved2_flat(pos_near, b, x, y, z) > half_near2
        fast += v2 * dt * dt > half_skin2
        flawed += (not d2 < math.inf) | (
            (x < domain_lo[0]) | (x > domain_hi[0])
            | (y < domain_lo[1]) | (y > domain_hi[1])
            | (z < domain_lo[2]) | (z > domain_hi[2])
        )  # fmt: skip
    return far, far_near, fast, flawed


@njit
def _first_flawed(pos, pos_build, domain_lo, domain_hi):
    """(status, particle) of the first particle that is not finite or left the domain."""
    for i in range(pos.shape[0]):
        x = pos[i, 0]
        y = pos[i, 1]
        z = pos[i, 2]
        if not _moved2(pos_build, i, x, y, z) < math.inf:  # NaN or infinite
            return _NONFINITE, i
        if (
            x < domain_lo[0] or x > domain_hi[0]
            or y < domain_lo[1] or y > domain_hi[1]
            or z < domain_lo[2] or z > domain_hi[2]
        ):  # fmt: skip
            return _ESCAPED, i
    return 0, -1


@njit(_nrt=False)
def body_work(mass, vel, ax, ay, az, dt):
    """Work [J] of the body acceleration (ax, ay, az) [m/s²] over a step of
    ``dt`` [s] at the velocities ``vel``, summed in particle order."""
    w = 0.0
    for i in range(mass.shape[0]):
        w += mass[i] * (ax * vel[i, 0] + ay * vel[i, 1] + az * vel[i, 2]) * dt
    return w


@njit
def rebuild(
    pos, radius, level, level_cell, skin, periodic_axis, period_lo, period_len,
    meta, cell_of, cell_start, cell_sorted, pos_build,
    pair_i, pair_j, n_pairs, hist, pair_i2, pair_j2, hist2,
):  # fmt: skip
    """Wrap periodic coordinates, rebuild the pair list and carry history over.

    Returns the new number of pairs; a value larger than the capacity means the
    buffers must grow (the old list and history are then left untouched).
    """
    n_new = rebuild_into(
        pos, radius, level, level_cell, skin, periodic_axis, period_lo, period_len,
        meta, cell_of, cell_start, cell_sorted, pos_build,
        pair_i, pair_j, n_pairs, hist, pair_i2, pair_j2, hist2,
    )  # fmt: skip
    if n_new > pair_i2.shape[0]:
        return n_new
    _copy_pairs(n_new, pair_i2, pair_j2, hist2, pair_i, pair_j, hist)
    return n_new


@njit
def rebuild_into(
    pos, radius, level, level_cell, skin, periodic_axis, period_lo, period_len,
    meta, cell_of, cell_start, cell_sorted, pos_build,
    pair_i, pair_j, n_pairs, hist, pair_i2, pair_j2, hist2,
):  # fmt: skip
    """:func:`rebuild` leaving the new list and history in ``pair_i2``,
    ``pair_j2``, ``hist2`` (the caller swaps the buffers' roles)."""
    n = pos.shape[0]
    if periodic_axis >= 0:
        for i in range(n):
            x = pos[i, periodic_axis]
            pos[i, periodic_axis] = x - period_len * math.floor(
                (x - period_lo) / period_len
            )
    n_new = build_pairs(
        pos, radius, level, level_cell, skin, periodic_axis, period_lo, period_len,
        meta, cell_of, cell_start, cell_sorted, pair_i2, pair_j2,
    )  # fmt: skip
    if n_new > pair_i2.shape[0]:
        return n_new
    merge_history(n, pair_i, pair_j, n_pairs, hist, pair_i2, pair_j2, n_new, hist2)
    for i in range(n):
        pos_build[i, 0] = pos[i, 0]
        pos_build[i, 1] = pos[i, 1]
        pos_build[i, 2] = pos[i, 2]
    return n_new


@njit
def open_chunk(
    pos, radius, pair_i, pair_j, counts, hist, near_skin, periodic_axis, period_len,
    near, pos_near, near_hist, cand_i, cand_w, n_walls, wall_hist, cand_hist,
):  # fmt: skip
    """Before :func:`run_chunk`: copy the wall candidates' history into
    ``cand_hist`` and make the near list with its history rows."""
    gather_candidate_history(cand_i, cand_w, counts[3], n_walls, wall_hist, cand_hist)
    _make_near_list(
        pos, radius, pair_i, pair_j, counts, hist, near_skin, periodic_axis, period_len,
        near, pos_near, near_hist,
    )  # fmt: skip


@njit
def close_chunk(
    counts, near, near_hist, hist, cand_i, cand_w, n_walls, cand_hist, wall_hist
):
    """After :func:`run_chunk`: write the history rows back into ``hist`` and
    ``wall_hist``."""
    scatter_candidate_history(cand_i, cand_w, counts[3], n_walls, cand_hist, wall_hist)
    scatter_near_history(near, counts[5], near_hist, hist)


@njit
def _make_near_list(
    pos, radius, pair_i, pair_j, counts, hist, near_skin, periodic_axis, period_len,
    near, pos_near, near_hist,
):  # fmt: skip
    counts[5] = near_pairs(
        pos, radius, pair_i, pair_j, counts[0], hist, near_skin, periodic_axis,
        period_len, near,
    )  # fmt: skip
    gather_near_history(near, counts[5], hist, near_hist)
    counts[6] += 1
    _copy_positions(pos, pos_near)


@njit(inline="always")
def _copy_positions(pos, dst):
    for i in range(pos.shape[0]):
        dst[i, 0] = pos[i, 0]
        dst[i, 1] = pos[i, 1]
        dst[i, 2] = pos[i, 2]


@njit(inline="always")
def _copy_pairs(n_pairs, pair_i, pair_j, hist, dst_i, dst_j, dst_hist):
    for k in range(n_pairs):
        dst_i[k] = pair_i[k]
        dst_j[k] = pair_j[k]
        for c in range(hist.shape[1]):
            dst_hist[k, c] = hist[k, c]


@njit(inline="always")
def _copy_home(swapped, n_near, near, near_hist, home, home_hist, pairs_swapped,
               n_pairs, pair_i, pair_j, hist, home_i, home_j, home_pair_hist):  # fmt: skip
    """Copy the near list and the pair list in use into their home buffers
    where they are the spares."""
    _copy_near_home(swapped, n_near, near, near_hist, home, home_hist)
    if pairs_swapped:
        _copy_pairs(n_pairs, pair_i, pair_j, hist, home_i, home_j, home_pair_hist)


@njit(inline="always")
def _copy_near_home(swapped, n_near, near, near_hist, home, home_hist):
    """Copy the near list in use into its home buffers when it is the spare."""
    if swapped:
        for q in range(n_near):
            home[q, 0] = near[q, 0]
            home[q, 1] = near[q, 1]
            home[q, 2] = near[q, 2]
            for c in range(near_hist.shape[1]):
                home_hist[q, c] = near_hist[q, c]


@njit
def run_chunk(
    n_steps, step0, dt, resume_after_drift,
    pos, vel, omega, vel_est, spin_books, force, torque, radius, mass, inv_mass,
    inv_inertia, mat_id,
    gravity, shake_acc, shake_omega, gas_density, gas_viscosity, domain_lo, domain_hi,
    level, level_cell, skin, periodic_axis, period_lo, period_len,
    meta, cell_of, cell_start, cell_sorted, pos_build, near, pos_near, near_skin, near_hist,
    near2, near_hist2,
    pair_i, pair_j, counts, hist, pair_i2, pair_j2, hist2, block_in, block_out, block_lane,
    wall_kind, wall_geom, wall_motion, wall_frame, wall_mat, wall_static,
    cand_i, cand_w, cand_hist, wall_hist,
    pp, rolling_model, cohesion_model, flags, overlap_limit,
    diss, wall_work, impact_class, impact_stats,
):  # fmt: skip
    """Advance up to ``n_steps`` velocity-Verlet steps from step ``step0``.

    A chunk is opened by :func:`open_chunk` and closed by :func:`close_chunk`:
    while it runs, the wall candidates' history lives in the consecutive rows
    of ``cand_hist`` and the near pairs' history in those of ``near_hist``.
    Between neighbour rebuilds, each new near list is made from the last one
    into the spare buffers ``near2``, ``near_hist2`` and the two swap roles; the
    list in use is copied home into ``near``, ``near_hist`` before returning. A
    rebuild likewise makes the pair list and its history in ``pair_i2``,
    ``pair_j2``, ``hist2``, which then swap roles with ``pair_i``, ``pair_j``,
    ``hist``.

    Times are formed as ``step * dt`` so that a run split into chunks is
    bit-identical to one long run. ``flags`` bit 0: tangential damping while
    sticking, bit 1: energy books, bit 2: keep the full-step velocity estimates
    ``vel_est`` (read by the energy books and impact statistics). ``spin_books``
    is the (N, ``contact.SPIN_COLS``) work array of the energy books, all zero.

    ``counts`` is an int64 work array: ``counts[0]`` the number of pairs,
    ``counts[1]`` the number of rebuilds, ``counts[2]`` the pair count wanted
    after an overflow, ``counts[3]`` the number of wall candidates, ``counts[4]``
    the number of dangerous steps (a particle moved more than half the skin),
    ``counts[5]`` the length of the near list ``near`` (pairs with a gap
    under ``near_skin``, made from the positions ``pos_near``), ``counts[6]``
    the number of near lists made. ``diss[5]`` accumulates the work of the body force [J], ``diss[6]`` the
    work dissipated by gas drag [J] (when ``gas_density > 0``).

    Returns
    -------
    (status, steps_done, particle) : (int, int, int)
        ``status`` is 0 when all steps were done. On PAIR_OVERFLOW the step
        ``steps_done`` has been drifted but not finished: grow the buffers and call
        again with ``resume_after_drift=True``. Other bits mean divergence at
        particle ``particle``.
    """
    n = pos.shape[0]
    n_walls = wall_kind.shape[0]
    half = 0.5 * dt
    half_skin2 = 0.25 * skin * skin
    half_near2 = 0.25 * near_skin * near_skin
    # the closing half kick of a step is applied by the next step's pass over
    # the particles (same operations, one pass fewer); the last step applies it
    kick_pending = False
    estimates = (flags & 4) != 0
    # near list in use and the spare; `swapped`: the spare pair is in use
    near_alt = near2
    near_hist_alt = near_hist2
    # pair list in use and the spare, as for the near list
    home_i, home_j, home_hist = pair_i, pair_j, hist
    pair_i_alt, pair_j_alt, hist_alt = pair_i2, pair_j2, hist2
    pairs_swapped = False
    swapped = False
    # flat (3 N,) views of the vector state for the kick-drift pass
    flat_pos = pos.reshape(3 * n)
    flat_vel = vel.reshape(3 * n)
    flat_omega = omega.reshape(3 * n)
    flat_vel_est = vel_est.reshape(3 * n)
    flat_force = force.reshape(3 * n)
    flat_torque = torque.reshape(3 * n)
    flat_pos_build = pos_build.reshape(3 * n)
    flat_pos_near = pos_near.reshape(3 * n)
    for s in range(n_steps):
        t_start = (step0 + s) * dt
        need_rebuild = True
        need_near = True
        if not (s == 0 and resume_after_drift):
            ax, ay, az = body_acceleration(
                t_start + half, gravity, shake_acc, shake_omega
            )
            far, far_near, fast, flawed = kick_drift(
                dt, kick_pending, estimates, flat_pos, flat_vel, flat_omega,
                flat_vel_est, flat_force, flat_torque, inv_mass,
                inv_inertia, flat_pos_build, flat_pos_near, half_skin2, half_near2,
                domain_lo, domain_hi,
            )  # fmt: skip
            if flawed:
                status, bad = _first_flawed(pos, pos_build, domain_lo, domain_hi)
                _copy_home(swapped, counts[5], near, near_hist, near_alt,
                           near_hist_alt, pairs_swapped, counts[0], pair_i, pair_j,
                           hist, home_i, home_j, home_hist)  # fmt: skip
                return status, s, bad
            diss[5] += body_work(mass, vel, ax, ay, az, dt)
            need_rebuild = far > 0
            need_near = far_near > 0
            if fast:
                counts[4] += 1  # two particles could close the skin in one step
        if need_rebuild:
            scatter_near_history(near, counts[5], near_hist, hist)
            n_new = rebuild_into(
                pos, radius, level, level_cell, skin, periodic_axis, period_lo,
                period_len, meta, cell_of, cell_start, cell_sorted, pos_build,
                pair_i, pair_j, counts[0], hist, pair_i_alt, pair_j_alt, hist_alt,
            )  # fmt: skip
            if n_new > pair_i_alt.shape[0]:
                counts[2] = n_new
                # the history is all in `hist` now; the near list is remade
                # from it when the chunk resumes
                _copy_home(swapped, counts[5], near, near_hist, near_alt,
                           near_hist_alt, pairs_swapped, counts[0], pair_i, pair_j,
                           hist, home_i, home_j, home_hist)  # fmt: skip
                return _PAIR_OVERFLOW, s, -1
            pair_i, pair_i_alt = pair_i_alt, pair_i
            pair_j, pair_j_alt = pair_j_alt, pair_j
            hist, hist_alt = hist_alt, hist
            pairs_swapped = not pairs_swapped
            counts[0] = n_new
            counts[1] += 1
            scatter_candidate_history(
                cand_i, cand_w, counts[3], n_walls, cand_hist, wall_hist
            )
            counts[3] = wall_candidates(
                pos, radius, skin, wall_kind, wall_geom, wall_frame, wall_static,
                wall_hist, cand_i, cand_w,
            )  # fmt: skip
            gather_candidate_history(
                cand_i, cand_w, counts[3], n_walls, wall_hist, cand_hist
            )
            _make_near_list(
                pos, radius, pair_i, pair_j, counts, hist, near_skin, periodic_axis,
                period_len, near, pos_near, near_hist,
            )  # fmt: skip
        elif need_near:
            counts[5] = renew_near_list(
                pos, radius, pair_i, pair_j, counts[0], near_skin, periodic_axis,
                period_len, near, counts[5], near_hist, hist, near_alt, near_hist_alt,
            )  # fmt: skip
            near, near_alt = near_alt, near
            near_hist, near_hist_alt = near_hist_alt, near_hist
            swapped = not swapped
            counts[6] += 1
            _copy_positions(pos, pos_near)
        status, bad = compute_forces(
            (step0 + s + 1) * dt, dt, pos, vel, omega, vel_est, spin_books, radius, mass,
            inv_mass, inv_inertia, mat_id,
            gravity, shake_acc, shake_omega, gas_density, gas_viscosity,
            near, counts[5], near_hist, block_in, block_out, block_lane,
            wall_kind, wall_geom, wall_motion, wall_frame, wall_mat, wall_static,
            cand_i, cand_w, counts[3], cand_hist, wall_hist, pp, rolling_model,
            cohesion_model, flags, periodic_axis, period_len,
            overlap_limit, force, torque, diss, wall_work, impact_class, impact_stats,
        )  # fmt: skip
        if status != 0:
            _copy_home(swapped, counts[5], near, near_hist, near_alt, near_hist_alt,
                       pairs_swapped, counts[0], pair_i, pair_j, hist, home_i, home_j,
                       home_hist)  # fmt: skip
            return status, s, bad
        if s < n_steps - 1:
            kick_pending = True
            continue
        for i in range(n):
            im = inv_mass[i]
            ii = inv_inertia[i]
            vel[i, 0] += half * force[i, 0] * im
            vel[i, 1] += half * force[i, 1] * im
            vel[i, 2] += half * force[i, 2] * im
            omega[i, 0] += half * torque[i, 0] * ii
            omega[i, 1] += half * torque[i, 1] * ii
            omega[i, 2] += half * torque[i, 2] * ii
    _copy_home(swapped, counts[5], near, near_hist, near_alt, near_hist_alt,
               pairs_swapped, counts[0], pair_i, pair_j, hist, home_i, home_j,
               home_hist)  # fmt: skip
    return 0, n_steps, -1
