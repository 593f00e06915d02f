"""What differs between the Blender versions the extension supports (4.2 LTS to 5.x), in one place."""

import bpy

FREE_NORMALS = bpy.app.version >= (4, 5, 0)  # custom normals as a float3 "custom_normal" point attribute
