#!/usr/bin/env python3
"""Write scenes with coloured glass panes (alphaMode BLEND) as self-contained glTF 2.0.

  make_glass.py arena LIGHTS [SEED] [--no-panes] > glass_arena_LIGHTS.gltf
      The arena of make_arena.py (same seed, same floor, objects, lights and camera)
      with 24 double-sided coloured panes (3-5 m by 2.5-4.5 m) standing among the objects
      and lights, alpha 0.4 to 0.7. With --no-panes the output is make_arena.py's arena itself: the
      pane-free twin that the frame cost is compared with (glass_arena_256.gltf against
      arena_256.gltf).
  make_glass.py crossing > glass_crossing.gltf
      A small scene for the order of blending: two panes crossing in an X, a third
      behind them, over a grey floor and a white wall, three point lights (one between
      the wall and the panes, which lights the panes' backs only).
"""
import base64, io, json, math, struct, sys, contextlib

import make_arena


def quad():
    # a unit square in the XY plane, facing +Z
    pos = [[-0.5, -0.5, 0.0], [0.5, -0.5, 0.0], [0.5, 0.5, 0.0], [-0.5, 0.5, 0.0]]
    return pos, [[0.0, 0.0, 1.0]] * 4, [0, 1, 2, 0, 2, 3]


def yaw(deg):
    a = math.radians(deg) / 2
    return [0.0, math.sin(a), 0.0, math.cos(a)]


class Doc:
    """A glTF document whose one buffer is appended to."""

    def __init__(self, doc):
        self.doc = doc
        uri = doc["buffers"][0]["uri"]
        self.blob = bytearray(base64.b64decode(uri.split(",", 1)[1]))

    def add_mesh(self, name, pos, nrm, idx, material):
        views, accessors = self.doc["bufferViews"], self.doc["accessors"]
        first = len(accessors)
        for data, fmt, target, typ, ctype in ((pos, "<3f", 34962, "VEC3", 5126),
                                              (nrm, "<3f", 34962, "VEC3", 5126),
                                              (idx, "<I", 34963, "SCALAR", 5125)):
            while len(self.blob) % 4:
                self.blob.append(0)
            off = len(self.blob)
            for d in data:
                self.blob.extend(struct.pack(fmt, *d) if isinstance(d, list) else struct.pack(fmt, d))
            views.append({"buffer": 0, "byteOffset": off, "byteLength": len(self.blob) - off, "target": target})
            acc = {"bufferView": len(views) - 1, "componentType": ctype, "count": len(data), "type": typ}
            if typ == "VEC3" and not accessors[first:]:
                acc["min"] = [min(p[i] for p in data) for i in range(3)]
                acc["max"] = [max(p[i] for p in data) for i in range(3)]
            accessors.append(acc)
        self.doc["meshes"].append({"name": name, "primitives": [{
            "attributes": {"POSITION": first, "NORMAL": first + 1}, "indices": first + 2, "material": material}]})
        return len(self.doc["meshes"]) - 1

    def add_material(self, m):
        self.doc.setdefault("materials", []).append(m)
        return len(self.doc["materials"]) - 1

    def add_node(self, node):
        self.doc["nodes"].append(node)
        self.doc["scenes"][0]["nodes"].append(len(self.doc["nodes"]) - 1)

    def dump(self):
        self.doc["buffers"][0] = {"byteLength": len(self.blob), "uri": "data:application/octet-stream;base64,"
                                  + base64.b64encode(bytes(self.blob)).decode()}
        self.doc["asset"]["generator"] = "make_glass.py"
        json.dump(self.doc, sys.stdout, separators=(",", ":"))


def glass(name, rgb, alpha, roughness=0.15):
    return {"name": name, "alphaMode": "BLEND", "doubleSided": True, "pbrMetallicRoughness": {
        "baseColorFactor": [*rgb, alpha], "metallicFactor": 0.0, "roughnessFactor": roughness}}


GLASS = [(0.9, 0.2, 0.2), (0.2, 0.8, 0.3), (0.2, 0.4, 0.95), (0.95, 0.8, 0.2), (0.8, 0.3, 0.9), (0.3, 0.9, 0.9)]


