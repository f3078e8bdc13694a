"""The front door: the README's commands, the documentation site, and what the words cite.

The site is built as a user builds it (``sphinx-build -W``: a warning is an error, the
tutorial runs) and opened in headless Chromium; every command the README shows runs after
its two set-up commands, in a copy of the reduced grid's directory; every file the project
cites exists, and nothing in it speaks of how it was developed.
"""

import re
import shutil
import subprocess
import sys

import pytest
from snakerun import ENV, ROOT, artifacts_dir

from lemsim.cli import COMMANDS

#: Where the project's own words live (code, rules, docs, tests, benchmarks, configs).
WORDS = [ROOT / "README.md", ROOT / "Snakefile", ROOT / "pyproject.toml"] + [
    p
    for folder in ("lemsim", "docs", "workflow", "tests", "benchmarks", "config", ".ci")
    for p in sorted((ROOT / folder).rglob("*"))
    if p.is_file() and p.suffix in {".py", ".md", ".smk", ".yaml", ".rst", ""}
    and "_build" not in p.parts and "__pycache__" not in p.parts and "figures" not in p.parts
]  # fmt: skip


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-b", "html", str(ROOT / "docs"),
         str(out)],
        capture_output=True, text=True, env=ENV, timeout=1200,
    )  # fmt: skip
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-4000:]
    return out


def _open(browser, path):
    page = browser.new_page(viewport={"width": 1300, "height": 1000})
    errors, failed = [], []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("requestfailed", lambda r: failed.append(r.url))
    page.goto(path.as_uri())
    page.wait_for_load_state("load")
    return page, errors, failed


def test_the_site_builds_and_its_landing_page_shows_the_figure(site, browser):
    page, errors, failed = _open(browser, site / "index.html")
    text = page.inner_text("main")
    assert "cemented granular solids" in text and "28 nodes per diameter" in text
    images = page.evaluate("Array.from(document.images).map(i => [i.src, i.naturalWidth])")
    assert any(src.endswith("fig3.png") and width > 1000 for src, width in images), images
    nav = page.inner_text("body")
    for title in ("Tutorial", "Command-line reference", "API reference", "The model"):
        assert title in nav, title
    page.screenshot(path=str(artifacts_dir() / "docs_landing.png"))
    assert not errors and not failed, (errors, failed)


def test_an_api_page_renders_the_numpydoc_sections(site, browser):
    page, errors, failed = _open(browser, site / "api" / "solve.html")
    text = page.inner_text("main")
    # lemsim.solver.solve, with its numpydoc sections rendered as such.
    assert "lemsim.solver.solve(" in text
    headings = page.evaluate(
        "Array.from(document.querySelectorAll('dl.field-list > dt')).map(e => e.innerText)"
    )
    assert {"Parameters", "Returns", "Raises"} <= {h.strip(": \n") for h in headings}, headings
    assert "lemsim.newton.iterate(" in text and "lemsim.lowrank.LowRankSolver" in text
    page.screenshot(path=str(artifacts_dir() / "docs_api_solve.png"))
    assert not errors and not failed, (errors, failed)


def test_the_tutorial_ran_at_the_build_and_the_cli_page_lists_every_command(site):
    tutorial = (site / "tutorial.html").read_text()
    # Outputs of the executed cells: printed numbers, the dataset and the figure.
    assert re.search(r"solid fraction 0\.8\d\d, coordination [34]\.\d\d", tutorial)
    assert re.search(r"tension: E_eff \d+\.\d{3} k_m/d", tutorial)
    assert "xarray.Dataset" in tutorial
    assert "<img" in tutorial.split('id="the-pdfs-of-the-vertical-stress"')[1]  # the plot
    cli = (site / "cli.html").read_text()
    for command in COMMANDS:
        assert f'id="{command.name}"' in cli or f'id="lemsim-{command.name}"' in cli, command.name
    assert "--nodes-per-diameter" in cli and "--crack-strain" in cli


def _blocks(text, lang):
    return re.findall(rf"^```{lang}\n(.*?)^```$", text, flags=re.M | re.S)


def test_every_command_the_readme_shows_runs_after_the_two_set_up_commands(ci_grid, tmp_path):
    readme = (ROOT / "README.md").read_text()
    setup, *rest = _blocks(readme, "sh")
    # The first block is the two set-up commands (.ci/run takes the test one from it).
    assert len(setup.strip().splitlines()) == 2 and "pytest" in setup.splitlines()[1]
    assert readme.index("```sh") == readme.index("```") == readme.index(setup) - len("```sh\n")
    commands = [line.split("  #")[0].strip() for block in rest for line in block.splitlines()]
    commands = [c for c in commands if c]
    assert len(commands) >= 8, commands
    # Where the first set-up command leaves a user: a checkout that ran the reduced grid.
    work = tmp_path / "checkout"
    shutil.copytree(ci_grid, work, symlinks=True)
    for part in ("Snakefile", "workflow", "config"):
        src = ROOT / part
        (shutil.copytree if src.is_dir() else shutil.copy2)(src, work / part)
    for command in commands:
        proc = subprocess.run(["bash", "-c", command], cwd=work, capture_output=True,
                              text=True, env=ENV, timeout=900)  # fmt: skip
        assert proc.returncode == 0, (command, (proc.stdout + proc.stderr)[-3000:])
    assert (work / "report.html").stat().st_size > 100_000
    assert (work / "grains.png").stat().st_size > 10_000
    for code in _blocks(readme, "python"):
        proc = subprocess.run([sys.executable, "-c", code], cwd=work, capture_output=True,
                              text=True, env=ENV, timeout=300)  # fmt: skip
        assert proc.returncode == 0, (code, proc.stderr[-3000:])
        assert proc.stdout.strip(), code


def _links(path):
    text = path.read_text()
    return [m for m in re.findall(r"\]\(([^)\s]+)\)", text) if not re.match(r"[a-z]+:", m)]


def test_every_file_the_project_cites_exists():
    missing = []
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for link in _links(path):
            target = (path.parent / link.split("#")[0]).resolve()
            if link.split("#")[0] and not target.exists():
                missing.append(f"{path.relative_to(ROOT)}: {link}")
    folders = "docs|benchmarks|workflow|config|tests|lemsim"
    cited = re.compile(rf"\b((?:{folders})/[\w./-]+\.(?:md|py|yaml|smk|rst))")
    for path in WORDS:
        for name in cited.findall(path.read_text(errors="replace")):
            if not (ROOT / name).exists():
                missing.append(f"{path.relative_to(ROOT)}: {name}")
    assert not missing, missing


def test_no_word_speaks_of_how_the_project_was_developed():
    # Files outside the repository, and the history of the work instead of the result.
    patterns = [
        r"(?<![\w/])(MODEL|DESIGN|PERFORMANCE|DEVELOPERS)\.md",
        r"\.\./shared",
        r"\b[Ss]essions?\b",
        r"\b[Ii]ssues? ?#?\d+",
        r"\b[Tt]rack" + r"er\b",
        r"\b[Tt]he issue\b",
        r"\b(this|that|next|last|a later|an earlier) stop\b",
    ]
    found = []
    for path in WORDS:
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), start=1):
            line = line.replace('scope="session"', "")  # pytest's fixture scope
            for pattern in patterns:
                if re.search(pattern, line):
                    found.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()[:100]}")
    assert not found, found
