"""The report document (report/document.py) without a campaign: registry, detection, failing
figures, HTML and CSV; and the small computations of the sections."""

import json
from html.parser import HTMLParser

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from bayesaero.errors import InputError
from bayesaero.report import blocks
from bayesaero.report import document as doc
from bayesaero.report.sections.coefficients import fit_covariance
from bayesaero.report.sections.results import most_correlated, worst_weights


def _line_figure(data):
    fig = Figure(figsize=(3, 2))
    FigureCanvasAgg(fig)
    fig.add_subplot().plot(data["x"], data["y"])
    return fig


class _Refs(HTMLParser):
    """Every src and href of a page."""

    def __init__(self):
        super().__init__()
        self.refs = []

    def handle_starttag(self, tag, attrs):
        self.refs += [(tag, k, v) for k, v in attrs if k in ("src", "href")]


@pytest.fixture
def calibration_kind(monkeypatch):
    """A kind of results folder that does not exist yet, registered the way a new one is: one function."""
    monkeypatch.setattr(blocks, "_KINDS", dict(doc.folder_kinds()))

    @doc.folder_section("calibration", title="Calibration", files=("calibration.json",), order=65)
    def calibration(folder, ctx):
        c = folder.json("calibration.json")
        return [doc.text(f"gain {c['gain']}"),
                doc.figure("calibration-gain", "gain", lambda: {"x": [0, 1], "y": [0, c["gain"]]}, _line_figure),
                doc.figure("calibration-broken", "broken", lambda: 1 / 0, _line_figure)]
    return calibration


def test_a_new_kind_of_folder_is_one_function_detected_by_its_files(tmp_path, calibration_kind):
    folder = tmp_path / "cal"
    folder.mkdir()
    (folder / "calibration.json").write_text(json.dumps({"gain": 1.5, "campaign": "c1"}))
    found, campaigns = doc.detect(folder)
    assert [f.kind for f in found] == ["calibration"] and campaigns == []
    report = doc.build_report([tmp_path])  # found one level down as well
    sec = report.section("calibration-cal")
    assert sec.title == "Calibration: cal"
    good, broken = report.figures["calibration-gain"], report.figures["calibration-broken"]
    assert good.data == {"x": [0, 1], "y": [0, 1.5]} and good.png.startswith(b"\x89PNG")
    # A failing figure is reported (page and problems) and skipped, never a crash.
    assert broken.png is None and broken.error.startswith("ZeroDivisionError")
    assert any("calibration-broken" in p and "ZeroDivisionError" in p for p in report.problems)
    page = doc.render_html(report)
    assert "Figure not drawn: ZeroDivisionError" in page and "gain 1.5" in page
    # No campaign: said once at the top, and the campaign sections are left out.
    assert "no campaign folder found" in page
    assert all(s.id not in ("campaign", "flights", "coefficients") for s in report.sections)


def test_the_page_references_nothing_outside_itself(tmp_path, calibration_kind):
    (tmp_path / "calibration.json").write_text(json.dumps({"gain": 2.0}))
    page = doc.render_html(doc.build_report([tmp_path]))
    p = _Refs()
    p.feed(page)
    assert p.refs, "the page has images and contents links"
    for tag, key, value in p.refs:
        assert value.startswith("#") or value.startswith("data:image/png;base64,"), (tag, key, value[:40])
    assert "http://" not in page and "https://" not in page


def test_a_section_that_crashes_is_shown_and_the_others_remain(tmp_path, monkeypatch):
    monkeypatch.setattr(blocks, "_KINDS", dict(doc.folder_kinds()))

    @doc.folder_section("design", title="Design", files=("design.json",), order=66)
    def design(folder, ctx):
        raise KeyError("trials")

    (tmp_path / "design.json").write_text("{}")
    report = doc.build_report([tmp_path])
    sec = next(s for s in report.sections if s.title == f"Design: {tmp_path.name}")
    assert sec.failed.startswith("KeyError") and "could not be built: KeyError" in sec.blocks[0].html
    assert any("KeyError" in p for p in report.problems)
    assert report.section("provenance")  # the report sections still come


def test_folders_without_results_and_broken_json_are_refused_by_name(tmp_path):
    with pytest.raises(InputError, match="holds no results"):
        doc.detect(tmp_path)
    (tmp_path / "identifiability.json").write_text("{not json")
    with pytest.raises(InputError, match="identifiability.json.*not valid JSON"):
        doc.build_report([tmp_path])


def test_results_of_two_campaigns_are_refused(tmp_path):
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "sensitivity.json").write_text(json.dumps({"campaign": f"campaign-{name}"}))
    with pytest.raises(InputError, match="different campaigns.*campaign-a.*campaign-b"):
        doc.build_context([tmp_path / "a", tmp_path / "b"])


