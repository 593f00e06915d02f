"""Standard strut lengths on the surface: the particles move within the surface (and their
constraints) until the struts take their class's length.

**Where a particle may go.**  Each particle of the solved part gets a chart of the surface around
where it was grown: a frame (T1, T2, N) and a height function
``h(u, v) = a1 u + a2 v + A u^2/2 + B u v + C v^2/2`` fitted by least squares to its 2-ring (and
the 2-ring's mirror images across the mirrors it touches, so a chart near a mirror sees the surface
on both sides), and moves as ``x = x0 + u T1 + v T2 + (h(u, v) + w) N``:

- a free particle: (u, v) in its tangent plane, N its vertex normal;
- a mirror particle: u along its boundary curve only (T1 = the curve's tangent, T2 the mirror's
  normal, N the surface normal in the mirror; h even in v), so it stays in its mirror;
- a particle on a straight line of the surface (P's b-c): u along the line, h = 0;
- fixed particles and those where a segment crosses the surface: not at all.

``w``, the distance from the grown surface along N, is a variable only when a surface tolerance
is allowed; it is penalized and clamped to that tolerance.  With none (the default) the particles
stay on the fitted surface, whose error at the tiny moves involved (a few per cent of an edge) is
third order: measured against the unrationalized net's own triangles, 1e-7 a.

**The half-turn.**  The soap mode's P state is the triangle b-c-d's particles followed by their
images under the half-turn about b-c (soap.HalfTurnUnfold); only the first part has variables, the
images are moved by the same rotation, so the symmetry stays exact.

**The fit.**  Levenberg-Marquardt on the relative length residuals ``(l - L_c)/L_c`` of the patch's
springs, each weighted by the module struts it stands for (48, or 24 on a mirror), with a Cauchy
loss of scale ``tolerance`` (IRLS) so that the struts that cannot reach a class (at the corners and
the irregular vertices) give up instead of pulling the rest off their length.  The normal
equations are sparse (one row per spring, at most six columns), solved by SuperLU.  Between rounds
the classes are chosen again on the current lengths (classes.coverage_classes) and each spring
aims at its nearest class.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..cells import FACE, FREE, SEGMENT
from ..shape import cross3, total_area, vertex_normals
from .classes import LengthClasses, coverage_classes, nearest_class, weighted_share_within

ITERATIONS = 6  # LM steps per class choice
FOLD_COS = 0.5

# the Cauchy loss's scale, relative to the tolerance: wide in the first round (every strut pulls
# towards its class), narrowing by DECAY per round to FINAL_SCALE (the struts that cannot reach a
# class give up); measured on default P, K = 6: one fixed scale of 1-3 gives 88 % within +-1 %, the
# schedule 93-94 %
START_SCALE, DECAY, FINAL_SCALE = 10.0, 0.7, 1.5
ROUNDS = 12  # a step may not turn a triangle's normal by more than 60 degrees


@dataclass
class Rationalized:
    positions: np.ndarray  # (n, 3) the whole patch, moved
    classes: LengthClasses  # the standard lengths
    lengths: np.ndarray  # (S,) patch spring lengths after
    lengths_before: np.ndarray
    spring_class: np.ndarray  # (S,) nearest class
    deviation: np.ndarray  # (S,) relative to that class's length
    weights: np.ndarray  # (S,) module struts per patch spring
    tolerance: float
    figures: dict = field(default_factory=dict)

    @property
    def special(self) -> np.ndarray:
        return np.abs(self.deviation) > self.tolerance


@dataclass(frozen=True)
class Solved:
    """Which particles carry variables: the solved part, and where every particle of the whole
    patch comes from (``owner``, under ``rotation`` + ``shift``)."""
    count: int  # particles with variables (the first ``count`` rows of the state)
    owner: np.ndarray  # (n,) the solved particle each whole-patch particle is a copy of
    image: np.ndarray  # (n,) bool: a half-turn image
    rotation: np.ndarray  # (3, 3)
    shift: np.ndarray  # (3,) scene units


def solved_part(state, unfold=None) -> Solved:
    """The whole patch as one part, or (``unfold``: soap.HalfTurnUnfold built for this state) the
    half and its images."""
    n = state.particle_count
    if unfold is None or unfold.topology is None:
        return Solved(n, np.arange(n), np.zeros(n, bool), np.eye(3), np.zeros(3))
    image = unfold.topology["image"]
    half = n - len(image)
    owner = np.concatenate([np.arange(half), image])
    flag = np.zeros(n, bool)
    flag[half:] = True
    return Solved(half, owner, flag, unfold.rotation, unfold.shift)


class SurfaceCharts:
    """Every solved particle's chart (see the module docstring) and its variables."""

    def __init__(self, geometry, state, solved: Solved, surface_tolerance: float):
        X, kind, cid = state.positions, state.kind, state.constraint
        n, count = state.particle_count, solved.count
        self.x0 = X[:count].copy()
        normals = vertex_normals(X, state.triangles)
        d, t = geometry.directions(normals, kind, cid)
        kind_s, cid_s = kind[:count], cid[:count]
        free = kind_s == FREE
        face = kind_s == FACE
        line = (kind_s == SEGMENT) & geometry.surface_line[np.maximum(cid_s, 0)]
        N = np.zeros((count, 3))
        T1 = np.zeros((count, 3))
        T2 = np.zeros((count, 3))
        N[free] = normals[:count][free]
        helper = np.where(np.abs(N[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
        T1[free] = _unit(cross3(N[free], helper[free]))
        T2[free] = cross3(N[free], T1[free])
        N[face] = d[:count][face]
        T1[face] = t[:count][face]
        T2[face] = geometry.face_normals[cid_s[face]]
        T1[line] = t[:count][line]
        self.N, self.T1, self.T2 = N, T1, T2
        self.coef = np.zeros((count, 5))  # a1, a2, A, B, C
        fit = np.flatnonzero(free | face)
        self.coef[fit] = _fit_heights(geometry, state, fit, N, T1, T2, face)
        # the variables: u for every moving particle, v for free ones, w where a tolerance allows
        has_w = (free | face) & (surface_tolerance > 0)
        has = np.stack([free | face | line, free, has_w], axis=1)
        self.dof = np.full((count, 3), -1, np.int64)
        self.dof[has] = np.arange(int(has.sum()))
        self.m = int(has.sum())
        self.w_dofs = self.dof[has_w, 2]
        self.surface_tolerance = float(surface_tolerance)

    def heights(self, points: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Signed distances of ``points`` (in the solved part's frame) above the charts ``rows``
        along their normals (0 for particles without a chart: they stay on their line or point)."""
        rel = points - self.x0[rows]
        u, v, n = (np.einsum("ij,ij->i", rel, F[rows]) for F in (self.T1, self.T2, self.N))
        a1, a2, A, B, C = self.coef[rows].T
        return n - (a1 * u + a2 * v + 0.5 * A * u * u + B * u * v + 0.5 * C * v * v)

    def positions(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(positions of the solved particles, their derivatives (count, 3, 3) along u, v, w)."""
        u, v, w = (np.where(self.dof[:, k] >= 0, q[np.maximum(self.dof[:, k], 0)], 0.0) for k in range(3))
        a1, a2, A, B, C = self.coef.T
        h = a1 * u + a2 * v + 0.5 * A * u * u + B * u * v + 0.5 * C * v * v
        hu, hv = a1 + A * u + B * v, a2 + B * u + C * v
        N = self.N
        x = self.x0 + u[:, None] * self.T1 + v[:, None] * self.T2 + (h + w)[:, None] * N
        D = np.stack([self.T1 + hu[:, None] * N, self.T2 + hv[:, None] * N, N], axis=1)
        return x, D


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=1)[:, None]


def _fit_heights(geometry, state, rows, N, T1, T2, face):
    """Least-squares heights over each particle's 2-ring and its mirror images (module docstring)."""
    import scipy.sparse as sp

    X, n = state.positions, state.particle_count
    S = state.springs
    A = sp.coo_matrix((np.ones(2 * len(S)), (np.r_[S[:, 0], S[:, 1]], np.r_[S[:, 1], S[:, 0]])), shape=(n, n)).tocsr()
    A = A + sp.identity(n, format="csr")
    ring = (A @ A)[rows].tocoo()
    i, j = rows[ring.row], ring.col
    keep = i != j
    i, j = i[keep], j[keep]
    points = X[j]
    mirror_faces = [f for f in range(geometry.face_count) if (geometry.mirror_bits >> f) & 1]
    touched = np.zeros(len(X), np.int64)
    np.bitwise_or.at(touched, i, state.on_faces[j] & geometry.mirror_bits)
    pi, pp = [i], [points]
    offsets = geometry.constraints.offsets
    for f in mirror_faces:
        sel = (touched[i] >> f) & 1 == 1
        fn = geometry.face_normals[f]
        p = points[sel]
        pi.append(i[sel])
        pp.append(p - 2.0 * ((p @ fn) - offsets[f])[:, None] * fn)
    i, p = np.concatenate(pi), np.concatenate(pp)
    rel = p - X[i]
    u, v, hgt = (np.einsum("ij,ij->i", rel, F[i]) for F in (T1, T2, N))
    scale = np.sqrt(np.bincount(i, u * u + v * v, minlength=n) / np.maximum(np.bincount(i, minlength=n), 1))
    s = scale[i]
    su, sv = u / s, v / s
    phi = np.stack([su, sv, 0.5 * su * su, su * sv, 0.5 * sv * sv], axis=1)
    slot = np.searchsorted(rows, i)
    # a mirror particle's surface is even in v (its image is the surface too): no v, no u v
    phi[face[rows[slot]]] *= [1.0, 0.0, 1.0, 0.0, 1.0]
    M = np.zeros((len(rows), 5, 5))
    b = np.zeros((len(rows), 5))
    for r in range(5):
        b[:, r] = np.bincount(slot, phi[:, r] * hgt, minlength=len(rows))
        for c in range(5):
            M[:, r, c] = np.bincount(slot, phi[:, r] * phi[:, c], minlength=len(rows))
    M += 1e-12 * np.eye(5)  # the unused columns of mirror charts
    coef = np.linalg.solve(M, b[:, :, None])[:, :, 0]
    sc = scale[rows][:, None]
    return coef / np.concatenate([sc, sc, sc * sc, sc * sc, sc * sc], axis=1)


class LengthFit:
    """Levenberg-Marquardt on the weighted, robust relative length residuals (module docstring)."""

    def __init__(self, charts: SurfaceCharts, solved: Solved, springs: np.ndarray, triangles: np.ndarray,
                 weights: np.ndarray, scale: float):
        self.charts, self.solved, self.springs, self.triangles = charts, solved, springs, triangles
        self.weights = weights / weights.sum()
        self.scale = float(scale)  # of the Cauchy loss, relative
        owner = solved.owner
        self.cols = charts.dof[owner]  # (n, 3) the variables each whole-patch particle moves with
        self.q = np.zeros(charts.m)

    def whole(self, q):
        x, D = self.charts.positions(q)
        s = self.solved
        X = x[s.owner]
        Dw = D[s.owner]
        if s.image.any():
            X[s.image] = X[s.image] @ s.rotation.T + s.shift
            Dw[s.image] = Dw[s.image] @ s.rotation.T
        return X, Dw

    def _penalty(self, q):
        c = self.charts
        if not len(c.w_dofs):
            return 0.0
        return float(((q[c.w_dofs] / c.surface_tolerance) ** 2).sum()) * 1e-6

    def cost(self, X, target, q):
        e = X[self.springs[:, 1]] - X[self.springs[:, 0]]
        r = (np.sqrt(np.einsum("ij,ij->i", e, e)) - target) / target
        return float((self.weights * self.loss(r)[0]).sum()) + self._penalty(q)

    def loss(self, r):
        """(the Cauchy loss of each relative residual, its IRLS weight loss' / (2 r))."""
        c = self.scale
        return c * c * np.log1p((r / c) ** 2), 1.0 / (1.0 + (r / c) ** 2)

    def solve(self, target: np.ndarray, iterations: int, lam: float) -> float:
        import scipy.sparse as sp
        from scipy.sparse.linalg import splu

        c = self.charts
        m = c.m
        if m == 0:
            return lam
        S = self.springs
        X, Dw = self.whole(self.q)
        cost = self.cost(X, target, self.q)
        normals0 = _triangle_normals(X, self.triangles)
        for _ in range(iterations):
            e = X[S[:, 1]] - X[S[:, 0]]
            length = np.sqrt(np.einsum("ij,ij->i", e, e))
            unit = e / length[:, None]
            r = (length - target) / target
            irls = self.loss(r)[1]
            wt = self.weights * irls / target**2  # on the residual l - L
            # d l / d q = unit . (D_j - D_i) over each end's variables
            dj = np.einsum("ej,ekj->ek", unit, Dw[S[:, 1]])
            di = -np.einsum("ej,ekj->ek", unit, Dw[S[:, 0]])
            cols = np.concatenate([self.cols[S[:, 1]], self.cols[S[:, 0]]], axis=1)
            vals = np.concatenate([dj, di], axis=1)
            rows = np.repeat(np.arange(len(S)), 6).reshape(len(S), 6)
            ok = cols >= 0
            J = sp.csr_matrix((vals[ok], (rows[ok], cols[ok])), shape=(len(S), m))
            JW = J.T.multiply(wt[None, :]).tocsr()
            H = (JW @ J).tocsc()
            g = JW @ (length - target)
            if len(c.w_dofs):
                pen = np.zeros(m)
                pen[c.w_dofs] = 1e-6 / c.surface_tolerance**2
                H = H + sp.diags(pen, format="csc")
                g = g + pen * self.q
            diag = H.diagonal()
            floor = 1e-9 * float(diag.max())
            while True:
                A = (H + sp.diags(lam * diag + floor, format="csc")).tocsc()
                step = splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                            options=dict(SymmetricMode=True)).solve(-g)
                trial = self.q + step
                if len(c.w_dofs):
                    tol = c.surface_tolerance
                    trial[c.w_dofs] = np.clip(trial[c.w_dofs], -tol, tol)
                Xt, Dt = self.whole(trial)
                folded = (np.einsum("ij,ij->i", _triangle_normals(Xt, self.triangles), normals0) < FOLD_COS).any()
                new_cost = np.inf if folded else self.cost(Xt, target, trial)
                if new_cost < cost:
                    self.q, X, Dw, cost = trial, Xt, Dt, new_cost
                    lam = max(lam / 3.0, 1e-9)
                    break
                lam *= 10.0
                if lam > 1e8:
                    return lam
        return lam


def _triangle_normals(X, T):
    p = X[T]
    return _unit(cross3(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]))


def rationalize(geometry, state, weights: np.ndarray, k: int, tolerance: float, surface_tolerance: float = 0.0,
                unfold=None, rounds: int = ROUNDS, iterations: int = ITERATIONS) -> Rationalized:
    """Move the particles of ``state`` (the whole patch) so that its springs take ``k`` standard
    lengths; ``weights``: module struts per spring (struts.ModuleStruts.weights).  Tolerances are
    relative to the length (``tolerance``) and to the cube edge (``surface_tolerance``)."""
    size = geometry.constraints.size
    solved = solved_part(state, unfold)
    charts = SurfaceCharts(geometry, state, solved, surface_tolerance * size)
    fit = LengthFit(charts, solved, state.springs, state.triangles, np.asarray(weights, float), tolerance)
    S = state.springs

    def lengths_of(X):
        return np.linalg.norm(X[S[:, 1]] - X[S[:, 0]], axis=1)

    before = lengths_of(state.positions)
    lam = 1e-3
    for rnd in range(rounds):
        # graduated: a wide loss first (every strut pulls), narrowing to the tolerance
        fit.scale = tolerance * max(FINAL_SCALE, START_SCALE * DECAY**rnd)
        X, _ = fit.whole(fit.q)
        classes = coverage_classes(lengths_of(X), weights, k, tolerance)
        cls, _ = nearest_class(lengths_of(X), classes.nominal)
        lam = fit.solve(classes.nominal[cls], iterations, lam)
    X, _ = fit.whole(fit.q)
    positions = geometry.project(X, state.kind, state.constraint)
    after = lengths_of(positions)
    classes = coverage_classes(after, weights, k, tolerance)
    cls, dev = nearest_class(after, classes.nominal)
    w = np.asarray(weights, float)
    figures = dict(
        classes=int(len(classes.nominal)),
        tolerance=float(tolerance),
        share_within_tolerance=weighted_share_within(dev, w, tolerance),
        share_within_1pct=weighted_share_within(dev, w, 0.01),
        share_within_3pct=weighted_share_within(dev, w, 0.03),
        share_before_within_tolerance=coverage_classes(before, weights, k, tolerance).covered,
        worst_deviation=float(np.abs(dev).max()),
        area_change=total_area(positions, state.triangles) / total_area(state.positions, state.triangles) - 1.0,
        surface_distance_max_a=float(np.abs(chart_distance(charts, solved, state, positions)).max() / size),
        net_distance_max_a=float(net_distance(state.positions, state.triangles, positions).max() / size),
        largest_move_a=float(np.linalg.norm(positions - state.positions, axis=1).max() / size),
        surface_tolerance_a=float(surface_tolerance),
    )
    return Rationalized(positions, classes, after, before, cls, dev, w, float(tolerance), figures)


def chart_distance(charts: SurfaceCharts, solved: Solved, state, X: np.ndarray) -> np.ndarray:
    """Per particle, the distance of its new position from the unrationalized surface: its height
    above the chart of the grown particle nearest to it among itself and its neighbours (a chart
    other than its own wherever it moved closer to a neighbour)."""
    S = state.springs
    n = state.particle_count
    cand_p = np.concatenate([np.arange(n), S[:, 0], S[:, 1]])
    cand_q = np.concatenate([np.arange(n), S[:, 1], S[:, 0]])
    has_chart = (state.kind == FREE) | (state.kind == FACE)
    ok = has_chart[cand_q]
    cand_p, cand_q = cand_p[ok], cand_q[ok]
    gap = np.linalg.norm(X[cand_p] - state.positions[cand_q], axis=1)
    best = np.full(n, np.inf)
    np.minimum.at(best, cand_p, gap)
    first = np.flatnonzero(gap == best[cand_p])
    nearest = np.full(n, -1)
    nearest[cand_p[first[::-1]]] = cand_q[first[::-1]]
    out = np.zeros(n)
    sel = np.flatnonzero(nearest >= 0)
    q = nearest[sel]
    p = X[sel]
    img = solved.image[q]
    # into the solved part's frame: the half-turn is its own inverse
    p[img] = (p[img] - solved.shift) @ solved.rotation
    out[sel] = charts.heights(p, solved.owner[q])
    return out


def net_distance(X0: np.ndarray, T: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Per particle, the distance of its new position ``X`` from the unrationalized net's triangles
    (``X0``, ``T``) around where it was (its star and its neighbours'; no particle moves by more
    than a fraction of an edge).  A flat triangle misses the surface by up to about
    curvature * edge^2 / 8, so this bounds the distance from the surface only to that."""
    import scipy.sparse as sp

    n = len(X0)
    inc = sp.coo_matrix((np.ones(T.size), (T.ravel(), np.repeat(np.arange(len(T)), 3))), shape=(n, len(T))).tocsr()
    near = (inc @ inc.T @ inc).tocoo()  # particle -> triangles of its neighbours' stars
    p, t = near.row, near.col
    d = _point_triangle_distance(X[p], X0[T[t, 0]], X0[T[t, 1]], X0[T[t, 2]])
    out = np.full(n, np.inf)
    np.minimum.at(out, p, d)
    return out


def _point_triangle_distance(p, a, b, c):
    """Distances of points from triangles (rows), vectorized: the plane where the projection falls
    inside, else the nearest edge."""
    ab, ac = b - a, c - a
    nrm = cross3(ab, ac)
    nn = np.einsum("ij,ij->i", nrm, nrm)
    ap = p - a
    # barycentric coordinates of the projection
    w_b = np.einsum("ij,ij->i", cross3(ap, ac), nrm) / nn
    w_c = np.einsum("ij,ij->i", cross3(ab, ap), nrm) / nn
    inside = (w_b >= 0) & (w_c >= 0) & (w_b + w_c <= 1)
    plane = np.abs(np.einsum("ij,ij->i", ap, nrm)) / np.sqrt(nn)

    def seg(p, u, v):
        e = v - u
        s = np.clip(np.einsum("ij,ij->i", p - u, e) / np.einsum("ij,ij->i", e, e), 0.0, 1.0)
        q = u + s[:, None] * e - p
        return np.sqrt(np.einsum("ij,ij->i", q, q))

    edge = np.minimum(np.minimum(seg(p, a, b), seg(p, b, c)), seg(p, c, a))
    return np.where(inside, plane, edge)
