"""The kit's files: module.obj (as rationalized; its edges are the struts), cutlist.csv,
cutlist_summary.csv, joints.csv, cutlist.svg (an assembly sheet) and, when asked, rings.csv,
ring_pairs.csv and hubs/.  ``write_parts`` writes them into a folder being written (the CLI's
output); ``export_kit`` makes them a folder of their own, written whole like the CLI's output.

The files are the kit as its ``Placement`` puts it (scaled, turned and moved) in one length unit,
which every file names (the CSV headers, module.obj's comment, the sheet).  Lengths are written with 12 significant digits, computed from the module's vertices as
module.obj writes them (%.17g), so the cut list's actual lengths are the OBJ's edge lengths.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...model.deadline import UNLIMITED, Deadline
from .. import folders, io
from .rings import RingSet, pair_states

# a label s<spring>.g<copy>.m<module> names the patch spring, the symmetry copy and the lattice module
CUTLIST_COLUMNS = ("label", "class", "nominal_length", "actual_length", "deviation", "joint_a", "joint_b")
SUMMARY_COLUMNS = ("class", "count", "nominal_length", "total_length", "worst_deviation", "shortest", "longest")
JOINT_COLUMNS = ("label", "type", "valence", "position", "directions")
LENGTH_COLUMNS = {"nominal_length", "actual_length", "total_length", "shortest", "longest", "position",
                  "radius", "rod_length", "centre", "overlap"}  # their headers name the unit
SPECIAL = "special"
MANIFEST = "tpms_parts.json"  # a kit's own folder: lists every file in it (core/product/folders.py)
SIZE_UNITS = "scene units"  # the unit of the cell's size, as the command line calls it


@dataclass(frozen=True, eq=False)  # arrays: compared by identity
class Placement:
    """Where the kit's files put it: a kit point x at ``scale * rotation @ x + offset``, a length l at
    ``scale * l``, both in ``unit`` (Blender's export: the object as it stands in the scene, in the
    scene's length unit).  The default is the kit as it is, in the units of its size."""
    unit: str = SIZE_UNITS
    scale: float = 1.0
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))  # orthogonal (a mirror too)
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def moves(self) -> bool:
        return self.scale != 1.0 or not np.array_equal(self.rotation, np.eye(3)) or np.any(self.offset != 0)

    def points(self, x: np.ndarray) -> np.ndarray:
        return self.scale * (x @ self.rotation.T) + self.offset if self.moves else x

    def directions(self, d: np.ndarray) -> np.ndarray:
        return d @ self.rotation.T if self.moves else d

    def header(self, columns: tuple[str, ...]) -> tuple[str, ...]:
        return tuple(f"{c} ({self.unit})" if c in LENGTH_COLUMNS else c for c in columns)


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


def strut_table(kit, placement: Placement = Placement()):
    """Per module strut: its class index (-1: special), nominal length, actual length, deviation; the
    lengths as ``placement`` puts them (the actual ones from its vertices), the classes the kit's own."""
    r = kit.rationalized
    s = kit.struts
    actual = kit.strut_lengths()
    nominal = r.classes.nominal[r.spring_class[s.spring]]
    deviation = actual / nominal - 1.0
    cls = np.where(np.abs(deviation) <= r.tolerance, r.spring_class[s.spring], -1)
    if placement.moves:
        v = placement.points(s.mesh.vertices)
        actual = np.linalg.norm(v[s.edges[:, 1]] - v[s.edges[:, 0]], axis=1)
        nominal = placement.scale * nominal
        deviation = actual / nominal - 1.0
    return cls, nominal, actual, deviation


