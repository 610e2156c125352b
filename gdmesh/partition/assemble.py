"""Assemble the partition from the walks' vertices: triangles (co-circular
polygons fanned), then channels from the incident triangles around each site.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from gdmesh.geometry.bisector import channel_points
from gdmesh.geometry.grid import counting_index
from gdmesh.partition.walk import TWO_PI, positive_arc, sinusoids

# Vertices closer than MERGE_RTOL times the coordinates' magnitude are one
# co-circular vertex. Merging moves the polygon's corners off the channel map
# J by about the vertices' distance (the mean centre is off the pair bisectors
# by that much), so it is the conformity tolerance of J itself (1e-12 of the
# coordinates, ~4500 ulps): far above the walks' round-off, below anything a
# caller can measure on the channel map.
MERGE_RTOL = 1e-12


def merge_tolerance(sites) -> float:
    return MERGE_RTOL * sites.magnitude


def site_channel_lists(channel_sites, v):
    """CSR (indptr, channels) of the channels of every site."""
    e = len(channel_sites)
    indptr, order = counting_index(np.concatenate([channel_sites[:, 0], channel_sites[:, 1]]), v)
    return indptr, (order % e).astype(np.int64)


def canonical_triples(triples):
    """Rotate each counterclockwise triple so its smallest site comes first."""
    a, b, c = triples[:, 0], triples[:, 1], triples[:, 2]
    first = (a <= b) & (a <= c)  # as argmin: the first smallest
    second = ~first & (b <= c)
    out = np.empty_like(triples)
    for col, (x, y, z) in enumerate(((a, b, c), (b, c, a), (c, a, b))):
        out[:, col] = np.where(first, x, np.where(second, y, z))
    return out


MAX_SITES = 2_097_151  # (v - 1)^3 + ... < 2^63: triple codes fit in int64


def triple_codes(triples, v):
    """One int64 per (ordered) triple of site numbers below v."""
    if v > MAX_SITES:
        raise ValueError(f"triple codes overflow int64 for {v} sites (at most {MAX_SITES})")
    t = triples.astype(np.int64)
    return (t[:, 0] * v + t[:, 1]) * v + t[:, 2]


def rotation_codes(triples, v):
    """The code of each ordered triple's canonical rotation (the smallest of its
    three rotations' codes, as the smallest site leads), and the position of the
    triple's first site in that rotation."""
    triple_codes(triples[:0], v)  # the overflow check
    return _rotation_codes(np.asarray(triples, np.int64), v)


@njit(cache=True, nogil=True)
def _rotation_codes(t, v):
    code = np.empty(len(t), np.int64)
    corner = np.empty(len(t), np.int64)
    for r in range(len(t)):
        a, b, c = t[r, 0], t[r, 1], t[r, 2]
        ca, cb, cc = (a * v + b) * v + c, (b * v + c) * v + a, (c * v + a) * v + b
        m = min(min(ca, cb), cc)
        code[r] = m
        corner[r] = 0 if m == ca else (2 if m == cb else 1)
    return code, corner


