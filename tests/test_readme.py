"""The README as a newcomer meets it: short, its example runs, its links lead somewhere.

The python blocks marked ``<!-- tested: tests/test_readme.py -->`` are run in a fresh
interpreter, in an empty folder, with a headless matplotlib and warnings as errors (as the
rest of the suite), exactly as a user would paste them after ``pip install``.
"""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MARKER = "<!-- tested: tests/test_readme.py -->"

#: The entry points the example may use: public modules whose names stay while the
#: package's internals move.
PUBLIC_MODULES = {
    "shapegrasp",
    "shapegrasp.correspond",
    "shapegrasp.datasets",
    "shapegrasp.demo",
    "shapegrasp.grasp",
    "shapegrasp.io.frames",
    "shapegrasp.plot",
    "shapegrasp.scene",
}

#: The documents whose relative links are checked.
DOCS = [
    README,
    ROOT / "CHANGELOG.md",
    *sorted((ROOT / "docs").glob("**/*.md")),
    ROOT / "benchmarks" / "README.md",
    *sorted((ROOT / "benchmarks" / "results").glob("**/*.md")),
    *sorted((ROOT / "benchmarks" / "experiments").glob("**/*.md")),
]

_FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def marked_blocks(text: str) -> list[str]:
    """The python blocks of `text` that directly follow the marker line."""
    blocks = []
    for m in _FENCE.finditer(text):
        before = text[: m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        if m.group(1) == "python" and before.strip() == MARKER:
            blocks.append(m.group(2))
    return blocks


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[`*_]|\[([^\]]*)\]\([^)]*\)", r"\1", heading.strip()).lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def anchors(path: Path) -> set[str]:
    text = _FENCE.sub("", path.read_text(encoding="utf-8"))
    found: set[str] = set()
    for line in text.splitlines():
        m = re.match(r"#{1,6} (.+)", line)
        if m:
            base = slug(m.group(1))
            name, k = base, 0
            while name in found:  # GitHub numbers repeated headings
                k += 1
                name = f"{base}-{k}"
            found.add(name)
    return found


def test_slug_matches_github():
    assert slug("Contours (§II) — `shapegrasp.contour`") == "contours-ii--shapegraspcontour"
    assert slug("Retrieval (§IV): all 979,300 pairs") == "retrieval-iv-all-979300-pairs"


def test_marked_blocks_follow_the_marker_only():
    text = f"```python\nuntested\n```\n\n{MARKER}\n```python\nx = 1\n```\n"
    assert marked_blocks(text) == ["x = 1\n"]


def test_readme_is_short():
    assert len(README.read_text(encoding="utf-8").splitlines()) <= 250


def test_quick_start_commands_are_those_ci_runs():
    readme = README.read_text(encoding="utf-8")
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    test_command = 'pip install -e ".[test]" && pytest'
    assert f"```sh\n{test_command}\n```" in readme
    assert test_command in ci  # the comment of .ci/run names the README's command
    assert "```sh\npip install . && shapegrasp demo\n```" in readme


def test_example_uses_only_public_entry_points():
    blocks = marked_blocks(README.read_text(encoding="utf-8"))
    assert blocks, f"no python block marked {MARKER!r} in the README"
    for block in blocks:
        for node in ast.walk(ast.parse(block)):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("shapegrasp"):
                assert node.module in PUBLIC_MODULES, node.module
                assert not any(a.name.startswith("_") for a in node.names), ast.dump(node)
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name.startswith("shapegrasp"):
                        assert alias.name in PUBLIC_MODULES, alias.name


def test_readme_example_runs(tmp_path):
    code = "\n\n".join(marked_blocks(README.read_text(encoding="utf-8")))
    env = dict(os.environ, MPLBACKEND="Agg")
    run = subprocess.run(
        [sys.executable, "-W", "error", "-c", code],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    out = run.stdout.splitlines()
    assert out[0].startswith("['mug']"), out  # the held-out mug is recognised
    assert out[-2].startswith(("grasp", "remove")), out  # the scene's decision
    tilt, opening = (float(v) for v in out[-1].split()[:2])  # the RGB-D frame
    assert 25 < tilt < 35 and 0 < opening < 0.3, out
    assert (tmp_path / "using-it.png").stat().st_size > 0


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(doc):
    text = _FENCE.sub("", doc.read_text(encoding="utf-8"))
    missing = []
    for target in _LINK.findall(text):
        if re.match(r"[a-z]+:", target):  # http:, https:, mailto:
            continue
        path, _, anchor = target.partition("#")
        dest = (doc.parent / path).resolve() if path else doc
        if not dest.exists():
            missing.append(target)
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            missing.append(target)
    assert not missing, f"{doc.relative_to(ROOT)}: links to nothing: {missing}"
