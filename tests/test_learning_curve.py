"""The learning curve (issue 30, item 4): `eval --learn` and `cogagent report` plot model
tokens and success per episode (OUT/learning.png, and the HTML report); a results.json
without `learning` reports as before; a `learning` that is not as cogagent writes it is one
line. No real model: the scripted `steps` backend of test_learn_while_working."""

from __future__ import annotations

import base64
import io
import json
import re

import pytest
from cogagent.backends import BackendEntry
from cogagent.backends.registry import BACKENDS
from learn_helpers import invoke
from test_learn_while_working import TASK, done_backend, steps_config

from cogagent import api

pytest.importorskip("matplotlib")


def _image(png: bytes):
    """The PNG decoded: (height, width, channels) pixels."""
    import matplotlib.image

    return matplotlib.image.imread(io.BytesIO(png), format="png")


def _embedded(page: str) -> list[bytes]:
    return [base64.b64decode(m) for m in re.findall(r"src='data:image/png;base64,([^']+)'",
                                                    page)]


@pytest.fixture(scope="module")
def learned_eval(tmp_path_factory):
    """`eval --learn` over the five find tasks with the scripted model: the first episode
    asks, the later ones ask less."""
    BACKENDS["steps"] = BackendEntry("test_learn_while_working:StepsBackend")
    try:
        tmp = tmp_path_factory.mktemp("curve")
        r = invoke("eval", "--model", str(steps_config(tmp)), "--learn", str(tmp / "learn"),
                 "--out", str(tmp / "out"), "--tasks", "find", "--trials", "1",
                 "--max-steps", "20")
    finally:
        del BACKENDS["steps"]
    assert r.exit_code == 0, r.output
    return tmp / "out", r


def test_eval_learn_writes_the_curve_and_says_where(learned_eval):
    out, r = learned_eval
    curve = json.loads((out / "results.json").read_text())["learning"]
    assert len(curve) == 5 and curve[0]["tokens"] > curve[-1]["tokens"]
    png = (out / "learning.png").read_bytes()
    pixels = _image(png)
    assert pixels.shape[0] > 100 and pixels.shape[1] > 100
    assert pixels.std() > 0.01  # something drawn, not a blank canvas
    # ten episodes at each end, fewer in a short run: two of five here
    first, last = curve[:2], curve[-2:]
    assert (f"learning curve: 5 episodes in the order they ran. First 2: "
            f"{sum(c['tokens'] for c in first) / 2:.1f} model tokens per episode, "
            f"{sum(c['success'] for c in first)}/2 succeeded; last 2: "
            f"{sum(c['tokens'] for c in last) / 2:.1f} model tokens per episode, "
            f"{sum(c['success'] for c in last)}/2 succeeded.") in r.output
    assert f"Plotted in {out / 'learning.png'}." in r.output
    md = (out / "results.md").read_text()
    assert "## Learning curve" in md and "![model tokens and success per episode]" \
        "(learning.png)" in md


def test_report_of_an_eval_learn_dir_holds_the_curve(learned_eval, tmp_path):
    import shutil

    out = tmp_path / "out"
    shutil.copytree(learned_eval[0], out)
    (out / "learning.png").unlink()  # the report draws it again from results.json
    r = invoke("report", str(out))
    assert r.exit_code == 0, r.output
    page = (out / "report.html").read_text()
    png = (out / "learning.png").read_bytes()
    assert png == (learned_eval[0] / "learning.png").read_bytes()  # the same figure
    assert "<h2>Learning curve</h2>" in page and "learning.png" in page
    assert png in _embedded(page)  # the page holds it (self-contained) and names the file
    assert len(_embedded(page)) == 3  # success, tokens, and the curve
    curve = json.loads((out / "results.json").read_text())["learning"]
    row = (f"<tr><td>1</td><td>{curve[0]['task']}</td><td>{curve[0]['llm_calls']}</td>"
           f"<td>{curve[0]['tokens']}</td><td>{curve[0]['ended_by']}</td>"
           f"<td>{'yes' if curve[0]['success'] else 'no'}</td></tr>")
    assert row in page


def test_a_results_file_without_learning_reports_as_before(learned_eval, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    res = json.loads((learned_eval[0] / "results.json").read_text())
    del res["learning"]
    (out / "results.json").write_text(json.dumps(res))
    r = invoke("report", str(out))
    assert r.exit_code == 0, r.output
    page = (out / "report.html").read_text()
    assert "Learning curve" not in page and len(_embedded(page)) == 2
    assert not (out / "learning.png").exists()


def test_the_report_of_a_learn_folder_plots_its_committed_episodes(tmp_path):
    learn = tmp_path / "learn"
    api.run_episode(TASK, scene="test_kitchen", model=done_backend(1), learn=learn)
    api.run_episode(TASK, scene="test_kitchen", model=done_backend(0), learn=learn)
    r = invoke("report", str(learn))
    assert r.exit_code == 0, r.output
    page = (learn / "report.html").read_text()
    assert "<h2>Learning curve</h2>" in page and "Rules as decision trees" in page
    assert _image((learn / "learning.png").read_bytes()).std() > 0.01
    # the model asked once, then not at all; success is not known there, the ending is
    assert "<tr><td>1</td><td>find a/an apple</td><td>1</td>" in page
    assert "<tr><td>2</td><td>find a/an apple</td><td>0</td><td>0</td><td>done</td>" \
        "<td>-</td></tr>" in page


@pytest.mark.parametrize("learning, says", [
    ("many", "`learning` must be a list of episode objects"),
    ([{"llm_calls": "lots"}], "episode 1: model calls and tokens must be whole numbers"),
    ([{"llm_calls": 1}, {"success": "yes"}], "episode 2: success must be true, false"),
])
def test_a_learning_list_not_as_cogagent_writes_it_is_one_line(learned_eval, tmp_path,
                                                                learning, says):
    out = tmp_path / "out"
    out.mkdir()
    res = json.loads((learned_eval[0] / "results.json").read_text())
    (out / "results.json").write_text(json.dumps({**res, "learning": learning}))
    r = invoke("report", str(out))
    errors = [x for x in r.output.splitlines() if x.startswith("Error:")]
    assert r.exit_code == 1 and len(errors) == 1 and says in errors[0], r.output
    assert not (out / "report.html").exists() and not (out / "learning.png").exists()
