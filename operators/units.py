"""The scene's length unit and where an object stands in it, for files written in that unit.

Blender stores lengths in Blender units and shows them as Blender units times the scene's Unit
Scale, in its Length unit (Adaptive: metres, or feet in imperial); with the unit system None it
shows the Blender units themselves, unscaled.
"""

from __future__ import annotations

import numpy as np

from ..core.model.errors import SettingsError
from ..core.product.fabrication.export import Placement
from .props_settings import typed

METRES = {'KILOMETERS': ("km", 1000.0), 'METERS': ("m", 1.0), 'CENTIMETERS': ("cm", 0.01),
          'MILLIMETERS': ("mm", 0.001), 'MICROMETERS': ("um", 1e-6), 'MILES': ("mi", 1609.344),
          'FEET': ("ft", 0.3048), 'INCHES': ("in", 0.0254), 'THOU': ("thou", 2.54e-5)}
ADAPTIVE = {'METRIC': 'METERS', 'IMPERIAL': 'FEET'}
BLENDER_UNITS = "Blender units"
UNIFORM = 1e-5  # relative: a float32 matrix's scales agree to about 1e-7


def scene_length_unit(scene) -> tuple[str, float]:
    """(the unit the scene shows lengths in, how many of it a Blender unit is)."""
    settings = scene.unit_settings
    if settings.system == 'NONE':
        return BLENDER_UNITS, 1.0
    name = ADAPTIVE[settings.system] if settings.length_unit == 'ADAPTIVE' else settings.length_unit
    symbol, metres = METRES[name]
    return symbol, float(f"{typed(settings.scale_length) / metres:.12g}")


def object_placement(obj, scene) -> Placement:
    """The object as it stands in the scene (its world matrix), in the scene's length unit.
    SettingsError for a non-uniform or sheared world scale: standard lengths do not survive it."""
    matrix = np.array(obj.matrix_world, float)
    linear = matrix[:3, :3]
    scales = np.linalg.norm(linear, axis=0)
    scale = typed(float(scales.mean()))
    if scale <= 0 or np.abs(linear.T @ linear / scale**2 - np.eye(3)).max() > UNIFORM:
        raise SettingsError(f"{obj.name!r} is scaled unevenly in the scene (world scale "
                            f"{', '.join(f'{s:.4g}' for s in scales)}): standard lengths do not survive it; "
                            f"scale it alike along X, Y and Z, or apply its scale (Ctrl+A)")
    u, _, vt = np.linalg.svd(linear / scale)
    unit, per_blender_unit = scene_length_unit(scene)
    return Placement(unit, scale * per_blender_unit, u @ vt, per_blender_unit * matrix[:3, 3])
