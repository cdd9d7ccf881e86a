"""Sphinx configuration of the documentation site (``make docs``: warnings are errors).

Some pages are made at every build from their one source: the environment pages (``envs/``) from
the core's tables, as the env classes' docstrings are, and the recorded reports and the shipped
agents' README (``reports/``) from the repository's files, their links pointed at the pages and
their plots and clip copied beside them."""

from __future__ import annotations

import pathlib
import re
import shutil

import suspension_gym
from suspension_gym import ENV_IDS
from suspension_gym.envs.facts import env_docstring

project = "suspension_gym"
release = suspension_gym.__version__
extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.napoleon"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
myst_heading_anchors = 3
myst_enable_extensions = ["colon_fence"]
html_theme = "furo"
html_title = "suspension_gym"
exclude_patterns = ["_build"]
autodoc_member_order = "bysource"

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent
#: The repository's Markdown files shown as pages: page name (under reports/) -> source.
REPORTS = {
    "index": "baselines/README.md",
    "half": "baselines/results/report.md",
    "full": "baselines/results/full_car/report.md",
    "realistic": "baselines/results/realistic/report.md",
    "held-out": "baselines/results/held_out/report.md",
    "preview": "baselines/results/preview/preview.md",
    "throughput": "baselines/results/throughput.md",
    "full-throughput": "baselines/results/full_car/throughput.md",
    "agents": "python/suspension_gym/data/agents/README.md",
}


def _write(path: pathlib.Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


def _report_page(name: str, source: pathlib.Path) -> str:
    pages = {(ROOT / s).resolve(): n for n, s in REPORTS.items()}
    media = HERE / "reports" / "_media"

    def link(match: re.Match[str]) -> str:
        bang, text, target = match.group(1), match.group(2), match.group(3)
        path_part, _, anchor = target.partition("#")
        if re.match(r"^[a-z]+://", target) or not path_part:
            return match.group(0)
        path = (source.parent / path_part).resolve()
        if path in pages:
            return f"[{text}]({pages[path]}.md{'#' + anchor if anchor else ''})"
        if path.is_file():
            copy = media / f"{name}-{path.name}"
            media.mkdir(parents=True, exist_ok=True)
            if not copy.exists() or copy.read_bytes() != path.read_bytes():
                shutil.copyfile(path, copy)
            if bang:
                return f"![{text}](_media/{copy.name})"
            return f"{{download}}`{text.strip('`')} <_media/{copy.name}>`"
        if not path.is_dir():
            raise ValueError(f"{source}: the link {target!r} names nothing in the repository")
        return f"{text} (`{path.relative_to(ROOT)}`)"  # a directory of the repository

    return re.sub(r"(!?)\[([^\]]*)\]\(([^)\s]+)\)", link, source.read_text())


for _model in ENV_IDS:
    _write(HERE / "envs" / f"{_model}.md", f"# {ENV_IDS[_model]}\n\n" + env_docstring(_model, "single") + "\n")
for _name, _source in REPORTS.items():
    _write(HERE / "reports" / f"{_name}.md", _report_page(_name, ROOT / _source))
