"""Writes assets/env/sky.hdr: a small procedural equirectangular sky (Radiance RGBE,
flat/uncompressed scanlines), 256x128. Blue zenith to a bright horizon, a warm soft sun
disc of 10 degrees radius, radiance 6 (broad and dim enough that the reference's
BSDF-sampled escaping rays converge without fireflies), a grey-brown ground with a
checker of darker tiles (a visible pattern in mirror reflections). Python stdlib only.

`--sharp OUT` writes the sharp variant instead (issue 19's test of the reference's
environment importance sampling): the same sky plus a small sun of 2 degrees radius and
radiance 400, which BSDF sampling alone finds only by chance."""
import math, os, struct, sys

W, H = 256, 128
SHARP = "--sharp" in sys.argv
SUN = (math.radians(35.0), math.radians(40.0))  # elevation, azimuth


def direction(x, y):
    u, v = (x + 0.5) / W, (y + 0.5) / H
    phi = (u - 0.5) * 2 * math.pi
    theta = v * math.pi
    return (math.sin(theta) * math.cos(phi), math.cos(theta), math.sin(theta) * math.sin(phi))


def radiance(d):
    x, y, z = d
    sun = (math.cos(SUN[0]) * math.cos(SUN[1]), math.sin(SUN[0]), math.cos(SUN[0]) * math.sin(SUN[1]))
    c = max(-1.0, min(1.0, x * sun[0] + y * sun[1] + z * sun[2]))
    ang = math.degrees(math.acos(c))
    if y >= 0:
        t = y ** 0.5
        sky = [0.9 * (1 - t) + 0.25 * t, 0.95 * (1 - t) + 0.45 * t, 1.0 * (1 - t) + 0.95 * t]
    else:
        # the ground: a checker of 20-degree tiles
        phi = math.atan2(z, x)
        tile = (int(math.degrees(phi + math.pi) / 20) + int(math.degrees(math.asin(-y)) / 20)) % 2
        g = 0.35 if tile else 0.18
        sky = [g, g * 0.85, g * 0.7]
    if SHARP and ang < 2.0:
        sky = [s + 400.0 * v for s, v in zip(sky, (1.0, 0.95, 0.85))]
    if ang < 10.0:
        sky = [s + 6.0 * v for s, v in zip(sky, (1.0, 0.9, 0.75))]
    elif ang < 30.0:
        k = 1.5 * math.exp(-(ang - 10.0) / 6.0)
        sky = [s + k * v for s, v in zip(sky, (1.0, 0.85, 0.6))]
    return sky


def rgbe(c):
    m = max(c)
    if m < 1e-32:
        return bytes(4)
    e = math.frexp(m)[1]
    scale = 256.0 / (2.0 ** e)
    return bytes([int(c[0] * scale), int(c[1] * scale), int(c[2] * scale), e + 128])


def main():
    out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "sky.hdr")
    if SHARP:
        out = sys.argv[sys.argv.index("--sharp") + 1]
    body = bytearray()
    for y in range(H):
        for x in range(W):
            body += rgbe(radiance(direction(x, y)))
    header = b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y %d +X %d\n" % (H, W)
    with open(out + ".tmp", "wb") as f:
        f.write(header + bytes(body))
    os.replace(out + ".tmp", out)
    print(out, os.path.getsize(out), "bytes")


if __name__ == "__main__":
    main()
