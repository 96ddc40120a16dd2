"""Writes the scenes of README.md's "Measured: the scene bounds" (issue 15) into $OUT (default /tmp/bs-m):
warn/ (8 MiB of `mtllib / / /`), face/ (one 32 MiB face line), lights/ (a glass ball lit by 65 lights),
small/ (one triangle). run.sh and wait.sh then submit them."""
import os

OUT = os.environ.get("OUT", "/tmp/bs-m")
V = "v 0 0 0\nv 1 0 0\nv 0 1 0\n"


def scene(extra=""):
    return ('[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n[render]\nwidth = 32\nheight = 24\n'
            '[[light]]\nposition = [0, 5, 5]\n[[mesh]]\nobj = "tri.obj"\n' + extra)


def write(path, data):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "wb") as file:
        file.write(data if isinstance(data, bytes) else data.encode())


write(f"{OUT}/warn/tri.obj", (V + "f 1 2 3\nmtllib").encode() + b" /" * ((8 << 20) // 2) + b"\n")
write(f"{OUT}/warn/scene.toml", scene())
write(f"{OUT}/face/tri.obj", (V + "f").encode() + b" 1" * ((32 << 20) // 2) + b"\n")
write(f"{OUT}/face/scene.toml", scene())
write(f"{OUT}/small/tri.obj", V + "f 1 2 3\n")
write(f"{OUT}/small/scene.toml", scene())
glass = ("[camera]\neye = [0, 2, 6]\nlook_at = [0, 0, 0]\nfov_y = 40\n[render]\nwidth = 32\nheight = 24\n"
         "max_depth = 5\n[material.glass]\nkd = 0\nks = 0.5\nns = 200\nkr = 1\nkt = 1\nior = 1.5\nfresnel = true\n"
         "[material.floor]\nkd = 0.8\n[[plane]]\nmaterial = \"floor\"\nscale = 20\ntranslate = [0, -1, 0]\n"
         "[[sphere]]\nmaterial = \"glass\"\nsubdivisions = 5\n")
for index in range(65):
    glass += "[[light]]\nposition = [%s, 6, 2]\nintensity = 0.05\n" % (index * 0.25 - 4.0)
write(f"{OUT}/lights/scene.toml", glass)
