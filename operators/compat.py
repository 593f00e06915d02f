"""What differs between the Blender versions the extension supports (4.2 LTS to 5.x), in one place."""

import bpy

FREE_NORMALS = bpy.app.version >= (4, 5, 0)  # custom normals as a float3 "custom_normal" point attribute


def eevee_engine() -> str:
    """EEVEE's engine id: 'BLENDER_EEVEE_NEXT' in 4.2-4.4, 'BLENDER_EEVEE' again from 4.5 on."""
    items = bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items.keys()
    return "BLENDER_EEVEE_NEXT" if "BLENDER_EEVEE_NEXT" in items else "BLENDER_EEVEE"
