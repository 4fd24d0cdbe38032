"""Every relative link in the README and the pages of ``docs/`` points at a file that exists.

Why: the README is a front page and the reference lives in ``docs/``; a page renamed or moved
must not leave a link behind that leads nowhere, and the house plan must be read in the
repository, not in a folder beside it.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

#: ``[text](target)`` and ``![alt](target)``; the target ends at whitespace or ``)``.
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
FENCE = re.compile(r"^```.*?^```", re.S | re.M)


def relative_links(text: str) -> list[str]:
    """The link targets of a Markdown page that name a file of the repository.

    Args:
        text: the page's Markdown.

    Returns:
        Each target without its ``#anchor``, in order; web addresses, ``mailto:`` and
        in-page anchors are left out, and so is anything inside a fenced code block.
    """
    targets = []
    for target in LINK.findall(FENCE.sub("", text)):
        if re.match(r"[a-z][a-z0-9+.-]*:", target, re.I) or target.startswith("#"):
            continue
        targets.append(target.split("#", 1)[0])
    return targets


def test_the_checker_finds_links():
    text = "[a](docs/a.md) ![b](b.png) [c](https://x.org) [d](#here) [e](e.md#part)\n```\n[f](f.md)\n```\n"
    assert relative_links(text) == ["docs/a.md", "b.png", "e.md"]


def test_there_are_pages_to_check():
    assert len(PAGES) > 1 and (ROOT / "docs" / "architecture.md") in PAGES


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_points_at_a_file(page):
    text = page.read_text()
    missing = [t for t in relative_links(text) if not (page.parent / t).exists()]
    assert not missing, f"{page.relative_to(ROOT)} links to missing files: {missing}"
    outside = [t for t in relative_links(text) if ROOT not in (page.parent / t).resolve().parents
               and (page.parent / t).resolve() != ROOT]
    assert not outside, f"{page.relative_to(ROOT)} links outside the repository: {outside}"
    assert "../shared" not in text, f"{page.relative_to(ROOT)} points outside the repository"
