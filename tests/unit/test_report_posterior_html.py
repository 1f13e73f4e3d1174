"""report.html of a posterior (report/html.posterior_index), checked through its content."""

from html.parser import HTMLParser

from bayesaero.report.html import posterior_index


class _Tables(HTMLParser):
    """Rows of every table as lists of cell texts, plus the paragraphs' text."""

    def __init__(self):
        super().__init__()
        self.rows, self.text, self._row, self._cell = [], [], None, None

    def handle_starttag(self, tag, attrs):
        if tag == "tr":
            self._row = []
        elif tag in ("td", "th"):
            self._cell = ""

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._row is not None:
            self._row.append(self._cell)
            self._cell = None
        elif tag == "tr":
            self.rows.append(self._row)
            self._row = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell += data
        self.text.append(data)


def _e(m, s, lo, hi):
    return {"estimate": m, "mean": m, "sd": s, "hdi_90": [lo, hi]}


EST = {"parameters": {"CD0": _e(1.29, 0.0037, 1.288, 1.300), "Cmq0": _e(-475.6, 4.8, -483.8, -468.2),
                      "CLa4": {"estimate": 0.0, "mean": 0.0, "sd": 0.0, "hdi_90": [0.0, 0.0], "fixed": True}},
       "CNa": {"M1.8": {"mach": 1.8, **_e(13.41, 0.035, 13.36, 13.47)}},
       "hierarchy": {"Cmq0": {"tau": _e(25.6, 11.1, 12.8, 39.2), "trials_per_model": {"B2": 1, "C2": 3},
                              "deviation": {"B2": _e(-0.1, 1.0, -1.9, 1.5), "C2": _e(0.1, 1.0, -1.5, 1.9)},
                              "per_model": {"B2": _e(-475.7, 4.9, -483, -467), "C2": _e(-475.5, 5.0, -483, -467)}}},
       "notes": ["case3: 2 spike samples <blanked>"], "start": "least-squares estimates (init)",
       "provenance": {"command": "bayesaero sample x", "seed": 0}}
DIAG = {"converged": True, "problems": [], "warnings": [], "max_rhat": 1.009, "min_ess_bulk": 981.0,
        "min_ess_tail": 814.0, "divergence_fraction": 0.0,
        "settings": {"chains": 2, "draws": 1000, "tune": 1000, "sampler": "nutpie"}}
IDENT = {"contraction": {"CD0": 0.99, "Cmq0": 0.98},
         "power_scaling": {"diagnosis": {"CD0": "likelihood-dominated", "Cmq0": "likelihood-dominated"}}}


def _parse(doc):
    p = _Tables()
    p.feed(doc)
    return p


def test_weights_cna_and_hierarchy_tables():
    p = _parse(posterior_index("Posterior", EST, DIAG, IDENT, ["figures/cmq_posterior.png"]))
    rows = {r[0]: r[1:] for r in p.rows if r}
    assert rows["CD0"] == ["1.29", "0.0037", "[1.288, 1.3]", "0.99", "likelihood-dominated"]
    assert rows["Cmq0"][0] == "-475.6"
    assert rows["CLa4"] == ["0"]  # held weights in their own table
    assert rows["1.8"] == ["13.41", "0.035", "[13.36, 13.47]"]
    assert rows["B2"] == ["1", "-475.7", "4.9", "-0.1"] and rows["C2"][0] == "3"


def test_verdict_first_notes_escaped_and_figures_linked():
    doc = posterior_index("Posterior", EST, DIAG, IDENT, ["figures/cmq_posterior.png"])
    text = "".join(_parse(doc).text)
    assert text.index("Posterior converged") < text.index("Estimated weights")
    assert "&lt;blanked&gt;" in doc and "<blanked>" not in doc
    assert '<img src="figures/cmq_posterior.png"' in doc


def test_a_posterior_that_did_not_converge_says_so_at_the_top():
    bad = DIAG | {"converged": False, "problems": ["R-hat 1.05 > 1.01 (x0[case1,r0])"],
                  "warnings": ["tree depth at its limit in 3 % of draws"]}
    text = "".join(_parse(posterior_index("Posterior", EST, bad, IDENT)).text)
    assert "Posterior NOT converged: R-hat 1.05 > 1.01 (x0[case1,r0])" in text
    assert "Warning: tree depth at its limit" in text
