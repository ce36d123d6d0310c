"""The gallery's examples: each runs in quick mode, writes its figure and has a gallery page."""

from __future__ import annotations

import ast
import re

import imageio.v3 as iio3
import pytest
from gallery import DOCS_MISSING, EXAMPLES, SKIP_DOCS, built_site, example_runs

NAMES = [p.stem for p in EXAMPLES]


def test_the_gallery_has_the_issues_examples():
    wanted = {
        "problem_types",
        "road_network",
        "lqr_vs_mpc",
        "ilqr_swingup",
        "hjb_value",
        "pontryagin_check",
        "cartpole_mpc",
        "drone_mujoco",
        "car_mujoco",
        "benchmark_readout",
        "custom_transcription",
        "ekf_vs_mhe",
    }
    assert wanted <= set(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_an_example_runs_quick_and_writes_its_figure(name):
    folder, runs = example_runs()
    run = runs[name]
    assert run.returncode == 0, run.stderr[-3000:]
    image = iio3.imread(folder / f"{name}.png")
    assert image.shape[0] >= 300 and image.shape[1] >= 400
    assert image[..., :3].std() > 10  # not a blank canvas
    assert f"wrote {name}.png" in run.stdout


@pytest.mark.parametrize("script", EXAMPLES, ids=NAMES)
def test_an_example_is_documented_and_takes_the_flags(script):
    source = script.read_text()
    doc = ast.get_docstring(ast.parse(source))
    assert doc and len(doc.splitlines()) >= 3, "a title line and a paragraph for the gallery"
    assert '"--quick"' in source and '"--out"' in source
    assert f'default="{script.stem}.png"' in source  # the documented default figure


def test_the_new_backend_is_under_50_lines():
    source = (EXAMPLES[0].parent / "custom_transcription.py").read_text()
    body = re.search(r"@register\(.*?\n(?=\n\n)", source, re.S).group(0)
    assert "class Trapezoidal(Transcription)" in body and "def build(self, ctx" in body
    assert len(body.splitlines()) < 50


@pytest.mark.skipif(bool(DOCS_MISSING), reason=SKIP_DOCS)
@pytest.mark.parametrize("name", NAMES)
def test_an_example_has_a_gallery_page_with_its_figure(name):
    site, build = built_site()
    assert build.returncode == 0, build.stderr[-3000:]
    folder, _ = example_runs()
    page = (site / "gallery" / name / "index.html").read_text()
    assert f'src="../{name}.png"' in page
    assert (site / "gallery" / f"{name}.png").read_bytes() == (folder / f"{name}.png").read_bytes()
    index = (site / "gallery" / "index.html").read_text()
    assert f'href="{name}/"' in index