def group_sort(group, key, local=False):
    """The permutation np.lexsort((key, group)) gives (stable: by group, then key,
    then position; keys finite). ``local``: the groups are site numbers in the spatial
    order, whose rows lie near each other: a counting sort by group, then each group's
    few rows by key (the 10^6 partition's corners: 0.45 s -> 0.14 s; groups in input order scatter,
    and there it took twice as long as the packed sort). Else one sort of packed 64-bit
    words: group, key quantized to the bits left, position; rows whose group and
    quantized key collide are put in exact order afterwards (there are few)."""
    m = len(group)
    if m < 2:
        return np.arange(m)
    group = np.asarray(group, np.int64)
    if local and group.min() >= 0 and group.max() < 2 * m:
        return _counting_group_sort(group, np.asarray(key), int(group.max()) + 1)
    g_bits = max(int(group.max()).bit_length(), 1)
    i_bits = max((m - 1).bit_length(), 1)
    if g_bits + i_bits > 63 or group.min() < 0:
        return np.lexsort((key, group))
    q_bits = max(63 - g_bits - i_bits, 0)
    lo, hi = float(np.min(key)), float(np.max(key))
    scale = ((1 << q_bits) - 1) / (hi - lo) if hi > lo and np.isfinite(hi - lo) else 0.0
    # floor of a monotone float map: key order is kept, equal keys stay equal
    q = np.minimum(((np.asarray(key, float) - lo) * scale).astype(np.int64), (1 << q_bits) - 1)
    packed = np.sort((group << (q_bits + i_bits)) | (q << i_bits) | np.arange(m))
    order = packed & ((1 << i_bits) - 1)
    if hi == lo:  # one key: position order within a group is the answer
        return order
    top = packed >> i_bits  # (group, q)
    same = top[1:] == top[:-1]
    if same.any():
        # a run of equal (group, q) is in position order: right unless its keys differ
        sk = np.asarray(key)[order]
        run = np.concatenate([[0], np.cumsum(~same)])
        bad = np.zeros(run[-1] + 1, bool)
        bad[run[1:][same & (sk[1:] != sk[:-1])]] = True
        at = np.flatnonzero(bad[run])
        if len(at):
            sub = order[at]
            order[at] = sub[np.lexsort((sub, key[sub], group[sub]))]
    return order


@njit(cache=True, nogil=True)
def _counting_group_sort(group, key, groups):
    indptr, order = counting_index(group, groups)  # by group, in position order
    for g in range(groups):
        lo, hi = indptr[g], indptr[g + 1]
        if hi - lo <= 32:  # insertion by key: stable, and quick on a few rows
            for p in range(lo + 1, hi):
                row = order[p]
                q = p
                while q > lo and key[order[q - 1]] > key[row]:
                    order[q] = order[q - 1]
                    q -= 1
                order[q] = row
        else:
            rows = order[lo:hi].copy()
            order[lo:hi] = rows[np.argsort(key[rows], kind="mergesort")]
    return order


@njit(cache=True, nogil=True)
def _corner_after(f):
    """Flat (triangle, corner) index 3 t + k -> 3 t + (k + 1) % 3 (a number, or an array)."""
    return f - f % 3 + (f + 1) % 3


@njit(cache=True, nogil=True)
def _corner_before(f):
    """Flat (triangle, corner) index 3 t + k -> 3 t + (k + 2) % 3 (a number, or an array)."""
    return f - f % 3 + (f + 2) % 3


MERGE_ULPS = 64  # a far circle's centre is known to its last bits only: merged within this many ulps too


def close_clusters(points, tol):
    """Labels of points closer than tol, or than MERGE_ULPS ulps of their coordinates
    (connected components). A co-circular vertex 1e6 out is computed by its discs a few
    ulps (1e-10) apart, above any tolerance of the input's size; merging there moves the
    polygon's corners by that times r / t only."""
    if len(points) < 2:
        return np.zeros(len(points), np.int64)
    mag = np.abs(points).max(axis=1)
    own = MERGE_ULPS * np.finfo(float).eps * mag
    if len(points) <= BRUTE_CLUSTERS:  # the usual few ties: every pair, and no scipy start-up (0.3 s)
        dist = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)
        near = dist <= np.maximum(tol, np.maximum(own[:, None], own[None, :]))
        return _components(len(points), *np.nonzero(np.triu(near, 1)))
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pairs = cKDTree(points).query_pairs(max(tol, float(own.max())), output_type="ndarray")
    if len(pairs):
        dist = np.linalg.norm(points[pairs[:, 0]] - points[pairs[:, 1]], axis=1)
        pairs = pairs[dist <= np.maximum(tol, np.maximum(own[pairs[:, 0]], own[pairs[:, 1]]))]
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(points),) * 2)
    return connected_components(g, directed=False)[1].astype(np.int64)


BRUTE_CLUSTERS = 1024  # points below which close_clusters compares every pair


