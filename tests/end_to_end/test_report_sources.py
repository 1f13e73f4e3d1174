"""``bayesaero report`` of a fit alone, of a posterior alone and of both together, checked
through the data the figures draw and the page's HTML (on the demo's folders, made once
per session by the ``demo_run`` fixture)."""

from __future__ import annotations

import csv
import json
import math
import re

import numpy as np
import pytest
import xarray as xr

from bayesaero.campaign import load_campaign
from bayesaero.cli import main
from bayesaero.report.document import csv_path, write_report


@pytest.fixture(scope="module")
def campaign(demo_run):
    return load_campaign(demo_run.out / "campaign")


def _figure_ids(page: str) -> dict[str, bool]:
    """Figure id -> drawn (an embedded image) or not."""
    out = {}
    for m in re.finditer(r'<figure id="([^"]+)"( class="figure-failed")?>', page):
        out[m.group(1)] = m.group(2) is None
    return out


def _covariance(est, names):
    """Covariance of the weights from estimates.json, written out here independently of the report."""
    cn, cm = est["correlation"]["names"], est["correlation"]["matrix"]
    sd = [est["parameters"].get(n, {}).get("sd") or 0.0 for n in names]
    C = np.zeros((len(names), len(names)))
    for i, a in enumerate(names):
        for j, b in enumerate(names):
            if a in cn and b in cn:
                r = cm[cn.index(a)][cn.index(b)]
                C[i, j] = (1.0 if i == j else (r or 0.0)) * sd[i] * sd[j]
            elif i == j:
                C[i, j] = sd[i] ** 2
    return C


