"""Numba z-buffer triangle rasterizer: the one hot loop of the renderer.

Conventions (shared with :class:`hmpo.camera.PinholeCamera`): pixel ``(u, v)`` has its centre
at integer coordinates, so a pixel is covered when its centre lies inside the projected
triangle (edges inclusive, like TinyRenderer). Points are in the camera optical frame.

The z-buffer holds inverse depth ``1/z`` (0 = empty, larger = nearer): ``1/z`` is affine in
screen space for a pinhole camera, so perspective-correct depth costs one add per pixel and no
division until the resolve pass. The face buffer holds the winning face index; colours and link
ids are looked up per pixel afterwards, which keeps the inner loop to one compare and two
stores. With radial distortion, vertices are projected exactly and the triangles between them
stay straight in the image (exact at vertices, sub-pixel elsewhere for small triangles).

Every kernel is ``@njit(cache=True)``: compiled once per machine into ``__pycache__`` and
loaded from there by each process (``warmup`` does it up front).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Lambert shading of a face: ambient + diffuse * max(0, n . light), light fixed in the camera
# frame (above-left of the camera, shining forward) so the overlay reads the same everywhere.
AMBIENT = 0.35
DIFFUSE = 0.65
_LIGHT = np.array([-0.3, -0.6, -1.0])
LIGHT_DIRECTION = _LIGHT / np.linalg.norm(_LIGHT)  # surface -> light, camera optical frame


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _project(x, y, z, fx, fy, cx, cy, k1, k2):
    xn = x / z
    yn = y / z
    if k1 != 0.0 or k2 != 0.0:
        r2 = xn * xn + yn * yn
        radial = 1.0 + k1 * r2 + k2 * r2 * r2
        xn *= radial
        yn *= radial
    return fx * xn + cx, fy * yn + cy


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _fill_triangle(x0, y0, iz0, x1, y1, iz1, x2, y2, iz2, face, zbuf, fbuf, box, write_face):
    """Scan-convert one screen-space triangle into the buffers; grow ``box`` (x0, y0, x1, y1).
    ``write_face`` False leaves ``fbuf`` alone (a depth-only layer: the same depths).

    Returns whether any pixel centre was inside (drawn or hidden).
    """
    height, width = zbuf.shape
    area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
    if abs(area) < 1e-12:
        return False
    ymin = max(0, int(math.ceil(min(y0, y1, y2))))
    ymax = min(height - 1, int(math.floor(max(y0, y1, y2))))
    xlo = max(0, int(math.ceil(min(x0, x1, x2))))
    xhi = min(width - 1, int(math.floor(max(x0, x1, x2))))
    if ymin > ymax or xlo > xhi:
        return False
    # Plane of 1/z over the screen: iz = A x + B y + C.
    inv_area = 1.0 / area
    a_z = ((iz1 - iz0) * (y2 - y0) - (iz2 - iz0) * (y1 - y0)) * inv_area
    b_z = ((iz2 - iz0) * (x1 - x0) - (iz1 - iz0) * (x2 - x0)) * inv_area
    c_z = iz0 - a_z * x0 - b_z * y0
    # Each edge bounds x on a row: inside is a x + b y + c >= 0, so the bound -(b y + c) / a
    # moves by -b / a per row. Left bounds (a > 0) and right bounds (a < 0) are kept apart;
    # a horizontal edge (a = 0) bounds y only, which the row range already enforces.
    s = 1.0 if area > 0 else -1.0
    # A triangle's three edge coefficients ``a`` sum to 0, so at most two are of one sign:
    # two left and two right bounds suffice.
    left0 = -1e30
    left1 = -1e30
    right0 = 1e30
    right1 = 1e30
    dl0 = 0.0
    dl1 = 0.0
    dr0 = 0.0
    dr1 = 0.0
    for k in range(3):
        if k == 0:
            px, py, qx, qy = x1, y1, x2, y2
        elif k == 1:
            px, py, qx, qy = x2, y2, x0, y0
        else:
            px, py, qx, qy = x0, y0, x1, y1
        ea = -(qy - py) * s
        eb = (qx - px) * s
        ec = -(ea * px + eb * py)
        if ea > 1e-12 or ea < -1e-12:
            inv = -1.0 / ea
            start = (eb * ymin + ec) * inv
            slope = eb * inv
            if ea > 0:
                if left0 == -1e30:
                    left0, dl0 = start, slope
                else:
                    left1, dl1 = start, slope
            else:
                if right0 == 1e30:
                    right0, dr0 = start, slope
                else:
                    right1, dr1 = start, slope
        elif eb * ymin + ec < 0.0 and eb * ymax + ec < 0.0:
            return False
    any_inside = False
    bx0 = width
    bx1 = -1
    by0 = height
    by1 = -1
    step = np.float32(a_z)
    for y in range(ymin, ymax + 1):
        lo = max(xlo, int(math.ceil(max(left0, left1))))
        hi = min(xhi, int(math.floor(min(right0, right1))))
        left0 += dl0
        left1 += dl1
        right0 += dr0
        right1 += dr1
        if lo > hi:
            continue
        any_inside = True
        bx0 = min(bx0, lo)
        bx1 = max(bx1, hi)
        by0 = min(by0, y)
        by1 = y
        row = np.float32(a_z * lo + b_z * y + c_z)
        # Indexed in place: a span view per row costs more than a small triangle's pixels.
        if write_face:
            for i in range(hi + 1 - lo):
                iz = row + step * np.float32(i)
                if iz > zbuf[y, lo + i]:
                    zbuf[y, lo + i] = iz
                    fbuf[y, lo + i] = face
        else:
            for i in range(hi + 1 - lo):
                iz = row + step * np.float32(i)
                if iz > zbuf[y, lo + i]:
                    zbuf[y, lo + i] = iz
    if any_inside:
        box[0] = min(box[0], bx0)
        box[1] = min(box[1], by0)
        box[2] = max(box[2], bx1 + 1)
        box[3] = max(box[3], by1 + 1)
    return any_inside


@njit(cache=True, nogil=True, error_model="numpy")
def rasterize(
    vertices,
    faces,
    chunk_part,
    chunk_vertex_start,
    chunk_face_start,
    chunk_sphere,
    part_cull,
    part_colour,
    part_transform,
    side_planes,
    intrinsics,
    near,
    light,
    zbuf,
    fbuf,
    face_rgb,
    scratch,
    codes,
    write_face=True,
):
    """Draw every chunk in the view frustum into ``zbuf``/``fbuf``; return the touched box.

    ``vertices`` (N, 3) are in their part's frame and ``faces`` (F, 3) index them globally;
    chunk ``c`` owns vertices ``chunk_vertex_start[c]:[c+1]`` and faces likewise and moves with
    part ``chunk_part[c]``, whose ``part_transform`` (P, 3, 4) maps it into the camera frame.
    A chunk is skipped when its bounding sphere (``chunk_sphere`` (C, 4), part frame) lies
    behind the near plane or outside one of ``side_planes`` (S, 3) (unit inward normals of
    planes through the optical centre; S = 0 for distorted cameras). ``intrinsics`` is
    (fx, fy, cx, cy, k1, k2). ``face_rgb`` (F, 3) uint8 receives the Lambert-shaded colour
    of every face that covers a pixel centre. ``scratch`` (N, 6) and ``codes`` (N,) hold
    camera-frame vertices, their projections and image outcodes; ``write_face`` False
    (a depth-only layer) leaves ``fbuf`` and ``face_rgb`` alone. Faces of parts with
    ``part_cull`` set are dropped when they face away (needs closed, outward-wound meshes);
    triangles crossing the near plane are clipped against it. Returns (x0, y0, x1, y1),
    exclusive ends, with x0 > x1 when nothing was drawn.
    """
    height, width = zbuf.shape
    fx, fy, cx, cy, k1, k2 = (
        intrinsics[0],
        intrinsics[1],
        intrinsics[2],
        intrinsics[3],
        intrinsics[4],
        intrinsics[5],
    )
    box = np.array([width, height, -1, -1], dtype=np.int64)
    poly = np.empty((4, 3))
    lx, ly, lz = light[0], light[1], light[2]
    umax = width - 1.0
    vmax = height - 1.0
    for ch in range(chunk_part.shape[0]):
        p = chunk_part[ch]
        m = part_transform[p]
        sx, sy, sz, sr = (
            chunk_sphere[ch, 0],
            chunk_sphere[ch, 1],
            chunk_sphere[ch, 2],
            chunk_sphere[ch, 3],
        )
        ccx = m[0, 0] * sx + m[0, 1] * sy + m[0, 2] * sz + m[0, 3]
        ccy = m[1, 0] * sx + m[1, 1] * sy + m[1, 2] * sz + m[1, 3]
        ccz = m[2, 0] * sx + m[2, 1] * sy + m[2, 2] * sz + m[2, 3]
        if ccz + sr < near:
            continue
        outside = False
        for k in range(side_planes.shape[0]):
            d = side_planes[k, 0] * ccx + side_planes[k, 1] * ccy + side_planes[k, 2] * ccz
            if d < -sr:
                outside = True
                break
        if outside:
            continue
        for i in range(chunk_vertex_start[ch], chunk_vertex_start[ch + 1]):
            vx, vy, vz = vertices[i, 0], vertices[i, 1], vertices[i, 2]
            x = m[0, 0] * vx + m[0, 1] * vy + m[0, 2] * vz + m[0, 3]
            y = m[1, 0] * vx + m[1, 1] * vy + m[1, 2] * vz + m[1, 3]
            z = m[2, 0] * vx + m[2, 1] * vy + m[2, 2] * vz + m[2, 3]
            scratch[i, 0] = x
            scratch[i, 1] = y
            scratch[i, 2] = z
            if z >= near:  # projected once per vertex, not once per face
                u, v = _project(x, y, z, fx, fy, cx, cy, k1, k2)
                scratch[i, 3] = u
                scratch[i, 4] = v
                scratch[i, 5] = 1.0 / z
                # Outcodes: a face whose three vertices are beyond one image border covers no
                # pixel centre and is dropped with one AND.
                code = 0
                if u < 0.0:
                    code |= 1
                elif u > umax:
                    code |= 2
                if v < 0.0:
                    code |= 4
                elif v > vmax:
                    code |= 8
                codes[i] = code
            else:
                codes[i] = 16  # behind the near plane: screen position unknown
        cull = part_cull[p]
        cr, cg, cb = part_colour[p, 0], part_colour[p, 1], part_colour[p, 2]
        for f in range(chunk_face_start[ch], chunk_face_start[ch + 1]):
            a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
            if codes[a] & codes[b] & codes[c]:
                continue
            ax, ay, az = scratch[a, 0], scratch[a, 1], scratch[a, 2]
            bx, by, bz = scratch[b, 0], scratch[b, 1], scratch[b, 2]
            qx, qy, qz = scratch[c, 0], scratch[c, 1], scratch[c, 2]
            ux, uy, uz = bx - ax, by - ay, bz - az
            wx, wy, wz = qx - ax, qy - ay, qz - az
            nx = uy * wz - uz * wy
            ny = uz * wx - ux * wz
            nz = ux * wy - uy * wx
            facing = nx * ax + ny * ay + nz * az  # < 0: the front side faces the camera
            if cull and facing >= 0.0:
                continue
            if (codes[a] | codes[b] | codes[c]) & 16 == 0:
                drawn = _fill_triangle(
                    scratch[a, 3],
                    scratch[a, 4],
                    scratch[a, 5],
                    scratch[b, 3],
                    scratch[b, 4],
                    scratch[b, 5],
                    scratch[c, 3],
                    scratch[c, 4],
                    scratch[c, 5],
                    f,
                    zbuf,
                    fbuf,
                    box,
                    write_face,
                )
            else:
                drawn = _fill_clipped(
                    ax,
                    ay,
                    az,
                    bx,
                    by,
                    bz,
                    qx,
                    qy,
                    qz,
                    near,
                    fx,
                    fy,
                    cx,
                    cy,
                    k1,
                    k2,
                    f,
                    zbuf,
                    fbuf,
                    box,
                    poly,
                    write_face,
                )
            if not drawn or not write_face:
                continue
            norm = math.sqrt(nx * nx + ny * ny + nz * nz)
            if facing > 0.0:  # seen from behind: light the side we see
                norm = -norm
            lam = (nx * lx + ny * ly + nz * lz) / norm if norm != 0.0 else 1.0
            shade = AMBIENT + DIFFUSE * max(0.0, lam)
            face_rgb[f, 0] = min(255, int(cr * shade + 0.5))
            face_rgb[f, 1] = min(255, int(cg * shade + 0.5))
            face_rgb[f, 2] = min(255, int(cb * shade + 0.5))
    return box


@njit(cache=True, nogil=True, error_model="numpy")
def _fill_clipped(
    ax,
    ay,
    az,
    bx,
    by,
    bz,
    qx,
    qy,
    qz,
    near,
    fx,
    fy,
    cx,
    cy,
    k1,
    k2,
    f,
    zbuf,
    fbuf,
    box,
    poly,
    write_face,
):
    """Clip a triangle against z = near (Sutherland-Hodgman: 3 or 4 vertices) and fill it."""
    n = 0
    for e in range(3):
        if e == 0:
            sx, sy, sz, tx, ty, tz = ax, ay, az, bx, by, bz
        elif e == 1:
            sx, sy, sz, tx, ty, tz = bx, by, bz, qx, qy, qz
        else:
            sx, sy, sz, tx, ty, tz = qx, qy, qz, ax, ay, az
        if sz >= near:
            poly[n, 0], poly[n, 1], poly[n, 2] = sx, sy, sz
            n += 1
        if (sz >= near) != (tz >= near):
            t = (near - sz) / (tz - sz)
            poly[n, 0] = sx + t * (tx - sx)
            poly[n, 1] = sy + t * (ty - sy)
            poly[n, 2] = near
            n += 1
    drawn = False
    x0, y0 = _project(poly[0, 0], poly[0, 1], poly[0, 2], fx, fy, cx, cy, k1, k2)
    for j in range(1, n - 1):
        x1, y1 = _project(poly[j, 0], poly[j, 1], poly[j, 2], fx, fy, cx, cy, k1, k2)
        x2, y2 = _project(poly[j + 1, 0], poly[j + 1, 1], poly[j + 1, 2], fx, fy, cx, cy, k1, k2)
        iz0, iz1, iz2 = 1.0 / poly[0, 2], 1.0 / poly[j, 2], 1.0 / poly[j + 1, 2]
        if _fill_triangle(x0, y0, iz0, x1, y1, iz1, x2, y2, iz2, f, zbuf, fbuf, box, write_face):
            drawn = True
    return drawn


@njit(cache=True, nogil=True, error_model="numpy")
def resolve(zbuf, fbuf, box, face_rgb, face_label, depth, colour, label):
    """Turn the buffers inside ``box`` into depth/colour/label images and clear ``zbuf`` there.

    ``depth``, ``colour`` and ``label`` must arrive filled with their empty values (+inf, 0,
    -1); only covered pixels are written. Clearing ``zbuf`` here leaves the scratch buffer
    ready for the next frame without a full-image memset.
    """
    for y in range(box[1], box[3]):
        zrow = zbuf[y]
        frow = fbuf[y]
        drow = depth[y]
        crow = colour[y]
        lrow = label[y]
        for x in range(box[0], box[2]):
            iz = zrow[x]
            if iz > 0.0:
                f = frow[x]
                drow[x] = np.float32(1.0) / iz
                crow[x, 0] = face_rgb[f, 0]
                crow[x, 1] = face_rgb[f, 1]
                crow[x, 2] = face_rgb[f, 2]
                lrow[x] = face_label[f]
                zrow[x] = 0.0


@njit(cache=True, nogil=True, error_model="numpy")
def resolve_depth(zbuf, box, depth):
    """Depth only: ``depth = 1 / zbuf`` inside ``box`` (+inf where empty), then clear zbuf.

    Branch-free over row spans (1 / 0 is +inf under numpy's error model), so it vectorizes.
    """
    one = np.float32(1.0)
    for y in range(box[1], box[3]):
        zrow = zbuf[y, box[0] : box[2]]
        drow = depth[y, box[0] : box[2]]
        for i in range(zrow.shape[0]):
            drow[i] = one / zrow[i]
            zrow[i] = 0.0
