"""The kit's files: module.obj (as rationalized; its edges are the struts), cutlist.csv,
cutlist_summary.csv, joints.csv, cutlist.svg (an assembly sheet) and, when asked, rings.csv,
ring_pairs.csv and hubs/.  ``write_parts`` writes them into a folder being written (the CLI's
output); ``export_kit`` makes them a folder of their own, written whole like the CLI's output.

Lengths are written with 12 significant digits, computed from the module's vertices as module.obj
writes them (%.17g), so the cut list's actual lengths are the OBJ's edge lengths.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...model.deadline import UNLIMITED, Deadline
from .. import folders, io
from .rings import RingSet, pair_states

# a label s<spring>.g<copy>.m<module> names the patch spring, the symmetry copy and the lattice module
CUTLIST_COLUMNS = ("label", "class", "nominal_length", "actual_length", "deviation", "joint_a", "joint_b")
SUMMARY_COLUMNS = ("class", "count", "nominal_length", "total_length", "worst_deviation", "shortest", "longest")
JOINT_COLUMNS = ("label", "type", "valence", "position", "directions")
SPECIAL = "special"
MANIFEST = "tpms_parts.json"  # a kit's own folder: lists every file in it (core/product/folders.py)


def class_names(k: int) -> list[str]:
    """A, B, ..., Z, AA, AB, ... (spreadsheet column names)."""
    out = []
    for i in range(k):
        name, i = "", i + 1
        while i:
            i, r = divmod(i - 1, 26)
            name = chr(65 + r) + name
        out.append(name)
    return out


def strut_table(kit):
    """Per module strut: its class index (-1: special), nominal length, actual length, deviation."""
    r = kit.rationalized
    s = kit.struts
    actual = kit.strut_lengths()
    nominal = r.classes.nominal[r.spring_class[s.spring]]
    deviation = actual / nominal - 1.0
    cls = np.where(np.abs(deviation) <= r.tolerance, r.spring_class[s.spring], -1)
    return cls, nominal, actual, deviation


def type_names(counts: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Joint types numbered by how many joints they have (J001 the most common): (rank per type, names)."""
    order = np.lexsort((np.arange(len(counts)), -counts))
    rank = np.empty(len(counts), np.int64)
    rank[order] = np.arange(len(counts))
    return rank, [f"J{i + 1:03d}" for i in range(len(counts))]


def write_parts(kit, folder: Path, header: str, rings=None, hub_diameter: float | None = None,
                deadline: Deadline = UNLIMITED) -> list[str]:
    """Every file of the kit into ``folder`` (which exists); returns the names written (``hubs/``
    with one STL per joint type when a strut diameter is given).  LimitExceeded when ``deadline``
    passes before a file (the files before it stay: the folder is the caller's to drop)."""
    folder = Path(folder)
    mesh = kit.struts.mesh
    due = lambda name: deadline.check(f"writing the parts ({name})")  # noqa: E731
    due("module.obj")
    io.write_obj(folder / "module.obj", mesh.vertices, mesh.faces, header + "\nrationalized module: its edges are the struts")
    due("cutlist.csv")
    write_cutlist(kit, folder / "cutlist.csv", folder / "cutlist_summary.csv")
    due("joints.csv")
    write_joints(kit, folder / "joints.csv")
    due("cutlist.svg")
    write_svg(kit, folder / "cutlist.svg")
    written = ["module.obj", "cutlist.csv", "cutlist_summary.csv", "joints.csv", "cutlist.svg"]
    if rings is not None:
        due("rings.csv")
        write_rings(kit, rings, folder / "rings.csv", folder / "ring_pairs.csv")
        written += ["rings.csv", "ring_pairs.csv"]
    if hub_diameter:
        due("hubs")
        write_hubs(kit, folder / "hubs", hub_diameter)
        written.append("hubs")
    return written


