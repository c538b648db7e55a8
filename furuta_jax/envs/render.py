"""A small NumPy rasteriser: the pendulum drawn in an oblique view as an RGB array (no plotting library)."""

from __future__ import annotations

import numpy as np

__all__ = ["draw", "SIZE"]

SIZE = 240
"""Width and height of the image (pixels)."""


def _line(img: np.ndarray, p: np.ndarray, q: np.ndarray, color, width: int) -> None:
    n = int(max(abs(q - p).max(), 1)) * 2 + 1
    pts = np.rint(p[None] + np.linspace(0.0, 1.0, n)[:, None] * (q - p)[None]).astype(int)
    r = width // 2
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            x, y = pts[:, 0] + dx, pts[:, 1] + dy
            ok = (x >= 0) & (x < img.shape[1]) & (y >= 0) & (y < img.shape[0])
            img[y[ok], x[ok]] = color


def draw(z: np.ndarray, plant) -> np.ndarray:
    """An RGB image (SIZE, SIZE, 3) uint8 of the state z (4,) of a plant (its l1, l2 set the scale):
    the base and the arm in grey and blue, the pendulum in red; phi2 = 0 points up."""
    l1, l2 = float(plant.l1), float(plant.l2)
    phi1, phi2 = float(z[0]), float(z[2])
    tip = np.array([l1 * np.cos(phi1), l1 * np.sin(phi1), 0.0])
    tangent = np.array([-np.sin(phi1), np.cos(phi1), 0.0])
    bob = tip + 2.0 * l2 * (np.sin(phi2) * tangent + np.array([0.0, 0.0, np.cos(phi2)]))
    scale = 0.42 * SIZE / (l1 + 2.0 * l2)

    def project(p):  # oblique view: x to the right, y into the picture (raised), z up
        return np.array([SIZE / 2 + scale * (p[0] + 0.35 * p[1]), SIZE * 0.55 - scale * (p[2] + 0.35 * p[1])])

    img = np.full((SIZE, SIZE, 3), 255, np.uint8)
    origin = np.zeros(3)
    _line(img, project(origin + np.array([0, 0, -0.6 * l1])), project(origin), (120, 120, 120), 7)
    _line(img, project(origin), project(tip), (40, 90, 200), 5)
    if np.all(np.isfinite(bob)):
        _line(img, project(tip), project(bob), (210, 50, 40), 4)
    return img
