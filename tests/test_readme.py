"""The README's Python snippets are part of the documentation's contract: run them."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
SNIPPETS = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)


def test_readme_has_snippets():
    assert SNIPPETS, "README.md should carry at least one runnable ```python example"


@pytest.mark.parametrize("index", range(len(SNIPPETS)))
def test_readme_snippet_runs(index, tmp_path, monkeypatch):
    # Each snippet checks what it shows: its own asserts, against the numbers the README states.
    assert re.search(r"^assert ", SNIPPETS[index], flags=re.M), "a snippet that checks nothing"
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "__readme__"}
    exec(compile(SNIPPETS[index], f"README.md[python #{index}]", "exec"), namespace)


ROOT = README.parent
#: Pages whose every link must stay in the repository (extend to all of docs/*.md once every
#: page cites docs/model.md).
PAGES = [README, *sorted((ROOT / "docs").glob("*.md"))]


@pytest.mark.parametrize("page", PAGES, ids=[p.name for p in PAGES])
def test_links_stay_inside_the_repository_and_resolve(page):
    text = page.read_text(encoding="utf-8")
    assert "MODEL.md" not in text and "../shared" not in text
    for target in re.findall(r"\]\(([^)#\s]+)", text):
        if re.match(r"[a-z]+://", target):
            continue  # a public web page
        resolved = (page.parent / target).resolve()
        assert resolved.is_relative_to(ROOT.resolve()), target
        assert resolved.exists(), f"{page.name}: {target} does not exist"


def test_the_model_page_keeps_the_section_numbers_the_sources_cite():
    model = (ROOT / "docs" / "model.md").read_text(encoding="utf-8")
    numbers = [int(n) for n in re.findall(r"^## (\d+)\. ", model, flags=re.M)]
    assert numbers == list(range(1, 10))
    cited = {int(n) for path in (ROOT / "src").rglob("*.py")
             for n in re.findall(r"(?:MODEL\.md|docs/model\.md) §(\d)", path.read_text())}
    assert cited <= set(numbers)
