"""The KKT benchmark's reading of MUMPS's report, checked against the NLP and IPOPT's theory.

``benchmarks/kkt.py`` parses what MUMPS prints inside IPOPT. On the paper's 6 × 10 plan the
parsed numbers must agree with what is known without MUMPS: one analysis (one mesh); a KKT
order of free variables + constraints + one slack per inequality row (IPOPT's augmented
system, fixed variables removed); at least one factorisation per IPOPT iteration; and, at
the last factorisation (the accepted step of the last iteration), exactly as many negative
pivots as constraints — the inertia IPOPT requires of a step.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.kkt import parse_mumps_report, plan_with_report  # noqa: E402


def test_mumps_report_matches_the_nlp_and_the_inertia_ipopt_requires():
    summary, text = plan_with_report({}, refine=False)
    assert summary["nlp_success"]
    sizes = summary["sizes"]
    analyses = parse_mumps_report(text)
    assert len(analyses) == 1
    (analysis,) = analyses
    assert analysis.order == sizes["variables"] + sizes["constraints"] + sizes["inequalities"]
    iterations = summary["history"][0]["iterations"]
    assert len(analysis.factorisations) >= iterations
    assert analysis.factorisations[-1]["negative"] == sizes["constraints"]
    assert all(0 <= f["delayed"] < analysis.order for f in analysis.factorisations)
    assert summary["cpu"] > 0 and summary["wall"] > 0
