"""Standard strut lengths on the surface: the particles move within the surface (and their
constraints) until the struts take their class's length.

**The surface held.**  A reference net of the surface (core.product.reference.fine_reference: for a
soap net the cell's finest soap preset grown at the same size, the true minimal surface to about
2e-6 a; else the net itself).  Every round, each particle of the solved part gets a chart of the
reference where it is now: a frame (T1, T2, N) and a height function
``h(u, v) = a0 + a1 u + a2 v + A u^2/2 + B u v + C v^2/2`` fitted by least squares to the
reference's nearest particles (and their mirror images across the mirrors they lie on, so a chart
near a mirror sees the surface on both sides), and it moves as
``x = x0 + u T1 + v T2 + (h(u, v) + w) N``:

- a free particle: (u, v) in its tangent plane, N its vertex normal;
- a mirror particle: u along its boundary curve only (T1 = the curve's tangent, T2 the mirror's
  normal, N the surface normal in the mirror; h even in v), so it stays in its mirror;
- a particle on a straight line of the surface (P's b-c): u along the line, h = 0;
- fixed particles and those where a segment crosses the surface: not at all (the latter are put
  where the reference's particle on that segment is).

``w``, the distance from the reference along N, is a variable only when a surface tolerance is
allowed; it is penalized and clamped to that tolerance.  With none (the default) the particles
stay on the charts, whose error over the moves of one round (a few per cent of an edge) is third
order; the distance from the reference's triangles is measured and reported.

**The half-turn.**  The soap mode's P state is the triangle b-c-d's particles followed by their
images under the half-turn about b-c (soap.HalfTurnUnfold); only the first part has variables, the
images are moved by the same rotation, so the symmetry stays exact.

**The fit.**  Levenberg-Marquardt on the relative length residuals ``(l - L_c)/L_c`` of the patch's
springs, each weighted by the module struts it stands for (48, or 24 on a mirror inside the
module), with a Cauchy loss (IRLS) whose scale narrows round by round to the tolerance, so that
the struts that cannot reach a class (at the corners and the irregular vertices) give up instead
of pulling the rest off their length, though one given up is held within STRETCH of its grown
length by a hinge term; a second, "edge" term that is zero within EDGE tolerances of the class and
robust beyond keeps the struts just outside that band pulled into it after the first term has
given up on them (without it, narrowing to the tolerance cost the +-3 % share); a step that would
turn a triangle by more than 60 degrees is refused.
The normal equations are sparse (one row per spring, at most six columns), solved by SuperLU.
Between rounds the classes are chosen again on the current lengths (classes.coverage_classes) and
each spring aims at its nearest class; the windows they are chosen with start at SELECT_START
times the tolerance and narrow with the loss to the tolerance, so that the first rounds spread the
classes over the tails of the lengths (the extreme classes catch more of them) rather than
crowding them where the grown lengths are densest.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...model.cells import FACE, FREE, SEGMENT
from ...model.deadline import UNLIMITED, Deadline
from ...model.mesh import cross_rows, dot_rows, total_area, triangle_cross, vertex_normals
from .classes import LengthClasses, coverage_classes, nearest_class, weighted_share_within

ROUNDS = 16  # class choices, each with new charts
ITERATIONS = 6  # LM steps per round
FOLD_COS = 0.5  # a step may not turn a triangle's normal by more than 60 degrees
FIT_POINTS = 16  # reference particles a chart is fitted to (about the 2-ring of a net of the same spacing)
NEAREST_FOR_DISTANCE = 6  # reference particles whose triangles a distance is measured to
START_JITTER = 0.15  # random starts: moves in the surface of up to this fraction of the mean spring
# a strut given up by the loss may still not be stretched beyond STRETCH times its grown length, or
# shrunk below its inverse, without a quadratic cost of weight HOLD in log units: without it, P-fine
# had a strut shrunk to 3.5 % of its length (a collapsing triangle) and one stretched 2.4 times;
# with it every strut stays within 0.66-1.54 times its grown length, for 0.8 % of the +-1 % share
STRETCH, HOLD = 1.5, 1.0
W_PENALTY = 1e-6  # the weight of (w / surface tolerance)^2 against the (normalized) length loss

# the Cauchy loss's scale, relative to the tolerance: wide in the first round (every strut pulls
# towards its class), narrowing by DECAY per round to FINAL_SCALE (the struts that cannot reach a
# class give up); the class windows from SELECT_START tolerances, narrowing by DECAY to one; the
# edge term (module docstring) beyond EDGE tolerances, of scale EDGE_SCALE tolerances and weight
# EDGE_WEIGHT.  Measured on default P (2 349 particles), K = 6, share within +-1 % / +-3 %: windows
# of the tolerance, narrowing to 2: 89.6 / 96.6 %; windows from 2, narrowing to 2: 87.8 / 97.6 %, to
# 1.2: 92.6 / 97.2 %, to 1: 93.7 / 96.9 %; and the edge term (these): 91.6 / 97.9 % (on two
# neighbouring nets too, 90.9-91.2 / 96.7-98.1 %, where the first row gave 88.9-89.3 / 95.6-95.8 %).
# The coverage search asks for the +-T share alone and goes without the edge term (at 95 % within
# +-1 % it then needs K = 8, with it 9, as before these changes).
START_SCALE, DECAY, FINAL_SCALE = 10.0, 0.8, 1.0
SELECT_START = 2.0
SELECT_LIMIT = 0.75  # a window of relative half-width t spans (1 + t) / (1 - t): finite below 1
EDGE, EDGE_SCALE, EDGE_WEIGHT = 2.5, 2.0, 0.5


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


def solved_part(state, unfold, size: float) -> Solved:
    """The whole patch as one part (``unfold`` None), or (``unfold``: soap.HalfTurnUnfold built for
    this state) the half and its images; ``state`` at the cell's size ``size``."""
    n = state.particle_count
    if unfold is None or unfold.topology is None:
        return Solved(n, np.arange(n), np.zeros(n, bool), np.eye(3), np.zeros(3))
    image = unfold.topology["image"]
    half = n - len(image)
    owner = np.concatenate([np.arange(half), image])
    flag = np.zeros(n, bool)
    flag[half:] = True
    return Solved(half, owner, flag, unfold.rotation, unfold.shift * size)  # the engine's shift is in units of a


