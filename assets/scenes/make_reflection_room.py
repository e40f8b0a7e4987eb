#!/usr/bin/env python3
"""Write the reflection test room of issue #19 as a self-contained glTF 2.0 file: a
closed 8 x 4 x 8 m room (grey walls, floor and ceiling, all facing inward), a polished
dark floor patch (dielectric, roughness 0.05) under a grid of ten 0.45 m spheres, the
back row metal (base colour 0.95, 0.93, 0.88) and the front row a blue dielectric,
perceptual roughness 0, 0.25, 0.5, 0.75, 1 left to right, four point lights under the
ceiling, a box reflection probe at the centre (closed room only) and a camera at the
front looking at the grid. `--open` leaves the ceiling out
(the sky then reaches the inside: the scene the environment map is exact for).
Usage: make_reflection_room.py [--open] > reflection_room.gltf
"""
import base64, json, math, struct, sys

ROOM = (8.0, 4.0, 8.0)
ROUGHNESS = [0.0, 0.25, 0.5, 0.75, 1.0]
RADIUS = 0.45


def box_inward(sx, sy, sz, open_top):
    """The room's six faces as quads with inward normals (the ceiling left out when open)."""
    x, y, z = sx / 2, sy, sz / 2
    faces = [
        ([[-x, 0, -z], [x, 0, -z], [x, 0, z], [-x, 0, z]], [0, 1, 0]),  # floor
        ([[-x, y, -z], [-x, y, z], [x, y, z], [x, y, -z]], [0, -1, 0]),  # ceiling
        ([[-x, 0, -z], [-x, y, -z], [x, y, -z], [x, 0, -z]], [0, 0, 1]),  # back
        ([[-x, 0, z], [x, 0, z], [x, y, z], [-x, y, z]], [0, 0, -1]),  # front
        ([[-x, 0, -z], [-x, 0, z], [-x, y, z], [-x, y, -z]], [1, 0, 0]),  # left
        ([[x, 0, -z], [x, y, -z], [x, y, z], [x, 0, z]], [-1, 0, 0]),  # right
    ]
    if open_top:
        faces.pop(1)
    pos, nrm, idx = [], [], []
    for q, n in faces:
        # wind counter-clockwise seen from the normal's side
        a, b, c = q[0], q[1], q[2]
        e1 = [b[i] - a[i] for i in range(3)]
        e2 = [c[i] - a[i] for i in range(3)]
        cr = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]]
        if sum(cr[i] * n[i] for i in range(3)) < 0:
            q = q[::-1]
        base = len(pos)
        pos += q
        nrm += [n] * 4
        idx += [base, base + 1, base + 2, base, base + 2, base + 3]
    return pos, nrm, idx


def patch(half_x, half_z, y):
    pos = [[-half_x, y, -half_z], [-half_x, y, half_z], [half_x, y, half_z], [half_x, y, -half_z]]
    return pos, [[0, 1, 0]] * 4, [0, 1, 2, 0, 2, 3]


def sphere(rings=32, segs=64):
    pos, idx = [], []
    for r in range(rings + 1):
        th = math.pi * r / rings
        for k in range(segs + 1):
            ph = 2 * math.pi * k / segs
            pos.append([math.sin(th) * math.cos(ph), math.cos(th), math.sin(th) * math.sin(ph)])
    for r in range(rings):
        for k in range(segs):
            a = r * (segs + 1) + k
            b = a + segs + 1
            idx += [a, a + 1, b, a + 1, b + 1, b]
    return pos, [list(p) for p in pos], idx


