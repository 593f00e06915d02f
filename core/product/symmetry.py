"""Reflection: the cell's symmetry group, the welded module and the welded lattice.

The group is the closure of the cell's generators (its mirrors and half-turn lines) reduced modulo
the lattice translations, each element placed so that it maps the cell into the module box.
Welding uses the seam map the closure knows: a patch vertex on the mirror (or line) of generator
``s`` is fixed by ``s``, so copy ``g`` of it and copy ``g*s`` of it are the same point.  When
``g*s`` is a lattice translation ``T`` away from its placed element ``h``, the point is on the
module's boundary, and the weld joins module ``m`` to module ``m + T`` in a lattice.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..model.cells import Cell, load_cell
from ..model.group import SymmetryGroup, group_closure
from ..model.mesh import vertex_normals
from ..model.state import NetState


def symmetry_group(cell: Cell) -> SymmetryGroup:
    """The cell's group (:func:`group_closure`), computed once per cell and process."""
    return _group_of(cell.name)


@lru_cache(maxsize=None)
def _group_of(cell_name: str) -> SymmetryGroup:
    return group_closure(load_cell(cell_name))


def fixed_vertex_mask(cell: Cell, on_faces: np.ndarray, on_segments: np.ndarray, generator: int) -> np.ndarray:
    kind, element = cell.generator_fixed[generator]
    bits = on_faces if kind == "face" else on_segments
    return (bits & (1 << element)) != 0


def seam_vertex_mask(cell: Cell, state: NetState) -> np.ndarray:
    """(n,) bool: particles on an element that a generator fixes, the vertices the module's copies share."""
    mask = np.zeros(state.particle_count, bool)
    for s in range(len(cell.generators)):
        mask |= fixed_vertex_mask(cell, state.on_faces, state.on_segments, s)
    return mask


def seam_normals(cell: Cell, state: NetState, positions: np.ndarray | None = None) -> np.ndarray:
    """(n, 3) area-weighted unit vertex normals made to agree with every copy across the seams.

    ``positions``: the state's, or a float32 view of them (faster, for display).  A copy through a
    mirror sees the normal mirrored: their average lies in the mirror plane.  A copy through a
    half-turn about a line of the surface sees it turned and flipped: their average is
    perpendicular to the line.  So on each seam the normal is projected accordingly (onto the
    intersection where a vertex lies on several).
    """
    n = vertex_normals(state.positions if positions is None else positions, state.triangles)
    directions = []
    code = np.zeros(state.particle_count, np.int64)
    for s, (kind, element) in enumerate(cell.generator_fixed):
        if kind == "face":
            u = cell.face_normals[element]
        else:
            d = cell.segment_ends[element, 1] - cell.segment_ends[element, 0]
            u = d / np.linalg.norm(d)
        directions.append(u)
        code |= fixed_vertex_mask(cell, state.on_faces, state.on_segments, s).astype(np.int64) << s
    seam = np.flatnonzero(code)
    if len(seam):
        codes, inverse = np.unique(code[seam], return_inverse=True)
        for i, c in enumerate(codes):  # one projection per combination of seams
            span = np.array([directions[s] for s in range(len(directions)) if c >> s & 1]).T
            q, r = np.linalg.qr(span)
            q = q[:, np.abs(np.diag(r)) > 1e-9]
            v = seam[inverse == i]
            n[v] -= (n[v] @ q) @ q.T
    length = np.linalg.norm(n, axis=1)
    length[length == 0] = 1.0
    return n / length[:, None]


@dataclass(frozen=True)
class WeldedMesh:
    vertices: np.ndarray  # (n, 3)
    faces: np.ndarray  # (f, 3)
    source: np.ndarray  # (n, 3) int: module index, group element, patch vertex of each vertex
    index: np.ndarray | None = None  # (M*G, V) int: the vertex that copy m*G + g of patch vertex v became


