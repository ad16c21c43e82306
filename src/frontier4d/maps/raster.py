"""Polygon rasterisation that reproduces OpenCV's filled ``cv2.drawContours`` bit for bit (no OpenCV).

PseudoSLAM (the HouseExpo simulator, paper Sec. V-A) turns a HouseExpo ``verts`` polygon into a map with
``cv2.drawContours(img, [verts], 0, 255, -1)``. With ``thickness = -1`` OpenCV (``CollectPolyEdges`` +
``FillEdgeCollection`` in ``drawing.cpp``) does two things, which :func:`fill_polygon` repeats exactly:

1. every edge is drawn as an 8-connected Bresenham line (``cv::Line``, ``LINE_8``, walked left to right), so
   the boundary is always part of the filled region and 1-px / diagonal walls stay closed;
2. the interior is scan-converted: for each row ``y`` every non-horizontal edge with ``y0 <= y < y1`` gives
   an ``x`` in 16.16 fixed point (``x0 + (y - y0) * dx`` with ``dx`` truncated), active edges are sorted by
   ``x`` and consecutive pairs fill ``ceil(x_left) .. floor(x_right)`` inclusive (even-odd rule on pixel
   centres, which sit at integer coordinates).
"""

from __future__ import annotations

import numba
import numpy as np

_XY_SHIFT = 16
_XY_ONE = 1 << _XY_SHIFT


@numba.njit(cache=True)
def _draw_line(img: np.ndarray, x1: int, y1: int, x2: int, y2: int) -> None:
    """8-connected Bresenham line as ``cv::LineIterator(..., 8, left_to_right=true)`` sets it (value 1)."""
    if x2 < x1:  # left to right
        x1, y1, x2, y2 = x2, y2, x1, y1
    dx = x2 - x1
    dy = y2 - y1
    sy = 1
    if dy < 0:
        dy = -dy
        sy = -1
    h, w = img.shape
    if dy > dx:  # y is the major axis
        err = dy - 2 * dx
        x, y = x1, y1
        for _ in range(dy + 1):
            if 0 <= y < h and 0 <= x < w:
                img[y, x] = 1
            if err < 0:
                err += 2 * dy - 2 * dx
                x += 1
            else:
                err -= 2 * dx
            y += sy
    else:
        err = dx - 2 * dy
        x, y = x1, y1
        for _ in range(dx + 1):
            if 0 <= y < h and 0 <= x < w:
                img[y, x] = 1
            if err < 0:
                err += 2 * dx - 2 * dy
                y += sy
            else:
                err -= 2 * dy
            x += 1


@numba.njit(cache=True)
def _fill_polygon(img: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> None:
    n = xs.shape[0]
    h, w = img.shape
    # edges: y0, y1, x (fixed point at y0), dx (fixed point per row)
    ey0 = np.empty(n, np.int64)
    ey1 = np.empty(n, np.int64)
    ex = np.empty(n, np.int64)
    edx = np.empty(n, np.int64)
    m = 0
    px, py = xs[n - 1], ys[n - 1]
    for i in range(n):
        cx, cy = xs[i], ys[i]
        _draw_line(img, px, py, cx, cy)
        if py != cy:
            x0f = px << _XY_SHIFT
            x1f = cx << _XY_SHIFT
            num = x1f - x0f
            den = cy - py
            q = abs(num) // abs(den)  # C++ integer division truncates towards zero
            if (num < 0) != (den < 0):
                q = -q
            if py < cy:
                ey0[m], ey1[m], ex[m] = py, cy, x0f
            else:
                ey0[m], ey1[m], ex[m] = cy, py, x1f
            edx[m] = q
            m += 1
        px, py = cx, cy
    if m < 2:
        return
    ymin = ey0[:m].min()
    ymax = min(ey1[:m].max(), h)
    xsect = np.empty(m, np.int64)
    for y in range(max(ymin, 0), ymax):
        k = 0
        for j in range(m):
            if ey0[j] <= y < ey1[j]:
                xsect[k] = ex[j] + (y - ey0[j]) * edx[j]
                k += 1
        if k < 2:
            continue
        xa = np.sort(xsect[:k])
        for p in range(0, k - 1, 2):
            xl = (xa[p] + _XY_ONE - 1) >> _XY_SHIFT
            xr = xa[p + 1] >> _XY_SHIFT
            if xl < 0:
                xl = 0
            if xr >= w:
                xr = w - 1
            for x in range(xl, xr + 1):
                img[y, x] = 1


def fill_polygon(shape: tuple[int, int], vertices_xy: np.ndarray) -> np.ndarray:
    """Filled polygon (boundary included) on a ``shape`` grid, as ``cv2.drawContours(..., -1)`` draws it.

    Args:
        shape: ``(H, W)`` of the output.
        vertices_xy: ``int [N, 2]`` pixel coordinates ``(x = col, y = row)``, N >= 1.

    Returns:
        ``bool [H, W]``, True inside the polygon or on its 8-connected boundary.
    """
    v = np.asarray(vertices_xy, dtype=np.int64)
    img = np.zeros(shape, dtype=np.uint8)
    if v.shape[0] == 0:
        return img.astype(bool)
    _fill_polygon(img, np.ascontiguousarray(v[:, 0]), np.ascontiguousarray(v[:, 1]))
    return img.astype(bool)


def houseexpo_pixel_vertices(
    verts_m: np.ndarray, meter2pixel: float, border_pad: int = 1
) -> tuple[np.ndarray, tuple[int, int]]:
    """PseudoSLAM's ``jsonReader.read_json`` vertex transform and image size.

    ``verts * meter2pixel`` is truncated to int, shifted so the minimum x and y sit at ``border_pad``, and
    the image is ``(y_max - y_min + 2 * border_pad, x_max - x_min + 2 * border_pad)`` (H, W). With
    ``border_pad = 1`` (pseudoSLAM) the maximum vertex lands on the last row / column.
    """
    v = (np.asarray(verts_m, dtype=np.float64) * meter2pixel).astype(np.int64)
    xmin, ymin = v[:, 0].min(), v[:, 1].min()
    xmax, ymax = v[:, 0].max(), v[:, 1].max()
    shape = (int(ymax - ymin + 2 * border_pad), int(xmax - xmin + 2 * border_pad))
    v = v - np.array([xmin, ymin]) + border_pad
    return v, shape


def rasterize_houseexpo(verts_m: np.ndarray, meter2pixel: float = 16, border_pad: int = 1) -> np.ndarray:
    """HouseExpo polygon (metres) -> ``bool [H, W]`` free mask exactly as pseudoSLAM's ``read_json``."""
    v, shape = houseexpo_pixel_vertices(verts_m, meter2pixel, border_pad)
    return fill_polygon(shape, v)
