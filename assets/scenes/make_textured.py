#!/usr/bin/env python3
"""Write the textured test scenes (issue #17) as self-contained glTF 2.0 files.

Standard library only (PNGs are written with zlib here, since CI has no PIL); every
texture is at most 256 x 256 and embedded as a data URI, so each scene is one file:

  textured_normal_plane.gltf  a plane with an analytic sinusoidal-bump normal map
                              under a grazing directional light
  textured_mr_checker.gltf    spheres and a floor with a metallic-roughness checker
  textured_alpha_fence.gltf   an alpha-MASK fence before a wall, a shadowing spot light
  textured_leaf.gltf          a double-sided, alpha-masked leaf seen (and lit) from
                              its back
  textured_transform.gltf     KHR_texture_transform tiles (offset, rotation, scale,
                              texCoord override) with a CLAMP sampler

glTF UVs put (0, 0) at the image's top-left; tangent-space normals have +X along +U
and +Y up the image (towards -V). Run from this directory: python3 make_textured.py
(the textured arena comes from make_arena.py 256 1 --textured).
"""
import base64
import json
import math
import struct
import zlib


def png(width, height, pixels, channels=4):
    """PNG bytes of 8-bit pixels (a flat list of rows of `channels`-tuples)."""
    kind = {1: 0, 2: 4, 3: 2, 4: 6}[channels]
    raw = bytearray()
    for y in range(height):
        raw.append(0)
        for x in range(width):
            raw.extend(pixels[y * width + x])

    def chunk(tag, data):
        c = struct.pack(">I", len(data)) + tag + data
        return c + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    return (b"\x89PNG\r\n\x1a\n"
            + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, kind, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(bytes(raw), 9))
            + chunk(b"IEND", b""))


def data_uri(mime, data):
    return f"data:{mime};base64," + base64.b64encode(data).decode()


def texture(size, fn, channels=4):
    """PNG of fn(u, v) -> channel tuple of floats in [0, 1], at texel centres."""
    px = []
    for y in range(size):
        for x in range(size):
            c = fn((x + 0.5) / size, (y + 0.5) / size)
            px.append(bytes(max(0, min(255, int(round(v * 255)))) for v in c))
    return png(size, size, px, channels)


def normal_texel(dhdu, dhdv):
    """Tangent-space normal of a height field h(u, v), encoded: +X = +U, +Y = -V."""
    n = [-dhdu, dhdv, 1.0]
    s = math.sqrt(sum(c * c for c in n))
    return tuple(0.5 + 0.5 * c / s for c in n)