def reflect(cell: Cell, state: NetState, size: float, counts: tuple[int, int, int] = (1, 1, 1),
            periodic: bool = False) -> WeldedMesh:
    """The patch mapped into ``counts`` modules (a lattice of modules), welded by the seam map;
    ``periodic`` also welds across the lattice's outer faces (the surface on the 3-torus, whose
    Euler characteristic gives the genus).

    The module is welded copy by copy; a lattice is the module repeated and joined only at the
    module's boundary vertices (a graph of those alone: a 3x3x3 lattice welds in a fraction of the
    time a graph of every copy's every vertex takes)."""
    if periodic:
        return _weld_copies(cell, state, size, tuple(counts), periodic=True)
    module = _weld_copies(cell, state, size, (1, 1, 1))
    if tuple(counts) == (1, 1, 1):
        return module
    return _weld_modules(cell, state, size, module, tuple(counts))


def _weld_modules(cell: Cell, state: NetState, size: float, module: WeldedMesh, counts) -> WeldedMesh:
    """The welded lattice from the welded module: copy m of module vertex i is node m*n + i; the
    module's own seam relations that leave it (a lattice translation T) join m to m + T."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    group = symmetry_group(cell)
    G, V, n = group.order, state.particle_count, len(module.vertices)
    shape = np.array(counts, np.int64)
    modules = np.stack(np.unravel_index(np.arange(int(shape.prod())), counts), axis=1).astype(np.int64)
    M = len(modules)
    flip = module_flips(cell, group, state.on_faces, state.on_segments, modules).astype(bool)
    rows, cols = [], []
    for g, s, h, t in group.relations:
        if t == 0:
            continue
        verts = np.flatnonzero(fixed_vertex_mask(cell, state.on_faces, state.on_segments, s))
        target = modules + group.translations[t]
        inside = ((target >= 0) & (target < shape)).all(axis=1)
        if not len(verts) or not inside.any():
            continue
        m_from = np.flatnonzero(inside)
        m_to = np.ravel_multi_index(target[inside].T, counts)
        rows.append((m_from[:, None] * n + module.index[g, verts]).ravel())
        cols.append((m_to[:, None] * n + module.index[h, verts]).ravel())
    keep = np.ones(M * n, bool)
    representative = np.arange(M * n)
    if rows:
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        nodes, pairs = np.unique(np.concatenate([rows, cols]), return_inverse=True)
        k = len(nodes)
        graph = coo_matrix((np.ones(len(rows)), (pairs[:len(rows)], pairs[len(rows):])), shape=(k, k))
        _, labels = connected_components(graph, directed=False)
        lowest = np.full(labels.max() + 1, M * n, np.int64)
        np.minimum.at(lowest, labels, nodes)  # each joined set keeps its lowest node
        representative[nodes] = lowest[labels]
        keep[nodes] = lowest[labels] == nodes
    compact = np.cumsum(keep) - 1
    compact = compact[representative]

    period = cell.lattice_period * size
    vertices = (module.vertices[None] + modules[:, None] * period).reshape(-1, 3)[keep]
    source = np.concatenate([np.repeat(np.arange(M), n)[:, None], np.tile(module.source[:, 1:], (M, 1))],
                            axis=1)[keep]
    faces = np.empty((M, len(module.faces), 3), np.int64)  # module by module: no lattice-sized temporaries
    index = np.empty((M, G, V), np.int64)
    for m in range(M):
        faces[m] = compact[(module.faces[:, ::-1] if flip[m] else module.faces) + m * n]
        index[m] = compact[module.index + m * n]
    faces, index = faces.reshape(-1, 3), index.reshape(M * G, V)
    return WeldedMesh(vertices, faces, source, index)


def _weld_copies(cell: Cell, state: NetState, size: float, counts: tuple[int, int, int],
                 periodic: bool = False) -> WeldedMesh:
    """Every copy of every module joined at the seam vertices, in one numpy pass over the copies.

    Copy c = m*G + g of patch vertex v is the welded vertex of its class's lowest copy (the classes
    come from :func:`copy_classes`, one small graph per seam code, not a graph of every copy's every
    vertex); welded vertices are numbered by (lowest copy, patch vertex), the order a graph of all
    copies' nodes c*V + v would give its components."""
    group = symmetry_group(cell)
    positions, triangles = state.positions, state.triangles
    V, G = len(positions), group.order
    classes = copy_classes(cell, state.on_faces, state.on_segments, counts, periodic)
    N = classes.copies
    lowest = classes.lowest.T[:, classes.code_of]  # (N, V): the class's lowest copy of each copy of each vertex
    own = lowest == np.arange(N)[:, None]  # (N, V): the copies that are welded vertices
    number = np.cumsum(own.ravel()) - 1  # the welded vertex of node c*V + v, where ``own``
    index = number[lowest * V + np.arange(V)]  # (N, V): the welded vertex of every copy

    c_of, v_of = np.nonzero(own)
    m_of, g_of = np.divmod(c_of, G)
    period = cell.lattice_period * size
    perm, sign, shift = _signed_permutations(group, size)
    copies = positions.T[perm] * sign[:, :, None] + shift[:, :, None]  # (G, 3, V)
    vertices = copies[g_of, :, v_of] + classes.modules[m_of] * period

    reverse = (group.parity[np.arange(N) % G] ^ classes.flip[np.arange(N) // G]).astype(bool)
    faces = index[:, triangles]  # (N, t, 3)
    first = faces[reverse, :, 0]  # reversed winding: swap the first and last corner
    faces[reverse, :, 0] = faces[reverse, :, 2]
    faces[reverse, :, 2] = first
    source = np.stack([m_of, g_of, v_of], axis=1)
    return WeldedMesh(vertices, faces.reshape(-1, 3), source, index)


def _signed_permutations(group: SymmetryGroup, size: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(G, 3) perm, sign and shift (scene units): the elements are signed permutations, so copy g's
    coordinate i is sign * the patch's coordinate perm, plus shift (exactly what the matrix product
    gives once the shift is added: the products by 0 and 1 are exact)."""
    rotation = group.matrices[:, :3, :3]
    perm = np.abs(rotation).argmax(axis=2)
    return perm, np.take_along_axis(rotation, perm[:, :, None], axis=2)[:, :, 0], group.matrices[:, :3, 3] * size


class WeldedBlocks:
    """reflect's welded mesh (its vertices and faces in the same order) produced copy by copy, for
    writing files without holding the mesh: memory of a few copies, not of all of them.  Copy c's
    vertices are those of its patch vertices whose class it is the lowest copy of; its faces need
    the welded numbers of its seam vertices' lower copies, which are kept (seam vertices only)."""

    def __init__(self, cell: Cell, state: NetState, size: float, counts=(1, 1, 1)):
        self.group = symmetry_group(cell)
        self.state, self.counts = state, tuple(counts)
        self.classes = copy_classes(cell, state.on_faces, state.on_segments, counts)
        self.transform = _signed_permutations(self.group, size)
        self.offsets = self.classes.modules * (cell.lattice_period * size)
        c = self.classes
        per_code = np.bincount(c.code_of, minlength=len(c.codes))
        owned = (c.lowest == np.arange(c.copies)) * per_code[:, None]  # (C, N): vertices copy c owns, per code
        self.first = np.concatenate([[0], np.cumsum(owned.sum(axis=0))])  # copy c's first welded vertex
        self.vertex_count = int(self.first[-1])
        self.face_count = c.copies * len(state.triangles)

    def _owned(self, c: int) -> tuple[np.ndarray, np.ndarray]:
        lowest = self.classes.lowest[self.classes.code_of, c]
        return lowest, lowest == c

    def vertex_blocks(self):
        """(k, 3) float64 per copy, in reflect's order."""
        perm, sign, shift = self.transform
        positions, G = self.state.positions, self.group.order
        for c in range(self.classes.copies):
            m, g = divmod(c, G)
            mine = positions[self._owned(c)[1]]
            yield (mine[:, perm[g]] * sign[g] + shift[g]) + self.offsets[m]

    def coordinate_blocks(self) -> tuple[np.ndarray, object]:
        """The sorted distinct coordinate values of the welded mesh and, per copy, (k, 3) indices of
        its vertices' coordinates into them (a writer formats each value once).  A coordinate is
        one of a few maps x -> sign * x + shift + offset of a patch coordinate, so the values come
        from the patch's columns under those maps, not from the copies."""
        perm, sign, shift = self.transform
        G, N = self.group.order, self.classes.copies
        c = np.arange(N)
        maps = np.stack([perm[c % G], sign[c % G], shift[c % G], self.offsets[c // G]], axis=2)  # (N, 3, 4)
        kinds, which = np.unique(maps.reshape(-1, 4), axis=0, return_inverse=True)
        columns = self.state.positions.T[kinds[:, 0].astype(np.intp)]
        values = (columns * kinds[:, 1, None] + kinds[:, 2, None]) + kinds[:, 3, None]  # (K, V), as vertex_blocks
        table, codes = np.unique(values, return_inverse=True)
        codes, which = codes.reshape(values.shape), which.reshape(N, 3)

        def blocks():
            for copy in range(N):
                yield codes[which[copy]][:, self._owned(copy)[1]].T

        return table, blocks()

    def face_blocks(self):
        """(t, 3) int64 welded vertex numbers per copy, in reflect's order and winding."""
        c_all, G = self.classes, self.group.order
        triangles = np.asarray(self.state.triangles, np.int64)
        reverse = self.group.parity[np.arange(c_all.copies) % G] ^ c_all.flip[np.arange(c_all.copies) // G]
        seam = np.flatnonzero(c_all.codes[c_all.code_of] != 0)
        seam_numbers = np.empty((c_all.copies, len(seam)), np.int64)  # the welded vertex of each copy's seam vertex
        for c in range(c_all.copies):
            lowest, mine = self._owned(c)
            number = self.first[c] + np.cumsum(mine) - 1
            lower = ~mine[seam]
            number[seam[lower]] = seam_numbers[lowest[seam[lower]], np.flatnonzero(lower)]
            seam_numbers[c] = number[seam]
            yield number[triangles[:, ::-1] if reverse[c] else triangles]


@dataclass(frozen=True)
class CopyClasses:
    """Which copies of a patch vertex are one welded vertex, per seam code (the set of generators
    whose element the vertex lies on): copies c = m*G + g of module m's group element g."""
    code_of: np.ndarray  # (V,) int: each patch vertex's row in ``lowest``
    codes: np.ndarray  # (C,) int: the seam codes (bit s: on generator s's element)
    lowest: np.ndarray  # (C, N) int: the lowest copy welded to copy c, per code
    modules: np.ndarray  # (M, 3) int: the modules' lattice positions
    flip: np.ndarray  # (M,) int: 1 where the module's winding flips (module_flips)

    @property
    def copies(self) -> int:
        return self.lowest.shape[1]


def copy_classes(cell: Cell, on_faces: np.ndarray, on_segments: np.ndarray, counts=(1, 1, 1),
                 periodic: bool = False) -> CopyClasses:
    """The seam map's classes of copies for ``counts`` modules (``periodic``: joined across the
    lattice's outer faces too): relation (g, s, h, T) joins copy g of module m to copy h of module
    m + T at the vertices on generator s's element."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    group = symmetry_group(cell)
    G, count = group.order, len(cell.generators)
    code = np.zeros(len(on_faces), np.int64)
    for s in range(count):
        code |= fixed_vertex_mask(cell, on_faces, on_segments, s).astype(np.int64) << s
    codes, code_of = np.unique(code, return_inverse=True)
    shape = np.array(counts, np.int64)
    modules = np.stack(np.unravel_index(np.arange(int(shape.prod())), tuple(counts)), axis=1).astype(np.int64)
    N = len(modules) * G
    links = [[] for _ in range(count)]  # per generator: (copy, copy) pairs it joins
    for g, s, h, t in group.relations:
        target = modules + group.translations[t]
        if periodic:
            target %= shape
        inside = ((target >= 0) & (target < shape)).all(axis=1)
        m_to = np.ravel_multi_index(target[inside].T, tuple(counts))
        links[s].append(np.stack([np.flatnonzero(inside) * G + g, m_to * G + h]))
    lowest = np.empty((len(codes), N), np.int64)
    for i, c in enumerate(codes.tolist()):
        pairs = [p for s in range(count) if c >> s & 1 for p in links[s]]
        rows, cols = np.concatenate(pairs, axis=1) if pairs else np.empty((2, 0), np.int64)
        graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(N, N))
        _, labels = connected_components(graph, directed=False)
        low = np.full(labels.max() + 1, N, np.int64)
        np.minimum.at(low, labels, np.arange(N))
        lowest[i] = low[labels]
    flip = module_flips(cell, group, on_faces, on_segments, modules)
    return CopyClasses(code_of.reshape(-1), codes, lowest, modules, flip)


def copy_orientation(cell: Cell) -> tuple[np.ndarray, np.ndarray, tuple[bool, bool, bool]]:
    """How a renderer that keeps each copy's winding through its matrix must orient the copies:
    (G,) ``turn`` (the copy shows the turned patch: the winding parity disagrees with the
    determinant's), (G,) ``mirror`` (det < 0: its faces flip when realized) and, per lattice axis,
    whether a unit step turns the module over (:func:`module_flips` with every seam taken as
    populated: a seam without vertices joins nothing, so its flip cannot matter); once per cell."""
    return _orientation_of(cell.name)


@lru_cache(maxsize=None)
def _orientation_of(cell_name: str) -> tuple[np.ndarray, np.ndarray, tuple[bool, bool, bool]]:
    cell = load_cell(cell_name)
    group = symmetry_group(cell)
    mirror = np.linalg.det(group.matrices[:, :3, :3]) < 0
    turn = group.parity.astype(bool) ^ mirror
    every = np.full(1, -1, np.int64)
    axes = module_flips(cell, group, every, every, np.eye(3, dtype=np.int64))
    return turn, mirror, tuple(bool(v) for v in axes)


def module_flips(cell: Cell, group: SymmetryGroup, on_faces, on_segments, modules: np.ndarray) -> np.ndarray:
    """Per module, 1 where a lattice translation swaps the surface's sides (D), so its winding flips."""
    phi = np.zeros(3, np.int64)
    for g, s, h, t in group.relations:
        vec = group.translations[t]
        if np.count_nonzero(vec) == 1 and fixed_vertex_mask(cell, on_faces, on_segments, s).any():
            axis = int(np.flatnonzero(vec)[0])
            phi[axis] = group.parity[g] ^ 1 ^ group.parity[h]
    return (modules @ phi) % 2


@dataclass(frozen=True)
class WeldedTopology:
    """What :func:`metrics.mesh_topology` says of reflect's welded mesh, without building it."""
    euler_characteristic: int
    boundary_loops: int
    manifold: bool
    vertices: int
    edges: int
    faces: int


def welded_topology(cell: Cell, state: NetState, counts=(1, 1, 1), periodic: bool = False) -> WeldedTopology:
    """The Euler characteristic, boundary loop count and manifoldness of ``reflect(cell, state, size,
    counts, periodic)``, from the patch's counts and the seam map: no pass over the copies.

    A patch vertex with seam code i is as many welded vertices as code i has classes of copies
    (:func:`copy_classes`); copy c of patch edge (a, b) is the same welded edge as copy c' exactly
    when both ends' classes agree, and it is used by (its class's size) x (the patch triangles on
    the edge) faces.  Away from the seams every copy is the patch itself, so the patch's own edge
    counts and fans decide there; only the edges at seam vertices are followed per class (a few
    copies of the patch's boundary).  The boundary loops are the components of the welded boundary
    edges (one loop each where the boundary is a 1-manifold, as mesh_topology walks them)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from ..model.mesh import edge_incidence

    group = symmetry_group(cell)
    G, V = group.order, state.particle_count
    triangles = np.asarray(state.triangles, np.int64)
    classes = copy_classes(cell, state.on_faces, state.on_segments, counts, periodic)
    N, code_of, lowest = classes.copies, classes.code_of, classes.lowest
    C = len(classes.codes)
    plain = classes.codes == 0  # no generator fixes these vertices: their copies stay apart
    class_size = np.stack([np.bincount(row, minlength=N) for row in lowest])  # (C, N), at each class's lowest copy
    vertex_count = int((class_size > 0).sum(axis=1)[code_of].sum())
    reverse = (group.parity[np.arange(N) % G] ^ classes.flip[np.arange(N) // G]).astype(np.int64)

    edges, uses, repeated = edge_incidence(triangles)
    manifold = not repeated and bool((uses <= 2).all())
    pair = code_of[edges[:, 0]] * C + code_of[edges[:, 1]]
    pairs, pair_of = np.unique(pair, return_inverse=True)
    edge_count = 0
    ends_a, ends_b, used = [], [], []  # the welded edges at seam vertices: nodes v*N + lowest copy
    for k, p in enumerate(pairs.tolist()):
        i, j = divmod(p, C)
        sel = np.flatnonzero(pair_of == k)
        if plain[i] and plain[j]:
            edge_count += len(sel) * N
            border = sel[uses[sel] == 1]  # boundary edges away from the seams: every copy is one
            copies = np.arange(N)
            ends_a.append((edges[border, 0, None] * N + copies).ravel())
            ends_b.append((edges[border, 1, None] * N + copies).ravel())
            used.append(np.ones(len(border) * N, np.int64))
            continue
        keys, inverse, size = np.unique(lowest[i] * N + lowest[j], return_inverse=True, return_counts=True)
        edge_count += len(sel) * len(keys)
        # two copies of a boundary edge joined into one inner edge must run opposite ways
        same_way = (np.bincount(inverse, weights=reverse, minlength=len(keys)) % 2 == 0) & (size == 2)
        manifold &= not (same_way.any() and (uses[sel] == 1).any())
        ends_a.append((edges[sel, 0, None] * N + keys // N).ravel())
        ends_b.append((edges[sel, 1, None] * N + keys % N).ravel())
        used.append((uses[sel, None] * size).ravel())
    ends_a, ends_b, used = np.concatenate(ends_a), np.concatenate(ends_b), np.concatenate(used)
    manifold &= bool((used <= 2).all())

    border = used == 1
    loops = 0
    if border.any():
        nodes, ends = np.unique(np.concatenate([ends_a[border], ends_b[border]]), return_inverse=True)
        half = len(ends) // 2
        graph = coo_matrix((np.ones(half), (ends[:half], ends[half:])), shape=(len(nodes), len(nodes)))
        loops = int(connected_components(graph, directed=False)[0])

    # fans: a welded vertex is a disk (no boundary edge) or a single fan with two boundary edges
    incident = np.bincount(triangles.ravel(), minlength=V)
    manifold &= bool((incident > 0).all())
    seam = ~plain[code_of]
    inner_p = np.bincount(edges[uses == 2].ravel(), minlength=V)
    border_p = np.bincount(edges[uses == 1].ravel(), minlength=V)
    manifold &= _fans_ok(incident[~seam], inner_p[~seam], border_p[~seam])
    if seam.any():
        v = np.flatnonzero(seam)
        cls, low = np.nonzero(class_size[code_of[v]])  # (vertex, lowest copy) of each welded seam vertex
        nodes = v[cls] * N + low
        sizes = class_size[code_of[v[cls]], low]
        at = np.concatenate([ends_a, ends_b])
        weight = np.concatenate([used, used])
        hit = np.isin(at, nodes)
        position = np.searchsorted(nodes, at[hit])  # nodes is sorted: v ascending, then low
        inner = np.bincount(position, weights=weight[hit] == 2, minlength=len(nodes))
        bdeg = np.bincount(position, weights=weight[hit] == 1, minlength=len(nodes))
        manifold &= _fans_ok(sizes * incident[v[cls]], inner, bdeg)
    faces = N * len(triangles)
    return WeldedTopology(vertex_count - edge_count + faces, loops, bool(manifold), vertex_count, edge_count, faces)


def _fans_ok(incident: np.ndarray, inner: np.ndarray, border: np.ndarray) -> bool:
    """Per vertex: its faces close around it (no boundary edge) or form one fan between two."""
    interior = border == 0
    fans = incident - inner
    return bool((fans[interior] == 0).all() and (fans[~interior] == 1).all() and (border[~interior] == 2).all())
