"""MuJoCo geoms as meshcat (three.js) objects, plus capsules, text labels and line traces.

meshcat 0.3.2 has boxes, spheres, ellipsoids and cylinders; its bundled
three.js has no capsule, so capsules are a triangle mesh made here. Its
cylinders run along three.js' +y while MuJoCo's run along +z: the geom
transform adds the quarter turn. Text labels use the viewer's ``_text``
canvas texture (which meshcat's JavaScript supports but 0.3.2's Python does
not expose) on a sprite that always faces the camera.
"""

from __future__ import annotations

from dataclasses import dataclass

import meshcat.geometry as mg
import numpy as np

#: rotation taking three.js' cylinder axis (+y) to MuJoCo's (+z)
Y_TO_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])
MUJOCO_DEFAULT_RGBA = np.array([0.5, 0.5, 0.5, 1.0])


def rgb_int(rgb) -> int:
    r, g, b = (int(round(float(np.clip(c, 0.0, 1.0)) * 255)) for c in rgb[:3])
    return (r << 16) | (g << 8) | b


def material(rgba, kind=mg.MeshLambertMaterial) -> mg.Material:
    rgba = np.asarray(rgba, dtype=float)
    a = float(rgba[3]) if len(rgba) > 3 else 1.0
    return kind(color=rgb_int(rgba), opacity=a, transparent=a < 1.0)


class BufferMesh(mg.Geometry):
    """An indexed triangle mesh with per-vertex normals."""

    def __init__(self, vertices: np.ndarray, normals: np.ndarray, faces: np.ndarray):
        super().__init__()
        self.vertices = np.asarray(vertices, dtype=np.float32)
        self.normals = np.asarray(normals, dtype=np.float32)
        self.faces = np.asarray(faces, dtype=np.uint32)

    def lower(self, object_data):
        return {
            "uuid": self.uuid,
            "type": "BufferGeometry",
            "data": {
                "attributes": {"position": mg.pack_numpy_array(self.vertices.T),
                               "normal": mg.pack_numpy_array(self.normals.T)},
                "index": mg.pack_numpy_array(self.faces.T),
            },
        }


def capsule(radius: float, half_length: float, segments: int = 20, rings: int = 6) -> BufferMesh:
    """A capsule along +z centred at the origin (two hemispheres joined by a cylinder)."""
    phis = np.concatenate([np.linspace(-np.pi / 2, 0, rings + 1), np.linspace(0, np.pi / 2, rings + 1)])
    centres = np.concatenate([np.full(rings + 1, -half_length), np.full(rings + 1, half_length)])
    theta = np.linspace(0, 2 * np.pi, segments + 1)
    verts, norms = [], []
    for phi, zc in zip(phis, centres):
        n = np.stack([np.cos(phi) * np.cos(theta), np.cos(phi) * np.sin(theta), np.full_like(theta, np.sin(phi))], 1)
        norms.append(n)
        verts.append(n * radius + np.array([0, 0, zc]))
    verts, norms = np.concatenate(verts), np.concatenate(norms)
    cols = segments + 1
    faces = []
    for i in range(len(phis) - 1):
        for j in range(segments):
            a, b = i * cols + j, i * cols + j + 1
            c, d = a + cols, b + cols
            faces += [(a, b, d), (a, d, c)]
    return BufferMesh(verts, norms, np.array(faces))


class PlaneGeometry(mg.Geometry):
    """three.js' PlaneGeometry: a width x height rectangle in the xy plane."""

    def __init__(self, width: float, height: float):
        super().__init__()
        self.width, self.height = float(width), float(height)

    def lower(self, object_data):
        return {"uuid": self.uuid, "type": "PlaneGeometry", "width": self.width, "height": self.height}


class TextTexture(mg.Texture):
    """meshcat's JavaScript ``_text`` texture: text drawn centred on a 256 x 256 canvas."""

    def __init__(self, text: str, font_size: int = 56, font_face: str = "sans-serif"):
        super().__init__()
        self.text, self.font_size, self.font_face = text, font_size, font_face

    def lower(self, object_data):
        return {"uuid": self.uuid, "type": "_text", "text": self.text,
                "font_size": self.font_size, "font_face": self.font_face}


class SpriteMaterial(mg.Material):
    def __init__(self, texture: mg.Texture):
        super().__init__()
        self.texture = texture

    def lower(self, object_data):
        return {"uuid": self.uuid, "type": "SpriteMaterial", "transparent": True, "depthTest": False,
                "sizeAttenuation": True, "map": self.texture.lower_in_object(object_data)}


class Sprite(mg.Object):
    """A camera-facing textured square of ``size`` metres (three.js Sprite)."""

    _type = "Sprite"

    def __init__(self, material: SpriteMaterial, size: float = 1.0):
        mg.SceneElement.__init__(self)
        self.material = material
        self.size = size

    def lower(self):
        data = {"metadata": {"version": 4.5, "type": "Object"}, "geometries": [], "materials": [], "textures": [],
                "object": {"uuid": self.uuid, "type": "Sprite", "material": self.material.uuid, "renderOrder": 10,
                           "matrix": list(np.diag([self.size, self.size, 1.0, 1.0]).flatten())}}
        self.material.lower_in_object(data)
        return data


