"""Particle–particle contact forces in blocks, so that the contact law runs in SIMD lanes.

The near list is swept in three stages per block of up to ``BLOCK`` touching pairs:

1. *gather* (scalar): each pair's centre distance is tested; a touching pair's
   inputs (separation, radii, relative velocity, spins, inverse masses and
   inertias, spring history) are copied into the rows of a small
   structure-of-arrays buffer. Pairs that have parted release their springs
   and reset their history here, and contacts that start are booked in the
   impact statistics.
2. *law* (vector): :func:`contact.contact_law` runs over the buffer's columns.
   The loop reads and writes only the two buffers, so the compiler evaluates
   several contacts per instruction (the law has no data-dependent branches,
   and the kernel runs without reference counting, whose calls would keep the
   loop scalar). A full block runs a loop of 64 lanes; a part-filled one (a
   small charge's few contacts, a step's last block) a loop of 16 or 32 lanes,
   the fewest that hold its filled lanes.
3. *scatter* (scalar): forces and torques are added to both particles in pair
   order, history is written back and the dissipated energies are summed.

Every floating-point operation is the one of a contact-at-a-time loop
(:func:`forces.pair_forces`, kept as the reference), in the same order, and the
forces are accumulated serially in pair order, so the two give bit-identical
forces, torques and history.
"""

from __future__ import annotations

import numpy as np

from ._jit import njit, sqrt
from .contact import add_spin_parts, contact_law, sjkr_area_sphere, spin_torque_parts
from .forces import LIVE, log_impact, separation, within_reach

# columns of the near history (see gather_near_history): the tangential
# spring, the live flag, the EPSD spring torque, the springs' energies and the
# last relative acceleration; a row is cut after the live flag without EPSD
# rolling friction and energy books, and after the spring torque without books
NH_S, NH_LIVE, NH_R, NH_UT, NH_UR, NH_A = 0, 3, 4, 7, 8, 9
NEAR_HIST_COLS = 12


def near_history_width(rolling_model: int, books: bool) -> int:
    """Columns of near history a model needs (4, 7 or 12)."""
    if books:
        return NEAR_HIST_COLS
    return 7 if rolling_model == 2 else 4


@njit(inline="always")
def _hist_column(c):
    """The pair-history column (``hist``) of near-history column ``c``."""
    if c < NH_LIVE:
        return c
    if c == NH_LIVE:
        return LIVE
    return c - 1


@njit
def gather_near_history(near, n_near, hist, near_hist):
    """Copy the near pairs' history rows, in near-list order (out: near_hist).

    The full history has a row for every listed pair; while a near list is in
    use, the force loop reads and writes only these consecutive, narrower rows
    (about a fifth of the bytes the full rows would move through the caches).
    """
    for q in range(n_near):
        k = near[q, 0]
        for c in range(near_hist.shape[1]):
            near_hist[q, c] = hist[k, _hist_column(c)]


@njit
def scatter_near_history(near, n_near, near_hist, hist):
    """Write the near pairs' history back into the full rows (out: hist)."""
    for q in range(n_near):
        k = near[q, 0]
        for c in range(near_hist.shape[1]):
            hist[k, _hist_column(c)] = near_hist[q, c]


@njit(_nrt=False)
def renew_near_list(
    pos, radius, pair_i, pair_j, n_pairs, near_skin, periodic_axis, period_len,
    near, n_near, near_hist, hist, near_new, near_hist_new,
):  # fmt: skip
    """Make the next near list from the current one (out: near_new,
    near_hist_new, hist); return its length.

    The result is the list and rows that :func:`scatter_near_history`,
    :func:`forces.near_pairs` and :func:`gather_near_history` would give, without
    touching the full history rows of the pairs that stay listed. This holds
    because every pair whose contact holds history is in the current list (a
    contact starts and is released only in the force loop, which visits only
    listed pairs), so an unlisted pair is never live: its row is read from
    ``hist`` only when it joins the list, and a row that leaves the list is
    written back to ``hist``. Both lists are in increasing pair order, so the
    current one is read by a pointer that advances with the pair index.
    """
    width = near_hist.shape[1]
    p = 0
    m = 0
    for k in range(n_pairs):
        i, j, keep = within_reach(
            pos, radius, pair_i, pair_j, k, near_skin, periodic_axis, period_len
        )
        if p < n_near and near[p, 0] == k:
            keep = keep or near_hist[p, NH_LIVE] != 0.0
            if keep:
                for c in range(width):
                    near_hist_new[m, c] = near_hist[p, c]
            else:
                for c in range(width):
                    hist[k, _hist_column(c)] = near_hist[p, c]
            p += 1
        elif keep:
            for c in range(width):
                near_hist_new[m, c] = hist[k, _hist_column(c)]
        near_new[m, 0] = k
        near_new[m, 1] = i
        near_new[m, 2] = j
        m += keep
    return m