def test_csv_keeps_full_precision_and_empty_cells():
    t = doc.TableBlock("t", ["weight", "mean", "sd"], [["CD0", 1.2345678912345, None], ["Cmq0", -475.5, float("nan")]])
    assert doc.table_csv(t) == "weight,mean,sd\nCD0,1.2345678912345,\nCmq0,-475.5,\n"


def test_pdf_without_chromium_names_the_package_before_any_work(tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(doc.BrowserMissing, match="apt-get install chromium"):
        doc.write_report([tmp_path / "nothing-here"], tmp_path / "r.html", pdf=True)


def test_fit_covariance_from_sds_and_correlation():
    est = {"parameters": {"CD0": {"estimate": 1.0, "sd": 0.1}, "Cma0": {"estimate": -10.0, "sd": 2.0},
                          "CLa4": {"estimate": 0.0, "sd": None}},
           "correlation": {"names": ["case1.V0", "Cma0", "CD0", "CLa4"],
                           "matrix": [[1, 0.3, 0.1, None], [0.3, 1, -0.5, None], [0.1, -0.5, 1, None],
                                      [None, None, None, 1]]}}
    C = fit_covariance(est, ["CD0", "Cma0", "CLa4", "Cmq0"])
    np.testing.assert_allclose(C, [[0.01, -0.1, 0, 0], [-0.1, 4.0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]])


def test_most_correlated_and_worst_weights():
    ident = {"names": ["a", "b", "c", "d", "e"],
             "correlation": [[1, 0.1, 0.2, 0.0, 0.0], [0.1, 1, 0.0, -0.95, 0.0], [0.2, 0.0, 1, 0.0, 0.8],
                             [0.0, -0.95, 0.0, 1, 0.0], [0.0, 0.0, 0.8, 0.0, 1]]}
    assert most_correlated(ident, 4) == ["b", "d", "c", "e"]
    assert most_correlated(ident, 3) == ["b", "d", "c"]
    diag = {"rhat": {"aero[a]": 1.01, "aero[b]": 1.2, "aero[c]": 1.05, "x0[case1,V0]": 2.0}}
    assert worst_weights(diag, ["a", "b", "c"], 2) == ["b", "c"]


def test_report_command_line_refusals_exit_2_naming_the_folder(tmp_path, capsys):
    from bayesaero.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["report", "--help"])
    assert exc.value.code == 0 and "usage: bayesaero report" in capsys.readouterr().out
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["report", str(empty), "--out", str(tmp_path / "r.html")]) == 2
    err = capsys.readouterr().err
    assert str(empty) in err and "holds no results" in err and "Traceback" not in err
    (empty / "sensitivity.json").write_text("{}")
    assert main(["report", str(empty), "--out", str(tmp_path)]) == 2
    assert "--out must name a file" in capsys.readouterr().err
    assert main(["report", str(tmp_path / "missing")]) == 2
    assert "is not a folder" in capsys.readouterr().err


def test_a_sensitivity_folder_alone(tmp_path):
    """The layout of bayes.sweep.compare: shifts per variant in baseline sds, sd ratios, the sensitive weights."""
    summary = {"baseline": "baseline", "parameters": ["CD0", "Cmq0"], "variants": ["baseline", "wide", "no_cfd"],
               "shift_sd": {"wide": {"CD0": 0.1, "Cmq0": 0.4}, "no_cfd": {"CD0": -0.05, "Cmq0": 1.7}},
               "sd_ratio": {"wide": {"CD0": 1.01, "Cmq0": 1.2}, "no_cfd": {"CD0": 1.0, "Cmq0": 1.9}},
               "prior_sensitive": ["Cmq0"], "limits": {"shift_sd": 0.5, "sd_ratio": 1.5}, "method": "laplace",
               "provenance": {"command": "bayesaero sensitivity camp --sweep s.toml --out sens", "seed": 3}}
    (tmp_path / "sensitivity.json").write_text(json.dumps(summary))
    report = doc.build_report([tmp_path])
    fig = report.figures[f"sensitivity-{tmp_path.name}".lower().replace("_", "-") + "-shifts"]
    assert fig.png is not None and fig.data["prior_sensitive"] == ["Cmq0"]
    table = next(t for t in report.tables.values() if t.id.endswith("-table"))
    assert table.headers == ["weight", "shift wide (sd)", "shift no_cfd (sd)", "sd ratio wide", "sd ratio no_cfd"]
    assert table.rows[1] == ["Cmq0", 0.4, 1.7, 1.2, 1.9]
    prov = report.tables["provenance"].rows
    assert prov[0][1].startswith("bayesaero sensitivity") and prov[0][3] == 3
    assert "Prior-sensitive weights" in doc.render_html(report) and "Cmq0." in doc.render_html(report)
