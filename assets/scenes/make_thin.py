#!/usr/bin/env python3
"""Write the thin-geometry scene for the anti-aliasing measurements (issue #18) as a
self-contained glTF 2.0 file: the geometry a post-process AA finds hardest. On a
light ground under a pale background: a row of telegraph poles receding into the
distance (0.2 m wide) before an emissive backdrop, joined by wires (2 cm), a picket fence at 25-60 m whose slats
(6 cm, 10 cm apart) fall below a pixel at 720p, and a few tilted crossbars (near-
horizontal edges, the staircases MLAA and SMAA reconstruct). A sun and three point
lights; one camera. Usage: make_thin.py > thin_geometry.gltf
"""
import base64, json, math, struct


def box(cx, cy, cz, sx, sy, sz, yaw=0.0, roll=0.0):
    """A box's 8 corners (centre, full sizes), rotated by yaw about y then roll about z."""
    out = []
    for dx in (-0.5, 0.5):
        for dy in (-0.5, 0.5):
            for dz in (-0.5, 0.5):
                x, y, z = dx * sx, dy * sy, dz * sz
                x, y = x * math.cos(roll) - y * math.sin(roll), x * math.sin(roll) + y * math.cos(roll)
                x, z = x * math.cos(yaw) + z * math.sin(yaw), -x * math.sin(yaw) + z * math.cos(yaw)
                out.append((cx + x, cy + y, cz + z))
    return out


FACES = [  # corner indices (dx, dy, dz bits: 4, 2, 1), outward counter-clockwise
    (0, 1, 3, 2), (4, 6, 7, 5),  # -x, +x
    (0, 4, 5, 1), (2, 3, 7, 6),  # -y, +y
    (0, 2, 6, 4), (1, 5, 7, 3),  # -z, +z
]


def sub(a, b):
    return [a[i] - b[i] for i in range(3)]


def cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def normalize(a):
    n = math.sqrt(sum(x * x for x in a)) or 1.0
    return [x / n for x in a]


class Mesh:
    def __init__(self):
        self.pos, self.nrm, self.idx = [], [], []

    def add_box(self, corners):
        for f in FACES:
            q = [corners[i] for i in f]
            n = normalize(cross(sub(q[1], q[0]), sub(q[2], q[0])))
            base = len(self.pos)
            for p in q:
                self.pos.append(p)
                self.nrm.append(n)
            self.idx += [base, base + 1, base + 2, base, base + 2, base + 3]


