"""Rendering kernels of the synthetic data generator (numba): triangles, normals, the room.

This renderer makes the *images* of the synthetic sequences; it is deliberately unlike the
tracker's vertex-patch silhouettes (it fills real triangles), so the tracker is never graded on
its own model.

Pixel convention (as OpenCV and docs/architecture.md): the centre of pixel ``[r, c]`` is the image
point ``(u, v) = (c, r)``. A triangle covers a pixel when the pixel centre lies inside it or on an
edge; the z-buffer keeps the nearest surface (camera-frame depth, interpolated perspective-correctly
as ``1 / z``).

The room is ray cast per pixel (exact under lens distortion, since the rays come from the distorted
pixel grid): an axis-aligned box room (floor at z = 0, four walls, ceiling) with axis-aligned
boxes standing in it as furniture, all textured procedurally from a seeded hash noise of the world
hit point, and Lambert-shaded by one directional light plus ambient light.
"""

from __future__ import annotations

import numba
import numpy as np

from mmocap.camera import Camera, distort_normalized

#: Triangles with a vertex closer than this to the camera plane (metres) are dropped.
NEAR = 0.05

# Surface kinds written by :func:`raycast_room` into its ``kind`` output.
FLOOR, WALL, CEILING, BOX = 1, 2, 3, 4


@numba.njit(cache=True, nogil=True)
def rasterize(uv, depth, faces, colors, label, image, zbuf, labels):
    """Fill triangles into an image with a z-buffer (in place).

    Parameters
    ----------
    uv : (V, 2) float64
        Vertex image points ``(u, v)`` = (column, row), lens distortion already applied.
    depth : (V,) float64
        Camera-frame depth ``Zc`` of each vertex, metres; a triangle with a vertex nearer than
        :data:`NEAR` (or NaN) is skipped.
    faces : (T, 3) int32
        Vertex indices; both windings are drawn (no back-face culling: the z-buffer decides).
    colors : (V, C) float32
        Per-vertex colours, interpolated perspective-correctly over each triangle.
    label : int
        Written into ``labels`` wherever a triangle wins the depth test.
    image : (H, W, C) float32
        Colour output, written where a triangle wins.
    zbuf : (H, W) float64
        Depth buffer: a pixel is drawn only if the surface is nearer than the stored depth, which
        is then updated. Start from ``inf`` (or the background's depth).
    labels : (H, W) int32
        Label output.
    """
    height, width = zbuf.shape
    n_channels = colors.shape[1]
    for t in range(faces.shape[0]):
        i0, i1, i2 = faces[t, 0], faces[t, 1], faces[t, 2]
        z0, z1, z2 = depth[i0], depth[i1], depth[i2]
        if not (z0 > NEAR and z1 > NEAR and z2 > NEAR):
            continue
        u0, v0 = uv[i0, 0], uv[i0, 1]
        u1, v1 = uv[i1, 0], uv[i1, 1]
        u2, v2 = uv[i2, 0], uv[i2, 1]
        area = (u1 - u0) * (v2 - v0) - (v1 - v0) * (u2 - u0)
        if not abs(area) > 1e-12:  # also drops NaN image points
            continue
        c_lo = max(0, int(np.ceil(min(u0, min(u1, u2)))))
        c_hi = min(width - 1, int(np.floor(max(u0, max(u1, u2)))))
        r_lo = max(0, int(np.ceil(min(v0, min(v1, v2)))))
        r_hi = min(height - 1, int(np.floor(max(v0, max(v1, v2)))))
        if c_lo > c_hi or r_lo > r_hi:
            continue
        inv_area = 1.0 / area
        iz0, iz1, iz2 = 1.0 / z0, 1.0 / z1, 1.0 / z2
        for r in range(r_lo, r_hi + 1):
            for c in range(c_lo, c_hi + 1):
                # Barycentric weights from edge functions, normalised by the signed area so that
                # inside means all three are >= 0 whatever the winding.
                b0 = ((u2 - u1) * (r - v1) - (v2 - v1) * (c - u1)) * inv_area
                b1 = ((u0 - u2) * (r - v2) - (v0 - v2) * (c - u2)) * inv_area
                b2 = 1.0 - b0 - b1
                if b0 < 0.0 or b1 < 0.0 or b2 < 0.0:
                    continue
                w0, w1, w2 = b0 * iz0, b1 * iz1, b2 * iz2
                inv_z = w0 + w1 + w2
                z = 1.0 / inv_z
                if z >= zbuf[r, c]:
                    continue
                zbuf[r, c] = z
                labels[r, c] = label
                for k in range(n_channels):
                    image[r, c, k] = (w0 * colors[i0, k] + w1 * colors[i1, k] + w2 * colors[i2, k]) * z


