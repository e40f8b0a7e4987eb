#!/usr/bin/env python3
"""Write the Cornell box as a self-contained glTF 2.0 file, from the published
measurements of the Cornell University Program of Computer Graphics
(https://www.graphics.cornell.edu/online/box/data.html), millimetres converted to
metres: a 556 x 548.8 x 559.2 mm room (white floor, ceiling and back wall, red left
wall, green right wall, open front), the short and the tall block, and the 130 x 105 mm
ceiling light as an emissive quad 0.5 mm below the ceiling (the published light is
coplanar with it). Reflectances and the light's radiance are the RGB values commonly
used for this scene (e.g. Mitsuba's cbox). Every mesh node is marked static for the
lightmap baker (extras {"lamplight_static": true}). The camera is the published one
(278, 273, -800) looking down +z, 35 mm lens on a 25 mm film (39.3 degrees).
Usage: make_cornell.py > cornell_box.gltf
"""
import base64, json, math, struct

MM = 0.001
WHITE = [0.725, 0.71, 0.68]
RED = [0.63, 0.065, 0.05]
GREEN = [0.14, 0.45, 0.091]
LIGHT_RADIANCE = [17.0, 12.0, 4.0]

ROOM_CENTER = [278.0, 274.4, 279.6]

FLOOR = [[552.8, 0, 0], [0, 0, 0], [0, 0, 559.2], [549.6, 0, 559.2]]
CEILING = [[556.0, 548.8, 0], [556.0, 548.8, 559.2], [0, 548.8, 559.2], [0, 548.8, 0]]
BACK = [[549.6, 0, 559.2], [0, 0, 559.2], [0, 548.8, 559.2], [556.0, 548.8, 559.2]]
RIGHT = [[0, 0, 559.2], [0, 0, 0], [0, 548.8, 0], [0, 548.8, 559.2]]
LEFT = [[552.8, 0, 0], [549.6, 0, 559.2], [556.0, 548.8, 559.2], [556.0, 548.8, 0]]
LIGHT = [[343.0, 548.3, 227.0], [343.0, 548.3, 332.0], [213.0, 548.3, 332.0], [213.0, 548.3, 227.0]]
SHORT = [
    [[130.0, 165.0, 65.0], [82.0, 165.0, 225.0], [240.0, 165.0, 272.0], [290.0, 165.0, 114.0]],
    [[290.0, 0, 114.0], [290.0, 165.0, 114.0], [240.0, 165.0, 272.0], [240.0, 0, 272.0]],
    [[130.0, 0, 65.0], [130.0, 165.0, 65.0], [290.0, 165.0, 114.0], [290.0, 0, 114.0]],
    [[82.0, 0, 225.0], [82.0, 165.0, 225.0], [130.0, 165.0, 65.0], [130.0, 0, 65.0]],
    [[240.0, 0, 272.0], [240.0, 165.0, 272.0], [82.0, 165.0, 225.0], [82.0, 0, 225.0]],
]
TALL = [
    [[423.0, 330.0, 247.0], [265.0, 330.0, 296.0], [314.0, 330.0, 456.0], [472.0, 330.0, 406.0]],
    [[423.0, 0, 247.0], [423.0, 330.0, 247.0], [472.0, 330.0, 406.0], [472.0, 0, 406.0]],
    [[472.0, 0, 406.0], [472.0, 330.0, 406.0], [314.0, 330.0, 456.0], [314.0, 0, 456.0]],
    [[314.0, 0, 456.0], [314.0, 330.0, 456.0], [265.0, 330.0, 296.0], [265.0, 0, 296.0]],
    [[265.0, 0, 296.0], [265.0, 330.0, 296.0], [423.0, 330.0, 247.0], [423.0, 0, 247.0]],
]


def sub(a, b):
    return [a[i] - b[i] for i in range(3)]


def cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def dot(a, b):
    return sum(a[i] * b[i] for i in range(3))


def norm(a):
    l = math.sqrt(dot(a, a))
    return [c / l for c in a]


def centroid(q):
    return [sum(p[i] for p in q) / len(q) for i in range(3)]


def quads(faces, facing):
    """One mesh of flat quads; `facing(quad_centre)` is a vector the normal must agree with."""
    pos, nrm, idx = [], [], []
    for q in faces:
        n = norm(cross(sub(q[1], q[0]), sub(q[2], q[0])))
        if dot(n, facing(centroid(q))) < 0:
            q = q[::-1]
            n = [-c for c in n]
        base = len(pos)
        for p in q:
            pos.append([c * MM for c in p])
            nrm.append(n)
        idx += [base, base + 1, base + 2, base, base + 2, base + 3]
    return pos, nrm, idx


def main():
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
        nodes.append({"name": name, "mesh": len(meshes) - 1, "extras": {"lamplight_static": True}})

    inward = lambda c: sub(ROOM_CENTER, c)
    mesh("floor", quads([FLOOR], inward), 0)
    mesh("ceiling", quads([CEILING], inward), 0)
    mesh("back_wall", quads([BACK], inward), 0)
    mesh("left_wall_red", quads([LEFT], inward), 1)
    mesh("right_wall_green", quads([RIGHT], inward), 2)
    for name, block in (("short_block", SHORT), ("tall_block", TALL)):
        c = centroid([p for q in block for p in q])
        c[1] = 0.5 * max(p[1] for q in block for p in q)
        mesh(name, quads(block, lambda q, c=c: sub(q, c)), 0)
    mesh("light", quads([LIGHT], lambda c: [0, -1, 0]), 3)

    strength = max(LIGHT_RADIANCE)
    materials = [
        {"name": "white", "pbrMetallicRoughness": {"baseColorFactor": WHITE + [1], "metallicFactor": 0, "roughnessFactor": 1}},
        {"name": "red", "pbrMetallicRoughness": {"baseColorFactor": RED + [1], "metallicFactor": 0, "roughnessFactor": 1}},
        {"name": "green", "pbrMetallicRoughness": {"baseColorFactor": GREEN + [1], "metallicFactor": 0, "roughnessFactor": 1}},
        {"name": "light", "pbrMetallicRoughness": {"baseColorFactor": [0.78, 0.78, 0.78, 1], "metallicFactor": 0, "roughnessFactor": 1},
         "emissiveFactor": [c / strength for c in LIGHT_RADIANCE],
         "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": strength}}},
    ]
    yfov = 2 * math.atan(12.5 / 35.0)
    nodes.append({"name": "camera", "camera": 0, "translation": [0.278, 0.273, -0.8], "rotation": [0, 1, 0, 0]})
    doc = {
        "asset": {"version": "2.0", "generator": "lamplight make_cornell.py"},
        "extensionsUsed": ["KHR_materials_emissive_strength"],
        "scene": 0,
        "scenes": [{"nodes": list(range(len(nodes)))}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": materials,
        "cameras": [{"type": "perspective", "perspective": {"yfov": yfov, "znear": 0.01, "aspectRatio": 1.0}}],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64," + base64.b64encode(bytes(blob)).decode()}],
    }
    print(json.dumps(doc, indent=1))


if __name__ == "__main__":
    main()
