"""Which IPOPT options a configuration file may set: an allow-list with typed ranges.

A configuration is untrusted input (it may come from someone else, run in a batch on a
shared machine). IPOPT reads and writes files and loads libraries when told to by options:
``hsllib``/``pardisolib`` (and ``linear_solver = "ma27"``, which loads libhsl) ``dlopen`` a
library whose constructor runs; ``output_file`` writes anywhere; ``option_file_name`` reads
any file and prints its lines. So ``[solver.ipopt]`` of a configuration accepts only the
algorithmic options below, each with its type and valid range; every other option, and a
value outside its range, is a :class:`~flexmotion.errors.ConfigError` before anything is
built. The option file is never read: every Solver passes ``option_file_name = ""``
(``flexmotion.ocp.solve``), so an ``ipopt.opt`` in the working directory is ignored.

The Python API is not restricted: ``Solver(ipopt_options=...)`` and a ``SolverOptions`` made
in Python pass what the caller gives, explicitly.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from flexmotion import checks
from flexmotion.errors import ConfigError

__all__ = ["ALLOWED", "ORDERED", "PLANNER_IPOPT", "REFUSED", "check_ipopt_options",
           "check_ordered"]

#: IPOPT options of every planner solve (the user's ``solver.ipopt`` override them). MUMPS's
#: default pivot tolerance (1e-6) misjudges the inertia of this KKT system: on the refined
#: paper case (467 points) IPOPT then needed 39 factorisations and 229 back-solves in 20
#: iterations, with 1e-3 22 and 66 in 21, for a 4 % larger factor.
#: MUMPS's QAMD ordering (6: approximate minimum degree that sets quasi-dense rows aside, here
#: the final time's column, which every collocation row has) instead of the Solver's AMF (2)
#: or plain AMD (0): on an idle machine the refined paper case spends 0.15 instead of 0.50 s
#: CPU in MUMPS's symbolic analyses and 2.07 instead of 2.59 s in IPOPT's linear solves, the
#: plan 4.6–4.9 s against 5.1–6.0 s (paired runs); the three next moves 4–15 % less; same
#: meshes, iterations within ±2 and t_f to 7 digits. AMD was 5.65 s against AMF's 7.16 s.
PLANNER_IPOPT = {"mumps_pivtol": 1e-3, "mumps_pivot_order": 6}
#: Options IPOPT requires in order (low ≤ high), with IPOPT's own defaults: a configuration
#: that sets one of a pair against the other's value (its own, the planner's or IPOPT's)
#: would pass the per-option ranges and then fail in IPOPT's initialisation.
ORDERED = (
    (("mumps_pivtol", 1e-6), ("mumps_pivtolmax", 0.1)),
    (("min_refinement_steps", 1), ("max_refinement_steps", 10)),
)

YES_NO = ("yes", "no")
#: Finite float option in [low, high].
_F = "float"
#: Integer option in [low, high].
_I = "int"

#: option -> ("float" | "int", low, high) or a tuple of the valid strings.
ALLOWED: dict[str, tuple] = {
    # termination
    "tol": (_F, 1e-14, 1e-1),
    "max_iter": (_I, 0, 100_000),
    "max_wall_time": (_F, 1e-6, 1e6),
    "max_cpu_time": (_F, 1e-6, 1e6),
    "dual_inf_tol": (_F, 1e-14, 1e10),
    "constr_viol_tol": (_F, 1e-14, 1e10),
    "compl_inf_tol": (_F, 1e-14, 1e10),
    "acceptable_tol": (_F, 1e-14, 1e10),
    "acceptable_iter": (_I, 0, 100_000),
    "acceptable_dual_inf_tol": (_F, 1e-14, 1e20),
    "acceptable_constr_viol_tol": (_F, 1e-14, 1e20),
    "acceptable_compl_inf_tol": (_F, 1e-14, 1e20),
    "acceptable_obj_change_tol": (_F, 0.0, 1e20),
    "diverging_iterates_tol": (_F, 1.0, 1e100),
    # barrier parameter
    "mu_strategy": ("monotone", "adaptive"),
    "mu_oracle": ("probing", "loqo", "quality-function"),
    "mu_init": (_F, 1e-20, 1e3),
    "mu_min": (_F, 1e-30, 1.0),
    "mu_max": (_F, 1e-20, 1e10),
    "mu_target": (_F, 0.0, 1.0),
    "barrier_tol_factor": (_F, 1e-3, 1e6),
    "mu_linear_decrease_factor": (_F, 1e-6, 0.999999),
    "mu_superlinear_decrease_power": (_F, 1.000001, 1.999999),
    "adaptive_mu_globalization": ("kkt-error", "obj-constr-filter", "never-monotone-mode"),
    # scaling and initialisation
    # ("user-scaling" and "equilibration-based" are left out: CasADi gives IPOPT no user
    # scaling, and equilibration needs HSL's MC19, which CasADi's IPOPT lacks; a solve with
    # either ends at once with Invalid_Option)
    "nlp_scaling_method": ("none", "gradient-based"),
    "nlp_scaling_max_gradient": (_F, 1e-6, 1e10),
    "obj_scaling_factor": (_F, 1e-10, 1e10),
    "bound_push": (_F, 1e-20, 0.5),
    "bound_frac": (_F, 1e-20, 0.5),
    "slack_bound_push": (_F, 1e-20, 0.5),
    "slack_bound_frac": (_F, 1e-20, 0.5),
    "bound_relax_factor": (_F, 0.0, 1e-2),
    "honor_original_bounds": YES_NO,
    "bound_mult_init_val": (_F, 1e-20, 1e10),
    "bound_mult_init_method": ("constant", "mu-based"),
    "constr_mult_init_max": (_F, 0.0, 1e10),
    "fixed_variable_treatment": ("make_parameter", "make_parameter_nodual", "make_constraint",
                                 "relax_bounds"),
    # warm start
    "warm_start_init_point": YES_NO,
    "warm_start_bound_push": (_F, 1e-20, 0.5),
    "warm_start_bound_frac": (_F, 1e-20, 0.5),
    "warm_start_slack_bound_push": (_F, 1e-20, 0.5),
    "warm_start_slack_bound_frac": (_F, 1e-20, 0.5),
    "warm_start_mult_bound_push": (_F, 1e-20, 1.0),
    "warm_start_mult_init_max": (_F, 0.0, 1e20),
    # line search and restoration
    "line_search_method": ("filter", "cg-penalty", "penalty"),
    "alpha_for_y": ("primal", "bound-mult", "min", "max", "full", "min-dual-infeas",
                    "safer-min-dual-infeas", "primal-and-full", "dual-and-full"),
    # ("acceptor" is left out: CasADi's IPOPT ends a solve with it with Invalid_Option)
    "recalc_y": YES_NO,
    "max_soc": (_I, 0, 100),
    "accept_every_trial_step": YES_NO,
    "watchdog_shortened_iter_trigger": (_I, 0, 1000),
    "expect_infeasible_problem": YES_NO,
    "start_with_resto": YES_NO,
    "required_infeasibility_reduction": (_F, 0.0, 0.999999),
    "max_resto_iter": (_I, 0, 100_000),
    "s_max": (_F, 1e-6, 1e10),
    "kappa_d": (_F, 0.0, 1e3),
    # linear algebra: MUMPS only (the HSL and Pardiso solvers load a library by name)
    "linear_solver": ("mumps",),
    "mumps_pivot_order": (_I, 0, 7),
    "mumps_pivtol": (_F, 0.0, 1.0),
    "mumps_pivtolmax": (_F, 0.0, 1.0),
    "mumps_mem_percent": (_I, 0, 10_000),
    "mumps_permuting_scaling": (_I, 0, 7),
    "mumps_scaling": (_I, -2, 77),
    "max_refinement_steps": (_I, 0, 1000),
    "min_refinement_steps": (_I, 0, 1000),
    "neg_curv_test_tol": (_F, 0.0, 1e10),
    "perturb_always_cd": YES_NO,
    # Hessian
    "hessian_approximation": ("exact", "limited-memory"),
    "limited_memory_max_history": (_I, 0, 1000),
    "limited_memory_update_type": ("bfgs", "sr1"),
    "check_derivatives_for_naninf": YES_NO,
}

#: Options refused with a reason of their own (everything not in ALLOWED is refused too).
REFUSED: dict[str, str] = {
    "option_file_name": "reads a file (the option file is always disabled)",
    "output_file": "writes a file outside --out",
    "file_print_level": "controls output_file",
    "file_append": "controls output_file",
    "hsllib": "loads a shared library",
    "pardisolib": "loads a shared library",
    "print_level": "use --verbose for IPOPT's log",
    "print_user_options": "prints to the terminal",
    "print_options_documentation": "prints to the terminal",
    "print_info_string": "prints to the terminal",
    "print_timing_statistics": "prints to the terminal",
    "print_advanced_options": "prints to the terminal",
    "sb": "prints to the terminal",
    "derivative_test": "a debugging aid that prints the derivatives",
}


def check_ipopt_options(options: Mapping[str, Any], where: str = "solver.ipopt") -> dict:
    """The IPOPT options of a configuration, checked against :data:`ALLOWED`.

    Parameters
    ----------
    options : mapping
        The ``[solver.ipopt]`` table as read.
    where : str
        The table's dotted name, for the messages.

    Returns
    -------
    dict
        The options with floats as float and integers as int.

    Raises
    ------
    ConfigError
        On an option not allowed from a configuration or a value outside its range.
    """
    if not isinstance(options, Mapping):
        raise ConfigError(f"`{where}` must be a table of IPOPT options, got {options!r}")
    checked = {}
    for key, value in options.items():
        name = f"{where}.{key}"
        if key in REFUSED or key not in ALLOWED:
            reason = REFUSED.get(key, "not on the allow-list of algorithmic options")
            raise ConfigError(
                f"`{name}` = {value!r} is not allowed in a configuration: {reason}"
                f"{checks.did_you_mean(key, ALLOWED) if key not in REFUSED else ''} "
                "(IPOPT options that name files or libraries or print are refused; the "
                "allowed ones are listed in docs/hardening.md)"
            )
        rule = ALLOWED[key]
        if rule[0] == _F:
            number = checks.number(value, name)
            if not rule[1] <= number <= rule[2]:
                raise ConfigError(f"`{name}` must be in [{rule[1]:g}, {rule[2]:g}], got {value!r}")
            checked[key] = number
        elif rule[0] == _I:
            checked[key] = checks.integer(value, name, rule[1], rule[2])
        else:
            checked[key] = checks.choice(value, name, rule)
    check_ordered(checked, where)
    return checked


def check_ordered(options: Mapping[str, Any], where: str = "solver.ipopt") -> None:
    """Raise a one-line ConfigError where ``options`` on top of :data:`PLANNER_IPOPT` (as IPOPT
    gets them) break an :data:`ORDERED` pair; an option neither sets has IPOPT's default."""
    for (low, low_default), (high, high_default) in ORDERED:
        (a, said_a) = _as_given(options, low, low_default, where)
        (b, said_b) = _as_given(options, high, high_default, where)
        if a > b:
            raise ConfigError(f"{said_a} must not exceed {said_b}: IPOPT needs {low} ≤ {high}")


def _as_given(options: Mapping[str, Any], key: str, default, where: str) -> tuple[Any, str]:
    """The value IPOPT gets for ``key`` and where it comes from, in words."""
    if key in options:
        return options[key], f"`{where}.{key}` = {options[key]!r}"
    if key in PLANNER_IPOPT:
        return PLANNER_IPOPT[key], f"{key} = {PLANNER_IPOPT[key]!r} (the planner's)"
    return default, f"{key} = {default!r} (IPOPT's default)"
