"""What differs between the Blender versions the extension supports (4.2 LTS to the newest), in one place.

Each difference is a fact measured in those versions and tested in tests/test_blender_compat.py;
the rest of the extension uses only these names, never ``bpy.app.version``.
"""

from __future__ import annotations

import bpy

# 4.5+: custom normals are a free float3 "custom_normal" point attribute, which Flip Faces keeps as
# they are; 4.2-4.4 store them relative to the faces (set through normals_split_custom_set_*), so
# Flip Faces negates them, and Realize Instances drops them in 4.2.
FREE_NORMALS = bpy.app.version >= (4, 5, 0)

# Whether Realize Instances keeps a mesh's custom normals: bpy 4.2.0 drops them (the realized copies
# shade with their own normals), 5.0.1 and 5.3.1 keep them; 4.3-4.4 (the old normals API) not measured.
REALIZE_KEEPS_CUSTOM_NORMALS = FREE_NORMALS

# 5.2 and later (the RNA type GeometryNodesModifierInterface is in bpy 5.2.0 and 5.3.1, not in 5.0.1
# or 5.1.0): a Geometry Nodes modifier's inputs are RNA properties under
# ``modifier.properties.inputs.<identifier>.value``; 5.3.1 refuses the older ID properties
# ``modifier[identifier]`` ("this type doesn't support IDProperties").
MODIFIER_INPUTS_AS_RNA = "properties" in bpy.types.NodesModifier.bl_rna.properties


# 4.5+: a path property that accepts "//" (the .blend's folder) says so with the option
# PATH_SUPPORTS_BLEND_RELATIVE; without it 4.5+ marks a "//" path as unsupported in its field.
# 4.2-4.4 have no such option (every path may start with "//").
BLEND_RELATIVE_PATH = ({'PATH_SUPPORTS_BLEND_RELATIVE'}
                       if "is_path_supports_blend_relative" in bpy.types.Property.bl_rna.properties else set())


def modifier_input(mod, identifier: str):
    """The value of a Geometry Nodes modifier's input (None where it has none)."""
    if MODIFIER_INPUTS_AS_RNA:
        item = getattr(mod.properties.inputs, identifier, None)
        return None if item is None else item.value
    return mod.get(identifier)


def set_modifier_input(mod, identifier: str, value) -> None:
    if MODIFIER_INPUTS_AS_RNA:
        getattr(mod.properties.inputs, identifier).value = value
    else:
        mod[identifier] = value


def eevee_engine() -> str:
    """EEVEE's engine id: 'BLENDER_EEVEE_NEXT' in 4.2-4.4, 'BLENDER_EEVEE' again from 4.5 on."""
    items = bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items.keys()
    return "BLENDER_EEVEE_NEXT" if "BLENDER_EEVEE_NEXT" in items else "BLENDER_EEVEE"
