"""The manual's links: every relative link in README.md and docs/*.md names a file that exists, and
every #anchor a heading of that file (GitHub's anchor rule)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def anchors(md: Path) -> set[str]:
    text = re.sub(r"(?ms)^```.*?^```", "", md.read_text())
    heads = re.findall(r"(?m)^#+ (.+)$", text)
    return {re.sub(r"[^a-z0-9 \-_]", "", h.strip().lower()).replace(" ", "-") for h in heads}


@pytest.mark.parametrize("md", DOCS, ids=lambda p: p.name)
def test_relative_links_resolve(md):
    text = re.sub(r"(?ms)^```.*?^```", "", md.read_text())
    broken = []
    for url in LINK.findall(text):
        if re.match(r"^(https?:|mailto:)", url):
            continue
        path, _, anchor = url.partition("#")
        target = (md.parent / path).resolve() if path else md
        if not target.exists():
            broken.append(url)
        elif anchor and target.suffix == ".md" and anchor not in anchors(target):
            broken.append(url)
    assert not broken, f"{md.name}: broken links {broken}"


def test_readme_is_a_manual_of_under_350_lines():
    assert len((ROOT / "README.md").read_text().splitlines()) < 350