def arena(args):
    panes = "--no-panes" not in args
    args = [a for a in args if a != "--no-panes"]
    out = io.StringIO()
    argv = sys.argv
    sys.argv = ["make_arena.py", *args]
    with contextlib.redirect_stdout(out):
        make_arena.main()
    sys.argv = argv
    if not panes:
        sys.stdout.write(out.getvalue())
        return
    d = Doc(json.loads(out.getvalue()))
    rnd = make_arena.lcg(977)
    mats = [d.add_material(glass(f"glass{i}", c, 0.4 + 0.06 * i)) for i, c in enumerate(GLASS)]
    meshes = [d.add_mesh(f"pane_{i}", *quad(), m) for i, m in enumerate(mats)]
    # 24 panes in the gaps between the grid's columns, around the camera's target
    for k in range(24):
        gx, gz = k % 8, k // 8
        x = -16 + 4 * gx              # between object columns (objects sit at -30 + 4 i)
        z = -10 + 9 * gz + 3 * next(rnd)
        w, h = 3.0 + 2.0 * next(rnd), 2.5 + 2.0 * next(rnd)
        d.add_node({"name": f"pane_{k}", "mesh": meshes[k % len(meshes)],
                    "translation": [x, h / 2, z], "rotation": yaw(-60 + 120 * next(rnd)), "scale": [w, h, 1.0]})
    d.dump()


def crossing():
    doc = {
        "asset": {"version": "2.0"}, "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": [
            {"type": "point", "color": [1.0, 0.95, 0.9], "intensity": 30.0, "range": 12.0},
            {"type": "point", "color": [0.6, 0.7, 1.0], "intensity": 20.0, "range": 12.0},
            {"type": "point", "color": [1.0, 0.6, 0.3], "intensity": 4.0, "range": 2.5},
        ]}},
        "scene": 0, "scenes": [{"nodes": []}], "nodes": [], "meshes": [], "materials": [],
        "cameras": [{"type": "perspective", "perspective": {"yfov": math.radians(45), "znear": 0.1}}],
        "accessors": [], "bufferViews": [], "buffers": [{"byteLength": 0, "uri": "data:application/octet-stream;base64,"}],
    }
    d = Doc(doc)
    grey = d.add_material({"name": "floor", "pbrMetallicRoughness": {"baseColorFactor": [0.6, 0.6, 0.6, 1], "metallicFactor": 0, "roughnessFactor": 0.8}})
    white = d.add_material({"name": "wall", "pbrMetallicRoughness": {"baseColorFactor": [0.9, 0.9, 0.9, 1], "metallicFactor": 0, "roughnessFactor": 0.9}})
    floor = d.add_mesh("floor", [[-6, 0, -6], [6, 0, -6], [6, 0, 6], [-6, 0, 6]], [[0, 1, 0]] * 4, [0, 2, 1, 0, 3, 2], grey)
    wall = d.add_mesh("wall", *quad(), white)
    d.add_node({"name": "floor", "mesh": floor})
    d.add_node({"name": "wall", "mesh": wall, "translation": [0, 2, -3], "scale": [12, 4, 1]})
    panes = [("red", (0.95, 0.15, 0.1), 0.5, [0, 1, 0], 40), ("blue", (0.1, 0.3, 0.95), 0.5, [0, 1, 0], -40),
             ("green", (0.2, 0.9, 0.3), 0.4, [0.3, 1.1, -1.6], 0)]
    for name, rgb, a, t, deg in panes:
        m = d.add_mesh(f"pane_{name}", *quad(), d.add_material(glass(f"glass_{name}", rgb, a, 0.2)))
        d.add_node({"name": f"pane_{name}", "mesh": m, "translation": t, "rotation": yaw(deg), "scale": [2.5, 1.8, 1]})
    for i, p in enumerate([[2.5, 3.0, 3.0], [-3.0, 2.5, 1.5], [0.0, 1.2, -2.4]]):
        d.add_node({"name": f"light{i}", "translation": p, "extensions": {"KHR_lights_punctual": {"light": i}}})
    eye, target = (0.0, 1.6, 5.0), (0.0, 1.0, 0.0)
    pitch = math.atan2(eye[1] - target[1], eye[2] - target[2])
    d.add_node({"name": "camera", "camera": 0, "translation": list(eye),
                "rotation": [-math.sin(pitch / 2), 0.0, 0.0, math.cos(pitch / 2)]})
    d.dump()


if __name__ == "__main__":
    if sys.argv[1:2] == ["arena"]:
        arena(sys.argv[2:])
    elif sys.argv[1:2] == ["crossing"]:
        crossing()
    else:
        sys.exit(__doc__)
