"""The documentation site (``mkdocs.yml``, pages under ``docs/``) builds with ``mkdocs build
--strict`` (broken links, missing pages and bad references are errors), every page the
documentation promises is in the navigation with content, the settings reference is generated
from the config schema and lists every setting, and only reports and figures are published."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _hooks():
    spec = importlib.util.spec_from_file_location("coil_docs_hooks", DOCS / "hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _nav_files(nav) -> list[str]:
    out = []
    for item in nav:
        if isinstance(item, str):
            out.append(item)
        elif isinstance(item, dict):
            for value in item.values():
                out += _nav_files(value) if isinstance(value, list) else [value]
    return out


NAV = _nav_files(yaml.safe_load((ROOT / "mkdocs.yml").read_text())["nav"])
#: The pages the site must have (issue: getting started, the method, robots and body files,
#: demonstrations, training and configuration, results and reproduction with each study's
#: report, run directories and reliability, performance, architecture, API, changelog).
REQUIRED = [
    "index.md",
    "getting-started.md",
    "method.md",
    "robots.md",
    "demonstrations.md",
    "training.md",
    "settings.md",
    "results.md",
    "results/reproduction.md",
    "results/coadaptation.md",
    "results/probes.md",
    "run-directories.md",
    "performance.md",
    "architecture.md",
    "api.md",
    "changelog.md",
]


def test_every_page_is_in_the_navigation_and_has_content():
    assert set(REQUIRED) <= set(NAV), sorted(set(REQUIRED) - set(NAV))
    for page in NAV:
        text = (DOCS / page).read_text(encoding="utf-8")
        if page == "changelog.md":  # the root CHANGELOG.md, included
            assert '--8<-- "CHANGELOG.md"' in text
            text = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
        words = len(re.findall(r"\w+", text))
        assert words > 150 or "<!-- generated:" in text or ":::" in text, f"{page}: {words}"


def test_the_settings_reference_lists_every_setting_from_the_schema():
    from coil.config.keys import settings
    from coil.config.schema import RunConfig

    assert "<!-- generated: settings -->" in (DOCS / "settings.md").read_text()
    reference = _hooks().settings_reference()
    listed = set(re.findall(r"^\| `([\w.]+)` \|", reference, re.M))
    keys = set(settings(RunConfig))
    assert keys == listed, f"missing {sorted(keys - listed)}, unknown {sorted(listed - keys)}"
    for key, s in settings(RunConfig).items():  # with its default
        row = next(line for line in reference.splitlines() if line.startswith(f"| `{key}` |"))
        assert f"`{_hooks()._cell(__import__('json').dumps(s.default))}`" in row, key


def test_the_api_page_documents_every_public_name():
    import coil

    text = (DOCS / "api.md").read_text()
    documented = {line.split(".")[-1] for line in re.findall(r"^::: ([\w.]+)$", text, re.M)}
    assert set(coil.__all__) - {"__version__"} <= documented


@pytest.mark.slow
def test_mkdocs_build_strict(tmp_path):
    pytest.importorskip("mkdocs")
    site = tmp_path / "site"
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**__import__("os").environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    for page in NAV:  # every page built (a folder's README.md is its index.html)
        built_page = Path(page.replace("README.md", "index.md")).with_suffix(".html")
        assert (site / built_page).is_file(), page
    from coil.config.keys import settings
    from coil.config.schema import RunConfig

    built = (site / "settings.html").read_text(encoding="utf-8")
    missing = [key for key in settings(RunConfig) if f"<code>{key}</code>" not in built]
    assert not missing, f"settings missing from the built page: {missing}"
    # only the reports and their figures: no run directories, tables, videos or scripts
    published = [p.relative_to(site) for p in site.rglob("*") if p.is_file()]
    artefacts = [
        p
        for p in published
        if p.suffix in {".csv", ".mp4", ".pdf", ".pt", ".npz", ".py", ".sh", ".toml"}
        or (p.suffix == ".json" and p.parts[0] != "search")
        or any(re.fullmatch(r"s\d+|\w+-s\d+", part) for part in p.parts)
    ]
    assert not artefacts, artefacts[:10]
    home = (site / "index.html").read_text(encoding="utf-8")
    assert "coil" in home and "getting-started.html" in home
