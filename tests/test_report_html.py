"""`bipednav report --format html`: one self-contained page whose numbers are the CSV's, every
run a sortable row linking to its figure; and the page as a person sees it, in headless Chromium."""

from __future__ import annotations

import io
import re

import pandas as pd
import pytest
from typer.testing import CliRunner

from bipednav_cli.commands.app import app
from bipednav_cli.report.html import best_and_worst, html_table, render_html, sweep_command
from bipednav_cli.report.table import (fmt_number, kernel_table, load_sweep, outcome_grid, render_csv, scope_grid,
                                       success_grid, success_table)

from browser_helpers import Browser, find_browser
from cli_helpers import run_cli
from report_helpers import make_sweep, run_row


@pytest.fixture
def sweep(tmp_path):
    return make_sweep(tmp_path / "sweep")


def _page(sweep, **kw) -> str:
    return render_html(load_sweep(sweep), **kw)


def test_the_page_fetches_nothing_and_embeds_its_figures(sweep):
    page = _page(sweep)
    assert page.startswith("<!DOCTYPE html>") and page.rstrip().endswith("</html>")
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", page), "a request to a network"
    assert "<link" not in page and "<script src" not in page
    images = re.findall(r'<img[^>]* src="([^"]+)"', page)
    assert len(images) >= 2 + 12 and all(src.startswith("data:image/") for src in images)


def test_the_page_holds_the_sweep_and_the_csv_numbers(sweep):
    page = _page(sweep)
    for fact in ("bipednav benchmark --kernel ak --kernel rbf --terrain a --terrain b --seeds 3", "0123abcd",
                 "testhost", "0 to 2 (3)", "python 3.11"):
        assert fact in page
    csv_frame = pd.read_csv(io.StringIO(render_csv(load_sweep(sweep))))
    success = csv_frame[csv_frame["table"] == "success"]
    for r in success.itertuples():
        assert f"{int(r.reached_goal)}/{int(r.runs)} ({100 * r.success_rate:.0f} %" in page
    means = csv_frame[(csv_frame["table"] == "kernel_table") & (csv_frame["n"] > 0)]
    for r in means.itertuples():
        assert fmt_number(r.mean) in page, (r.scope, r.kernel, r.metric)
    assert "Table I, a" in page and "Table I, b" in page and "How the other runs ended" in page
    records = load_sweep(sweep)
    table = kernel_table(records)
    for grid in (scope_grid(table, "overall", True), scope_grid(table, "a", False), scope_grid(table, "b", False),
                 success_grid(success_table(records)), outcome_grid(records)):
        assert html_table(*grid) in page  # the markdown's grids, cell for cell


@pytest.mark.parametrize("reached", [True, False])
def test_a_sweep_where_every_run_or_none_reached_the_goal_has_its_page(tmp_path, reached):
    rows = [run_row(k, t, s, steps=100 + s, ok=reached) for k in ("ak", "rbf") for t in ("a", "b") for s in range(3)]
    page = render_html(load_sweep(make_sweep(tmp_path / "all", rows, figures=False)))
    assert ("3/3 (100 % [44, 100])" if reached else "0/3 (0 % [0, 56])") in page


def test_a_run_id_of_any_characters_links_to_its_figure(tmp_path):
    rows = [run_row("ak", "a b", 0, steps=10), run_row("ak", "a#b?c%20", 1, steps=20)]
    page = render_html(load_sweep(make_sweep(tmp_path / "odd", rows)))
    links = re.findall(r'<a href="#([^"]+)">run.png</a>', page)
    assert len(links) == 2 and all(re.fullmatch(r"fig-\d+", a) and f'id="{a}"' in page for a in links)


def test_every_run_is_a_row_linking_to_its_figure(sweep):
    page = _page(sweep)
    rows = re.findall(r'<tr class="(reached|unsafe|stopped)"', page)
    assert len(rows) == 12 and rows.count("unsafe") == 1 and rows.count("stopped") == 1
    links = re.findall(r'<a href="#(fig-[^"]+)">run.png</a>', page)
    assert len(links) == 12 and all(f'id="{anchor}"' in page for anchor in links)


def test_best_and_worst_run_per_kernel(sweep):
    picks = best_and_worst(load_sweep(sweep).runs)
    best, worst = picks["ak"]
    assert best["run_id"] == "ak__a__seed1" and worst["run_id"] == "ak__b__seed2"  # fewest steps; the corner
    best, worst = picks["rbf"]
    assert best["run_id"] == "rbf__b__seed1" and worst["run_id"] == "rbf__a__seed1"  # the unsafe end first
    page = _page(sweep)
    assert "best: AK / a / seed 1: reached the goal, 90 steps" in page
    assert "worst: RBF / a / seed 1: stepped on untraversable ground" in page


def test_run_figures_tell_the_page_their_size(sweep, tmp_path):
    """Every run figure's <img> carries the image's own width and height, so the page keeps the
    room for a lazily loaded one and a link to a figure stays on it as the ones above load."""
    import base64

    from PIL import Image

    page = _page(sweep)
    tags = re.findall(r'<img loading="lazy"[^>]*>', page)
    assert len(tags) == 12
    for tag in tags:
        width, height, data = re.search(r'width="(\d+)" height="(\d+)" src="data:image/jpeg;base64,([^"]+)"',
                                        tag).groups()
        assert Image.open(io.BytesIO(base64.b64decode(data))).size == (int(width), int(height))
    linked = _page(sweep, assets=tmp_path / "figures", page_dir=tmp_path)
    for width, height, src in re.findall(r'<img[^>]* width="(\d+)" height="(\d+)" src="([^"]+\.png)"', linked):
        assert Image.open(tmp_path / src).size == (int(width), int(height))
    assert re.search(r'<img[^>]* width="\d+" height="\d+" src="[^"]+\.png"', linked)