def test_report_of_a_fit_alone(demo_run, campaign, tmp_path):
    out = demo_run.out
    res = write_report([out / "fit", out / "campaign"], tmp_path / "fit.html")
    rep = res["report"]
    assert rep.problems == []
    ids = [s.id for s in rep.sections]
    assert ids[:4] == ["campaign", "flights", "coefficients", "estimates"] and "fit-fit" in ids
    assert not any(i.startswith("sample-") or i.startswith("identifiability-") for i in ids)
    est = json.loads((out / "fit" / "estimates.json").read_text())

    # The flights are simulated from the fitted weights and states: residuals at the noise level.
    for tid, trial in campaign.trials.items():
        d = rep.figures[f"flight-{tid}"].data
        rms = float(np.sqrt(np.nanmean(d.radar_residual ** 2)))
        assert rms < 2.0 * trial.noise.radar_m_s, (tid, rms)
        assert d.has_states and np.nanmax(d.alpha_t_deg) > 0.5

    # Cramer-Rao band: estimate +- the delta-method sd of the fitted weights' covariance.
    aero = campaign.vehicle.aero
    names = list(aero.parameter_names)
    values = aero.with_values({n: p["estimate"] for n, p in est["parameters"].items()} | est.get("fixed", {})).vector
    C = _covariance(est, names)
    for coef in ("Cma", "Cmq", "CD"):
        d = rep.figures[f"coefficient-{coef}"].data
        assert list(d["sources"]) == ["multiple fit (fit)"] and d["sources"]["multiple fit (fit)"]["kind"] == "fit"
        s = d["sources"]["multiple fit (fit)"]
        for i, a in enumerate(d["alpha_t_deg"]):
            for k in (0, len(d["mach"]) // 2, len(d["mach"]) - 1):
                G = aero.design(coef, d["mach"][k], math.radians(a), names)[0]
                assert s["center"]["vs_mach"][i, k] == pytest.approx(G @ values, rel=1e-9, abs=1e-12)
                assert s["upper"]["vs_mach"][i, k] - s["center"]["vs_mach"][i, k] == pytest.approx(
                    math.sqrt(G @ C @ G), rel=1e-6, abs=1e-12)
        truth = campaign.truth
        G0 = truth.design(coef, d["mach"], 0.0)
        np.testing.assert_allclose(d["truth"]["vs_mach"][0], G0 @ truth.vector)
        assert "prior" not in d  # no posterior, no prior draws
    cna = rep.figures["coefficient-CNa"].data
    assert "fit" in cna and cna["fit"]["fit"]["estimate"].size and cna["posterior"] == {}

    # The table a customer copies, and the CSV beside the page with the same numbers.
    rows = list(csv.DictReader(res["csv"].read_text().splitlines()))
    assert res["csv"] == csv_path(tmp_path / "fit.html") and [r["weight"] for r in rows] == names
    for r in rows:
        p = est["parameters"].get(r["weight"])
        if p is not None:
            assert float(r["fit: estimate"]) == p["estimate"]
            assert (r["fit: sd"] == "") == (p["sd"] is None)
        assert float(r["truth"]) == campaign.truth.values[r["weight"]]
    page = res["html"].read_text()
    assert "Posterior" not in [m for m in re.findall(r"<h2>([^<]*)</h2>", page)]
    assert all(_figure_ids(page).values())


def test_report_of_a_posterior_alone_through_the_command_line(demo_run, tmp_path, capsys):
    out = demo_run.out
    html_path = tmp_path / "post" / "posterior.html"
    # The campaign is found through the posterior's provenance: only the folder is given.
    assert main(["report", str(out / "posterior"), "--out", str(html_path)]) == 0
    printed = capsys.readouterr().out
    assert f"wrote {html_path}" in printed and str(csv_path(html_path)) in printed
    page = html_path.read_text()
    figs = _figure_ids(page)
    assert all(figs.values()), [k for k, ok in figs.items() if not ok]
    for fid in ("sample-posterior-rank", "sample-posterior-forest", "sample-posterior-pair",
                "sample-posterior-correlation", "sample-posterior-contraction", "sample-posterior-ppc",
                "flight-case1", "predictive-case1", "coefficient-Cmq", "coefficient-CNa"):
        assert fid in figs, fid
    headings = re.findall(r"<h2>([^<]*)</h2>", page)
    assert "Campaign" in headings and "Posterior: posterior" in headings
    assert not any(h.startswith("Least-squares fit") for h in headings)
    diag = json.loads((out / "posterior" / "diagnostics.json").read_text())
    assert f"{diag['divergences']} divergent transitions" in page
    header = next(csv.reader(csv_path(html_path).read_text().splitlines()))
    assert "posterior: mean" in header and "posterior: 90 % high" in header and not any("fit:" in h for h in header)


def test_report_of_fit_and_posterior_together(demo_run, campaign, tmp_path):
    out = demo_run.out
    rep = write_report([out], tmp_path / "both.html")["report"]  # the demo's folder: its results one level down
    assert rep.problems == []
    kinds = sorted(f.kind for f in rep.context.folders)
    assert kinds == ["fit", "identifiability", "sample"] and rep.context.campaign.name == campaign.name
    d = rep.figures["coefficient-Cmq"].data
    assert set(d["sources"]) == {"posterior (posterior)", "multiple fit (fit)"}
    # The credible band is the 5-95 % quantile of the posterior draws' Cmq on the grid.
    tree = xr.open_datatree(out / "posterior" / "posterior.nc")
    a = tree["posterior"]["aero"].stack(s=("chain", "draw")).transpose("s", "parameter")
    G = campaign.vehicle.aero.design("Cmq", d["mach"][5], math.radians(d["alpha_t_deg"][-1]),
                                     [str(p) for p in a["parameter"].values])[0]
    q05, q95 = np.quantile(a.values @ G, [0.05, 0.95])
    s = d["sources"]["posterior (posterior)"]
    assert s["lower"]["vs_mach"][-1, 5] == pytest.approx(q05) and s["upper"]["vs_mach"][-1, 5] == pytest.approx(q95)
    assert "prior" in d and np.all(d["prior"]["upper"]["vs_mach"] >= d["prior"]["lower"]["vs_mach"])
    assert "cfd" in d  # the Basic Finner's CFD pitch-damping curve (models/priors)
    cna = rep.figures["coefficient-CNa"].data
    assert cna["posterior"]["posterior"]["points"] and cna["fit"] and cna["pairs"]
    table = rep.tables["estimates-table"]
    assert {"fit: estimate", "posterior: mean", "posterior: 90 % low", "vehicle file", "truth"} <= set(table.headers)
    prov = {r[0]: r for r in rep.tables["provenance"].rows}
    assert set(prov) == {"campaign (campaign)", "fit (fit)", "identifiability (identifiability)",
                         "posterior (sample)"}
    for r in prov.values():
        assert str(r[1]).startswith("bayesaero demo"), r
    assert prov["posterior (sample)"][3] == 0  # the seed of the posterior