def export_kit(kit, folder: Path, header: str, rings=None, hub_diameter: float | None = None) -> list[str]:
    """The kit as a folder of its own: ``folder`` must be absent, empty or an earlier kit (its
    tpms_parts.json lists every file in it), else FolderError before anything is written.  The kit is
    written beside it and renamed into place whole (folders.publish), so the folder holds the earlier
    kit or the new one, never a mix, and a failure leaves the earlier one as it was.  Returns the names
    written at the top of the folder."""
    folder = folders.check_target(Path(folder), MANIFEST)
    written = folders.staging(folder, MANIFEST)
    try:
        names = write_parts(kit, written.output, header, rings, hub_diameter)
        io.write_json(written.output / MANIFEST, folders.manifest_record(folders.listing(written.output) + [MANIFEST]))
        folders.publish(written, folder)
    finally:
        written.remove()
    return names + [MANIFEST]


def write_hubs(kit, folder: Path, diameter: float) -> None:
    """One printable hub per joint type (at the default tolerance), ``hubs/J001.stl`` ...: a core
    and a socket per strut direction, sized by the strut ``diameter`` (joints.hub_solid)."""
    from .joints import hub_solid, type_stars, write_stl

    types = kit.joints[kit.settings.joint_tolerance_deg]
    rank, names = type_names(types.counts)
    folder.mkdir()
    for t, star in enumerate(type_stars(kit.stars, types)):
        name = names[rank[t]]
        write_stl(folder / f"{name}.stl", hub_solid(star, diameter), name)


def _rows(fmt: str, values: np.ndarray) -> list[str]:
    """Each row of ``values`` formatted by ``fmt`` (one % over all of them: much faster than one per row)."""
    return ((fmt + "\n") * len(values) % tuple(values.ravel().tolist())).split("\n")[:-1]


def write_cutlist(kit, path: Path, summary_path: Path) -> None:
    s = kit.struts
    cls, nominal, actual, deviation = strut_table(kit)
    r = kit.rationalized
    k = len(r.classes.nominal)
    names = np.array(class_names(k) + [SPECIAL], object)
    joint = np.array(s.joint_labels, object)
    # the class and the nominal length: one of 2 K strings (a standard strut, or a special nearest that class)
    nearest = r.spring_class[s.spring]
    heads = np.array([f"{n},{x:.12g}" for n, x in zip(class_names(k), r.classes.nominal)]
                     + [f"{SPECIAL},{x:.12g}" for x in r.classes.nominal], object)
    head = heads[nearest + k * (cls < 0)]
    lengths = _rows("%.12g,%.6e", np.stack([actual, deviation], axis=1))
    body = "".join([f"{a},{b},{c},{d},{e}\n" for a, b, c, d, e in zip(
        s.strut_labels, head.tolist(), lengths, joint[s.edges[:, 0]].tolist(), joint[s.edges[:, 1]].tolist())])
    Path(path).write_text(",".join(CUTLIST_COLUMNS) + "\n" + body)
    rows = []
    for c, name in enumerate(names):
        sel = cls == (c if name != SPECIAL else -1)
        if name == SPECIAL and not sel.any():
            continue
        nom = "" if name == SPECIAL else repr(float(kit.rationalized.classes.nominal[c]))
        worst = float(np.abs(deviation[sel]).max()) if sel.any() else 0.0
        rows.append((name, int(sel.sum()), nom, float(actual[sel].sum()), worst,
                     float(actual[sel].min()) if sel.any() else "", float(actual[sel].max()) if sel.any() else ""))
    io.write_csv(summary_path, SUMMARY_COLUMNS, rows)