def test_assets_folder_keeps_the_figures_beside_the_page(sweep, tmp_path):
    out = tmp_path / "site" / "report.html"
    res = CliRunner().invoke(app, ["report", str(sweep), "--format", "html", "--out", str(out),
                                   "--assets", str(tmp_path / "site" / "figures")])
    assert res.exit_code == 0, res.output
    page = out.read_text()
    links = re.findall(r'<a href="([^"#][^"]*)">run.png</a>', page)
    assert len(links) == 12 and all((out.parent / link).is_file() for link in links)
    assert "data:image/jpeg" not in page  # run figures are linked, not embedded


def test_a_vary_sweep_has_its_table_against_the_value(tmp_path):
    rows = [run_row("ak", "a", s, steps=100 + s, varied=v, ok=not (v.endswith("2") and s == 0))
            for v in ("traversability.kappa=0", "traversability.kappa=2") for s in (0, 1)]
    page = render_html(load_sweep(make_sweep(tmp_path / "vary", rows)))
    assert "Against the varied values" in page and "Table I, traversability.kappa=2" in page
    assert "2/2 [34, 100 %], 0 unsafe" in page and "1/2 [" in page


def test_report_cli_refuses_what_it_cannot_do_in_one_line(sweep, tmp_path, capsys):
    for argv, needle in ((["--format", "md", "--assets", str(tmp_path / "f")], "--assets goes with --format html"),
                         (["--format", "docx"], "html"), ([str(sweep), str(sweep)], "one sweep folder, or two")):
        code, out, err = run_cli(["report", str(sweep), *argv], capsys)
        assert code != 0 and needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "f").exists()


@pytest.fixture(scope="module")
def browser():
    exe = find_browser()
    if exe is None:
        pytest.skip("no Chromium on PATH (.ci/run installs the Debian package chromium)")
    b = Browser(exe)
    yield b
    b.close()


def _steps(browser) -> list[int]:
    col = browser.evaluate("Array.from(document.querySelectorAll('#runs thead th'))"
                           ".findIndex(th => th.textContent.startsWith('steps'))")
    return browser.evaluate("Array.from(document.querySelectorAll('#runs tbody tr'))"
                            f".map(r => Number(r.cells[{col}].textContent))")


def test_the_page_in_a_browser_loads_sorts_and_links(browser, sweep, tmp_path):
    from PIL import Image

    out = tmp_path / "report.html"
    res = CliRunner().invoke(app, ["report", str(sweep), "--format", "html", "--out", str(out)])
    assert res.exit_code == 0, res.output
    browser.open(out.as_uri())
    assert browser.errors == []
    assert browser.evaluate("document.querySelectorAll('table').length") >= 6
    visible = browser.evaluate("Array.from(document.querySelectorAll('table, h2, img:not([loading=lazy])'))"
                               ".every(e => e.getBoundingClientRect().width > 0"
                               " && e.getBoundingClientRect().height > 0)")
    assert visible
    assert browser.evaluate("Array.from(document.images).filter(i => i.loading !== 'lazy')"
                            ".every(i => i.complete && i.naturalWidth > 0)")
    shot = Image.open(io.BytesIO(browser.screenshot()))
    assert shot.size[0] >= 1000 and shot.size[1] >= 600
    assert len(shot.convert("L").getcolors(1 << 16)) > 20, "a blank screenshot"
    before = _steps(browser)
    assert before != sorted(before)
    browser.click("#runs thead th:nth-child(6)")  # steps
    assert _steps(browser) == sorted(before)
    browser.click("#runs thead th:nth-child(6)")
    assert _steps(browser) == sorted(before, reverse=True)
    href = browser.evaluate("document.querySelector('#runs tbody a').getAttribute('href')")
    browser.click("#runs tbody a")
    assert browser.evaluate("location.hash") == href
    target = browser.evaluate(f"(() => {{ const e = document.getElementById({href[1:]!r});"
                              " const i = e.querySelector('img');"
                              " return [e.getBoundingClientRect().top, i.complete && i.naturalWidth > 0]; })()")
    assert abs(target[0]) < 5 and target[1], "the link scrolls to a loaded figure"
    assert browser.errors == []


def test_the_sweep_command_is_quoted_for_a_shell():
    import shlex

    manifest = {"arguments": {"kernels": ["ak"], "terrains": {"my terrain.npy": "0"}, "seeds": 2,
                              "protocol": "fixed", "overrides": ["gp.kernel=rbf", "sensor.note=a b"],
                              "vary": [["traversability.kappa", [0, 1]]]}, "config_file": None}
    words = shlex.split(sweep_command(manifest))
    assert words[:4] == ["bipednav", "benchmark", "--kernel", "ak"]
    assert words[words.index("--terrain") + 1] == "my terrain.npy"
    assert "sensor.note=a b" in words and "traversability.kappa=0,1" in words