def _components(m, i, j):
    """Connected components of m points joined by the pairs (i, j), numbered in the order
    of their smallest point (as scipy's connected_components)."""
    label = np.arange(m)
    while True:
        new = label.copy()
        low = np.minimum(label[i], label[j])
        np.minimum.at(new, i, low)
        np.minimum.at(new, j, low)
        new = new[new]  # (each point to its label's label: halves the paths)
        if np.array_equal(new, label):
            return np.unique(label, return_inverse=True)[1].astype(np.int64)
        label = new


def _three_side_vertices(sites):
    """Circles tangent to three box sides (no disc walks find these)."""
    n = sites.n_discs
    out_s, out_x, out_t = [], [], []
    for drop in range(4):
        w = [q for q in range(4) if q != drop]
        A = np.array([[*sites.normals[q], -1.0] for q in w])
        b = sites.offsets[w]
        if abs(np.linalg.det(A)) < 1e-12:
            continue
        x, y, t = np.linalg.solve(A, b)
        p = np.array([x, y])
        if t < 0:
            continue
        if sites.normals[drop] @ p - sites.offsets[drop] < t * (1 - 1e-12):
            continue
        if n and np.min(np.linalg.norm(sites.centres - p, axis=1) - sites.radii) < t * (1 - 1e-12):
            continue
        tri = np.array([n + q for q in w])
        u = -sites.normals[w]
        if (u[1, 0] - u[0, 0]) * (u[2, 1] - u[0, 1]) - (u[1, 1] - u[0, 1]) * (u[2, 0] - u[0, 0]) < 0:
            tri = tri[[0, 2, 1]]
        out_s.append(tri)
        out_x.append(p)
        out_t.append(t)
    return (np.array(out_s, np.int64).reshape(-1, 3), np.array(out_x).reshape(-1, 2), np.array(out_t))


def _touch_angle(sites, x, site):
    u = sites.project(x, site) - x
    return np.arctan2(u[..., 1], u[..., 0])


def _plain_vertices(triples, ties, v):
    """The rows that are their vertex's one plain row (a bool per row): found by the
    vertex's smallest site (so the row is its canonical triple), at no co-circular tie in
    any finder's walk, not found twice. The walks confirmed every vertex by all its discs,
    so these need no grouping; ties and repeats are grouped by their triple code."""
    own = np.flatnonzero((triples[:, 0] < triples[:, 1]) & (triples[:, 0] < triples[:, 2]))
    codes = triple_codes(triples[own], v)
    plain = np.ones(len(own), bool)
    if ties.any():
        plain &= ~np.isin(codes, rotation_codes(triples[ties], v)[0])
    srt = np.sort(codes)
    repeated = srt[1:][srt[1:] == srt[:-1]]
    if len(repeated):
        plain &= ~np.isin(codes, repeated)
    mask = np.zeros(len(triples), bool)
    mask[own[plain]] = True
    return mask


