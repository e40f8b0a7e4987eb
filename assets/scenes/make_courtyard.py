#!/usr/bin/env python3
"""The game example's courtyard: a walled 32 x 32 m yard with a colonnade, a fountain,
crates, and two roofed rooms on its north side, lit for the bake by a moon and four
braziers (all marked `lamplight_baked`; every node is `lamplight_static`).

One unit cube and one unit plane in courtyard.bin; every wall, pillar and crate is an
instance of them scaled into place, so the files stay small. The game adds the moving
lights (torches on the walls, lanterns over the yard, projectiles, searchlights).
Run from this directory: python3 make_courtyard.py
"""
import json
import math
import struct

YARD = 16.0  # half-size of the yard (inner face of the outer walls)
WALL_H = 5.0


def cube():
    """24 vertices (4 per face, face normals) and 36 indices of the unit cube."""
    pos, nrm, idx = [], [], []
    faces = [
        ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
        ((-1, 0, 0), (0, 1, 0), (0, 0, -1)),
        ((0, 1, 0), (0, 0, 1), (1, 0, 0)),
        ((0, -1, 0), (0, 0, -1), (1, 0, 0)),
        ((0, 0, 1), (1, 0, 0), (0, 1, 0)),
        ((0, 0, -1), (-1, 0, 0), (0, 1, 0)),
    ]
    for n, u, v in faces:
        base = len(pos)
        for su, sv in [(-1, -1), (1, -1), (1, 1), (-1, 1)]:
            pos.append([0.5 * (n[i] + su * u[i] + sv * v[i]) for i in range(3)])
            nrm.append(list(n))
        # Counter-clockwise seen from outside: u x v = n for every face above.
        idx += [base, base + 1, base + 2, base, base + 2, base + 3]
    return pos, nrm, idx


def plane():
    pos = [[-0.5, 0, -0.5], [-0.5, 0, 0.5], [0.5, 0, 0.5], [0.5, 0, -0.5]]
    return pos, [[0, 1, 0]] * 4, [0, 1, 2, 0, 2, 3]


def look_rotation(eye, target):
    """Quaternion (x, y, z, w) turning -Z towards target - eye (no roll)."""
    d = [t - e for t, e in zip(target, eye)]
    yaw = math.atan2(-d[0], -d[2])
    pitch = math.atan2(d[1], math.hypot(d[0], d[2]))
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    # q = yaw(Y) * pitch(X)
    return [cy * sp, sy * cp, -sy * sp, cy * cp]