@numba.njit(cache=True, nogil=True)
def vertex_normals(vertices, faces):
    """Unit vertex normals ``(V, 3) float64``: area-weighted sums of the adjacent face normals.

    Faces are counter-clockwise seen from outside, so the normals point outward. A vertex on no
    (or only degenerate) faces gets a zero normal.
    """
    normals = np.zeros(vertices.shape)
    for t in range(faces.shape[0]):
        a, b, c = faces[t, 0], faces[t, 1], faces[t, 2]
        e1x, e1y, e1z = vertices[b, 0] - vertices[a, 0], vertices[b, 1] - vertices[a, 1], vertices[b, 2] - vertices[a, 2]
        e2x, e2y, e2z = vertices[c, 0] - vertices[a, 0], vertices[c, 1] - vertices[a, 1], vertices[c, 2] - vertices[a, 2]
        # The cross product (length = twice the area: the area weighting), in scalars: no array per face.
        nx, ny, nz = e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x
        for i in (a, b, c):
            normals[i, 0] += nx
            normals[i, 1] += ny
            normals[i, 2] += nz
    for i in range(normals.shape[0]):
        length = np.sqrt(normals[i, 0] ** 2 + normals[i, 1] ** 2 + normals[i, 2] ** 2)
        if length > 0.0:
            normals[i] /= length
    return normals


@numba.njit(cache=True, nogil=True)
def point_box(uv, depth):
    """The box ``(u_lo, v_lo, u_hi, v_hi)`` of the image points in front of the camera, or None.

    Points with ``depth`` (V,) float64 above :data:`NEAR` and finite ``uv`` (V, 2) float64 count:
    the extent of the triangles :func:`rasterize` can draw.
    """
    u_lo, v_lo, u_hi, v_hi = np.inf, np.inf, -np.inf, -np.inf
    for i in range(uv.shape[0]):
        u, v = uv[i, 0], uv[i, 1]
        if depth[i] > NEAR and np.isfinite(u) and np.isfinite(v):
            u_lo, v_lo, u_hi, v_hi = min(u_lo, u), min(v_lo, v), max(u_hi, u), max(v_hi, v)
    if u_lo > u_hi:
        return None
    return u_lo, v_lo, u_hi, v_hi


@numba.njit(cache=True, nogil=True)
def scale_channels(source, gain, out):
    """``out = source * gain``: ``(H, W, C) float32`` C-contiguous arrays, ``gain (C,) float32``; returns ``out``."""
    flat, into = source.reshape(-1, source.shape[2]), out.reshape(-1, out.shape[2])
    for k in range(source.shape[2]):
        g = gain[k]
        for i in range(flat.shape[0]):
            into[i, k] = flat[i, k] * g
    return out


@numba.njit(cache=True, nogil=True)
def darken_floor(image, room, floor, soft, r0, c0, strength, gain):
    """``image[floor] = room[floor] * (1 - strength * soft) * gain`` over the window of ``soft (h, w)
    float32`` at ``(r0, c0)``; ``image`` and ``room`` (H, W, C) float32, ``gain`` (C,) float32.

    The float32 arithmetic of NumPy's ``image = room.copy()``, ``image[floor] *= (1.0 - strength *
    soft[floor])[:, None]``, ``image *= gain`` in the same order, so the images are the same bits;
    outside the window ``soft`` is 0 and ``image`` is ``room * gain`` already.
    """
    one = np.float32(1.0)
    for i in range(soft.shape[0]):
        for j in range(soft.shape[1]):
            if floor[r0 + i, c0 + j]:
                factor = one - strength * soft[i, j]
                for k in range(image.shape[2]):
                    image[r0 + i, c0 + j, k] = (room[r0 + i, c0 + j, k] * factor) * gain[k]


