"""TPMS Grower's engine: pure Python, numpy and scipy; no Blender module is imported here."""