def main():
    buf = bytearray()
    views, accessors = [], []

    def add(data, fmt, kind, count, target, minmax=None):
        while len(buf) % 4:
            buf.append(0)
        off = len(buf)
        for row in data:
            buf.extend(struct.pack(fmt, *row) if isinstance(row, list) else struct.pack(fmt, row))
        views.append({"buffer": 0, "byteOffset": off, "byteLength": len(buf) - off, "target": target})
        a = {"bufferView": len(views) - 1, "componentType": 5126 if kind != "SCALAR" else 5123,
             "count": count, "type": kind}
        if minmax:
            a["min"], a["max"] = minmax
        accessors.append(a)
        return len(accessors) - 1

    prims = {}
    for name, (p, n, i) in [("cube", cube()), ("plane", plane())]:
        lo = [min(v[k] for v in p) for k in range(3)]
        hi = [max(v[k] for v in p) for k in range(3)]
        prims[name] = {
            "POSITION": add(p, "<3f", "VEC3", len(p), 34962, (lo, hi)),
            "NORMAL": add(n, "<3f", "VEC3", len(n), 34962),
            "indices": add(i, "<H", "SCALAR", len(i), 34963),
        }

    materials = [
        ("stone floor", [0.42, 0.40, 0.37], 0.9),
        ("plaster wall", [0.62, 0.54, 0.44], 0.85),
        ("marble pillar", [0.75, 0.74, 0.71], 0.5),
        ("crate wood", [0.45, 0.30, 0.16], 0.8),
        ("roof tiles", [0.40, 0.24, 0.18], 0.7),
    ]
    gl_materials = [{"name": m, "pbrMetallicRoughness": {"baseColorFactor": c + [1.0],
                     "metallicFactor": 0.0, "roughnessFactor": r}} for m, c, r in materials]
    # One mesh per (shape, material), all sharing the two shapes' accessors.
    meshes, mesh_of = [], {}
    for shape, mat in [("plane", 0), ("cube", 0), ("cube", 1), ("cube", 2), ("cube", 3), ("cube", 4)]:
        p = prims[shape]
        mesh_of[(shape, mat)] = len(meshes)
        meshes.append({"name": f"{shape} {materials[mat][0]}", "primitives": [{
            "attributes": {"POSITION": p["POSITION"], "NORMAL": p["NORMAL"]},
            "indices": p["indices"], "material": mat}]})

    nodes = []
    static = {"lamplight_static": True}

    def box(name, center, size, mat):
        nodes.append({"name": name, "mesh": mesh_of[("cube", mat)], "translation": center,
                      "scale": size, "extras": static})

    nodes.append({"name": "floor", "mesh": mesh_of[("plane", 0)], "translation": [0, 0, 0],
                  "scale": [2 * YARD + 2, 1, 2 * YARD + 2], "extras": static})
    t = 1.0
    for name, c, s in [
        ("wall south", [0, WALL_H / 2, YARD + t / 2], [2 * YARD + 2 * t, WALL_H, t]),
        ("wall north", [0, WALL_H / 2, -YARD - t / 2], [2 * YARD + 2 * t, WALL_H, t]),
        ("wall east", [YARD + t / 2, WALL_H / 2, 0], [t, WALL_H, 2 * YARD]),
        ("wall west", [-YARD - t / 2, WALL_H / 2, 0], [t, WALL_H, 2 * YARD]),
    ]:
        box(name, c, s, 1)
    # Two rooms on the north side, 10 m wide, 7 m deep, each with a 2 m doorway.
    for k, x in enumerate([-9.0, 9.0]):
        z0, z1 = -YARD, -YARD + 7.0
        h = 3.6
        box(f"room {k} west", [x - 5 + 0.2, h / 2, (z0 + z1) / 2], [0.4, h, 7.0], 1)
        box(f"room {k} east", [x + 5 - 0.2, h / 2, (z0 + z1) / 2], [0.4, h, 7.0], 1)
        box(f"room {k} front left", [x - 3.0, h / 2, z1 - 0.2], [4.0, h, 0.4], 1)
        box(f"room {k} front right", [x + 3.0, h / 2, z1 - 0.2], [4.0, h, 0.4], 1)
        box(f"room {k} lintel", [x, h - 0.4, z1 - 0.2], [2.0, 0.8, 0.4], 1)
        box(f"room {k} roof", [x, h + 0.2, (z0 + z1) / 2], [10.4, 0.4, 7.4], 4)
    # A colonnade down the middle.
    for row, x in enumerate([-4.0, 4.0]):
        for i in range(6):
            box(f"pillar {row}.{i}", [x, 2.0, -4.0 + 3.2 * i], [0.7, 4.0, 0.7], 2)
    box("fountain", [0, 0.35, 5.0], [3.5, 0.7, 3.5], 2)
    box("fountain column", [0, 1.1, 5.0], [0.6, 1.5, 0.6], 2)
    for i, (x, z, s) in enumerate([(11, 6, 1.2), (12.3, 6.4, 1.0), (11.6, 7.8, 0.9),
                                   (-12, 10, 1.3), (-10.8, 11.2, 1.0), (6, 13, 1.1)]):
        box(f"crate {i}", [x, s / 2, z], [s, s, s], 3)

    lights = [{"name": "moon", "type": "directional", "color": [0.55, 0.62, 0.85],
               "intensity": 0.25, "extras": {"lamplight_baked": True}}]
    nodes.append({"name": "moon", "rotation": look_rotation([0, 0, 0], [0.4, -1.0, 0.6]),
                  "extensions": {"KHR_lights_punctual": {"light": 0}}})
    for i, (x, z) in enumerate([(-13, 13), (13, 13), (-13, -6), (13, -6)]):
        lights.append({"name": f"brazier {i}", "type": "point", "color": [1.0, 0.55, 0.25],
                       "intensity": 60.0, "range": 14.0, "extras": {"lamplight_baked": True}})
        nodes.append({"name": f"brazier {i}", "translation": [x, 1.2, z],
                      "extensions": {"KHR_lights_punctual": {"light": len(lights) - 1}}})
    eye = [0.0, 1.7, 14.0]
    nodes.append({"name": "player", "camera": 0, "translation": eye,
                  "rotation": look_rotation(eye, [0.0, 2.0, 0.0])})

    doc = {
        "asset": {"version": "2.0", "generator": "lamplight make_courtyard.py"},
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": lights}},
        "scene": 0,
        "scenes": [{"name": "courtyard", "nodes": list(range(len(nodes)))}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": gl_materials,
        "cameras": [{"type": "perspective", "perspective": {"yfov": 1.2, "znear": 0.05,
                                                            "aspectRatio": 16 / 9}}],
        "buffers": [{"uri": "courtyard.bin", "byteLength": len(buf)}],
        "bufferViews": views,
        "accessors": accessors,
    }
    with open("courtyard.bin", "wb") as f:
        f.write(buf)
    with open("courtyard.gltf", "w") as f:
        json.dump(doc, f, indent=1)


if __name__ == "__main__":
    main()