@dataclass(frozen=True)
class Reference:
    """The surface the particles are held on: a net of it (positions, triangles, mirror bits),
    finer than the one rationalized or the same."""
    positions: np.ndarray
    triangles: np.ndarray
    on_faces: np.ndarray
    name: str
    kind: np.ndarray | None = None  # with constraint: where the reference's segment particles are
    constraint: np.ndarray | None = None

    @property
    def tree(self):
        from scipy.spatial import cKDTree

        cached = self.__dict__.get("_tree")
        if cached is None:
            cached = cKDTree(self.positions)
            object.__setattr__(self, "_tree", cached)
        return cached


class SurfaceCharts:
    """Every solved particle's chart (see the module docstring) and its variables, anchored at the
    particles' current positions ``X`` (the whole patch)."""

    def __init__(self, geometry, state, X, solved: Solved, surface_tolerance: float, reference: Reference):
        kind, cid = state.kind, state.constraint
        count = solved.count
        self.x0 = X[:count].copy()
        normals = vertex_normals(X, state.triangles)
        d, t = geometry.directions(normals, kind, cid)
        kind_s, cid_s = kind[:count], cid[:count]
        free = kind_s == FREE
        face = kind_s == FACE
        line = kind_s == SEGMENT
        line[line] = geometry.surface_line[cid_s[line]]
        N = np.zeros((count, 3))
        T1 = np.zeros((count, 3))
        T2 = np.zeros((count, 3))
        N[free] = normals[:count][free]
        helper = np.where(np.abs(N[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
        T1[free] = _unit(cross_rows(N[free], helper[free]))
        T2[free] = cross_rows(N[free], T1[free])
        N[face] = d[:count][face]
        T1[face] = t[:count][face]
        T2[face] = geometry.face_normals[cid_s[face]]
        T1[line] = t[:count][line]
        self.N, self.T1, self.T2 = N, T1, T2
        self.coef = np.zeros((count, 6))  # a0, a1, a2, A, B, C
        fit = np.flatnonzero(free | face)
        self.coef[fit] = _fit_heights(geometry, reference, self.x0[fit], N[fit], T1[fit], T2[fit], face[fit])
        # the variables: u for every moving particle, v for free ones, w where a tolerance allows
        has_w = (free | face) & (surface_tolerance > 0)
        has = np.stack([free | face | line, free, has_w], axis=1)
        self.dof = np.full((count, 3), -1, np.int64)
        self.dof[has] = np.arange(int(has.sum()))
        self.m = int(has.sum())
        self.w_dofs = self.dof[has_w, 2]
        self.surface_tolerance = float(surface_tolerance)

    def positions(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(positions of the solved particles, their derivatives (count, 3, 3) along u, v, w)."""
        u, v, w = (np.where(self.dof[:, k] >= 0, q[np.maximum(self.dof[:, k], 0)], 0.0) for k in range(3))
        a0, a1, a2, A, B, C = self.coef.T
        h = a0 + a1 * u + a2 * v + 0.5 * A * u * u + B * u * v + 0.5 * C * v * v
        hu, hv = a1 + A * u + B * v, a2 + B * u + C * v
        N = self.N
        x = self.x0 + u[:, None] * self.T1 + v[:, None] * self.T2 + (h + w)[:, None] * N
        D = np.stack([self.T1 + hu[:, None] * N, self.T2 + hv[:, None] * N, N], axis=1)
        return x, D


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=1)[:, None]


def _fit_heights(geometry, reference: Reference, x0, N, T1, T2, face):
    """Least-squares heights over the reference's nearest particles to each chart's origin and
    their mirror images across the mirrors those lie on (module docstring)."""
    count = len(x0)
    _, near = reference.tree.query(x0, k=min(FIT_POINTS, len(reference.positions)))
    i = np.repeat(np.arange(count), near.shape[1])
    j = near.ravel()
    points = reference.positions[j]
    touched = np.zeros(count, np.int64)
    np.bitwise_or.at(touched, i, reference.on_faces[j] & geometry.mirror_bits)
    pi, pp = [i], [points]
    offsets = geometry.constraints.offsets
    for f in range(geometry.face_count):
        if not (geometry.mirror_bits >> f) & 1:
            continue
        sel = (touched[i] >> f) & 1 == 1
        fn = geometry.face_normals[f]
        p = points[sel]
        pi.append(i[sel])
        pp.append(p - 2.0 * ((p @ fn) - offsets[f])[:, None] * fn)
    i, p = np.concatenate(pi), np.concatenate(pp)
    rel = p - x0[i]
    u, v, hgt = (np.einsum("ij,ij->i", rel, F[i]) for F in (T1, T2, N))
    scale = np.sqrt(np.bincount(i, u * u + v * v, minlength=count) / np.bincount(i, minlength=count))
    su, sv = u / scale[i], v / scale[i]
    phi = np.stack([np.ones_like(su), su, sv, 0.5 * su * su, su * sv, 0.5 * sv * sv], axis=1)
    # a mirror particle's surface is even in v (its image is the surface too): no v, no u v
    phi[face[i]] *= [1.0, 1.0, 0.0, 1.0, 0.0, 1.0]
    M = np.zeros((count, 6, 6))
    b = np.zeros((count, 6))
    for r in range(6):
        b[:, r] = np.bincount(i, phi[:, r] * hgt, minlength=count)
        for c in range(r, 6):
            M[:, r, c] = M[:, c, r] = np.bincount(i, phi[:, r] * phi[:, c], minlength=count)
    M += 1e-12 * np.eye(6)  # the unused columns of mirror charts
    coef = np.linalg.solve(M, b[:, :, None])[:, :, 0]
    sc = scale[:, None]
    return coef / np.concatenate([np.ones_like(sc), sc, sc, sc * sc, sc * sc, sc * sc], axis=1)


class LengthFit:
    """Levenberg-Marquardt on the weighted, robust relative length residuals (module docstring)."""

    def __init__(self, solved: Solved, springs: np.ndarray, triangles: np.ndarray, weights: np.ndarray,
                 grown: np.ndarray):
        self.solved, self.springs, self.triangles = solved, springs, triangles
        self.grown = grown  # the springs' lengths as grown
        self.weights = weights / weights.sum()
        self.scale = 1.0  # of the Cauchy loss, relative
        self.edge = None  # (start, scale, weight) of the edge term, relative; None: none
        self.charts = None

    def anchor(self, charts: SurfaceCharts) -> None:
        """New charts at the current positions; the variables start from them (w from the height
        above the new chart, within the tolerance)."""
        self.charts = charts
        self.cols = charts.dof[self.solved.owner]  # (n, 3) the variables each whole-patch particle moves with
        self.q = np.zeros(charts.m)
        if len(charts.w_dofs):
            tol = charts.surface_tolerance
            self.q[charts.w_dofs] = np.clip(-charts.coef[charts.dof[:, 2] >= 0, 0], -tol, tol)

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
        return float(((q[c.w_dofs] / c.surface_tolerance) ** 2).sum()) * W_PENALTY

    def cost(self, X, target, q):
        e = X[self.springs[:, 1]] - X[self.springs[:, 0]]
        length = np.sqrt(np.einsum("ij,ij->i", e, e))
        r = (length - target) / target
        return (float((self.weights * self.loss(r)[0]).sum()) + self._penalty(q)
                + float((self.weights * self.stretch(length) ** 2).sum()) * HOLD)

    def stretch(self, length):
        """How far beyond STRETCH times its grown length (or its inverse) a strut is, in log units."""
        lr = np.log(length / self.grown)
        return np.sign(lr) * np.maximum(np.abs(lr) - np.log(STRETCH), 0.0)

    def loss(self, r):
        """(the loss of each relative residual, its IRLS weight loss' / (2 r)): the Cauchy loss, and
        the edge term's Cauchy loss of how far |r| is beyond its start."""
        c = self.scale
        value, weight = c * c * np.log1p((r / c) ** 2), 1.0 / (1.0 + (r / c) ** 2)
        if self.edge is not None:
            start, ce, we = self.edge
            a = np.abs(r)
            beyond = np.maximum(a - start, 0.0)
            value = value + we * ce * ce * np.log1p((beyond / ce) ** 2)
            weight = weight + we * beyond / np.maximum(a, start) / (1.0 + (beyond / ce) ** 2)
        return value, weight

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
            over = self.stretch(length)
            hold = self.weights * HOLD / length**2 * (over != 0)  # on the residual over * l
            # d l / d q = unit . (D_j - D_i) over each end's variables
            dj = np.einsum("ej,ekj->ek", unit, Dw[S[:, 1]])
            di = -np.einsum("ej,ekj->ek", unit, Dw[S[:, 0]])
            cols = np.concatenate([self.cols[S[:, 1]], self.cols[S[:, 0]]], axis=1)
            vals = np.concatenate([dj, di], axis=1)
            rows = np.repeat(np.arange(len(S)), 6).reshape(len(S), 6)
            ok = cols >= 0
            J = sp.csr_matrix((vals[ok], (rows[ok], cols[ok])), shape=(len(S), m))
            JW = J.T.multiply((wt + hold)[None, :]).tocsr()
            H = (JW @ J).tocsc()
            g = J.T @ (wt * (length - target) + hold * over * length)
            if len(c.w_dofs):
                pen = np.zeros(m)
                pen[c.w_dofs] = W_PENALTY / c.surface_tolerance**2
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
    return _unit(triangle_cross(X, T))


def fit_rounds(geometry, state, solved: Solved, reference: Reference, weights, target_of, scale_of,
               rounds: int, iterations: int, surface_tolerance: float = 0.0, jitter=None, edge=None,
               deadline: Deadline = UNLIMITED) -> np.ndarray:
    """Rounds of: charts anchored at the current positions, the targets chosen on the current
    lengths (``target_of(lengths, round)``), LM steps towards them with the loss scale
    ``scale_of(round)`` (and the edge term ``edge``: LengthFit.edge).
    ``jitter`` (a random generator) starts from random moves in the surface of up to
    START_JITTER of the mean spring.  Returns the whole patch's positions (LimitExceeded when a
    round would start past ``deadline``)."""
    S = state.springs
    X = _on_reference_segments(state, solved, reference)
    fit = LengthFit(solved, S, state.triangles, np.asarray(weights, float),
                    np.linalg.norm(state.positions[S[:, 1]] - state.positions[S[:, 0]], axis=1))
    fit.edge = edge
    lam = 1e-3
    for rnd in range(rounds):
        deadline.check("rationalizing the strut lengths")
        fit.anchor(SurfaceCharts(geometry, state, X, solved, surface_tolerance, reference))
        if jitter is not None and rnd == 0:
            spread = START_JITTER * float(np.linalg.norm(X[S[:, 1]] - X[S[:, 0]], axis=1).mean())
            moves = fit.charts.dof[:, :2][fit.charts.dof[:, :2] >= 0]
            fit.q[moves] = jitter.uniform(-spread, spread, len(moves))
        X, _ = fit.whole(fit.q)
        fit.scale = scale_of(rnd)
        lam = fit.solve(target_of(np.linalg.norm(X[S[:, 1]] - X[S[:, 0]], axis=1), rnd), iterations, lam)
        X, _ = fit.whole(fit.q)
    return geometry.project(X, state.kind, state.constraint)


def _on_reference_segments(state, solved: Solved, reference: Reference) -> np.ndarray:
    """The grown positions, with the particles where a segment crosses the surface (P's p_a and d:
    no variables) put where the reference's particle on that segment is."""
    X = state.positions.copy()
    if reference.kind is None:
        return X
    for i in np.flatnonzero(state.kind[:solved.count] == SEGMENT):
        same = np.flatnonzero((reference.kind == SEGMENT) & (reference.constraint == state.constraint[i]))
        if len(same) == 1:
            X[i] = reference.positions[same[0]]
    own = solved.owner
    img = solved.image
    X[img] = X[own[img]] @ solved.rotation.T + solved.shift
    return X


def rationalize(geometry, state, weights: np.ndarray, k: int, tolerance: float, surface_tolerance: float = 0.0,
                unfold=None, reference: Reference | None = None, starts: int = 1, seed: int = 0,
                edge_weight: float = EDGE_WEIGHT, rounds: int = ROUNDS, iterations: int = ITERATIONS,
                deadline: Deadline = UNLIMITED) -> Rationalized:
    """Move the particles of ``state`` (the whole patch) so that its springs take ``k`` standard
    lengths; ``weights``: module struts per spring (struts.ModuleStruts.weights); ``reference``:
    the surface to hold (default: the net itself).  Tolerances are relative to the length
    (``tolerance``) and to the cube edge (``surface_tolerance``).  ``starts`` > 1 also tries that
    many - 1 random starts (seeded) and keeps the one with the most struts within the tolerance
    (then within 3 %): worth it on coarse nets, where the fit finds a local optimum.
    ``edge_weight`` 0 leaves out the edge term (for the +-T share alone)."""
    size = geometry.constraints.size
    if reference is None:
        reference = Reference(state.positions, state.triangles, state.on_faces, "the grown net")
    solved = solved_part(state, unfold, size)
    S = state.springs

    def lengths_of(X):
        return np.linalg.norm(X[S[:, 1]] - X[S[:, 0]], axis=1)

    def targets(lengths, rnd):  # the classes chosen with windows narrowing to the tolerance
        widened = tolerance * max(1.0, SELECT_START * DECAY**rnd)
        classes = coverage_classes(lengths, weights, k, min(widened, max(tolerance, SELECT_LIMIT)))
        return classes.nominal[nearest_class(lengths, classes.nominal)[0]]

    def scale(rnd):  # graduated: a wide loss first (every strut pulls), narrowing to the tolerance
        return tolerance * max(FINAL_SCALE, START_SCALE * DECAY**rnd)

    edge = (EDGE * tolerance, EDGE_SCALE * tolerance, edge_weight) if edge_weight > 0 else None

    before = lengths_of(state.positions)
    w = np.asarray(weights, float)
    rng = np.random.default_rng(seed)
    best = None
    for start in range(starts):
        X = fit_rounds(geometry, state, solved, reference, weights, targets, scale, rounds, iterations,
                       surface_tolerance * size, jitter=rng if start else None, edge=edge, deadline=deadline)
        length = lengths_of(X)
        classes = coverage_classes(length, weights, k, tolerance)
        cls, dev = nearest_class(length, classes.nominal)
        score = (weighted_share_within(dev, w, tolerance), weighted_share_within(dev, w, 0.03))
        if best is None or score > best[0]:
            best = (score, X, length, classes, cls, dev)
    _, positions, after, classes, cls, dev = best
    figures = dict(
        classes=int(len(classes.nominal)),
        tolerance=float(tolerance),
        share_within_tolerance=weighted_share_within(dev, w, tolerance),
        share_within_1pct=weighted_share_within(dev, w, 0.01),
        share_within_3pct=weighted_share_within(dev, w, 0.03),
        share_before_within_tolerance=coverage_classes(before, weights, k, tolerance).covered,
        worst_deviation=float(np.abs(dev).max()),
        area_change=total_area(positions, state.triangles) / total_area(state.positions, state.triangles) - 1.0,
        surface_distance_max_a=float(reference_distance(reference, positions).max() / size),
        grown_distance_max_a=float(reference_distance(
            Reference(state.positions, state.triangles, state.on_faces, ""), positions).max() / size),
        reference_surface=reference.name,
        largest_move_a=float(np.linalg.norm(positions - state.positions, axis=1).max() / size),
        surface_tolerance_a=float(surface_tolerance),
        starts=int(starts),
    )
    return Rationalized(positions, classes, after, before, cls, dev, w, float(tolerance), figures)


def reference_distance(reference: Reference, X: np.ndarray) -> np.ndarray:
    """Per point, its distance from the reference net's triangles (those around its nearest
    particles).  A flat triangle misses the smooth surface by up to about curvature * edge^2 / 8,
    so against the net itself this bounds the distance from the surface only to that."""
    import scipy.sparse as sp

    T = reference.triangles
    n = len(reference.positions)
    _, near = reference.tree.query(X, k=min(NEAREST_FOR_DISTANCE, n))
    inc = sp.csr_matrix((np.ones(T.size), (T.ravel(), np.repeat(np.arange(len(T)), 3))), shape=(n, len(T)))
    pick = sp.csr_matrix((np.ones(near.size), (np.repeat(np.arange(len(X)), near.shape[1]), near.ravel())),
                         shape=(len(X), n))
    pairs = (pick @ inc).tocoo()
    p, t = pairs.row, pairs.col
    P = reference.positions
    d = _point_triangle_distance(X[p], P[T[t, 0]], P[T[t, 1]], P[T[t, 2]])
    out = np.full(len(X), np.inf)
    np.minimum.at(out, p, d)
    return out


def _point_triangle_distance(p, a, b, c):
    """Distances of points from triangles (rows), vectorized: the plane where the projection falls
    inside, else the nearest edge."""
    ab, ac = b - a, c - a
    nrm = cross_rows(ab, ac)
    nn = dot_rows(nrm, nrm)
    ap = p - a
    # barycentric coordinates of the projection
    w_b = dot_rows(cross_rows(ap, ac), nrm) / nn
    w_c = dot_rows(cross_rows(ab, ap), nrm) / nn
    inside = (w_b >= 0) & (w_c >= 0) & (w_b + w_c <= 1)
    plane = np.abs(dot_rows(ap, nrm)) / np.sqrt(nn)

    def seg(p, u, v):  # row-wise: each point to its own segment
        e = v - u
        t = np.clip(dot_rows(p - u, e) / dot_rows(e, e), 0.0, 1.0)
        return np.linalg.norm(u + t[:, None] * e - p, axis=1)

    edge = np.minimum(np.minimum(seg(p, a, b), seg(p, b, c)), seg(p, c, a))
    return np.where(inside, plane, edge)