@numba.njit(cache=True, nogil=True)
def finish_body(image, labels, zbuf, depth, gain, packed):
    """After :func:`rasterize` drew the body (label 1) over the lit room: scale its pixels by
    ``gain`` (C,) float32 as the rest of ``image`` (H, W, C) float32 already is, pack its
    silhouette into ``packed`` (H, ceil(W / 8)) uint8 (``np.packbits(labels == 1, axis=1)``'s
    bits), and leave ``labels`` (H, W) int32 at 0 and ``zbuf`` (H, W) float64 at ``depth`` again
    (the pixels the body drew are exactly those it labelled), ready for the next frame.
    """
    height, width = labels.shape
    for r in range(height):
        for b in range(packed.shape[1]):
            bits = 0
            for c in range(8 * b, min(8 * b + 8, width)):
                if labels[r, c] == 1:
                    bits |= 0x80 >> (c - 8 * b)
                    for k in range(image.shape[2]):
                        image[r, c, k] *= gain[k]
                    labels[r, c] = 0
                    zbuf[r, c] = depth[r, c]
            packed[r, b] = bits


@numba.njit(cache=True, nogil=True)
def _quantise(x, noise):
    """One pixel of :func:`quantise_with_noise` (float32 in, uint8 out)."""
    sigma = np.sqrt(np.float32(2.0) + np.float32(0.025) * max(x, np.float32(0.0)))
    y = np.rint(x + sigma * noise)
    return np.uint8(min(max(y, np.float32(0.0)), np.float32(255.0)))


@numba.njit(cache=True, nogil=True)
def mosaic_with_noise(image, noise):
    """The RGGB raw image of a BGR ``(H, W, 3) float32`` image, through :func:`quantise_with_noise`:
    ``(H, W) uint8`` (one pass: no float32 raw image in between)."""
    height, width = image.shape[:2]
    out = np.empty((height, width), np.uint8)
    for r in range(height):
        for c in range(width):
            # R at even row and column, B at odd/odd, G elsewhere (BGR channel 2, 0, 1).
            k = 2 if (r % 2 == 0 and c % 2 == 0) else (0 if (r % 2 == 1 and c % 2 == 1) else 1)
            out[r, c] = _quantise(image[r, c, k], noise[r, c])
    return out


@numba.njit(cache=True, nogil=True)
def quantise_with_noise(raw, noise):
    """Signal-dependent sensor noise and quantisation: ``(H, W) float32`` -> ``(H, W) uint8``.

    ``clip(rint(raw + sqrt(2 + 0.025 max(raw, 0)) * noise), 0, 255)`` in float32, operation by
    operation as NumPy computes it (same bits).
    """
    out = np.empty(raw.shape, np.uint8)
    for r in range(raw.shape[0]):
        for c in range(raw.shape[1]):
            out[r, c] = _quantise(raw[r, c], noise[r, c])
    return out


@numba.njit(cache=True)
def _hash(ix, iy, iz, seed):
    """A float in [0, 1) from four integers (a 32-bit integer mix; the lattice of the noise)."""
    h = (ix * 374761393 + iy * 668265263 + iz * 2147483647 + seed * 144665) & 0xFFFFFFFF
    h = ((h ^ (h >> 13)) * 1274126177) & 0xFFFFFFFF
    h = h ^ (h >> 16)
    return h / 4294967296.0


@numba.njit(cache=True)
def _value_noise(x, y, seed):
    """Smooth 2-D value noise in [0, 1) with unit lattice spacing."""
    ix, iy = int(np.floor(x)), int(np.floor(y))
    fx, fy = x - ix, y - iy
    sx, sy = fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy)
    a = _hash(ix, iy, 0, seed)
    b = _hash(ix + 1, iy, 0, seed)
    c = _hash(ix, iy + 1, 0, seed)
    d = _hash(ix + 1, iy + 1, 0, seed)
    return (a + (b - a) * sx) + ((c + (d - c) * sx) - (a + (b - a) * sx)) * sy


@numba.njit(cache=True)
def _fbm(x, y, seed, octaves):
    """Fractal noise (``octaves`` doublings of frequency, halving amplitude), roughly in [0, 1)."""
    total, amplitude, norm = 0.0, 1.0, 0.0
    for o in range(octaves):
        total += amplitude * _value_noise(x, y, seed + 17 * o)
        norm += amplitude
        amplitude *= 0.5
        x *= 2.0
        y *= 2.0
    return total / norm


@numba.njit(cache=True)
def _floor_albedo(x, y, palette, seed, out):
    """Carpet tiles (0.5 m) with a per-tile tint, dark seams and fine fibre noise."""
    tile = 0.5
    tx, ty = int(np.floor(x / tile)), int(np.floor(y / tile))
    fx, fy = x / tile - tx, y / tile - ty
    choice = _hash(tx, ty, 1, seed)
    k = 0 if choice < 0.6 else (1 if choice < 0.9 else 2)
    tint = 0.92 + 0.16 * _hash(tx, ty, 2, seed)
    fibre = 0.85 + 0.3 * _fbm(x * 40.0, y * 40.0, seed + 5, 2)
    stain = 0.9 + 0.2 * _fbm(x * 0.8, y * 0.8, seed + 9, 3)
    seam = 0.6 if min(min(fx, 1.0 - fx), min(fy, 1.0 - fy)) < 0.02 else 1.0
    for ch in range(3):
        out[ch] = palette[k, ch] * tint * fibre * stain * seam


