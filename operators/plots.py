"""The two plots of the Analysis section, drawn with numpy into image pixels.

- Growth curve: particles (blue, scaled to the run's maximum) and |area error| (orange, log scale
  from 1e-4 to 1) against iterations.
- Spring-length histogram: spring length / L from 0 to 2, the ideal length marked.

Images are named after the surface's id; pixels are written with ``foreach_set`` (float32 RGBA).
A ``gpu`` draw handler would not run headless; images are testable and show in the panel.
"""

from __future__ import annotations

import bpy
import numpy as np

from ..core.product.simulation import HISTORY_COLUMNS
from ..core.model.mesh import edge_lengths
from .registry import ensure_uid

WIDTH, HEIGHT = 192, 96
BACKGROUND = (0.12, 0.12, 0.12, 1.0)
GRID = (0.22, 0.22, 0.22, 1.0)
BLUE = (0.30, 0.60, 1.00, 1.0)
ORANGE = (1.00, 0.55, 0.15, 1.0)
WHITE = (0.85, 0.85, 0.85, 1.0)
HISTOGRAM_SPRINGS = 50_000  # at most this many springs (evenly strided) in the length histogram: a live
# tick redraws it, and at 10^5 particles all 4.6 x 10^5 springs would cost 25 ms for the same picture


def image_names(uid: str) -> tuple[str, str]:
    return f"TPMS Growth {uid[:8]}", f"TPMS Lengths {uid[:8]}"


def _canvas() -> np.ndarray:
    img = np.empty((HEIGHT, WIDTH, 4), np.float32)
    img[:] = BACKGROUND
    for y in (HEIGHT // 4, HEIGHT // 2, 3 * HEIGHT // 4):
        img[y, :] = GRID
    return img


def _polyline(img: np.ndarray, x: np.ndarray, y: np.ndarray, color) -> None:
    """A line through points given in pixel units (x right, y up), drawn by dense sampling."""
    if len(x) == 0:
        return
    if len(x) == 1:
        xs, ys = x, y
    else:
        seg = np.hypot(np.diff(x), np.diff(y))
        n = np.maximum(2, np.ceil(seg * 2).astype(int) + 1)
        xs = np.concatenate([np.linspace(x[i], x[i + 1], n[i]) for i in range(len(seg))])
        ys = np.concatenate([np.linspace(y[i], y[i + 1], n[i]) for i in range(len(seg))])
    xi = np.clip(np.round(xs).astype(int), 0, WIDTH - 1)
    yi = np.clip(np.round(ys).astype(int), 0, HEIGHT - 1)
    img[yi, xi] = color
    img[np.clip(yi + 1, 0, HEIGHT - 1), xi] = color


def growth_pixels(history: list, cell, size: float) -> np.ndarray:
    img = _canvas()
    if not history:
        return img
    h = np.array(history, np.float64).reshape(-1, len(HISTORY_COLUMNS))
    col = {name: i for i, name in enumerate(HISTORY_COLUMNS)}
    it = h[:, col["iteration"]]
    span = max(it.max(), 1.0)
    x = 2 + it / span * (WIDTH - 5)
    particles = h[:, col["particles"]]
    _polyline(img, x, 2 + particles / max(particles.max(), 1.0) * (HEIGHT - 5), BLUE)
    error = np.abs(cell.copies_per_unit_cell * h[:, col["patch_area"]] / size**2 / cell.reference_area - 1.0)
    log = (np.log10(np.clip(error, 1e-4, 1.0)) + 4.0) / 4.0
    _polyline(img, x, 2 + log * (HEIGHT - 5), ORANGE)
    return img


def histogram_pixels(lengths_over_l: np.ndarray) -> np.ndarray:
    img = _canvas()
    bins = WIDTH // 4
    counts, _ = np.histogram(np.clip(lengths_over_l, 0, 2), bins=bins, range=(0, 2))
    if counts.max() > 0:
        heights = np.round(counts / counts.max() * (HEIGHT - 4)).astype(int)
        for b, hgt in enumerate(heights):
            img[1:1 + hgt, 4 * b: 4 * b + 3] = BLUE
    img[:, WIDTH // 2] = WHITE  # L
    return img


def _image(name: str) -> bpy.types.Image:
    img = bpy.data.images.get(name)
    if img is None or tuple(img.size) != (WIDTH, HEIGHT):
        if img is not None:
            bpy.data.images.remove(img)
        img = bpy.data.images.new(name, WIDTH, HEIGHT, alpha=True, float_buffer=False)
        img.use_fake_user = True  # no material uses it: without this it would not be saved with the file
    return img


def update_plots(obj, sim) -> tuple:
    """Redraw the surface's two plot images from the simulation; returns (growth, lengths) images."""
    uid = ensure_uid(obj)
    growth_name, lengths_name = image_names(uid)
    growth = _image(growth_name)
    growth.pixels.foreach_set(growth_pixels(sim.history, sim.cell, sim.size).ravel())
    net = sim.net  # a ratio of lengths: the net in units of a is as good as the scaled state
    lengths = _image(lengths_name)
    stride = -(-net.spring_count // HISTOGRAM_SPRINGS) if net.spring_count else 1
    ratio = (edge_lengths(net.positions, net.springs[::stride]) / net.rest_lengths[::stride] if net.spring_count
             else np.zeros(0))
    lengths.pixels.foreach_set(histogram_pixels(ratio).ravel())
    for img in (growth, lengths):
        img.update()
        if not bpy.app.background and img.preview is not None:
            try:
                img.preview.reload()
            except (AttributeError, RuntimeError):
                pass
    return growth, lengths


def plot_images(obj):
    if not obj.tpms.uid:
        return None, None
    return tuple(bpy.data.images.get(n) for n in image_names(obj.tpms.uid))