def write_joints(kit, path: Path) -> None:
    s = kit.struts
    mesh = s.mesh
    rank, names = type_names(kit.joints[kit.settings.joint_tolerance_deg].counts)
    joint_names = np.array(names, object)[rank[kit.joint_type]]
    labels_ = s.joint_labels
    m, g, v = mesh.source.T
    rot = kit.group.matrices[:, :3, :3]
    valence = np.array([len(st) for st in kit.stars])[v]
    lines = np.empty(len(v), object)
    for k in np.unique(valence):
        sel = np.flatnonzero(valence == k)
        stars = np.stack([kit.stars[i] for i in v[sel]])  # (n, k, 3) in the patch frame
        directions = np.einsum("nij,nkj->nki", rot[g[sel]], stars)
        numbers = _rows("%.9g %.9g %.9g," + " ".join(["%.5f %.5f %.5f"] * int(k)),
                        np.concatenate([mesh.vertices[sel], directions.reshape(len(sel), -1)], axis=1))
        lines[sel] = [f"{a},{b},{k},{c}" for a, b, c in zip([labels_[i] for i in sel], joint_names[sel].tolist(), numbers)]
    Path(path).write_text(",".join(JOINT_COLUMNS) + "\n" + "\n".join(lines.tolist()) + "\n")