def type_names(counts: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Joint types numbered by how many joints they have (J001 the most common): (rank per type, names)."""
    order = np.lexsort((np.arange(len(counts)), -counts))
    rank = np.empty(len(counts), np.int64)
    rank[order] = np.arange(len(counts))
    return rank, [f"J{i + 1:03d}" for i in range(len(counts))]


def write_parts(kit, folder: Path, header: str, rings=None, hub_diameter: float | None = None,
                deadline: Deadline = UNLIMITED, placement: Placement = Placement()) -> list[str]:
    """Every file of the kit, as ``placement`` puts it, into ``folder`` (which exists); returns the
    names written (``hubs/`` with one STL per joint type when a strut diameter is given, in the
    placement's unit).  LimitExceeded when ``deadline`` passes before a file (the files before it
    stay: the folder is the caller's to drop)."""
    folder = Path(folder)
    mesh = kit.struts.mesh
    due = lambda name: deadline.check(f"writing the parts ({name})")  # noqa: E731
    due("module.obj")
    io.write_obj(folder / "module.obj", placement.points(mesh.vertices), mesh.faces,
                 header + f"\nrationalized module: its edges are the struts; lengths in {placement.unit}")
    due("cutlist.csv")
    write_cutlist(kit, folder / "cutlist.csv", folder / "cutlist_summary.csv", placement)
    due("joints.csv")
    write_joints(kit, folder / "joints.csv", placement)
    due("cutlist.svg")
    write_svg(kit, folder / "cutlist.svg", placement)
    written = ["module.obj", "cutlist.csv", "cutlist_summary.csv", "joints.csv", "cutlist.svg"]
    if rings is not None:
        due("rings.csv")
        write_rings(kit, rings, folder / "rings.csv", folder / "ring_pairs.csv", placement)
        written += ["rings.csv", "ring_pairs.csv"]
    if hub_diameter:
        due("hubs")
        write_hubs(kit, folder / "hubs", hub_diameter, placement)
        written.append("hubs")
    return written


def export_kit(kit, folder: Path, header: str, rings=None, hub_diameter: float | None = None,
               placement: Placement = Placement()) -> list[str]:
    """The kit as a folder of its own: ``folder`` must be absent, empty or an earlier kit (its
    tpms_parts.json lists every file in it and names the length unit), else FolderError before
    anything is written.  The kit is written beside it and renamed into place whole (folders.publish),
    so the folder holds the earlier kit or the new one, never a mix, and a failure leaves the earlier
    one as it was.  Returns the names written at the top of the folder."""
    folder = folders.check_target(Path(folder), MANIFEST)
    written = folders.staging(folder, MANIFEST)
    try:
        names = write_parts(kit, written.output, header, rings, hub_diameter, placement=placement)
        io.write_json(written.output / MANIFEST, {
            **folders.manifest_record(folders.listing(written.output) + [MANIFEST]), "length_unit": placement.unit})
        folders.publish(written, folder)
    finally:
        written.remove()
    return names + [MANIFEST]


def write_hubs(kit, folder: Path, diameter: float, placement: Placement = Placement()) -> None:
    """One printable hub per joint type (at the default tolerance), ``hubs/J001.stl`` ...: a core
    and a socket per strut direction, sized by the strut ``diameter`` (joints.hub_solid), turned as
    ``placement`` turns the kit (a mirrored kit takes mirrored hubs)."""
    from .joints import hub_solid, type_stars, write_stl

    types = kit.joints[kit.settings.joint_tolerance_deg]
    rank, names = type_names(types.counts)
    folder.mkdir()
    for t, star in enumerate(type_stars(kit.stars, types)):
        name = names[rank[t]]
        write_stl(folder / f"{name}.stl", hub_solid(placement.directions(star), diameter), name)


def _rows(fmt: str, values: np.ndarray) -> list[str]:
    """Each row of ``values`` formatted by ``fmt`` (one % over all of them: much faster than one per row)."""
    return ((fmt + "\n") * len(values) % tuple(values.ravel().tolist())).split("\n")[:-1]


def write_cutlist(kit, path: Path, summary_path: Path, placement: Placement = Placement()) -> None:
    s = kit.struts
    cls, nominal, actual, deviation = strut_table(kit, placement)
    r = kit.rationalized
    k = len(r.classes.nominal)
    names = np.array(class_names(k) + [SPECIAL], object)
    joint = np.array(s.joint_labels, object)
    # the class and the nominal length: one of 2 K strings (a standard strut, or a special nearest that class)
    nearest = r.spring_class[s.spring]
    standard = placement.scale * r.classes.nominal
    heads = np.array([f"{n},{x:.12g}" for n, x in zip(class_names(k), standard)]
                     + [f"{SPECIAL},{x:.12g}" for x in standard], object)
    head = heads[nearest + k * (cls < 0)]
    lengths = _rows("%.12g,%.6e", np.stack([actual, deviation], axis=1))
    body = "".join([f"{a},{b},{c},{d},{e}\n" for a, b, c, d, e in zip(
        s.strut_labels, head.tolist(), lengths, joint[s.edges[:, 0]].tolist(), joint[s.edges[:, 1]].tolist())])
    Path(path).write_text(",".join(placement.header(CUTLIST_COLUMNS)) + "\n" + body)
    rows = []
    for c, name in enumerate(names):
        sel = cls == (c if name != SPECIAL else -1)
        if name == SPECIAL and not sel.any():
            continue
        nom = "" if name == SPECIAL else repr(float(standard[c]))
        worst = float(np.abs(deviation[sel]).max()) if sel.any() else 0.0
        rows.append((name, int(sel.sum()), nom, float(actual[sel].sum()), worst,
                     float(actual[sel].min()) if sel.any() else "", float(actual[sel].max()) if sel.any() else ""))
    io.write_csv(summary_path, placement.header(SUMMARY_COLUMNS), rows)


def write_joints(kit, path: Path, placement: Placement = Placement()) -> None:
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
        directions = placement.directions(np.einsum("nij,nkj->nki", rot[g[sel]], stars))
        numbers = _rows("%.9g %.9g %.9g," + " ".join(["%.5f %.5f %.5f"] * int(k)), np.concatenate(
            [placement.points(mesh.vertices[sel]), directions.reshape(len(sel), -1)], axis=1))
        lines[sel] = [f"{a},{b},{k},{c}" for a, b, c in zip([labels_[i] for i in sel], joint_names[sel].tolist(), numbers)]
    Path(path).write_text(",".join(placement.header(JOINT_COLUMNS)) + "\n" + "\n".join(lines.tolist()) + "\n")


def _esc(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


# the assembly sheet is drawn on A4 landscape, its user unit a millimetre of the page
PAGE = (297.0, 210.0)
MARGIN = 10.0
TITLE, TEXT, SMALL = 4.5, 3.0, 2.5  # font sizes, mm: SMALL is the least that stays readable printed
CHAR = 0.6  # a monospace character's advance, in font sizes (the sheet's font is monospace)
PITCH = 1.4  # a line's height, in font sizes
GAP = 6.0  # between the sheet's blocks, mm
COLUMN_GAP = 3.0
SWATCH = 5.0  # the class colour before its name in the table, mm
HISTOGRAM = (90.0, 36.0)  # the bars' block, mm
HISTOGRAM_BINS = np.linspace(-5.0, 5.0, 41)  # per cent
PALETTE = ["#d33", "#36c", "#2a2", "#c6c", "#e90", "#0aa", "#963", "#777"]
SPECIAL_COLOUR = "#000"


def _text(x: float, y: float, text: str, size: float, anchor: str = "start", bold: bool = False,
          fill: str | None = None, cls: str | None = None, halo: bool = False) -> str:
    """One line of text; a ``halo`` (white, under the glyphs) keeps it readable over the drawing's lines."""
    extra = (f' text-anchor="{anchor}"' if anchor != "start" else "") + (' font-weight="bold"' if bold else "") \
        + (f' fill="{fill}"' if fill else "") + (f' class="{cls}"' if cls else "") \
        + (' stroke="#fff" stroke-width="0.5" paint-order="stroke"' if halo else "")
    return f'<text x="{x:.2f}" y="{y:.2f}" font-size="{size:g}"{extra}>{_esc(text)}</text>'


def _paragraph(x: float, y: float, text: str, size: float, width: float, bold: bool = False) -> tuple[list[str], float]:
    """``text`` in lines no wider than ``width`` (words kept whole) from the top ``y``: (elements, height)."""
    per_line = max(1, int(width / (CHAR * size)))
    lines, line = [], ""
    for word in text.split():
        if line and len(line) + 1 + len(word) > per_line:
            lines.append(line)
            line = word
        else:
            line = f"{line} {word}" if line else word
    lines.append(line)
    pitch = PITCH * size
    elements = [_text(x, y + (i + 1) * pitch - 0.3 * size, t, size, bold=bold) for i, t in enumerate(lines)]
    return elements, len(lines) * pitch


def _colour(index: int) -> str:
    return SPECIAL_COLOUR if index < 0 else PALETTE[index % len(PALETTE)]


def _label_boxes(x: np.ndarray, baseline: np.ndarray, texts: list[str], size: float) -> np.ndarray:
    """(n, 4) boxes x0, y0, x1, y1 of texts centred on x, standing on ``baseline``, ``size`` high."""
    half = 0.5 * CHAR * size * np.array([len(t) for t in texts], float)
    return np.column_stack([x - half, baseline - size, x + half, baseline])


def _overlapping(boxes: np.ndarray) -> bool:
    a, b = boxes[:, None], boxes[None, :]
    hit = (a[..., 0] < b[..., 2]) & (b[..., 0] < a[..., 2]) & (a[..., 1] < b[..., 3]) & (b[..., 1] < a[..., 3])
    np.fill_diagonal(hit, False)
    return bool(hit.any())


def _scale_bar_length(most: float) -> float:
    """The longest 1, 2 or 5 times a power of ten not above ``most``."""
    power = 10.0 ** np.floor(np.log10(most))
    return max(m * power for m in (1.0, 2.0, 5.0) if m * power <= most * (1 + 1e-12))


def _table_blocks(x: float, top: float, rows: list[tuple], unit: str, per_block: int) -> tuple[list[str], float]:
    """The class table from (x, top), ``per_block`` rows to a block, the blocks side by side: one
    text per cell (the class name after its colour, the numbers right-aligned), so the columns line
    up whatever the viewer's font.  Returns (elements, the width one block takes with its gap)."""
    head = [("class", ""), ("nominal", f"({unit})"), ("count", ""), ("total", f"({unit})"), ("worst", "(%)")]
    cells = [[name, "own" if nominal is None else f"{nominal:.6g}", f"{count}", f"{total:.6g}", f"{worst:.3f}"]
             for name, _, nominal, count, total, worst in rows]
    widths = [CHAR * TEXT * max(len(t) for t in [*h, *(c[i] for c in cells)]) for i, h in enumerate(head)]
    block_width = SWATCH + sum(widths) + COLUMN_GAP * (len(widths) - 1)
    pitch = PITCH * TEXT
    parts = []
    for b, first in enumerate(range(0, len(rows), per_block)):
        x0 = x + b * (block_width + GAP)
        ends = x0 + SWATCH + np.cumsum(widths) + COLUMN_GAP * np.arange(len(widths))
        columns = [x0 + SWATCH] + ends[1:].tolist()
        anchors = ["start"] + ["end"] * (len(head) - 1)
        parts.append('<g class="table-block">')
        for line, texts in enumerate(zip(*head)):
            parts += [_text(columns[i], top + (line + 1) * pitch - 0.3 * TEXT, t, TEXT, anchors[i], bold=True,
                            cls=f"table-column-{i}") for i, t in enumerate(texts) if t]
        for r, (row, texts) in enumerate(zip(rows[first:first + per_block], cells[first:first + per_block])):
            y = top + (r + 3) * pitch - 0.3 * TEXT
            colour = _colour(row[1])
            parts.append(f'<line x1="{x0:.2f}" y1="{y - 0.35 * TEXT:.2f}" x2="{x0 + SWATCH - 1.5:.2f}" '
                         f'y2="{y - 0.35 * TEXT:.2f}" stroke="{colour}" stroke-width="1.2"/>')
            parts += [_text(columns[i], y, t, TEXT, anchors[i], fill=colour if i == 0 else None,
                            cls=f"table-column-{i}") for i, t in enumerate(texts)]
        parts.append("</g>")
    return parts, block_width + GAP


def _histogram(x: float, top: float, width: float, deviation_pct: np.ndarray) -> tuple[list[str], float]:
    """The struts' deviations from their class in bins of 0.25 %, the outer bins holding all beyond
    +-5 %: (elements, height)."""
    parts, used = _paragraph(x, top, "struts by deviation from their class length (%)", TEXT, width, bold=True)
    hist, _ = np.histogram(np.clip(deviation_pct, -5.0, 5.0), bins=HISTOGRAM_BINS)
    bars_top, bars_height = top + used, HISTOGRAM[1]
    base = bars_top + bars_height
    per_count = bars_height / max(int(hist.max()), 1)
    bar = width / len(hist)
    parts.append('<g id="histogram">')
    parts += [f'<rect x="{x + i * bar:.2f}" y="{base - h * per_count:.2f}" width="{0.85 * bar:.2f}" '
              f'height="{h * per_count:.2f}" fill="#4a7"><title>{HISTOGRAM_BINS[i]:.2f} to '
              f'{HISTOGRAM_BINS[i + 1]:.2f} %: {h}</title></rect>' for i, h in enumerate(hist.tolist())]
    parts.append("</g>")
    parts.append(f'<line x1="{x:.2f}" y1="{base:.2f}" x2="{x + width:.2f}" y2="{base:.2f}" stroke="#000" '
                 f'stroke-width="0.2"/>')
    ticks = base + PITCH * SMALL
    parts += [_text(x + (t + 5) / 10 * width, ticks, f"{t}", SMALL, "middle") for t in (-5, -3, -1, 0, 1, 3, 5)]
    caption, more = _paragraph(x, ticks + 0.5, f"the tallest bar: {int(hist.max())} struts; the outer bins hold "
                               f"all beyond +-5 %", SMALL, width)
    return parts + caption, ticks + 0.5 + more - top


def _patch_drawing(box: tuple[float, float, float, float], uv: np.ndarray, springs: np.ndarray,
                   spring_class: np.ndarray, class_labels: list[str], scale: float, unit: str) -> list[str]:
    """The patch in ``box`` (x0, y0, x1, y1), fitted to it, its springs coloured by class: labelled
    spring by spring and particle by particle (``s12 A``, else ``s12``; ``p3``) when no two labels
    overlap, else by the table's colours alone; a scale bar under it."""
    x0, y0, x1, y1 = box
    springs = np.asarray(springs)
    ends = np.concatenate([0.5 * (uv[springs[:, 0]] + uv[springs[:, 1]]), uv])  # where the labels go
    particles = [f"p{i}" for i in range(len(uv))]
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    span = np.maximum(hi - lo, 1e-300)
    bar_room = 2 * PITCH * SMALL + 1.0  # the scale bar and its label
    captions = {True: "the fundamental patch on its base plane: every module strut is a copy of a spring s, every "
                      "joint of a particle p; struts coloured by class as in the table",
                False: f"the fundamental patch on its base plane, its {len(springs)} springs coloured by class as in "
                       f"the table (too many to label at this size)"}

    def fit(texts, caption_height):  # page mm per unit of uv and the drawing's corner, every label inside
        half = 0.5 * CHAR * SMALL * max((len(t) for t in texts), default=0)
        above, below = (0.65 * SMALL, 0.35 * SMALL) if texts else (0.0, 0.0)  # a label's box about its centre
        k = min((x1 - x0 - 2 * half) / span[0], (y1 - y0 - caption_height - bar_room - above - below) / span[1])
        return k, x0 + half, y0 + caption_height + above

    def place(k, ox, oy, points):
        return ox + (points[:, 0] - lo[0]) * k, oy + (hi[1] - points[:, 1]) * k

    labelled = None
    caption, height = _paragraph(x0, y0, captions[True], TEXT, x1 - x0, bold=True)
    for texts in ([f"s{e} {class_labels[c] if c >= 0 else SPECIAL}" for e, c in enumerate(spring_class.tolist())],
                  [f"s{e}" for e in range(len(springs))]):
        texts = texts + particles
        k, ox, oy = fit(texts, height)
        if k <= 0 or CHAR * SMALL * SMALL * sum(map(len, texts)) > 0.5 * span.prod() * k * k:
            continue  # the labels would cover more than half the drawing: they cannot all fit
        x, y = place(k, ox, oy, ends)
        if not _overlapping(_label_boxes(x, y + 0.35 * SMALL, texts, SMALL)):
            labelled = texts, x, y
            break
    if labelled is None:
        caption, height = _paragraph(x0, y0, captions[False], TEXT, x1 - x0, bold=True)
        k, ox, oy = fit([], height)
    parts = caption
    qx, qy = place(k, ox, oy, uv)
    stroke = float(np.clip(0.1 * k * np.median(np.linalg.norm(uv[springs[:, 1]] - uv[springs[:, 0]], axis=1)),
                           0.05, 0.4))
    parts += [f'<line x1="{qx[i]:.2f}" y1="{qy[i]:.2f}" x2="{qx[j]:.2f}" y2="{qy[j]:.2f}" stroke="{_colour(c)}" '
              f'stroke-width="{stroke:.2f}"/>' for (i, j), c in zip(springs.tolist(), spring_class.tolist())]
    if labelled:
        texts, x, y = labelled
        fills = [_colour(c) for c in spring_class.tolist()] + [None] * len(uv)
        parts += [_text(lx, ly + 0.35 * SMALL, t, SMALL, "middle", fill=fill, halo=True)
                  for t, lx, ly, fill in zip(texts, x.tolist(), y.tolist(), fills)]
    per_unit = k / scale  # page mm per unit of length
    length = _scale_bar_length(0.3 * (x1 - x0) / per_unit)
    bar_y, bar_end = oy + span[1] * k + SMALL, x0 + length * per_unit
    parts.append(f'<g id="scale-bar"><line x1="{x0:.2f}" y1="{bar_y:.2f}" x2="{bar_end:.2f}" y2="{bar_y:.2f}" '
                 f'stroke="#000" stroke-width="0.6"/>')
    parts += [f'<line x1="{end:.2f}" y1="{bar_y - 1:.2f}" x2="{end:.2f}" y2="{bar_y + 1:.2f}" stroke="#000" '
              f'stroke-width="0.3"/>' for end in (x0, bar_end)]
    parts.append(_text(x0, bar_y + 1.0 + PITCH * SMALL, f"{length:g} {unit}", SMALL) + "</g>")
    return parts


def assembly_sheet(title: str, subtitle: str, rows: list[tuple], deviation_pct: np.ndarray, uv: np.ndarray,
                   springs: np.ndarray, spring_class: np.ndarray, class_labels: list[str], scale: float,
                   unit: str) -> str:
    """The SVG of an A4 landscape sheet (its user unit a millimetre of the page; no text under
    2.5 mm, none over another): the title, the class table, the histogram of the struts' deviations
    from their class, and the patch drawn at ``uv``, its springs coloured by class (``spring_class``,
    -1 special).  ``rows``: (name, class index or -1, nominal length or None, count, total length,
    worst deviation in per cent); ``scale``: units of length per unit of ``uv``."""
    width, height = PAGE
    top, bottom, right = MARGIN, height - MARGIN, width - MARGIN
    parts, used = _paragraph(MARGIN, top, title, TITLE, right - MARGIN, bold=True)
    elements, more = _paragraph(MARGIN, top + used, subtitle, TEXT, right - MARGIN)
    parts += elements
    top += used + more + 0.5 * GAP
    # the histogram under the table when both fit, else the table's rows in blocks side by side and the
    # histogram beside them, above the patch
    histogram, histogram_height = _histogram(0.0, 0.0, HISTOGRAM[0], deviation_pct)
    pitch = PITCH * TEXT
    under = len(rows) <= int((bottom - top - histogram_height - GAP) / pitch) - 2
    per_block = len(rows) if under else int((bottom - top) / pitch) - 2
    table, block_width = _table_blocks(MARGIN, top, rows, unit, per_block)
    parts += table
    blocks = -(-len(rows) // per_block)
    if under:
        elements, _ = _histogram(MARGIN, top + (len(rows) + 2) * pitch + GAP, HISTOGRAM[0], deviation_pct)
        left = MARGIN + max(block_width, HISTOGRAM[0] + GAP)
        patch_top = top
    else:
        left = MARGIN + blocks * block_width
        elements, used = _histogram(left, top, min(HISTOGRAM[0], right - left), deviation_pct)
        patch_top = top + used + GAP
    parts += elements
    parts += _patch_drawing((left, patch_top, right, bottom), uv, springs, spring_class, class_labels, scale, unit)
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{width:g}mm" height="{height:g}mm" '
            f'viewBox="0 0 {width:g} {height:g}" font-family="monospace">\n' + "\n".join(parts) + "\n</svg>\n")


def table_rows(names: list[str], nominal: np.ndarray, cls: np.ndarray, lengths: np.ndarray,
               deviation: np.ndarray) -> list[tuple]:
    """The sheet's class table: per class that has struts, then the specials (``cls`` -1), (name,
    class index, nominal length or None, count, total length, worst deviation in per cent)."""
    rows = []
    for c, name in [*enumerate(names), (-1, SPECIAL)]:
        sel = cls == c
        if sel.any():
            rows.append((name, c, None if c < 0 else float(nominal[c]), int(sel.sum()), float(lengths[sel].sum()),
                         100 * float(np.abs(deviation[sel]).max())))
    return rows


def write_svg(kit, path: Path, placement: Placement = Placement()) -> None:
    """The assembly sheet (assembly_sheet) of the kit, its lengths as ``placement`` puts them."""
    r = kit.rationalized
    cls, _, actual, deviation = strut_table(kit, placement)
    names = class_names(len(r.classes.nominal))
    rows = table_rows(names, placement.scale * r.classes.nominal, cls, actual, deviation)
    unit = placement.unit
    title = f"TPMS Grower cut list: cell {kit.cell.name}, a = {placement.scale * kit.size:.6g} {unit}"
    subtitle = (f"{len(actual)} struts in {len(names)} standard lengths within +-{100 * r.tolerance:g} % and "
                f"specials (cut to their own lengths), {len(kit.struts.mesh.vertices)} joints; lengths in {unit}")
    st = kit.state
    uv = np.stack([st.positions @ kit.cell.base_u, st.positions @ kit.cell.base_v], axis=1)
    spring_class = np.where(r.special, -1, r.spring_class)
    Path(path).write_text(assembly_sheet(title, subtitle, rows, 100 * deviation, uv, st.springs, spring_class, names,
                                         placement.scale, unit))


RING_COLUMNS = ("label", "class", "radius", "rod_length", "centre", "normal")
PAIR_COLUMNS = ("strut", "ring_a", "ring_b", "overlap", "linked")


def write_rings(kit, rings: RingSet, path, pairs_path, placement: Placement = Placement()) -> None:
    """One row per module ring: its joint's label, class, radius, rod length (2 pi r + splice),
    centre and normal as ``placement`` puts the module; and one per neighbour pair (a strut): the two
    rings, the overlap r_a + r_b - l and whether they link (1) or not (0), as the rings were optimized
    (the same for every copy of a patch spring: a symmetry operation changes neither)."""
    _, g, v = kit.struts.mesh.source.T  # the kit is one module
    mats = kit.group.matrices
    centre = placement.points(np.einsum("nij,nj->ni", mats[g, :3, :3], rings.positions[v]) + mats[g, :3, 3] * kit.size)
    normal = placement.directions(np.einsum("nij,nj->ni", mats[g, :3, :3], rings.normals[v]))
    radius = placement.scale * rings.radii[rings.ring_class[v]]
    numbers = _rows("%.9g,%.9g,%.9g %.9g %.9g,%.6f %.6f %.6f",
                    np.column_stack([radius, 2 * np.pi * radius + placement.scale * rings.splice, centre, normal]))
    names = np.array(["a", "b", "c"], object)[rings.ring_class[v]].tolist()
    labels = kit.struts.joint_labels
    body = "".join([f"{a},{b},{c}\n" for a, b, c in zip(labels, names, numbers)])
    Path(path).write_text(",".join(placement.header(RING_COLUMNS)) + "\n" + body)
    s = kit.struts
    _, overlap, link = pair_states(rings.positions, kit.state.springs, rings.ring_class, rings.radii, rings.normals)
    joint = np.array(labels, object)
    values = _rows("%.9g,%d", np.column_stack([placement.scale * overlap[s.spring], link[s.spring]]))
    body = "".join([f"{a},{b},{c},{d}\n" for a, b, c, d in zip(
        s.strut_labels, joint[s.edges[:, 0]].tolist(), joint[s.edges[:, 1]].tolist(), values)])
    Path(pairs_path).write_text(",".join(placement.header(PAIR_COLUMNS)) + "\n" + body)