def assemble_triangles(sites, res, label) -> dict:
    v = sites.n_sites
    triples, xs, ts = res.vertex_sites, res.vertex_x, res.vertex_t
    if sites.box is not None:
        s3, x3, t3 = _three_side_vertices(sites)
        triples, xs, ts = np.concatenate([triples, s3]), np.concatenate([xs, x3]), np.concatenate([ts, t3])
    ties = res.vertex_tie
    if sites.box is not None:
        ties = np.concatenate([ties, np.ones(len(s3), bool)])  # cheap: at most four
    plain = _plain_vertices(triples, ties, v)
    plain_s, plain_x, plain_t = triples[plain], xs[plain], ts[plain]
    rest = ~plain & (ties | (triples[:, 0] < triples[:, 1]) & (triples[:, 0] < triples[:, 2]))
    triples, xs, ts, ties = triples[rest], xs[rest], ts[rest], ties[rest]
    tri = canonical_triples(triples)
    codes = triple_codes(tri, v)
    order = np.argsort(codes, kind="stable")
    new_key = np.r_[True, codes[order][1:] != codes[order][:-1]] if len(codes) else np.zeros(0, bool)
    first = order[new_key]
    uniq = codes[first]
    inverse = np.empty(len(codes), np.int64)
    inverse[order] = np.cumsum(new_key) - 1
    tie_u = np.zeros(len(uniq), bool)
    tie_u[inverse[ties]] = True
    count = np.bincount(inverse, minlength=len(uniq)).astype(float)
    centre = np.stack([np.bincount(inverse, xs[:, 0], len(uniq)), np.bincount(inverse, xs[:, 1], len(uniq))], 1) / count[:, None]
    radius = np.bincount(inverse, ts, len(uniq)) / count
    tsites = tri[first]
    split = np.full(len(uniq), -1)
    split_lists = []
    # co-circular sites: vertices that coincide are one polygon, fanned from its smallest site
    cand = np.flatnonzero(tie_u)
    cluster = np.full(len(uniq), -1)
    cluster[cand] = close_clusters(centre[cand], merge_tolerance(sites))
    sizes = np.bincount(cluster[cand], minlength=1) if len(cand) else np.zeros(1, int)
    merged = cand[sizes[cluster[cand]] > 1] if len(cand) else cand
    if len(merged):
        keep = np.ones(len(uniq), bool)
        keep[merged] = False
        new_s, new_c, new_r, new_split = [tsites[keep]], [centre[keep]], [radius[keep]], [split[keep]]
        order = np.argsort(cluster[merged], kind="stable")
        groups = np.split(merged[order], np.flatnonzero(np.diff(cluster[merged][order])) + 1)
        for members in groups:
            poly = np.unique(tsites[members])
            c = centre[members].mean(axis=0)
            r = radius[members].mean()
            ang = _touch_angle(sites, np.broadcast_to(c, (len(poly), 2)), poly)
            poly = poly[np.argsort(ang)]
            poly = np.roll(poly, -int(np.argmin(label[poly])))  # fan from the smallest input index
            fan = np.stack([np.full(len(poly) - 2, poly[0]), poly[1:-1], poly[2:]], 1)
            new_s.append(fan)
            new_c.append(np.broadcast_to(c, (len(fan), 2)))
            new_r.append(np.full(len(fan), r))
            new_split.append(np.full(len(fan), len(split_lists) if len(poly) > 3 else -1))
            if len(poly) > 3:  # a split polygon: its id is its place in split_lists
                split_lists.append(poly)
        tsites, centre, radius, split = (np.concatenate(a) for a in (new_s, new_c, new_r, new_split))
    tsites, centre = np.concatenate([plain_s, tsites.reshape(-1, 3)]), np.concatenate([plain_x, centre.reshape(-1, 2)])
    radius, split = np.concatenate([plain_t, radius]), np.concatenate([np.full(len(plain_s), -1), split])
    points = sites.project(centre[:, None, :], tsites)
    indptr = np.concatenate([[0], np.cumsum([len(p) for p in split_lists])]).astype(np.int64)
    flat = np.concatenate(split_lists).astype(np.int64) if split_lists else np.zeros(0, np.int64)
    return dict(triangle_sites=tsites.astype(np.int64), triangle_points=points, triangle_center=centre,
                triangle_radius=radius, triangle_split=split.astype(np.int64),
                split_sites_indptr=indptr, split_sites=flat)


# ---------------------------------------------------------------- channels

@njit(cache=True, nogil=True, inline="always")
def _preferred(a, b, n, label):
    """The channel is kept from site a if a is its first site: discs before sides, then smaller input index."""
    return (a < n and b >= n) or ((a < n) == (b < n) and label[a] < label[b])


@njit(cache=True, nogil=True)
def _preferred_rows(a, b, n, label):
    out = np.empty(len(a), np.bool_)
    for r in range(len(a)):
        out[r] = _preferred(a[r], b[r], n, label)
    return out


