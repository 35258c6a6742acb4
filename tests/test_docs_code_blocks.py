"""Every ``python`` code block in README.md and docs/*.md runs, and every relative link resolves.

Each fenced block tagged ``python`` is executed as a script in a fresh subprocess
(``sys.executable``, working directory = the repository root, a timeout per block). Shell blocks
(``bash``, ``sh``, ``shell``, ``console``), other languages (``toml``, ...) and untagged blocks are
not run.

``UAV_DOCS_QUICK=1`` is the one environment variable through which a block may shorten its
settings (step counts, training timesteps): this test sets it, and a block reads it as, e.g.,
``steps = 8 if os.environ.get("UAV_DOCS_QUICK") else 400``. Without it the blocks run as written.
Identical blocks (the README's training example is repeated in docs/policies.md) run once.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import unicodedata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC_FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
QUICK_ENV = "UAV_DOCS_QUICK"
TIMEOUT_S = 240

_FENCE = re.compile(r"^(?P<indent>[ \t]*)(?P<fence>`{3,}|~{3,})(?P<info>[^`]*)$")


def code_blocks(path: Path) -> list[tuple[int, str, int, str]]:
    """``(index, language, first line, code)`` of every fenced block of a Markdown file, in order."""
    blocks, lines = [], path.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, fence = m.group("indent"), m.group("fence")
        info = m.group("info").strip().split()
        lang = info[0].lower() if info else ""
        start, body = i + 1, []
        i += 1
        while i < len(lines) and not re.match(rf"^[ \t]*{re.escape(fence[0])}{{{len(fence)},}}\s*$", lines[i]):
            line = lines[i]
            body.append(line[len(indent):] if line.startswith(indent) else line.lstrip())
            i += 1
        blocks.append((len(blocks), lang, start + 1, "\n".join(body) + "\n"))
        i += 1
    return blocks


def _python_blocks() -> list:
    seen: dict[str, str] = {}
    params = []
    for path in DOC_FILES:
        for index, lang, line, code in code_blocks(path):
            if lang not in ("python", "py", "python3"):
                continue
            where = f"{path.relative_to(ROOT)} block {index} (line {line})"
            if code in seen:  # the same code, already run under another name
                continue
            seen[code] = where
            params.append(pytest.param(where, code, id=where.replace(" ", "_")))
    return params


PYTHON_BLOCKS = _python_blocks()


def test_the_docs_have_python_blocks():
    assert len(PYTHON_BLOCKS) >= 2, "README.md and docs/ should have runnable python blocks"


@pytest.mark.parametrize("where, code", PYTHON_BLOCKS)
def test_python_block_runs(where: str, code: str):
    env = {**os.environ, QUICK_ENV: "1", "PYTHONPATH": os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)}
    env.setdefault("MPLBACKEND", "Agg")
    try:
        proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
                              timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{where}: did not finish within {TIMEOUT_S} s")
    if proc.returncode != 0:
        pytest.fail(f"{where}: exited with {proc.returncode}\n--- code ---\n{code}\n--- stderr ---\n{proc.stderr[-4000:]}",
                    pytrace=False)


# ---------------------------------------------------------------------------------------- links

_LINK = re.compile(r"!?\[(?:[^\]\[]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")


def _prose(path: Path) -> str:
    """The file's text without its fenced code blocks and inline code spans."""
    out, fence = [], None
    for line in path.read_text(encoding="utf-8").splitlines():
        m = _FENCE.match(line)
        if m and (fence is None or m.group("fence")[0] == fence):
            fence = m.group("fence")[0] if fence is None else None
            continue
        if fence is None:
            out.append(re.sub(r"`[^`]*`", "", line))
    return "\n".join(out)


def _slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading.strip().lower())
    text = "".join(c for c in text if c in " -_" or unicodedata.category(c)[0] in "LN")
    return text.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    anchors, counts, fence = set(), {}, None
    for line in path.read_text(encoding="utf-8").splitlines():
        m = _FENCE.match(line)
        if m and (fence is None or m.group("fence")[0] == fence):
            fence = m.group("fence")[0] if fence is None else None
            continue
        h = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line) if fence is None else None
        if h:
            slug = _slug(h.group(1))
            n = counts.get(slug, 0)
            counts[slug] = n + 1
            anchors.add(slug if n == 0 else f"{slug}-{n}")
    return anchors


def test_relative_links_resolve():
    broken = []
    for path in DOC_FILES:
        for target in _LINK.findall(_prose(path)):
            if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I):  # http:, https:, mailto:
                continue
            file_part, _, anchor = target.partition("#")
            dest = (path.parent / file_part).resolve() if file_part else path
            rel = path.relative_to(ROOT)
            if not dest.exists():
                broken.append(f"{rel}: {target} (no such file)")
            elif anchor and dest.suffix == ".md" and anchor.lower() not in _anchors(dest):
                broken.append(f"{rel}: {target} (no such heading in {dest.relative_to(ROOT)})")
    assert not broken, "broken relative links:\n" + "\n".join(broken)


def test_readme_is_short():
    n = len((ROOT / "README.md").read_text(encoding="utf-8").splitlines())
    assert n <= 210, f"README.md has {n} lines; the details belong in docs/"