def look_rotation(eye, target, up=(0.0, 1.0, 0.0)):
    """Quaternion (x, y, z, w) whose -Z looks from eye to target, +Y towards up."""
    f = [t - e for t, e in zip(target, eye)]
    n = math.sqrt(sum(c * c for c in f))
    f = [c / n for c in f]
    r = [f[1] * up[2] - f[2] * up[1], f[2] * up[0] - f[0] * up[2], f[0] * up[1] - f[1] * up[0]]
    n = math.sqrt(sum(c * c for c in r))
    r = [c / n for c in r]
    u = [r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]]
    z = [-c for c in f]
    # rotation matrix columns r, u, z -> quaternion
    m00, m01, m02 = r[0], u[0], z[0]
    m10, m11, m12 = r[1], u[1], z[1]
    m20, m21, m22 = r[2], u[2], z[2]
    tr = m00 + m11 + m22
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        return [(m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s]
    if m00 > m11 and m00 > m22:
        s = math.sqrt(1.0 + m00 - m11 - m22) * 2
        return [0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s]
    if m11 > m22:
        s = math.sqrt(1.0 + m11 - m00 - m22) * 2
        return [(m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s]
    s = math.sqrt(1.0 + m22 - m00 - m11) * 2
    return [(m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s]


class Gltf:
    """Collects one buffer, meshes, materials, textures, lights, cameras and nodes."""

    def __init__(self, generator="make_textured.py"):
        self.blob = bytearray()
        self.doc = {"asset": {"version": "2.0", "generator": generator},
                    "extensionsUsed": ["KHR_lights_punctual"],
                    "extensions": {"KHR_lights_punctual": {"lights": []}},
                    "scene": 0, "scenes": [{"nodes": []}], "nodes": [], "meshes": [],
                    "materials": [], "textures": [], "images": [], "samplers": [],
                    "cameras": [], "accessors": [], "bufferViews": []}

    def _list(self, key, item):
        self.doc[key].append(item)
        return len(self.doc[key]) - 1

    def accessor(self, data, fmt, ty, target, minmax=False):
        while len(self.blob) % 4:
            self.blob.append(0)
        off = len(self.blob)
        for d in data:
            self.blob.extend(struct.pack(fmt, *d) if isinstance(d, (list, tuple)) else struct.pack(fmt, d))
        view = self._list("bufferViews", {"buffer": 0, "byteOffset": off,
                                          "byteLength": len(self.blob) - off, "target": target})
        comp = 5125 if fmt == "<I" else 5126
        a = {"bufferView": view, "componentType": comp, "count": len(data), "type": ty}
        if minmax:
            a["min"] = [min(p[i] for p in data) for i in range(3)]
            a["max"] = [max(p[i] for p in data) for i in range(3)]
        return self._list("accessors", a)

    def mesh(self, name, geometry, material, uv1=None):
        pos, nrm, uv, idx = geometry
        attrs = {"POSITION": self.accessor(pos, "<3f", "VEC3", 34962, minmax=True),
                 "NORMAL": self.accessor(nrm, "<3f", "VEC3", 34962),
                 "TEXCOORD_0": self.accessor(uv, "<2f", "VEC2", 34962)}
        if uv1 is not None:
            attrs["TEXCOORD_1"] = self.accessor(uv1, "<2f", "VEC2", 34962)
        prim = {"attributes": attrs, "indices": self.accessor(idx, "<I", "SCALAR", 34963),
                "material": material}
        return self._list("meshes", {"name": name, "primitives": [prim]})

    def image(self, name, data):
        return self._list("images", {"name": name, "uri": data_uri("image/png", data)})

    def texture(self, image, sampler=None):
        t = {"source": image}
        if sampler is not None:
            t["sampler"] = sampler
        return self._list("textures", t)

    def sampler(self, **s):
        return self._list("samplers", s)

    def material(self, m):
        return self._list("materials", m)

    def node(self, node):
        i = self._list("nodes", node)
        self.doc["scenes"][0]["nodes"].append(i)
        return i

    def light(self, name, light, eye, target=None, shadows=False):
        if shadows:
            light["extras"] = {"lamplight_shadows": True}
        li = self._list_ext(dict(light, name=name))
        node = {"name": name, "translation": list(eye),
                "extensions": {"KHR_lights_punctual": {"light": li}}}
        if target is not None:
            node["rotation"] = look_rotation(eye, target)
        return self.node(node)

    def _list_ext(self, light):
        lights = self.doc["extensions"]["KHR_lights_punctual"]["lights"]
        lights.append(light)
        return len(lights) - 1

    def camera(self, eye, target, yfov=50.0):
        c = self._list("cameras", {"type": "perspective", "perspective": {
            "yfov": math.radians(yfov), "aspectRatio": 16 / 9, "znear": 0.05, "zfar": 100.0}})
        return self.node({"name": "camera", "camera": c, "translation": list(eye),
                          "rotation": look_rotation(eye, target)})

    def use(self, extension):
        if extension not in self.doc["extensionsUsed"]:
            self.doc["extensionsUsed"].append(extension)

    def write(self, path):
        d = self.doc
        for key in ("textures", "images", "samplers", "cameras"):
            if not d[key]:
                del d[key]
        d["buffers"] = [{"byteLength": len(self.blob),
                         "uri": data_uri("application/octet-stream", bytes(self.blob))}]
        with open(path, "w") as f:
            json.dump(d, f, separators=(",", ":"))


def grid(size_x, size_z, n, uv_scale=1.0):
    """A plane in XZ facing +Y, centred on the origin, n x n quads; U along +X, V
    along +Z (so the image's top edge is at -Z)."""
    pos, nrm, uv, idx = [], [], [], []
    for j in range(n + 1):
        for i in range(n + 1):
            u, v = i / n, j / n
            pos.append([(u - 0.5) * size_x, 0.0, (v - 0.5) * size_z])
            nrm.append([0.0, 1.0, 0.0])
            uv.append([u * uv_scale, v * uv_scale])
    for j in range(n):
        for i in range(n):
            a = j * (n + 1) + i
            b, c, d = a + 1, a + n + 1, a + n + 2
            idx += [a, c, b, b, c, d]
    return pos, nrm, uv, idx


def quad(width, height, uv=((0, 1), (1, 1), (1, 0), (0, 0))):
    """A quad in XY facing +Z, centred on the origin, upright texture by default
    (corners bottom-left, bottom-right, top-right, top-left)."""
    w, h = width / 2, height / 2
    pos = [[-w, -h, 0.0], [w, -h, 0.0], [w, h, 0.0], [-w, h, 0.0]]
    return pos, [[0.0, 0.0, 1.0]] * 4, [list(t) for t in uv], [0, 1, 2, 0, 2, 3]


def sphere(radius, rings=24, segs=48):
    """A UV sphere: U around (+X towards -Z), V from the top pole down."""
    pos, nrm, uv, idx = [], [], [], []
    for r in range(rings + 1):
        th = math.pi * r / rings
        for s in range(segs + 1):
            ph = 2 * math.pi * s / segs
            n = [math.sin(th) * math.cos(ph), math.cos(th), -math.sin(th) * math.sin(ph)]
            pos.append([radius * c for c in n])
            nrm.append(n)
            uv.append([s / segs, r / rings])
    for r in range(rings):
        for s in range(segs):
            a = r * (segs + 1) + s
            b = a + segs + 1
            idx += [a, b, a + 1, a + 1, b, b + 1]
    return pos, nrm, uv, idx


# ---- textures shared with make_arena.py ----

def bump_normal_map(size=128, bumps=4, amplitude=0.04):
    """h = A sin(2 pi k u) sin(2 pi k v) over one repeat of the texture."""
    k = 2 * math.pi * bumps

    def f(u, v):
        return normal_texel(amplitude * k * math.cos(k * u) * math.sin(k * v),
                            amplitude * k * math.sin(k * u) * math.cos(k * v))
    return texture(size, f, 3)


def mr_checker(size=128, cells=8):
    """B metallic, G roughness: metal and smooth alternating with dielectric and rough."""
    def f(u, v):
        metal = (int(u * cells) + int(v * cells)) % 2 == 0
        return (1.0, 0.2, 1.0) if metal else (1.0, 0.8, 0.0)
    return texture(size, f, 3)


def tile_colour(size=128, tiles=4):
    """A light sRGB tile pattern with dark grout, tinted by each material's factor."""
    def f(u, v):
        fu, fv = (u * tiles) % 1.0, (v * tiles) % 1.0
        if min(fu, fv, 1 - fu, 1 - fv) < 0.04:
            return (0.25, 0.25, 0.25, 1.0)
        shade = 0.85 + 0.1 * math.sin(7 * int(u * tiles) + 3 * int(v * tiles))
        return (shade, shade, shade, 1.0)
    return texture(size, f)


def tile_normal(size=128, tiles=4):
    """Bevelled tiles: the height falls off over the outer 10% of each tile."""
    def h(u, v):
        fu, fv = (u * tiles) % 1.0, (v * tiles) % 1.0
        return min(1.0, min(fu, fv, 1 - fu, 1 - fv) / 0.1) * 0.02

    def f(u, v):
        e = 0.5 / size
        return normal_texel((h(u + e, v) - h(u - e, v)) / (2 * e),
                            (h(u, v + e) - h(u, v - e)) / (2 * e))
    return texture(size, f, 3)


# ---- the scenes ----

def normal_plane():
    g = Gltf()
    normal = g.texture(g.image("bumps_normal", bump_normal_map()))
    mat = g.material({"name": "bumpy", "pbrMetallicRoughness": {
        "baseColorFactor": [0.8, 0.8, 0.8, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.5},
        "normalTexture": {"index": normal, "scale": 1.0}})
    g.node({"name": "plane", "mesh": g.mesh("plane", grid(4.0, 4.0, 1), mat)})
    # light 12 degrees above the horizon, from -X
    el = math.radians(12)
    g.light("grazing_sun", {"type": "directional", "color": [1.0, 0.97, 0.9], "intensity": 3.0},
            [-math.cos(el) * 5, math.sin(el) * 5, 0.0], [0.0, 0.0, 0.0])
    g.camera([0.0, 3.2, 3.6], [0.0, 0.0, 0.2])
    g.write("textured_normal_plane.gltf")


def mr_checker_scene():
    g = Gltf()
    mr = g.texture(g.image("mr_checker", mr_checker()))
    gold = g.material({"name": "checker_gold", "pbrMetallicRoughness": {
        "baseColorFactor": [1.0, 0.78, 0.34, 1.0], "metallicFactor": 1.0, "roughnessFactor": 1.0,
        "metallicRoughnessTexture": {"index": mr}}})
    floor = g.material({"name": "checker_floor", "pbrMetallicRoughness": {
        "baseColorFactor": [0.6, 0.6, 0.65, 1.0], "metallicFactor": 1.0, "roughnessFactor": 1.0,
        "metallicRoughnessTexture": {"index": mr}}})
    g.node({"name": "floor", "mesh": g.mesh("floor", grid(8.0, 8.0, 1, uv_scale=2.0), floor)})
    ball = g.mesh("sphere", sphere(0.6), gold)
    for i, x in enumerate((-1.5, 0.0, 1.5)):
        g.node({"name": f"sphere{i}", "mesh": ball, "translation": [x, 0.6, 0.0],
                "rotation": [0.0, math.sin(0.3 * i), 0.0, math.cos(0.3 * i)]})
    g.light("key", {"type": "point", "color": [1.0, 0.95, 0.9], "intensity": 60.0, "range": 20.0},
            [2.0, 3.0, 2.5])
    g.light("sun", {"type": "directional", "color": [0.9, 0.95, 1.0], "intensity": 1.5},
            [-3.0, 4.0, 2.0], [0.0, 0.0, 0.0])
    g.camera([0.0, 2.2, 4.5], [0.0, 0.5, 0.0])
    g.write("textured_mr_checker.gltf")


def alpha_fence():
    g = Gltf()

    def bars(u, v):
        fu, fv = (u * 8) % 1.0, (v * 8) % 1.0
        solid = fu < 0.25 or fv < 0.25
        # holes keep the bars' colour so filtering and mipmaps do not darken the edges
        return (0.55, 0.35, 0.2, 1.0 if solid else 0.0)
    fence_tex = g.texture(g.image("fence", texture(128, bars)),
                          g.sampler(magFilter=9728, minFilter=9986))
    fence = g.material({"name": "fence", "pbrMetallicRoughness": {
        "baseColorTexture": {"index": fence_tex}, "metallicFactor": 0.0, "roughnessFactor": 0.7},
        "alphaMode": "MASK", "alphaCutoff": 0.5, "doubleSided": True})
    wall = g.material({"name": "wall", "pbrMetallicRoughness": {
        "baseColorFactor": [0.8, 0.8, 0.8, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.9}})
    g.node({"name": "fence", "mesh": g.mesh("fence", quad(3.0, 2.0), fence), "translation": [0.0, 1.0, 0.0]})
    g.node({"name": "wall", "mesh": g.mesh("wall", quad(8.0, 4.0), wall), "translation": [0.0, 2.0, -2.0]})
    g.node({"name": "floor", "mesh": g.mesh("floor", grid(8.0, 6.0, 1), wall), "translation": [0.0, 0.0, 1.0]})
    g.light("spot", {"type": "spot", "color": [1.0, 0.95, 0.85], "intensity": 120.0, "range": 30.0,
                     "spot": {"innerConeAngle": 0.45, "outerConeAngle": 0.6}},
            [1.2, 2.2, 4.0], [0.0, 1.2, -2.0], shadows=True)
    g.camera([-1.6, 1.6, 4.5], [0.0, 1.1, -0.5])
    g.write("textured_alpha_fence.gltf")


def leaf():
    g = Gltf()

    def leaf_texel(u, v):
        x, y = (u - 0.5) * 2, (v - 0.5) * 2  # y down the image
        inside = x * x / 0.36 + y * y < 0.95
        vein = abs(x) < 0.03 or abs(abs(x) - (0.55 * (y + 1.0) - 0.5) * 0.6) < 0.02 and abs(x) < 0.55
        c = (0.55, 0.75, 0.25) if vein and inside else (0.2, 0.55, 0.1)
        return (*c, 1.0 if inside else 0.0)
    leaf_tex = g.texture(g.image("leaf", texture(128, leaf_texel)))
    leaf_mat = g.material({"name": "leaf", "pbrMetallicRoughness": {
        "baseColorTexture": {"index": leaf_tex}, "metallicFactor": 0.0, "roughnessFactor": 0.6},
        "alphaMode": "MASK", "doubleSided": True})
    ground = g.material({"name": "ground", "pbrMetallicRoughness": {
        "baseColorFactor": [0.45, 0.4, 0.35, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.9}})
    # The leaf's front (+Z) faces away from the camera, which sees its back.
    g.node({"name": "leaf", "mesh": g.mesh("leaf", quad(1.2, 2.0), leaf_mat),
            "translation": [0.0, 1.2, 0.0]})
    g.node({"name": "ground", "mesh": g.mesh("ground", grid(6.0, 6.0, 1), ground)})
    # Lit from the camera's side, i.e. from behind the leaf's front face.
    g.light("back_light", {"type": "point", "color": [1.0, 0.95, 0.8], "intensity": 25.0, "range": 20.0},
            [0.8, 2.0, -2.5])
    g.light("fill", {"type": "directional", "color": [0.8, 0.85, 1.0], "intensity": 0.5},
            [0.0, 3.0, 3.0], [0.0, 0.0, 0.0])
    g.camera([0.3, 1.4, -3.0], [0.0, 1.1, 0.0])
    g.write("textured_leaf.gltf")


def arrow_texture(size=128):
    """Four coloured quadrants (red top-left, green top-right, blue bottom-left,
    yellow bottom-right) with a white arrow pointing up the image."""
    def f(u, v):
        x, y = u - 0.5, v - 0.5
        in_arrow = (abs(x) < 0.07 and -0.05 < y < 0.35) or (-0.35 < y < -0.05 and abs(x) < (y + 0.35) * 0.8)
        if in_arrow:
            return (1.0, 1.0, 1.0, 1.0)
        if min(u, v, 1 - u, 1 - v) < 0.03:
            return (0.1, 0.1, 0.1, 1.0)
        return {(0, 0): (0.9, 0.15, 0.1, 1.0), (1, 0): (0.1, 0.7, 0.15, 1.0),
                (0, 1): (0.1, 0.25, 0.9, 1.0), (1, 1): (0.95, 0.85, 0.1, 1.0)}[(int(u >= 0.5), int(v >= 0.5))]
    return texture(size, f)


def transform_tiles():
    g = Gltf()
    g.use("KHR_texture_transform")
    clamp = g.sampler(wrapS=33071, wrapT=33071, magFilter=9729, minFilter=9987)
    tex = g.texture(g.image("arrows", arrow_texture()), clamp)
    tiles = [
        ("identity", None),
        ("offset_u", {"offset": [0.5, 0.0]}),
        ("offset_v", {"offset": [0.0, 0.5]}),
        ("rotation_0.39", {"rotation": 0.39269908}),
        ("rotation_pi_2", {"rotation": math.pi / 2}),
        ("scale_1.5", {"scale": [1.5, 1.5]}),
        ("scale_0.5", {"scale": [0.5, 0.5]}),
        ("all_three", {"offset": [-0.2, -0.1], "rotation": 0.3, "scale": [1.5, 1.5]}),
        ("texcoord_1", {"texCoord": 1}),
    ]
    for i, (name, t) in enumerate(tiles):
        info = {"index": tex}
        if t is not None:
            info["extensions"] = {"KHR_texture_transform": t}
        m = g.material({"name": name, "pbrMetallicRoughness": {
            "baseColorTexture": info, "metallicFactor": 0.0, "roughnessFactor": 0.8}})
        geo = quad(1.0, 1.0)
        # TEXCOORD_1 is TEXCOORD_0 mirrored left-right: the override must pick it.
        uv1 = [[1 - u, v] for u, v in geo[2]]
        mesh = g.mesh(name, geo, m, uv1=uv1)
        g.node({"name": name, "mesh": mesh,
                "translation": [(i % 3 - 1) * 1.25, (1 - i // 3) * 1.25, 0.0]})
    g.light("front", {"type": "directional", "color": [1.0, 1.0, 1.0], "intensity": 3.0},
            [0.0, 0.0, 5.0], [0.0, 0.0, 0.0])
    g.camera([0.0, 0.0, 5.0], [0.0, 0.0, 0.0], yfov=45.0)
    g.write("textured_transform.gltf")


def main():
    normal_plane()
    mr_checker_scene()
    alpha_fence()
    leaf()
    transform_tiles()


if __name__ == "__main__":
    main()