def main():
    open_top = "--open" in sys.argv[1:]
    blob = bytearray()
    views, accessors, meshes, nodes = [], [], [], []

    def add(data, fmt, target):
        while len(blob) % 4:
            blob.append(0)
        off = len(blob)
        for d in data:
            blob.extend(struct.pack(fmt, *d) if isinstance(d, (list, tuple)) else struct.pack(fmt, d))
        views.append({"buffer": 0, "byteOffset": off, "byteLength": len(blob) - off, "target": target})
        return len(views) - 1

    def mesh(name, shape, material):
        pos, nrm, idx = shape
        pv = add(pos, "<3f", 34962)
        lo = [min(p[i] for p in pos) for i in range(3)]
        hi = [max(p[i] for p in pos) for i in range(3)]
        accessors.append({"bufferView": pv, "componentType": 5126, "count": len(pos), "type": "VEC3", "min": lo, "max": hi})
        nv = add(nrm, "<3f", 34962)
        accessors.append({"bufferView": nv, "componentType": 5126, "count": len(nrm), "type": "VEC3"})
        iv = add(idx, "<I", 34963)
        accessors.append({"bufferView": iv, "componentType": 5125, "count": len(idx), "type": "SCALAR"})
        a = len(accessors)
        meshes.append({"name": name, "primitives": [{"attributes": {"POSITION": a - 3, "NORMAL": a - 2}, "indices": a - 1, "material": material}]})
        return len(meshes) - 1

    def mat(name, color, metallic, roughness):
        return {"name": name, "pbrMetallicRoughness": {"baseColorFactor": color + [1], "metallicFactor": metallic, "roughnessFactor": roughness}}

    materials = [mat("walls", [0.6, 0.58, 0.55], 0, 0.9), mat("polished_floor", [0.05, 0.05, 0.06], 0, 0.05)]
    for r in ROUGHNESS:
        materials.append(mat(f"metal_r{r}", [0.95, 0.93, 0.88], 1, r))
    for r in ROUGHNESS:
        materials.append(mat(f"dielectric_r{r}", [0.1, 0.25, 0.7], 0, r))

    nodes.append({"name": "room", "mesh": mesh("room", box_inward(*ROOM, open_top), 0)})
    nodes.append({"name": "polished_floor", "mesh": mesh("polished_floor", patch(3.2, 1.8, 0.002), 1)})
    # the sphere's buffers once; one mesh per material (glTF materials live on primitives)
    ball = mesh("sphere", sphere(), 2)
    template = meshes.pop(ball)["primitives"][0]
    for row, base in ((0, 2), (1, 2 + len(ROUGHNESS))):
        for i, r in enumerate(ROUGHNESS):
            prim = dict(template, material=base + i)
            meshes.append({"name": f"sphere_{row}_{i}", "primitives": [prim]})
            x = -2.4 + 1.2 * i
            z = -0.6 + 1.2 * row
            nodes.append({"name": f"sphere_{row}_{i}", "mesh": len(meshes) - 1,
                          "translation": [x, RADIUS, z], "scale": [RADIUS] * 3})
    lights = []
    for i, (x, z) in enumerate([(-2.5, -2.0), (2.5, -2.0), (-2.5, 2.5), (2.5, 2.5)]):
        lights.append({"name": f"light{i}", "type": "point", "color": [1.0, 0.92, 0.8], "intensity": 18.0, "range": 20.0})
        nodes.append({"name": f"light{i}", "translation": [x, 3.6, z],
                      "extensions": {"KHR_lights_punctual": {"light": i}}})
    # a box reflection probe at the room's centre whose proxy is the room itself
    # (`src/probes.rs` documents the schema); the open room has none
    if not open_top:
        nodes.append({"name": "room_probe", "translation": [0.0, ROOM[1] / 2, 0.0],
                      "extras": {"lamplight_probe": {"shape": "box", "extent": list(ROOM), "blend": 0.5}}})
    # camera at the front, looking down at the grid
    eye, target = [0.0, 1.9, 3.7], [0.0, 0.45, -0.2]
    f = [target[i] - eye[i] for i in range(3)]
    pitch = math.atan2(f[1], math.hypot(f[0], f[2]))
    q = [math.sin(pitch / 2), 0.0, 0.0, math.cos(pitch / 2)]
    nodes.append({"name": "camera", "camera": 0, "translation": eye, "rotation": q})
    doc = {
        "asset": {"version": "2.0", "generator": "lamplight make_reflection_room.py"},
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": lights}},
        "scene": 0,
        "scenes": [{"nodes": list(range(len(nodes)))}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": materials,
        "cameras": [{"type": "perspective", "perspective": {"yfov": math.radians(55), "znear": 0.05}}],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64," + base64.b64encode(bytes(blob)).decode()}],
    }
    print(json.dumps(doc, indent=1))


if __name__ == "__main__":
    main()
