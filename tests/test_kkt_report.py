"""The KKT benchmark's reading of MUMPS's report, checked against the NLP and IPOPT's theory.

``benchmarks/kkt.py`` parses what MUMPS prints inside IPOPT. On the paper's 6 × 10 plan the
parsed numbers must agree with what is known without MUMPS: one analysis (one mesh); a KKT
order of free variables + constraints + one slack per inequality row (IPOPT's augmented
system, fixed variables removed); at least one factorisation per IPOPT iteration; and, at
the last factorisation (the accepted step of the last iteration), exactly as many negative
pivots as constraints — the inertia IPOPT requires of a step. IPOPT's own timers must add up
inside the process's CPU time, and the MUMPS wrapper of ``--compressed-ordering`` must reach
MUMPS (its report shows the control applied) without changing the optimum.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.kkt import parse_ipopt_timers, parse_mumps_report, plan_with_report  # noqa: E402


@pytest.fixture(scope="module")
def planner_report():
    """(summary, MUMPS's report) of the paper's 6 x 10 plan with the planner's settings."""
    return plan_with_report({}, refine=False)


def test_mumps_report_matches_the_nlp_and_the_inertia_ipopt_requires(planner_report):
    summary, text = planner_report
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


def test_ipopt_timers_are_parts_of_the_solve_and_the_process():
    summary, text = plan_with_report({}, refine=False, mumps_report=False)
    (timers,) = parse_ipopt_timers(text)  # one IPOPT solve on the fixed mesh
    assert len(summary["history"]) == 1
    rounding = 0.002  # IPOPT prints milliseconds
    assert 0 < timers["kkt_solves"] and 0 < timers["evaluations"]
    assert timers["kkt_solves"] + timers["evaluations"] <= timers["ipopt"] + rounding
    assert timers["ipopt"] <= summary["cpu"] + rounding


@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                    reason="the MUMPS wrapper needs a C compiler")
def test_compressed_ordering_reaches_mumps_and_keeps_the_optimum(planner_report):
    plain, plain_text = planner_report
    paired, paired_text = plan_with_report({}, refine=False, icntl={12: 2})
    (before,) = parse_mumps_report(plain_text)
    (after,) = parse_mumps_report(paired_text)
    assert (before.compressed, after.compressed) == (1, 2)
    assert after.order == before.order
    assert abs(paired["t_f"] - plain["t_f"]) <= 1e-9 * plain["t_f"]
    # what the compressed ordering is for: the zero-diagonal rows pivot with their variables
    delayed = [sum(f["delayed"] for f in a.factorisations) for a in (before, after)]
    assert delayed[1] < delayed[0]
