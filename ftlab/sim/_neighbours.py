"""The neighbour search: a half Verlet list from cell lists (numba kernels).

Row i of ``nbr`` holds every j > i closer than r_i + r_j + skin (minimum
image on periodic axes) whose kinds collide and that are not excluded
(``excl_ptr``/``excl_j``: a CSR table of the pairs (i, j > i) left out, e.g.
bonded voids, whose springs replace their contact); ``shear[i, k]`` is the
tangential history of pair (i, nbr[i, k]), carried to the pair's new slot at
every rebuild. The list is rebuilt when twice the largest displacement plus
twice the largest radius growth since the last build exceeds the skin.
``chunk_b`` splits the rows into the threads' equal shares, ``chunk_a``
into shares of equal work (pairs + 4 per row). Plain arrays, float64/int64.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


@njit(cache=True, error_model="numpy")
def min_image(dx, dy, dz, box, periodic):
    """The separation on periodic axes folded into [-L/2, L/2]."""
    if periodic[0] != 0:
        dx -= box[0] * np.rint(dx / box[0])
    if periodic[1] != 0:
        dy -= box[1] * np.rint(dy / box[1])
    if periodic[2] != 0:
        dz -= box[2] * np.rint(dz / box[2])
    return dx, dy, dz


@njit(cache=True, error_model="numpy")
def bin_particles(pos, cell, lo, ncell, periodic, box):
    """Counting sort of particles into cells. Returns (cell_start, cell_list)."""
    N = pos.shape[0]
    nc = ncell[0] * ncell[1] * ncell[2]
    cid = np.empty(N, np.int64)
    cnt = np.zeros(nc + 1, np.int64)
    for i in range(N):
        ijk = np.empty(3, np.int64)
        for c in range(3):
            x = pos[i, c]
            if periodic[c] != 0:
                x -= box[c] * math.floor(x / box[c])
            q = int(math.floor((x - lo[c]) / cell[c]))
            if q < 0:
                q = 0
            if q >= ncell[c]:
                q = ncell[c] - 1
            ijk[c] = q
        cid[i] = (ijk[0] * ncell[1] + ijk[1]) * ncell[2] + ijk[2]
        cnt[cid[i] + 1] += 1
    for c in range(nc):
        cnt[c + 1] += cnt[c]
    start = cnt.copy()
    fill = cnt[:-1].copy()
    lst = np.empty(N, np.int64)
    for i in range(N):
        lst[fill[cid[i]]] = i
        fill[cid[i]] += 1
    return start, lst


@njit(cache=True, parallel=True, error_model="numpy")
def build_rows(pos, radius, kind, cmask, skin, cell, lo, ncell, periodic, box, start, lst, nbr,
               nn, chunk_b, excl_ptr, excl_j):
    """Half neighbour list: row i holds every j > i with |x_i - x_j| <
    r_i + r_j + skin (minimum image on periodic axes) whose kinds collide
    (cmask[kind[i], kind[j]] != 0; pairs of kinds that never touch are not
    listed at all) and that are not excluded: with ``excl_ptr`` of shape
    (N + 1,), the pairs (i, excl_j[excl_ptr[i]:excl_ptr[i + 1]]) are left
    out (LAMMPS's ``special_bonds lj/coul 0``: bonded pairs, no contact);
    ``excl_ptr`` of shape (1,) = no exclusions. Returns the largest row
    length needed; if it exceeds nbr.shape[1] the rows are incomplete and the
    caller must grow nbr and call again."""
    T = chunk_b.shape[0] - 1
    M = nbr.shape[1]
    anyper = periodic[0] != 0 or periodic[1] != 0 or periodic[2] != 0
    has_ex = excl_ptr.shape[0] > 1
    need = np.zeros(T, np.int64)
    for t in prange(T):
        offs = np.empty((3, 3), np.int64)
        noff = np.empty(3, np.int64)
        ci = np.empty(3, np.int64)
        mx = 0
        for i in range(chunk_b[t], chunk_b[t + 1]):
            for c in range(3):
                x = pos[i, c]
                if periodic[c] != 0:
                    x -= box[c] * math.floor(x / box[c])
                q = int(math.floor((x - lo[c]) / cell[c]))
                q = min(max(q, 0), ncell[c] - 1)
                ci[c] = q
                n = 0
                if periodic[c] != 0 and ncell[c] < 3:
                    for qq in range(ncell[c]):
                        offs[c, n] = qq
                        n += 1
                else:
                    for d in range(-1, 2):
                        qq = q + d
                        if periodic[c] != 0:
                            qq = (qq + ncell[c]) % ncell[c]
                        elif qq < 0 or qq >= ncell[c]:
                            continue
                        offs[c, n] = qq
                        n += 1
                noff[c] = n
            cnt = 0
            xi = pos[i, 0]
            yi = pos[i, 1]
            zi = pos[i, 2]
            ri = radius[i]
            cm = cmask[kind[i]]
            for a in range(noff[0]):
                for b in range(noff[1]):
                    for g in range(noff[2]):
                        cc = (offs[0, a] * ncell[1] + offs[1, b]) * ncell[2] + offs[2, g]
                        for s in range(start[cc], start[cc + 1]):
                            j = lst[s]
                            if j <= i or cm[kind[j]] == 0:
                                continue
                            dx = xi - pos[j, 0]
                            dy = yi - pos[j, 1]
                            dz = zi - pos[j, 2]
                            if anyper:
                                dx, dy, dz = min_image(dx, dy, dz, box, periodic)
                            cut = ri + radius[j] + skin
                            if dx * dx + dy * dy + dz * dz < cut * cut:
                                if has_ex:
                                    skip = False
                                    for q in range(excl_ptr[i], excl_ptr[i + 1]):
                                        if excl_j[q] == j:
                                            skip = True
                                            break
                                    if skip:
                                        continue
                                if cnt < M:
                                    nbr[i, cnt] = j
                                cnt += 1
            nn[i] = min(cnt, M)
            if cnt > mx:
                mx = cnt
        need[t] = mx
    return need.max()


@njit(cache=True, parallel=True, error_model="numpy")
def remap_history(old_nbr, old_nn, old_shear, nbr, nn, shear, chunk_b):
    """Carry the shear history of pair (i, j) from its old slot in row i to
    its new slot (pairs keep their row: the list is half by index)."""
    T = chunk_b.shape[0] - 1
    for t in prange(T):
        for i in range(chunk_b[t], chunk_b[t + 1]):
            for k in range(nn[i]):
                j = nbr[i, k]
                shear[i, k, 0] = 0.0
                shear[i, k, 1] = 0.0
                shear[i, k, 2] = 0.0
                for q in range(old_nn[i]):
                    if old_nbr[i, q] == j:
                        shear[i, k, 0] = old_shear[i, q, 0]
                        shear[i, k, 1] = old_shear[i, q, 1]
                        shear[i, k, 2] = old_shear[i, q, 2]
                        break


@njit(cache=True, error_model="numpy")
def balance_chunks(nn, T, chunk_a):
    """Split rows into T ranges with about equal work (pairs + 4 per row)."""
    N = nn.shape[0]
    total = 0.0
    for i in range(N):
        total += nn[i] + 4.0
    chunk_a[0] = 0
    acc = 0.0
    t = 1
    for i in range(N):
        acc += nn[i] + 4.0
        while t < T and acc >= total * t / T:
            chunk_a[t] = i + 1
            t += 1
    while t <= T:
        chunk_a[t] = N
        t += 1


@njit(cache=True, error_model="numpy")
def fill_history(nbr, nn, shear, hi, hj, hs):
    """Put pair histories (hi[m] < hj[m], row indices) into their list slots."""
    for m in range(hi.shape[0]):
        i = hi[m]
        j = hj[m]
        for k in range(nn[i]):
            if nbr[i, k] == j:
                shear[i, k, 0] = hs[m, 0]
                shear[i, k, 1] = hs[m, 1]
                shear[i, k, 2] = hs[m, 2]
                break


@njit(cache=True, error_model="numpy")
def rebuild(pos, radius, kind, cmask, skin, periodic, box, nbr, nn, shear, use_t, chunk_a,
            chunk_b, disp, scal, rbuild, excl_ptr, excl_j):
    """Rebuild the half list (cell lists), carry shear histories to the new
    slots, rebalance the force chunks, reset displacements (``excl_ptr``,
    ``excl_j``: the pairs left out, `build_rows`). Returns the
    largest row length needed; when it exceeds nbr.shape[1] nothing is
    changed and the caller must grow the list arrays first.
    scal[0]: radius growth since the last build (reset here)."""
    N = pos.shape[0]
    if N == 0:
        return 0
    rmax = radius.max()
    cs = 2.0 * rmax + skin
    lo = np.empty(3)
    cell = np.empty(3)
    ncell = np.empty(3, np.int64)
    ncap = max(4, int(round((8.0 * N) ** (1.0 / 3.0))) + 2)
    for c in range(3):
        if periodic[c] != 0:
            lo[c] = 0.0
            n = max(1, int(math.floor(box[c] / cs)))
            ncell[c] = n
            cell[c] = box[c] / n
        else:
            a = pos[:, c].min()
            b = pos[:, c].max()
            lo[c] = a
            ext = b - a
            n = max(1, min(ncap, int(math.floor(ext / cs)) + 1))
            ncell[c] = n
            cell[c] = max(cs, ext / n * (1.0 + 1e-12))
    start, lst = bin_particles(pos, cell, lo, ncell, periodic, box)
    old_nbr = nbr.copy()
    old_nn = nn.copy()
    need = build_rows(pos, radius, kind, cmask, skin, cell, lo, ncell, periodic, box, start, lst,
                      nbr, nn, chunk_b, excl_ptr, excl_j)
    if need > nbr.shape[1]:
        nbr[:] = old_nbr
        nn[:] = old_nn
        return need
    if use_t:
        old_shear = shear.copy()
        remap_history(old_nbr, old_nn, old_shear, nbr, nn, shear, chunk_b)
    balance_chunks(nn, chunk_a.shape[0] - 1, chunk_a)
    disp[:] = 0.0
    scal[0] = 0.0
    rbuild[:] = radius
    return need