#: contacts per vector sweep (the two buffers, about 40 KiB, stay in the L1 cache)
BLOCK = 64
#: the shorter sweeps of a part-filled block (whole vector iterations of 4 or 8
#: doubles; every trip count is a constant, which is what the compiler vectorises)
PART_LANES = (16, 32)

# rows of the input buffer
_DX = 0  # centre i minus centre j [m], 3 rows
_RI, _RJ = 3, 4  # radii [m]
_V = 5  # v_i - v_j [m/s], 3 rows
_WI, _WJ = 8, 11  # spins [rad/s], 3 rows each
_IM = 14  # 1/m_i + 1/m_j [1/kg]
_III, _IIJ = 15, 16  # 1/I_i, 1/I_j [1/(kg m²)]
_PAR = 17  # pair parameters (materials.P_* order), 8 rows
_S = 25  # tangential spring [m], 3 rows
_R = 28  # EPSD spring torque [N m], 3 rows (EPSD only)
_UT, _UR = 31, 32  # energy the springs hold [J] (energy books only)
_A = 33  # last relative acceleration of the centres, 3 rows (energy books only)
_E = 36  # full-step estimate of v_i - v_j, 3 rows (energy books only)
N_IN = 39

# rows of the output buffer
_F = 0  # total force on i [N], 3 rows
_TI = 3  # torque on i [N m], 3 rows
_TJ = 6  # torque on j [N m], 3 rows
_H = 9  # new history columns 0-10, 11 rows
_D = 20  # dissipated energies [J], 5 rows
_B = 25  # i's torques by what they dissipate, 15 rows (energy books only)
_LEVER = 40  # c_j / c_i (energy books only)
N_OUT = 41

_OVERLAP_TOO_LARGE = 8