def _esc(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def write_svg(kit, path: Path) -> None:
    """The assembly sheet: the class table, the deviation histogram, the patch with its labels."""
    r = kit.rationalized
    cls, nominal, actual, deviation = strut_table(kit)
    names = class_names(len(r.classes.nominal))
    parts = []
    y = 30
    parts.append(f'<text x="20" y="{y}" font-size="18" font-weight="bold">TPMS Grower cut list: cell '
                 f'{_esc(kit.cell.name)}, a = {kit.size:g}, {len(actual)} struts, '
                 f'{len(kit.struts.mesh.vertices)} joints</text>')
    y += 30
    parts.append(f'<text x="20" y="{y}" font-size="13" font-weight="bold">class  nominal length  count  total length'
                 f'  worst deviation</text>')
    for c, name in enumerate(names + [SPECIAL]):
        sel = cls == (c if c < len(names) else -1)
        if not sel.any():
            continue
        y += 18
        nom = f"{r.classes.nominal[c]:.6g}" if c < len(names) else "own lengths"
        parts.append(f'<text x="20" y="{y}" font-size="12" class="row">{name}  {nom}  {int(sel.sum())}  '
                     f'{actual[sel].sum():.6g}  {100 * np.abs(deviation[sel]).max():.3f} %</text>')
    # the histogram of deviations from the nearest class, in per cent
    y += 40
    top, height, width = y, 160, 600
    edges = np.linspace(-5.0, 5.0, 41)
    hist, _ = np.histogram(np.clip(100 * deviation, -5.0, 5.0), bins=edges)
    scale = height / max(int(hist.max()), 1)
    parts.append(f'<text x="20" y="{top - 8}" font-size="13" font-weight="bold">deviation from the class length '
                 f'(per cent; the outer bins hold everything beyond +-5 %)</text>')
    bar = width / len(hist)
    for i, h in enumerate(hist.tolist()):
        x = 20 + i * bar
        parts.append(f'<rect x="{x:.1f}" y="{top + height - h * scale:.1f}" width="{bar - 1:.1f}" '
                     f'height="{h * scale:.1f}" fill="#4a7"><title>{edges[i]:.2f} to {edges[i + 1]:.2f} %: {h}</title></rect>')
    for t in (-5, -3, -1, 0, 1, 3, 5):
        x = 20 + (t + 5) / 10 * width
        parts.append(f'<text x="{x:.1f}" y="{top + height + 14}" font-size="10" text-anchor="middle">{t}</text>')
    # the patch on the cell's base plane, struts coloured by class, with strut and joint labels
    y = top + height + 40
    st = kit.state
    uv = np.stack([st.positions @ kit.cell.base_u, st.positions @ kit.cell.base_v], axis=1)
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    side = 900.0
    k = side / max(float((hi - lo).max()), 1e-300)
    px = 20 + (uv[:, 0] - lo[0]) * k
    py = y + side - (uv[:, 1] - lo[1]) * k
    parts.append(f'<text x="20" y="{y - 8}" font-size="13" font-weight="bold">the fundamental patch (every module '
                 f'strut is a copy of one of its springs s, every joint of one of its particles p)</text>')
    spring_class = r.spring_class
    special = r.special
    palette = ["#d33", "#36c", "#2a2", "#c6c", "#e90", "#0aa", "#963", "#777"]
    font = max(2.0, min(10.0, 0.25 * k * float(np.median(r.lengths))))
    for e, (i, j) in enumerate(st.springs.tolist()):
        colour = "#000" if special[e] else palette[spring_class[e] % len(palette)]
        name = SPECIAL if special[e] else names[spring_class[e]]
        parts.append(f'<line x1="{px[i]:.2f}" y1="{py[i]:.2f}" x2="{px[j]:.2f}" y2="{py[j]:.2f}" stroke="{colour}" '
                     f'stroke-width="{0.15 * font:.2f}"/>')
        parts.append(f'<text x="{(px[i] + px[j]) / 2:.2f}" y="{(py[i] + py[j]) / 2:.2f}" font-size="{0.6 * font:.2f}" '
                     f'fill="{colour}">s{e} {name}</text>')
    for i in range(st.particle_count):
        parts.append(f'<text x="{px[i]:.2f}" y="{py[i]:.2f}" font-size="{0.7 * font:.2f}">p{i}</text>')
    total_height = y + side + 20
    svg = (f'<svg xmlns="http://www.w3.org/2000/svg" width="{side + 40:.0f}" height="{total_height:.0f}" '
           f'font-family="monospace">\n' + "\n".join(parts) + "\n</svg>\n")
    Path(path).write_text(svg)


RING_COLUMNS = ("label", "class", "radius", "rod_length", "centre", "normal")
PAIR_COLUMNS = ("strut", "ring_a", "ring_b", "overlap", "linked")


def write_rings(kit, rings: RingSet, path, pairs_path) -> None:
    """One row per module ring: its joint's label, class, radius, rod length (2 pi r + splice),
    centre and normal in the module frame; and one per neighbour pair (a strut): the two rings, the
    overlap r_a + r_b - l and whether they link (1) or not (0), as the rings were optimized (the
    same for every copy of a patch spring: a symmetry operation changes neither)."""
    _, g, v = kit.struts.mesh.source.T  # the kit is one module
    mats = kit.group.matrices
    centre = np.einsum("nij,nj->ni", mats[g, :3, :3], rings.positions[v]) + mats[g, :3, 3] * kit.size
    normal = np.einsum("nij,nj->ni", mats[g, :3, :3], rings.normals[v])
    radius = rings.radii[rings.ring_class[v]]
    numbers = _rows("%.9g,%.9g,%.9g %.9g %.9g,%.6f %.6f %.6f",
                    np.column_stack([radius, 2 * np.pi * radius + rings.splice, centre, normal]))
    names = np.array(["a", "b", "c"], object)[rings.ring_class[v]].tolist()
    labels = kit.struts.joint_labels
    body = "".join([f"{a},{b},{c}\n" for a, b, c in zip(labels, names, numbers)])
    Path(path).write_text(",".join(RING_COLUMNS) + "\n" + body)
    s = kit.struts
    _, overlap, link = pair_states(rings.positions, kit.state.springs, rings.ring_class, rings.radii, rings.normals)
    joint = np.array(labels, object)
    values = _rows("%.9g,%d", np.column_stack([overlap[s.spring], link[s.spring]]))
    body = "".join([f"{a},{b},{c},{d}\n" for a, b, c, d in zip(
        s.strut_labels, joint[s.edges[:, 0]].tolist(), joint[s.edges[:, 1]].tolist(), values)])
    Path(pairs_path).write_text(",".join(PAIR_COLUMNS) + "\n" + body)