def label(text: str, size: float = 1.0) -> Sprite:
    return Sprite(SpriteMaterial(TextTexture(text)), size)


def line_segments(points: np.ndarray, color: int, linewidth: float = 2.0) -> mg.LineSegments:
    """A polyline through ``points`` ``(T, 3)`` as segment pairs."""
    p = np.asarray(points, dtype=np.float32)
    pairs = np.repeat(p, 2, axis=0)[1:-1] if len(p) > 1 else np.repeat(p, 2, axis=0)
    return mg.LineSegments(mg.PointsGeometry(pairs.T), mg.LineBasicMaterial(color=color, linewidth=linewidth))


# -- MuJoCo geoms -------------------------------------------------------------------------------
@dataclass
class GeomShape:
    """One MuJoCo geom converted: a meshcat object and its pose in its body frame."""

    name: str
    body: int
    obj: object
    transform: np.ndarray  # 4x4 in the body frame
    kind: str


def pose(pos, quat_wxyz) -> np.ndarray:
    w, x, y, z = (float(v) for v in quat_wxyz)
    m = np.eye(4)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    m[:3, 3] = pos
    return m


def geom_rgba(model, g: int) -> np.ndarray:
    """The colour MuJoCo draws: the geom's rgba, or its material's where rgba is left at the default."""
    rgba = np.array(model.geom_rgba[g], dtype=float)
    mat = int(model.geom_matid[g])
    if mat >= 0 and np.allclose(rgba, MUJOCO_DEFAULT_RGBA):
        rgba = np.array(model.mat_rgba[mat], dtype=float)
        tex = _material_texture_mean(model, mat)
        if tex is not None:
            rgba[:3] = rgba[:3] * tex
    return rgba


def _material_texture_mean(model, mat: int):
    """Mean RGB of a material's texture (a checker floor becomes its average grey), or None."""
    try:
        texid = np.asarray(model.mat_texid[mat]).ravel()
        tex = int(next((t for t in texid if t >= 0), -1))
        if tex < 0:
            return None
        adr, w, h, nc = (int(model.tex_adr[tex]), int(model.tex_width[tex]), int(model.tex_height[tex]),
                         int(model.tex_nchannel[tex]))
        data = np.asarray(model.tex_data[adr:adr + w * h * nc], dtype=float).reshape(-1, nc)
        return data[:, :3].mean(axis=0) / 255.0
    except Exception:  # texture layout differs between MuJoCo versions: the colour is cosmetic
        return None


def convert_geom(model, g: int, plane_size: float = 10.0) -> GeomShape | None:
    """A meshcat object for geom ``g`` (box, sphere, capsule, cylinder, ellipsoid, plane), else None."""
    import mujoco

    t = int(model.geom_type[g])
    size = np.array(model.geom_size[g], dtype=float)
    rgba = geom_rgba(model, g)
    mat = material(rgba)
    local = pose(model.geom_pos[g], model.geom_quat[g])
    T = mujoco.mjtGeom
    if t == int(T.mjGEOM_BOX):
        obj, kind = mg.Mesh(mg.Box((2 * size).tolist()), mat), "box"
    elif t == int(T.mjGEOM_SPHERE):
        obj, kind = mg.Mesh(mg.Sphere(float(size[0])), mat), "sphere"
    elif t == int(T.mjGEOM_ELLIPSOID):
        obj, kind = mg.Mesh(mg.Ellipsoid(size.tolist()), mat), "ellipsoid"
    elif t == int(T.mjGEOM_CAPSULE):
        obj, kind = mg.Mesh(capsule(float(size[0]), float(size[1])), mat), "capsule"
    elif t == int(T.mjGEOM_CYLINDER):
        obj, kind = mg.Mesh(mg.Cylinder(2 * float(size[1]), float(size[0])), mat), "cylinder"
        local = local @ Y_TO_Z
    elif t == int(T.mjGEOM_PLANE):
        w = 2 * size[0] if size[0] > 0 else plane_size
        h = 2 * size[1] if size[1] > 0 else plane_size
        obj, kind = mg.Mesh(PlaneGeometry(w, h), material(rgba, mg.MeshLambertMaterial)), "plane"
    else:
        return None
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
    return GeomShape(name, int(model.geom_bodyid[g]), obj, local, kind)


def rotation_y_to(direction: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` taking +y to unit ``direction`` ``(..., 3)`` (shortest arc)."""
    d = np.asarray(direction, dtype=float)
    d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)
    y = np.array([0.0, 1.0, 0.0])
    v = np.cross(y, d)
    c = d[..., 1]
    out = np.empty(d.shape[:-1] + (3, 3))
    K = np.zeros(d.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2] = -v[..., 2], v[..., 1]
    K[..., 1, 0], K[..., 1, 2] = v[..., 2], -v[..., 0]
    K[..., 2, 0], K[..., 2, 1] = -v[..., 1], v[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(1 + c > 1e-9, 1.0 / (1 + c), 0.0)
    out[:] = np.eye(3) + K + (K @ K) * f[..., None, None]
    flip = 1 + c <= 1e-9  # pointing along -y: half turn about x
    out[flip] = np.diag([1.0, -1.0, -1.0])
    return out