def block_buffers() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fresh input, output and lane-index buffers for :func:`pair_forces_blocked`.

    The input starts as a harmless contact (unit radii, masses and moduli, a
    small overlap), so the unused lanes of a part-filled block compute finite
    values.
    """
    inp = np.zeros(N_IN * BLOCK)
    for row, value in ((_DX + 2, 1.9), (_RI, 1.0), (_RJ, 1.0), (_IM, 2.0),
                       (_III, 1.0), (_IIJ, 1.0), (_PAR, 1.0), (_PAR + 1, 1.0)):  # fmt: skip
        inp[row * BLOCK : (row + 1) * BLOCK] = value
    return inp, np.zeros(N_OUT * BLOCK), np.zeros((BLOCK, 3), dtype=np.int64)


@njit(forceinline=True)
def _get(buf, row, c):
    return buf[row * BLOCK + c]


@njit(forceinline=True)
def _get3(buf, row, c):
    return buf[row * BLOCK + c], buf[(row + 1) * BLOCK + c], buf[(row + 2) * BLOCK + c]


@njit(forceinline=True)
def _put(buf, row, c, a):
    buf[row * BLOCK + c] = a


@njit(forceinline=True)
def _put3(buf, row, c, a, b, d):
    buf[row * BLOCK + c] = a
    buf[(row + 1) * BLOCK + c] = b
    buf[(row + 2) * BLOCK + c] = d


@njit(forceinline=True)
def _law_lane(inp, out, c, rolling_model, cohesion_model, flags, dt):
    """Stage 2 for lane ``c``: the contact law on the buffered inputs."""
    dx, dy, dz = _get3(inp, _DX, c)
    ri = _get(inp, _RI, c)
    rj = _get(inp, _RJ, c)
    r = sqrt(dx * dx + dy * dy + dz * dz)
    inv_r = 1.0 / r
    nx = dx * inv_r
    ny = dy * inv_r
    nz = dz * inv_r
    rs = ri + rj
    delta = rs - r
    R_eff = ri * rj / rs
    ci = ri - 0.5 * delta
    cj = rj - 0.5 * delta
    Ii = _get(inp, _III, c)
    Ij = _get(inp, _IIJ, c)
    ux, uy, uz = _get3(inp, _V, c)
    oix, oiy, oiz = _get3(inp, _WI, c)
    ojx, ojy, ojz = _get3(inp, _WJ, c)
    sx = ci * oix + cj * ojx
    sy = ci * oiy + cj * ojy
    sz = ci * oiz + cj * ojz
    vel = (ux - (sy * nz - sz * ny), uy - (sz * nx - sx * nz), uz - (sx * ny - sy * nx))
    ang = (oix - ojx, oiy - ojy, oiz - ojz)
    inertia = (_get(inp, _IM, c), Ii + Ij)
    par = (
        _get(inp, _PAR, c), _get(inp, _PAR + 1, c), _get(inp, _PAR + 2, c),
        _get(inp, _PAR + 3, c), _get(inp, _PAR + 4, c), _get(inp, _PAR + 5, c),
        _get(inp, _PAR + 6, c), _get(inp, _PAR + 7, c),
    )  # fmt: skip
    s0, s1, s2 = _get3(inp, _S, c)
    r0, r1, r2 = _get3(inp, _R, c)
    a0, a1, a2 = _get3(inp, _A, c)
    row = (s0, s1, s2, r0, r1, r2, _get(inp, _UT, c), _get(inp, _UR, c),
           a0, a1, a2)  # fmt: skip
    area = sjkr_area_sphere(r, ri, rj) if cohesion_model == 1 else 0.0
    (fx, fy, fz, ftx, fty, ftz, mx, my, mz, h0, h1, h2, h3, h4, h5, h6, h7,
     h8, h9, h10, d_nd, d_td, d_sl, d_rl, d_rel, split) = contact_law(
        (delta, nx, ny, nz, R_eff), vel, ang, _get3(inp, _E, c), (0.0, 0.0, 0.0),
        inertia, par, row, area, rolling_model, flags, dt,
    )  # fmt: skip
    # torque of the tangential force: -c (n × F_t) on both spheres
    cx = ny * ftz - nz * fty
    cy = nz * ftx - nx * ftz
    cz = nx * fty - ny * ftx
    _put3(out, _F, c, fx, fy, fz)
    _put3(out, _TI, c, mx - ci * cx, my - ci * cy, mz - ci * cz)
    _put3(out, _TJ, c, -mx - cj * cx, -my - cj * cy, -mz - cj * cz)
    _put3(out, _H, c, h0, h1, h2)
    _put3(out, _H + 3, c, h3, h4, h5)
    _put(out, _H + 6, c, h6)
    _put(out, _H + 7, c, h7)
    _put3(out, _H + 8, c, h8, h9, h10)
    _put3(out, _D, c, d_nd, d_td, d_sl)
    _put(out, _D + 3, c, d_rl)
    _put(out, _D + 4, c, d_rel)
    if (flags & 2) != 0:
        gx, gy, gz, slide, msx, msy, msz = split
        p = spin_torque_parts(
            ci, nx, ny, nz, ftx, fty, ftz, mx, my, mz, gx, gy, gz, slide, msx, msy, msz
        )  # fmt: skip
        # unrolled: a tuple indexed by a loop variable would be copied to the stack
        _put3(out, _B, c, p[0], p[1], p[2])
        _put3(out, _B + 3, c, p[3], p[4], p[5])
        _put3(out, _B + 6, c, p[6], p[7], p[8])
        _put3(out, _B + 9, c, p[9], p[10], p[11])
        _put3(out, _B + 12, c, p[12], p[13], p[14])
        _put(out, _LEVER, c, cj / ci)


@njit(_nrt=False)
def _law_sweep(inp, out, rolling_model, cohesion_model, flags, dt):
    """Stage 2 over all ``BLOCK`` lanes (a fixed trip count: vectorised).

    The lanes compute every branch of the law and select, so the loop is
    compiled once per rolling model and energy-books setting, each copy free
    of the others' work.
    """
    _law_books(inp, out, BLOCK, rolling_model, cohesion_model, flags, dt)


@njit(forceinline=True)
def _law_loop(inp, out, n, rolling_model, cohesion_model, flags, dt):
    for c in range(n):
        _law_lane(inp, out, c, rolling_model, cohesion_model, flags, dt)


@njit(forceinline=True)
def _law_loop_rolling(inp, out, n, rolling_model, cohesion_model, flags, dt):
    if rolling_model == 1:
        _law_loop(inp, out, n, 1, cohesion_model, flags, dt)
    elif rolling_model == 2:
        _law_loop(inp, out, n, 2, cohesion_model, flags, dt)
    else:
        _law_loop(inp, out, n, 0, cohesion_model, flags, dt)


@njit(forceinline=True)
def _law_sweep_sized(inp, out, m, rolling_model, cohesion_model, flags, dt):
    """The lanes' loop for ``m`` filled lanes, with a trip count of 16, 32 or
    ``BLOCK``, a constant once inlined: the compiler vectorises a constant
    trip count, while one known only at run time stays scalar (the law is
    inlined by LLVM, see ``_jit``), and one of 8 is unrolled scalar."""
    if m <= PART_LANES[0]:
        _law_loop_rolling(
            inp, out, PART_LANES[0], rolling_model, cohesion_model, flags, dt
        )
    elif m <= PART_LANES[1]:
        _law_loop_rolling(
            inp, out, PART_LANES[1], rolling_model, cohesion_model, flags, dt
        )
    else:
        _law_loop_rolling(inp, out, BLOCK, rolling_model, cohesion_model, flags, dt)


@njit(forceinline=True)
def _law_books(inp, out, m, rolling_model, cohesion_model, flags, dt):
    """The sweep for ``m`` filled lanes, with the energy books on or off and
    the tangential damping bit as the only other flag."""
    tangential_damping = flags & 1
    if (flags & 2) != 0:
        _law_sweep_sized(
            inp, out, m, rolling_model, cohesion_model, tangential_damping | 2, dt
        )
    else:
        _law_sweep_sized(
            inp, out, m, rolling_model, cohesion_model, tangential_damping, dt
        )


@njit(_nrt=False)
def _law_sweep_part(inp, out, m, rolling_model, cohesion_model, flags, dt):
    """Stage 2 over the first ``m`` < ``BLOCK`` lanes, rounded up to 16 or 32
    lanes: a part-filled block (a small charge's few contacts, a step's last
    block) costs about the lanes it fills. Kept apart from :func:`_law_sweep`,
    whose constant ``m`` leaves only the 64-lane loop in it."""
    _law_books(inp, out, m, rolling_model, cohesion_model, flags, dt)


@njit(inline="always")
def _gather(
    inp, m, q, i, j, dx, dy, dz, ri, rj, vel, omega, vel_est, inv_mass,
    inv_inertia, near_hist, epsd, books,
):  # fmt: skip
    """Stage 1 for one touching pair: copy its inputs into lane ``m``."""
    _put3(inp, _DX, m, dx, dy, dz)
    _put(inp, _RI, m, ri)
    _put(inp, _RJ, m, rj)
    _put3(
        inp, _V, m, vel[i, 0] - vel[j, 0], vel[i, 1] - vel[j, 1], vel[i, 2] - vel[j, 2]
    )
    _put3(inp, _WI, m, omega[i, 0], omega[i, 1], omega[i, 2])
    _put3(inp, _WJ, m, omega[j, 0], omega[j, 1], omega[j, 2])
    _put(inp, _IM, m, inv_mass[i] + inv_mass[j])
    _put(inp, _III, m, inv_inertia[i])
    _put(inp, _IIJ, m, inv_inertia[j])
    h = near_hist
    _put3(inp, _S, m, h[q, NH_S], h[q, NH_S + 1], h[q, NH_S + 2])
    if epsd:
        _put3(inp, _R, m, h[q, NH_R], h[q, NH_R + 1], h[q, NH_R + 2])
    if books:
        _put(inp, _UT, m, h[q, NH_UT])
        _put(inp, _UR, m, h[q, NH_UR])
        _put3(inp, _A, m, h[q, NH_A], h[q, NH_A + 1], h[q, NH_A + 2])
        _put3(
            inp, _E, m, vel_est[i, 0] - vel_est[j, 0], vel_est[i, 1] - vel_est[j, 1],
            vel_est[i, 2] - vel_est[j, 2],
        )  # fmt: skip


@njit(inline="always")
def _book_impact(impact_stats, cls, dx, dy, dz, r2, i, j, vel_est, inv_mass):
    """Book a contact that starts, with the full-step approach speed (the spins
    do not move the contact points along the normal)."""
    inv_r = 1.0 / sqrt(r2)
    ex = vel_est[i, 0] - vel_est[j, 0]
    ey = vel_est[i, 1] - vel_est[j, 1]
    ez = vel_est[i, 2] - vel_est[j, 2]
    approach = -(ex * (dx * inv_r) + ey * (dy * inv_r) + ez * (dz * inv_r))
    log_impact(impact_stats, cls, approach, 1.0 / (inv_mass[i] + inv_mass[j]))


@njit(_nrt=False)
def pair_forces_blocked(
    pos, vel, omega, vel_est, spin_books, radius, inv_mass, inv_inertia, mat_id,
    near, n_near, near_hist, pp, rolling_model, cohesion_model, flags,
    periodic_axis, period_len, overlap_limit, dt, force, torque, diss,
    impact_class, impact_stats, inp, out, lane,
):  # fmt: skip
    """Add all particle–particle contact forces (out: force, torque, near_hist, diss,
    spin_books).

    Same contract and results as :func:`forces.pair_forces`, except that the
    history of near pair ``q`` is row ``q`` of ``near_hist`` (see
    :func:`gather_near_history`); ``inp``, ``out`` and ``lane`` (each lane's
    near row and particles) come from :func:`block_buffers`.
    """
    status = 0
    bad = -1
    books = (flags & 2) != 0
    epsd = rolling_model == 2
    d_nd = 0.0
    d_td = 0.0
    d_sl = 0.0
    d_rl = 0.0
    d_rel = 0.0
    d_sep = 0.0
    held = False  # whether every lane holds the parameters of (held_a, held_b)
    held_a = np.uint64(0)
    held_b = np.uint64(0)
    q = 0
    while q < n_near:
        # --- stage 1: gather up to BLOCK touching pairs
        m = 0
        ma0 = np.uint64(0)
        mb0 = np.uint64(0)
        uniform = True
        while q < n_near and m < BLOCK:
            r = np.uint64(q)  # near row: this pair's history row
            i = np.uint64(near[q, 1])
            j = np.uint64(near[q, 2])
            q += 1
            dx, dy, dz = separation(pos, i, j, periodic_axis, period_len)
            r2 = dx * dx + dy * dy + dz * dz
            ri = radius[i]
            rj = radius[j]
            rs = ri + rj
            if r2 >= rs * rs:
                if near_hist[r, NH_LIVE] != 0.0:  # parted: the springs are released
                    if books:
                        d_sep += near_hist[r, NH_UT] + near_hist[r, NH_UR]
                    for col in range(near_hist.shape[1]):
                        near_hist[r, col] = 0.0
                continue
            lane[m, 0] = r
            lane[m, 1] = i
            lane[m, 2] = j
            _gather(
                inp, m, r, i, j, dx, dy, dz, ri, rj, vel, omega, vel_est,
                inv_mass, inv_inertia, near_hist, epsd, books,
            )  # fmt: skip
            ma = np.uint64(mat_id[i])
            mb = np.uint64(mat_id[j])
            if m == 0:
                ma0 = ma
                mb0 = mb
            elif ma != ma0 or mb != mb0:
                uniform = False
            if near_hist[r, NH_LIVE] == 0.0:
                near_hist[r, NH_LIVE] = 1.0
                cls = impact_class[ma, mb]
                if cls >= 0:
                    _book_impact(
                        impact_stats, cls, dx, dy, dz, r2, i, j, vel_est, inv_mass
                    )
            lim = rs - overlap_limit * min(ri, rj)  # overlap limit, as a distance
            if lim > 0.0 and r2 < lim * lim:
                status |= _OVERLAP_TOO_LARGE
                bad = np.int64(i)
            m += 1
        if m == 0:
            continue
        # pair parameters: one set in every lane (kept while the blocks share
        # it), or one per lane
        if uniform:
            if not held or ma0 != held_a or mb0 != held_b:
                for p in range(8):
                    v = pp[ma0, mb0, p]
                    for c in range(BLOCK):
                        inp[(_PAR + p) * BLOCK + c] = v
                held = True
                held_a = ma0
                held_b = mb0
        else:
            for c in range(m):
                ma = np.uint64(mat_id[np.uint64(lane[c, 1])])
                mb = np.uint64(mat_id[np.uint64(lane[c, 2])])
                for p in range(8):
                    inp[(_PAR + p) * BLOCK + c] = pp[ma, mb, p]
            held = False
        # --- stage 2: the contact law in SIMD lanes
        if m == BLOCK:
            _law_sweep(inp, out, rolling_model, cohesion_model, flags, dt)
        else:
            _law_sweep_part(inp, out, m, rolling_model, cohesion_model, flags, dt)
        # --- stage 3: scatter in pair order
        for c in range(m):
            kk = np.uint64(lane[c, 0])
            i = np.uint64(lane[c, 1])
            j = np.uint64(lane[c, 2])
            fx = _get(out, _F, c)
            fy = _get(out, _F + 1, c)
            fz = _get(out, _F + 2, c)
            force[i, 0] += fx
            force[i, 1] += fy
            force[i, 2] += fz
            force[j, 0] -= fx
            force[j, 1] -= fy
            force[j, 2] -= fz
            torque[i, 0] += _get(out, _TI, c)
            torque[i, 1] += _get(out, _TI + 1, c)
            torque[i, 2] += _get(out, _TI + 2, c)
            torque[j, 0] += _get(out, _TJ, c)
            torque[j, 1] += _get(out, _TJ + 1, c)
            torque[j, 2] += _get(out, _TJ + 2, c)
            h = near_hist
            h[kk, NH_S] = _get(out, _H, c)
            h[kk, NH_S + 1] = _get(out, _H + 1, c)
            h[kk, NH_S + 2] = _get(out, _H + 2, c)
            if epsd:
                h[kk, NH_R] = _get(out, _H + 3, c)
                h[kk, NH_R + 1] = _get(out, _H + 4, c)
                h[kk, NH_R + 2] = _get(out, _H + 5, c)
            if books:
                h[kk, NH_UT] = _get(out, _H + 6, c)
                h[kk, NH_UR] = _get(out, _H + 7, c)
                for col in range(3):
                    h[kk, NH_A + col] = _get(out, _H + 8 + col, c)
                parts = (
                    _get(out, _B, c), _get(out, _B + 1, c), _get(out, _B + 2, c),
                    _get(out, _B + 3, c), _get(out, _B + 4, c), _get(out, _B + 5, c),
                    _get(out, _B + 6, c), _get(out, _B + 7, c), _get(out, _B + 8, c),
                    _get(out, _B + 9, c), _get(out, _B + 10, c), _get(out, _B + 11, c),
                    _get(out, _B + 12, c), _get(out, _B + 13, c), _get(out, _B + 14, c),
                )  # fmt: skip
                add_spin_parts(spin_books, i, parts, 1.0, 1.0)
                add_spin_parts(spin_books, j, parts, _get(out, _LEVER, c), -1.0)
                d_nd += _get(out, _D, c)
                d_td += _get(out, _D + 1, c)
                d_sl += _get(out, _D + 2, c)
                d_rl += _get(out, _D + 3, c)
                d_rel += _get(out, _D + 4, c)
    diss[0] += d_nd
    diss[1] += d_td
    diss[2] += d_sl
    diss[3] += d_rl
    diss[4] += d_rel
    diss[4] += d_sep  # springs released as pairs part, summed apart
    return status, bad