@njit(cache=True, nogil=True)
def _successors(site, order, n):
    """In the sorted (site, parameter) order of the (triangle, corner)s: each one's
    successor around its site (cyclic), and whether the two are joined by a channel
    (the site after the first is the site before the second; a box side's last
    corner is not joined to its first)."""
    m = len(order)
    succ = np.empty(m, np.int64)
    joined = np.empty(m, np.bool_)
    start = 0
    while start < m:
        s = site[order[start]]
        stop = start + 1
        while stop < m and site[order[stop]] == s:
            stop += 1
        for p in range(start, stop):
            q = p + 1 if p + 1 < stop else start
            succ[p] = q
            # the site after p's (before it in its triangle) is the site before q's (after it)
            same = site[_corner_before(order[p])] == site[_corner_after(order[q])]
            joined[p] = same and not (q == start and s >= n)
        start = stop
    return succ, joined


@njit(cache=True, nogil=True)
def _finite_channels(site, order, succ, joined, param_s, touch, n, label, extra):
    """The joined pairs whose channel is kept from this site (see _preferred): sites,
    end triangles, parameter range and corners, in arrays with ``extra`` rows left
    at the end (the open channels'); the channel at each triangle side (3 t + k:
    corners k, k + 1), and whether a side was claimed twice."""
    m = len(order)
    keep = np.zeros(m, np.bool_)
    count = 0
    for p in range(m):
        if joined[p]:
            if _preferred(site[order[p]], site[_corner_before(order[p])], n, label):
                keep[p] = True
                count += 1
    rows = count + extra
    sites_ = np.empty((rows, 2), np.int64)
    tri = np.empty((rows, 2), np.int64)
    rng = np.empty((rows, 2))
    corners = np.empty((rows, 4, 2))
    tri_ch = np.full(len(site), -1, np.int64)
    twice = False
    c = 0
    for p in range(m):
        if not keep[p]:
            continue
        q = succ[p]
        f0, f1 = order[p], order[q]  # a's corner at both ends
        b0, b1 = _corner_before(f0), _corner_after(f1)  # b's corner in t0 (before a), in t1 (after a)
        a = site[f0]
        sites_[c, 0] = a
        sites_[c, 1] = site[b0]
        tri[c, 0] = f0 // 3
        tri[c, 1] = f1 // 3
        lo, hi = param_s[p], param_s[q]
        rng[c, 0] = lo
        rng[c, 1] = lo + (hi - lo) % TWO_PI if a < n else hi
        for k, g in enumerate((f0, f1, b1, b0)):
            corners[c, k, 0] = touch[g, 0]
            corners[c, k, 1] = touch[g, 1]
        for side in (b0, f1):  # the triangle sides it ends at
            twice |= tri_ch[side] >= 0
            tri_ch[side] = c
        c += 1
    return sites_, tri, rng, corners, tri_ch, twice