def main():
    meshes = {"ground": Mesh(), "poles": Mesh(), "wires": Mesh(), "fence": Mesh(), "bars": Mesh(), "sky": Mesh()}
    meshes["ground"].add_box(box(0, -0.05, -40, 80, 0.1, 120))
    # The pale background: an emissive backdrop far behind everything.
    meshes["sky"].add_box(box(0, 40, -100, 400, 100, 1))
    # Poles along x = -4, every 8 m from z = -4 to -84, 7 m tall, with crossarms.
    for i in range(11):
        z = -4.0 - 8.0 * i
        meshes["poles"].add_box(box(-4, 3.5, z, 0.2, 7, 0.2))
        meshes["poles"].add_box(box(-4, 6.6, z, 1.6, 0.1, 0.1))
        for dx in (-0.7, 0.7):
            if i < 10:
                # a wire to the next pole, sagging 0.3 m in the middle (two segments)
                z2 = z - 8.0
                for a, b, y0, y1 in ((z, z - 4, 6.7, 6.4), (z - 4, z2, 6.4, 6.7)):
                    length = math.hypot(a - b, y0 - y1)
                    pitch = math.atan2(y0 - y1, a - b)
                    c = box(0, 0, 0, 0.02, 0.02, length)
                    # pitch about x, then move to the segment's middle
                    mid = ((a + b) / 2, (y0 + y1) / 2)
                    rot = []
                    for (x, y, zz) in c:
                        y2 = y * math.cos(pitch) - zz * math.sin(pitch)
                        z3 = y * math.sin(pitch) + zz * math.cos(pitch)
                        rot.append((-4 + dx + x, mid[1] + y2, mid[0] + z3))
                    meshes["wires"].add_box(rot)
    # A picket fence across the view at z = -25 .. -60, x from 2 to 14, slats 6 cm wide.
    for row, z in enumerate((-25.0, -40.0, -60.0)):
        x = 1.0 + row
        while x < 14.0:
            meshes["fence"].add_box(box(x, 0.6, z, 0.06, 1.2, 0.03))
            x += 0.16
        meshes["fence"].add_box(box(7.5 + row / 2, 0.9, z + 0.03, 13.0 - row, 0.05, 0.02))
        meshes["fence"].add_box(box(7.5 + row / 2, 0.3, z + 0.03, 13.0 - row, 0.05, 0.02))
    # Tilted bars near the camera: edges a few degrees off horizontal and vertical.
    for k, (roll, y) in enumerate(((0.03, 1.2), (-0.06, 2.0), (0.12, 2.8), (1.52, 1.5))):
        meshes["bars"].add_box(box(2.5 + 0.6 * k, y, -9.0, 3.0, 0.12, 0.12, roll=roll))

    buf = bytearray()
    views, accessors = [], []

    def add(data, fmt, target, count, kind, minmax=None):
        while len(buf) % 4:
            buf.append(0)
        off = len(buf)
        buf.extend(data)
        views.append({"buffer": 0, "byteOffset": off, "byteLength": len(data), "target": target})
        acc = {"bufferView": len(views) - 1, "componentType": fmt, "count": count, "type": kind}
        if minmax:
            acc["min"], acc["max"] = minmax
        accessors.append(acc)
        return len(accessors) - 1

    materials = [
        {"name": "ground", "pbrMetallicRoughness": {"baseColorFactor": [0.55, 0.5, 0.42, 1], "metallicFactor": 0, "roughnessFactor": 0.9}},
        {"name": "wood", "pbrMetallicRoughness": {"baseColorFactor": [0.18, 0.11, 0.06, 1], "metallicFactor": 0, "roughnessFactor": 0.7}},
        {"name": "wire", "pbrMetallicRoughness": {"baseColorFactor": [0.03, 0.03, 0.03, 1], "metallicFactor": 1, "roughnessFactor": 0.4}},
        {"name": "paint", "pbrMetallicRoughness": {"baseColorFactor": [0.85, 0.85, 0.8, 1], "metallicFactor": 0, "roughnessFactor": 0.5}},
        {"name": "sky", "pbrMetallicRoughness": {"baseColorFactor": [0, 0, 0, 1], "metallicFactor": 0, "roughnessFactor": 1}, "emissiveFactor": [0.55, 0.65, 0.8], "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 2.0}}},
        {"name": "steel", "pbrMetallicRoughness": {"baseColorFactor": [0.6, 0.1, 0.08, 1], "metallicFactor": 0, "roughnessFactor": 0.35}},
    ]
    mat_of = {"ground": 0, "poles": 1, "wires": 2, "fence": 3, "sky": 4, "bars": 5}
    gl_meshes, nodes = [], []
    for name, m in meshes.items():
        pos = b"".join(struct.pack("<3f", *p) for p in m.pos)
        nrm = b"".join(struct.pack("<3f", *n) for n in m.nrm)
        idx = b"".join(struct.pack("<I", i) for i in m.idx)
        lo = [min(p[i] for p in m.pos) for i in range(3)]
        hi = [max(p[i] for p in m.pos) for i in range(3)]
        a_pos = add(pos, 5126, 34962, len(m.pos), "VEC3", (lo, hi))
        a_nrm = add(nrm, 5126, 34962, len(m.nrm), "VEC3")
        a_idx = add(idx, 5125, 34963, len(m.idx), "SCALAR")
        gl_meshes.append({"name": name, "primitives": [{"attributes": {"POSITION": a_pos, "NORMAL": a_nrm}, "indices": a_idx, "material": mat_of[name]}]})
        nodes.append({"name": name, "mesh": len(gl_meshes) - 1})

    def look_rotation(pitch, yaw):
        # quaternion for yaw about y then pitch about x
        cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
        cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
        return [cy * sp, sy * cp, -sy * sp, cy * cp]

    lights = [
        {"type": "directional", "color": [1.0, 0.95, 0.85], "intensity": 3.0, "name": "sun"},
        {"type": "point", "color": [1.0, 0.6, 0.3], "intensity": 400.0, "range": 20.0, "name": "lamp 1"},
        {"type": "point", "color": [0.4, 0.6, 1.0], "intensity": 400.0, "range": 20.0, "name": "lamp 2"},
        {"type": "point", "color": [1.0, 1.0, 1.0], "intensity": 300.0, "range": 20.0, "name": "lamp 3"},
    ]
    nodes.append({"name": "sun", "rotation": look_rotation(-0.9, 0.6), "extensions": {"KHR_lights_punctual": {"light": 0}}})
    for i, p in enumerate(([-2, 3, -8], [6, 2.5, -14], [1, 4, -30])):
        nodes.append({"name": f"lamp {i + 1}", "translation": p, "extensions": {"KHR_lights_punctual": {"light": i + 1}}})
    nodes.append({"name": "camera", "translation": [1.5, 1.7, 2.0], "rotation": look_rotation(0.05, 0.08), "camera": 0})
    doc = {
        "asset": {"version": "2.0", "generator": "lamplight make_thin.py"},
        "extensionsUsed": ["KHR_lights_punctual", "KHR_materials_emissive_strength"],
        "extensions": {"KHR_lights_punctual": {"lights": lights}},
        "scene": 0,
        "scenes": [{"nodes": list(range(len(nodes)))}],
        "nodes": nodes,
        "meshes": gl_meshes,
        "materials": materials,
        "cameras": [{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.05, "aspectRatio": 16 / 9}}],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(buf), "uri": "data:application/octet-stream;base64," + base64.b64encode(bytes(buf)).decode()}],
    }
    print(json.dumps(doc, indent=1))


if __name__ == "__main__":
    main()