@numba.njit(cache=True)
def _wall_albedo(s, z, wall, palette, seed, out):
    """Painted wall with a skirting band, curtain panels with folds, and posters.

    ``s`` runs along the wall (metres), ``z`` is the height; ``palette`` rows 3.. are wall colours.
    """
    paint = 0.9 + 0.2 * _fbm(s * 3.0, z * 3.0, seed + 31 + wall, 3)
    panel = int(np.floor(s / 1.3))
    kind = _hash(panel, wall, 3, seed)
    if z < 0.12:  # skirting board
        for ch in range(3):
            out[ch] = palette[5, ch] * paint
        return
    if kind < 0.35:  # curtain: dark cloth with vertical folds
        fold = 0.75 + 0.25 * np.sin(s * 2.0 * np.pi / 0.14 + 3.0 * _value_noise(s * 2.0, z * 0.5, seed))
        for ch in range(3):
            out[ch] = palette[4, ch] * fold * (0.95 + 0.1 * _fbm(s * 20.0, z * 2.0, seed + 41, 2))
        return
    local_s = s - panel * 1.3
    if kind > 0.75 and 0.25 < local_s < 1.05 and 1.0 < z < 1.8:  # a poster on this panel
        cell = int(np.floor(local_s * 5.0)) + 7 * int(np.floor(z * 5.0))
        for ch in range(3):
            out[ch] = 40.0 + 200.0 * _hash(panel * 31 + cell, wall, 4 + ch, seed)
        return
    for ch in range(3):
        out[ch] = palette[3, ch] * paint


@numba.njit(cache=True)
def _slab(o, d, lo, hi):
    """Entry distance of the ray ``o + t d`` into the box [lo, hi] and the hit axis, or (-1, -1)."""
    t_near, t_far, axis = -1e30, 1e30, -1
    for k in range(3):
        if abs(d[k]) < 1e-12:
            if o[k] < lo[k] or o[k] > hi[k]:
                return -1.0, -1
            continue
        t1 = (lo[k] - o[k]) / d[k]
        t2 = (hi[k] - o[k]) / d[k]
        if t1 > t2:
            t1, t2 = t2, t1
        if t1 > t_near:
            t_near, axis = t1, k
        t_far = min(t_far, t2)
    if t_near > t_far or t_near <= 0.0:
        return -1.0, -1
    return t_near, axis