def assemble_channels(sites, tri, hull, events, label) -> dict:
    n = sites.n_discs
    ts, pts, cen = tri["triangle_sites"], tri["triangle_points"], tri["triangle_center"]
    T = len(ts)
    # every (triangle, corner), flat (3 t + corner): its site (the sites before and after it are
    # those of _corner_after and _corner_before: counterclockwise around the circle)
    site = ts.reshape(-1)
    touch = pts.reshape(-1, 2)
    param = sites.parameter(touch, site)
    order = group_sort(site, param, local=True)
    site_s, param_s = site[order], param[order]
    same = np.flatnonzero((site_s[1:] == site_s[:-1]) & (param_s[1:] == param_s[:-1]))
    if len(same):
        # ties at one point (a fanned polygon): by the previous site's touching point around the centre
        run = np.unique(np.concatenate([same, same + 1]))
        sub = order[run]
        c = cen[sub // 3]
        u_self, u_prev = touch[sub] - c, touch[_corner_after(sub)] - c
        tie = np.mod(np.arctan2(u_prev[:, 1], u_prev[:, 0]) - np.arctan2(u_self[:, 1], u_self[:, 0]), TWO_PI)
        order[run] = sub[np.lexsort((tie, param[sub], site[sub]))]
        site_s, param_s = site[order], param[order]
    del param
    succ, joined = _successors(site, order, n)
    # an unbounded cell: where its edge leaves to infinity, the two triangles are not joined
    for i, ang in zip(events.hull_sites[events.hull_kind > 0, 0], events.hull_angle[events.hull_kind > 0]):
        lo, hi = np.searchsorted(site_s, i), np.searchsorted(site_s, i, side="right")
        if hi > lo:
            k = lo + (np.searchsorted(param_s[lo:hi], np.angle(np.exp(1j * ang))) - 1) % (hi - lo)
            joined[k] = False
    # an open end: a hull end (discs) or a box corner (sides)
    o = np.flatnonzero(~joined)
    f, fs = order[o], order[succ[o]]
    a, e, p_ = site[f], site[_corner_before(f)], site[_corner_after(fs)]
    alpha_o, beta_o = param_s[o], np.empty(len(o))
    alpha_i, beta_i = np.empty(len(o)), param_s[succ[o]]
    disc = a < n
    if disc.any():
        phi, w = positive_arc(*sinusoids(sites, a[disc], e[disc]))
        beta_o[disc] = alpha_o[disc] + np.mod(phi + w - alpha_o[disc], TWO_PI)
        phi, w = positive_arc(*sinusoids(sites, a[disc], p_[disc]))
        alpha_i[disc] = phi - w
        beta_i[disc] = alpha_i[disc] + np.mod(beta_i[disc] - alpha_i[disc], TWO_PI)
    if (~disc).any():
        seg = sites.side_segments()[a[~disc] - n]
        nrm = sites.normals[a[~disc] - n]
        tau = np.stack([-nrm[:, 1], nrm[:, 0]], 1)
        beta_o[~disc] = np.einsum("ij,ij->i", seg[:, 0], tau)  # the corner where the side starts
        alpha_i[~disc] = np.einsum("ij,ij->i", seg[:, 1], tau)
    rows = [(a, e, f // 3, np.full(len(o), -1), alpha_o, beta_o),
            (a, p_, np.full(len(o), -1), fs // 3, alpha_i, beta_i)]  # (a, b, t0, t1, alpha, beta)
    ca, cb, c0, c1, al, be = (np.concatenate(x) for x in zip(*rows))
    mine = _preferred_rows(ca, cb, n, label)
    agree = _twins_agree(order, succ, joined)
    ca, cb, c0, c1, al, be = ca[mine], cb[mine], c0[mine], c1[mine], al[mine], be[mine]
    # channels with no triangle at all: both ends on the hull (collinear discs, N = 2)
    if hull is not None and len(hull.sites) > 1:
        s = hull.sites
        hp = np.sort(np.stack([s, np.roll(s, -1)], 1), axis=1)
        hp = hp[hp[:, 0] != hp[:, 1]]
        open_ends = np.concatenate([np.sort(np.stack([ca, cb], 1)[c0 < 0], axis=1),
                                    np.sort(np.stack([ca, cb], 1)[c1 < 0], axis=1)])
        left = _multiset_minus(hp, open_ends)
        pairs, cnt = np.unique(left, axis=0, return_counts=True) if len(left) else (np.zeros((0, 2), int), np.zeros(0, int))
        if np.any(cnt % 2):
            agree = False
        fa = np.repeat(pairs[:, 0], cnt // 2)
        fb = np.repeat(pairs[:, 1], cnt // 2)
        swap = label[fa] > label[fb]  # the first site is the smaller input index
        fa, fb = np.where(swap, fb, fa), np.where(swap, fa, fb)
        if len(fa):
            phi, w = positive_arc(*sinusoids(sites, fa, fb))
            ca, cb = np.concatenate([ca, fa]), np.concatenate([cb, fb])
            c0, c1 = np.concatenate([c0, -np.ones(len(fa), int)]), np.concatenate([c1, -np.ones(len(fa), int)])
            al, be = np.concatenate([al, phi - w]), np.concatenate([be, phi + w])
    # finite channels, from their preferred site: a at corner p of t0 (b after it), at p' of t1 (b before it);
    # then the open ones in the rows left at the end
    channel_sites, channel_triangles, channel_range, corners, tri_ch, twice = _finite_channels(
        site, order, succ, joined, param_s, touch, n, label, len(ca))
    F = len(channel_sites) - len(ca)
    channel_sites[F:] = np.stack([ca, cb], 1)
    channel_triangles[F:] = np.stack([c0, c1], 1)
    channel_range[F:] = np.stack([al, be], 1)
    corners[F:] = _channel_corners(sites, ts, pts, ca, cb, c0, c1, al, be)
    # which side of each end triangle an open channel is
    slots, owner = [], []
    for end in (c0, c1):
        has = np.flatnonzero(end >= 0)
        t = end[has]
        s3 = ts[t]
        side_ok = ((s3 == ca[has, None]) & (np.roll(s3, -1, axis=1) == cb[has, None])) | \
                  ((s3 == cb[has, None]) & (np.roll(s3, -1, axis=1) == ca[has, None]))
        slots.append(3 * t + np.argmax(side_ok, axis=1))
        owner.append(F + has)
    slots, owner = np.concatenate(slots), np.concatenate(owner)
    twice = twice or bool(np.any(tri_ch[slots] >= 0)) or len(np.unique(slots)) < len(slots)
    tri_ch[slots] = owner
    consistent = bool(agree and not twice)
    return dict(channel_sites=channel_sites, channel_triangles=channel_triangles,
                channel_range=channel_range, channel_corners=corners, triangle_channels=tri_ch.reshape(T, 3),
                consistent=consistent)


def _channel_corners(sites, ts, pts, ca, cb, c0, c1, al, be):
    """J(alpha,0), J(beta,0), J(beta,1), J(alpha,1): at a triangle end these are
    that triangle's touching points (shared exactly); open ends are evaluated."""
    corners = np.empty((len(ca), 4, 2))
    for end, (ka, kb), s in ((c0, (0, 3), al), (c1, (1, 2), be)):
        t = np.flatnonzero(end >= 0)
        tri = ts[end[t]]
        ia = np.argmax(tri == ca[t, None], axis=1)
        ib = np.argmax(tri == cb[t, None], axis=1)
        corners[t, ka] = pts[end[t], ia]
        corners[t, kb] = pts[end[t], ib]
        o = np.flatnonzero(end < 0)
        if len(o):
            corners[o, ka], corners[o, kb] = channel_points(sites, ca[o], cb[o], s[o])
    return corners


@njit(cache=True, nogil=True)
def _twins_agree(order, succ, joined) -> bool:
    """Both sites of every channel see it: the pair (T_a -> T_b) around site s
    with edge site e must be the pair (T_b -> T_a) around e, and an open end
    around s an open end around e (checked by position, no sorting).
    ``order``: the flat (triangle, corner) index 3 t + k at each sorted position."""
    m = len(order)
    at = np.empty(m, np.int64)
    pred = np.empty(m, np.int64)
    for p in range(m):
        at[order[p]] = p  # sorted position of each (triangle, corner)
        pred[succ[p]] = p
    for p in range(m):
        # e is the corner k + 2 of s in T_a and k + 1 of s in T_b
        fa, fb = order[p], order[succ[p]]
        e_in_a, e_in_b = at[_corner_before(fa)], at[_corner_after(fb)]
        if joined[p]:
            if succ[e_in_b] != e_in_a or not joined[e_in_b]:
                return False
        elif joined[pred[e_in_a]] or joined[e_in_b]:
            return False
    return True


def _multiset_minus(a, b):
    """Rows of a minus rows of b, as multisets (both (k, 2) int)."""
    if not len(b):
        return a
    ua, ca_ = np.unique(a, axis=0, return_counts=True) if len(a) else (np.zeros((0, 2), int), np.zeros(0, int))
    ub, cb_ = np.unique(b, axis=0, return_counts=True)
    out = []
    bmap = {tuple(r): c for r, c in zip(ub.tolist(), cb_.tolist())}
    for r, c in zip(ua.tolist(), ca_.tolist()):
        left = c - bmap.get(tuple(r), 0)
        out += [r] * max(left, 0)
    return np.array(out, dtype=np.int64).reshape(-1, 2)
