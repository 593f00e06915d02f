"""What a surface displays: the level shown (the fallback above a face count, for the viewport only:
a render shows the level asked for) and whether its mesh needs seam normals; the memory a render or
a bake of it would need.  Decided from the properties alone, below the stack and the registry."""

from __future__ import annotations

from ..core.model.cells import load_cell
from ..core.model.estimate import RENDER_BYTES_PER_FACE, available_memory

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


def render_faces(props, triangles: int) -> int:
    """Faces a render of the surface realizes: its asked-for level, both sheets with a thickness."""
    copies = load_cell(props.cell).group_order
    faces = {"PATCH": triangles, "MODULE": triangles * copies,
             "LATTICE": triangles * copies * props.lattice_x * props.lattice_y * props.lattice_z}[props.display]
    return 2 * faces if props.use_solidify and props.thickness > 0 else faces


def render_memory_message(scene) -> str:
    """One line when the surfaces a render of ``scene`` shows would need more memory than is available."""
    faces = sum(render_faces(obj.tpms, len(obj.data.polygons)) for obj in scene.objects
                if obj.type == 'MESH' and (obj.tpms.is_surface or obj.modifiers.get("TPMS Reflect"))
                and not obj.hide_render)
    need, have = faces * RENDER_BYTES_PER_FACE, available_memory()
    if need <= have:
        return ""
    return (f"this render realizes {faces:,} faces of TPMS surfaces, about {need / 2**30:.1f} GB, more than the "
            f"{have / 2**30:.1f} GB of memory available")