@numba.njit(cache=True, nogil=True)
def raycast_room(origin, rays, optical_axis, room, boxes, palette, light, ambient, seed, color, depth, kind):
    """Ray cast the furnished room for every pixel of one camera (in place).

    Parameters
    ----------
    origin : (3,) float64
        Camera centre, world metres (inside the room).
    rays : (H, W, 3) float64
        Unit world direction of the ray through each pixel centre.
    optical_axis : (3,) float64
        Unit world direction of the camera's Z axis (to turn ray lengths into depths).
    room : (3,) float64
        Half-length along X, half-length along Y and height of the room; centred on the origin.
    boxes : (B, 7) float64
        Furniture: ``x0, y0, z0, x1, y1, z1, palette row`` of axis-aligned boxes.
    palette : (K, 3) float64
        BGR albedos (0..255): rows 0-2 floor tiles, 3 wall paint, 4 curtain, 5 skirting,
        6 ceiling, 7.. furniture.
    light : (3,) float64
        Unit direction *towards* the light.
    ambient : float
        Ambient share of the lighting (0..1); the rest is Lambertian.
    seed : int
        Seed of the procedural textures.
    color : (H, W, 3) float32
        Shaded BGR output.
    depth : (H, W) float64
        Camera-frame depth of the visible surface.
    kind : (H, W) uint8
        :data:`FLOOR`, :data:`WALL`, :data:`CEILING` or :data:`BOX`.
    """
    height, width = depth.shape
    albedo = np.empty(3)
    normal = np.empty(3)
    lo = np.array([-room[0], -room[1], 0.0])
    hi = np.array([room[0], room[1], room[2]])
    for r in range(height):
        for c in range(width):
            d = rays[r, c]
            # Leaving the room box: the exit face is the nearest positive slab distance.
            t_hit, axis = 1e30, -1
            for k in range(3):
                if d[k] > 1e-12:
                    t = (hi[k] - origin[k]) / d[k]
                elif d[k] < -1e-12:
                    t = (lo[k] - origin[k]) / d[k]
                else:
                    continue
                if t < t_hit:
                    t_hit, axis = t, k
            box = -1
            box_axis = -1
            for b in range(boxes.shape[0]):
                t, k = _slab(origin, d, boxes[b, 0:3], boxes[b, 3:6])
                if k >= 0 and t < t_hit:
                    t_hit, box, box_axis = t, b, k
            p = origin + t_hit * d
            normal[:] = 0.0
            if box >= 0:
                kind[r, c] = BOX
                normal[box_axis] = -1.0 if d[box_axis] > 0 else 1.0
                row = int(boxes[box, 6])
                u = p[0] + p[1] if box_axis == 2 else (p[1] if box_axis == 0 else p[0])
                grain = 0.85 + 0.3 * _fbm(u * 25.0, p[2] * 2.0 + box_axis * 7.0, seed + 51 + box, 2)
                for ch in range(3):
                    albedo[ch] = palette[row, ch] * grain
            elif axis == 2 and d[2] < 0:
                kind[r, c] = FLOOR
                normal[2] = 1.0
                _floor_albedo(p[0], p[1], palette, seed, albedo)
            elif axis == 2:
                kind[r, c] = CEILING
                normal[2] = -1.0
                lamp = 1.25 if (abs((p[0] % 2.0) - 1.0) < 0.3 and abs((p[1] % 3.0) - 1.5) < 0.6) else 1.0
                for ch in range(3):
                    albedo[ch] = palette[6, ch] * lamp
            else:
                kind[r, c] = WALL
                normal[axis] = -1.0 if d[axis] > 0 else 1.0
                wall = 2 * axis + (1 if d[axis] > 0 else 0)
                _wall_albedo(p[1 - axis] + room[1 - axis], p[2], wall, palette, seed, albedo)
            lambert = max(0.0, normal[0] * light[0] + normal[1] * light[1] + normal[2] * light[2])
            shade = ambient + (1.0 - ambient) * lambert
            for ch in range(3):
                color[r, c, ch] = albedo[ch] * shade
            depth[r, c] = t_hit * (d[0] * optical_axis[0] + d[1] * optical_axis[1] + d[2] * optical_axis[2])


# The lens model of mmocap.camera compiled as it is: the same operations in the same order on
# scalars as NumPy makes on arrays, so the rays (and the images) keep their bits.
_distort_one = numba.njit(cache=True, nogil=True)(distort_normalized)


@numba.njit(cache=True, nogil=True)
def _undistort(xd, yd, dist, iterations, x, y):
    """Fixed-point inversion of the lens model, pixel by pixel: ``(N,) float64`` distorted
    normalised coordinates ``xd, yd`` to ideal ``x, y`` (written). One pass over the grid instead
    of 30 of NumPy's, each of a dozen full-grid temporaries."""
    for i in range(xd.shape[0]):
        xi, yi = xd[i], yd[i]
        for _ in range(iterations):
            dx, dy = _distort_one(xi, yi, dist)
            xi, yi = xi + (xd[i] - dx), yi + (yd[i] - dy)
        x[i], y[i] = xi, yi


def undistorted_rays(camera: Camera, iterations: int = 30) -> np.ndarray:
    """World directions of the rays through the centres of every pixel of ``camera``.

    The distortion is inverted by fixed-point iteration on the whole pixel grid (OpenCV's
    ``undistortPoints`` would drop a skewed ``K``); the residual is far below a pixel for
    HumanEva-like barrel distortion.

    Returns
    -------
    (H, W, 3) float64
        Unit vectors in the world frame.
    """
    K = camera.K
    rows, cols = np.mgrid[0 : camera.height, 0 : camera.width].astype(np.float64)
    yd = (rows - K[1, 2]) / K[1, 1]
    xd = (cols - K[0, 2] - K[0, 1] * yd) / K[0, 0]
    x, y = np.empty_like(xd), np.empty_like(yd)
    _undistort(xd.ravel(), yd.ravel(), np.asarray(camera.dist, dtype=np.float64), iterations, x.ravel(), y.ravel())
    directions = np.stack([x, y, np.ones_like(x)], axis=-1) @ camera.R  # R.T @ d per pixel
    return directions / np.linalg.norm(directions, axis=-1, keepdims=True)
