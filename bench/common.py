"""What the table modules of bench/run.py share: paths, running a command and reading its JSON, and the table
record that run.py turns into markdown.

Commands are recorded as they would be typed from the repository's root, with these short names (BENCHMARKS.md
defines them once above the tables):
  $F   target/release/farm            $X   target/release/examples
  $M   ../shared/scenes/models        $K   .peers/bin/python ../shared/peers/raykit.py
  $O   bench-out (ray files, images and raw results of the last run)
"""
import json
import os
import shlex
import subprocess
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED = os.path.normpath(os.path.join(ROOT, "..", "shared"))
MODELS = os.path.join(SHARED, "scenes", "models")
RAYKIT = os.path.join(SHARED, "peers", "raykit.py")
VENV = os.path.join(ROOT, ".peers")
PY = os.path.join(VENV, "bin", "python")
RELEASE = os.path.join(ROOT, "target", "release")
FARM = os.path.join(RELEASE, "farm")
EXAMPLES = os.path.join(RELEASE, "examples")
OUT = os.path.join(ROOT, "bench-out")

SHORT = [(RELEASE + "/examples", "$X"), (RELEASE + "/farm", "$F"), (MODELS, "$M"), (PY + " " + RAYKIT, "$K"),
         (OUT, "$O"), (RELEASE, "target/release"), (ROOT + "/", "")]


def shown(cmd):
    """A command as BENCHMARKS.md shows it: from the root, with the short names."""
    text = " ".join(shlex.quote(str(part)) for part in cmd)
    for long, short in SHORT:
        text = text.replace(long, short)
    return text


def run(cmd, env=None, timeout=600, cwd=None):
    """Runs a command, failing loudly with its stderr; returns its stdout."""
    result = subprocess.run([str(part) for part in cmd], capture_output=True, text=True, env=env, timeout=timeout,
                            cwd=cwd)
    if result.returncode != 0:
        raise RuntimeError(f"{shown(cmd)} failed ({result.returncode}):\n{result.stderr[-3000:]}")
    return result.stdout


def run_json(cmd, env=None):
    """Runs a command whose last stdout line is a JSON object."""
    return json.loads(run(cmd, env).strip().splitlines()[-1])


def run_json_lines(cmd):
    """Runs a command that prints one JSON object per line (other lines are skipped)."""
    return [json.loads(line) for line in run(cmd).splitlines() if line.startswith("{")]


def model(name):
    return os.path.join(MODELS, name + ".obj")


def embree_available():
    """Whether the peer's venv can run Embree (raykit's `trace`)."""
    if not os.path.exists(PY):
        return False
    return subprocess.run([PY, "-c", "import embreex, numpy"], capture_output=True).returncode == 0


def numpy_available():
    return os.path.exists(PY) and subprocess.run([PY, "-c", "import numpy"], capture_output=True).returncode == 0


def load_average():
    return os.getloadavg()[0]


class Table:
    """One generated table: what it measures, the commands, the rows, and what they say."""

    def __init__(self, key, title, columns):
        self.key = key
        self.title = title
        self.columns = columns
        self.rows = []
        self.intro = []
        self.notes = []
        self.started = time.time()
        self.load_before = load_average()
        self.seconds = None
        self.load_after = None
        self.data = {}
        # A table computed from other tables' figures, not measured itself.
        self.computed = False

    def row(self, *cells):
        assert len(cells) == len(self.columns), (self.title, cells)
        self.rows.append([str(cell) for cell in cells])

    def done(self):
        self.seconds = time.time() - self.started
        self.load_after = load_average()
        return self

    def markdown(self):
        lines = [f"### {self.title}", ""]
        lines += [" ".join(self.intro), ""] if self.intro else []
        lines.append("| " + " | ".join(self.columns) + " |")
        lines.append("|" + "---|" * len(self.columns))
        lines += ["| " + " | ".join(row) + " |" for row in self.rows]
        lines.append("")
        lines += [f"- {note}" for note in self.notes]
        if self.computed:
            return "\n".join(lines) + "\n"
        lines.append(f"- Measured in {self.seconds:.0f} s of this run; load average {self.load_before:.1f} before, "
                     f"{self.load_after:.1f} after (2 cores).")
        return "\n".join(lines) + "\n"


def code(cmd):
    """A command as a table cell."""
    return "`" + shown(cmd).replace("|", "\\|") + "`"
