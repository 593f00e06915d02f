"""What a surface displays: the level shown (the fallback above a face count) and whether its
mesh needs seam normals.  Decided from the properties alone, below the stack and the registry."""

from __future__ import annotations

from ..core.cells import load_cell

# Faces above which a display level falls back to the next smaller one.
VIEW_FACE_LIMIT = {False: 8_000_000, True: 2_000_000}  # live instances, welded (realized) geometry


def effective_display(props, triangles: int) -> str:
    """The display level shown: the one asked for, or smaller when its face count is too high."""
    limit = VIEW_FACE_LIMIT[bool(props.weld)]
    order = ["PATCH", "MODULE", "LATTICE"]
    level = order.index(props.display)
    copies = load_cell(props.cell).group_order
    faces = {"PATCH": triangles, "MODULE": triangles * copies,
             "LATTICE": triangles * copies * props.lattice_x * props.lattice_y * props.lattice_z}
    while level > 0 and faces[order[level]] > limit:
        level -= 1
    return order[level]


def needs_seam_normals(props, triangles: int) -> bool:
    """Custom normals matter only where copies meet on screen: the live (unwelded) module or lattice."""
    return not props.weld and effective_display(props, triangles) != "PATCH"
