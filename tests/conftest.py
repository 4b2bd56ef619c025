"""Fixtures and helpers shared by the test modules: the quadcopter model, the paper's maneuvers, controllers.

The fixtures are module-scoped, as they were in each module: every test module gets a model and
scenarios of its own. A module that defines a fixture of the same name (``tests/test_simulation.py``
has a pendulum ``model``) uses its own. Helper functions are imported by name:
``from conftest import make_controller``.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import contractive_mpc as cm
from contractive_mpc.models import Model
from contractive_mpc.scenarios import climb_forward_land, spiral_descent

#: The algorithms whose constructor takes the wind bound ``b`` of (19): the two tube controllers.
ROBUST = ("tube", "iterated")

#: The tests left out of the contributors' quick loop (``bash scripts/test.sh --quick``, i.e. ``-m "not slow"``),
#: as ``file::function`` (every parametrization): each took 3 s or more in a full run with ``--durations=0`` on
#: the 2-core machine (docs/design.md, "The quick loop for contributors"). Every test marked ``notebook`` or
#: ``site`` is slow too, and so is every test that requests a fixture of :data:`SLOW_FIXTURES`. The full suite
#: (``bash scripts/test.sh``, ``.ci/run``) runs them all.
SLOW_TESTS = frozenset({
    "test_algorithms.py::test_J_never_exceeds_J0_at_any_step_eq15",
    "test_algorithms.py::test_every_algorithm_flies_the_spiral_of_sec52_and_lands",
    "test_backends.py::test_direct_and_cvxpy_backends_give_the_same_solution",
    "test_backends.py::test_screening_and_always_socp_fly_the_same_closed_loop",
    "test_bad_inputs.py::test_a_huge_horizon_is_refused_before_it_exhausts_the_memory",
    "test_baselines.py::test_cannon_flies_a_short_run_without_a_failed_step",
    "test_baselines.py::test_cannon_problem_is_dpp_and_labelled",
    "test_codegen.py::test_compiled_rollout_jacobians_equal_the_virtual_machine",
    "test_codegen.py::test_parallel_workers_compile_a_library_once_and_all_load_it",
    "test_compare.py::test_a_dask_sweep_loses_nothing_when_a_worker_is_killed_mid_run",
    "test_compare.py::test_a_factory_runs_in_worker_processes_and_an_instance_is_refused_there",
    "test_compare.py::test_ctrl_c_stops_joblib_workers_promptly",
    "test_compare.py::test_dask_cluster_runs_the_same_cases",
    "test_compare.py::test_joblib_processes_give_the_same_rows",
    "test_compare.py::test_tables_are_bit_identical_whatever_the_order_and_the_engine",
    "test_compare.py::test_the_command_stops_on_ctrl_c_prints_how_to_resume_and_resumes",
    "test_compare.py::test_the_papers_flight_and_the_readme_examples_count_as_successes",
    "test_condensing.py::test_closed_loops_equal_the_uncondensed_path",
    "test_extension.py::test_a_roll_bound_on_the_absolute_state_holds_in_closed_loop",
    "test_figures.py::test_fast_builders_write_every_png_and_the_data",
    "test_figures.py::test_fig2_fast_data_shapes_and_errors_come_from_the_runs",
    "test_figures.py::test_fig2_reaches_3m_and_is_on_the_ground_at_touchdown",
    "test_figures.py::test_fig5_fast_matching_horizon_follows_the_rule",
    "test_figures.py::test_same_seed_same_fig3_data_twice_without_the_cache",
    "test_grader.py::test_grade_all_command_grades_a_folder_in_parallel",
    "test_grader.py::test_grade_all_on_a_dask_cluster",
    "test_grader.py::test_grade_command_writes_real_results_over_a_faked_file",
    "test_grader.py::test_in_the_sandbox_reference_scores_full_marks_and_template_zero",
    "test_grader.py::test_infinite_loop_is_stopped_at_the_time_limit",
    "test_grader.py::test_reference_scores_full_marks_and_template_zero",
    "test_grader_gradescope.py::test_a_correct_submission_gets_full_marks",
    "test_grader_gradescope.py::test_one_command_builds_the_bundle_with_everything_gradescope_needs",
    "test_grader_gradescope.py::test_requirements_pin_every_distribution_the_grader_imports",
    "test_grader_guide.py::test_add_an_exercise_makes_a_gradable_exercise",
    "test_grader_instructor.py::test_grade_refuses_a_notebook_of_another_assignment",
    "test_grader_instructor.py::test_unknown_assignments_and_options_are_refused_before_any_work",
    "test_grader_instructor.py::test_validate_in_the_sandbox_grades_references_and_templates_as_students_files",
    "test_grader_instructor.py::test_validate_passes_on_this_repository",
    "test_grader_instructor.py::test_validate_reports_a_broken_reference_and_a_template_that_gives_points",
    "test_grader_instructor.py::test_validate_reports_a_malformed_check_and_a_key_exercise_outside_the_course",
    "test_grader_instructor.py::test_validate_reports_public_data_that_a_changed_reference_made_stale",
    "test_grader_security.py::test_an_exception_while_grading_one_submission_gives_it_zero_and_the_batch_goes_on",
    "test_grader_security.py::test_grade_refuses_an_unsafe_out_before_any_work",
    "test_grader_security.py::test_paths_in_the_command_line_are_seen_and_moved_to_a_memfd",
    "test_grader_security.py::test_started_without_dash_i_the_grader_re_executes_itself_before_importing_more",
    "test_grader_security.py::test_the_batch_goes_on_and_writes_its_gradebook",
    "test_grader_security.py::test_with_the_network_allowed_the_same_submission_connects",
    "test_linearization.py::test_a_controller_given_huge_body_rates_raises_non_finite_prediction_error",
    "test_linearization.py::test_remainder_bound_bounds_the_quadcopter_linearization_error_with_rotors_near_hover",
    "test_linearization.py::test_remainder_bound_matrix_is_safety_times_the_sampled_hessian_maximum",
    "test_packaging.py::test_readme_example_runs",
    "test_packaging.py::test_students_distributions_hold_no_solution_hidden_check_or_seed",
    "test_paper_results.py::test_paper_reading_iterated_tracks_far_better_than_plain_at_N3",
    "test_simulation.py::test_the_log_records_how_each_step_was_solved_and_counts_every_active_label",
})


#: Module fixtures whose setup is the cost (closed loops of every figure, the grader's sandboxed runs, a
#: Gradescope bundle, compiled models), by test file: a test that requests one is slow, wherever pytest would
#: charge the setup.
SLOW_FIXTURES = {
    "test_algorithms.py": {"spiral_runs"},
    "test_baselines.py": {"cannon"},
    "test_codegen.py": {"quad_models"},
    "test_figures.py": {"full"},
    "test_grader.py": {"sandboxed", "timed", "trusted"},
    "test_grader_gradescope.py": {"bundle", "gradescope"},
    "test_grader_guide.py": {"guide"},
    "test_grader_security.py": {"hostile"},
    "test_paper_results.py": {"climb_runs", "spiral"},
    "test_tube_containment.py": {"monte_carlo"},
}


@pytest.hookimpl(tryfirst=True)  # before ``-m`` deselects: the marks added here must be seen
def pytest_collection_modifyitems(config, items):
    """Mark :data:`SLOW_TESTS`, the users of :data:`SLOW_FIXTURES` and the notebook and site tests ``slow``.

    Warns about an entry of :data:`SLOW_TESTS` that names no test of a collected file (a renamed test).
    """
    seen_files, seen = set(), set()
    for item in items:
        key = f"{item.path.name}::{getattr(item, 'originalname', item.name)}"
        seen_files.add(item.path.name)
        seen.add(key)
        heavy = SLOW_FIXTURES.get(item.path.name, set()) & set(getattr(item, "fixturenames", ()))
        if key in SLOW_TESTS or heavy or any(item.get_closest_marker(m) is not None for m in ("notebook", "site")):
            item.add_marker(pytest.mark.slow)
    stale = sorted(k for k in SLOW_TESTS if k.split("::")[0] in seen_files and k not in seen)
    if stale:
        warnings.warn(f"tests/conftest.py SLOW_TESTS names tests that do not exist (renamed?): {stale}",
                      pytest.PytestWarning, stacklevel=1)


@pytest.fixture(scope="module")
def model():
    """The quadcopter of Sec. 5 (43) behind the RK4 map ``F`` of the package's defaults."""
    return cm.DiscreteModel(cm.Quadcopter())


@pytest.fixture(scope="module")
def climb():
    """The climb, forward flight and landing of Sec. 5.1 with the seed-0 colored wind."""
    return climb_forward_land(seed=0)


@pytest.fixture(scope="module")
def spiral():
    """The spiral descent of Sec. 5.2, seed 0."""
    return spiral_descent(seed=0)


class OneDofForcePlant(Model):
    """A user-written plant of one degree of freedom: states (pos, vel), a force input and a force disturbance.

    The input box is ``[-1, 1]`` and the equilibrium input zero. A subclass writes the
    ``dynamics`` and the ``state_envelope``.
    """

    state_names = ("pos", "vel")
    input_names = ("force",)
    disturbance_names = ("push",)

    def equilibrium_input(self):
        return np.zeros(1)

    @property
    def input_lower(self):
        return np.array([-1.0])

    @property
    def input_upper(self):
        return np.array([1.0])


def make_controller(name, model, scenario, **kwargs):
    """Construct the package's algorithm ``name`` with the weights of ``scenario``.

    Parameters
    ----------
    name : str
        A key of ``contractive_mpc.ALGORITHMS``.
    model : contractive_mpc.DiscreteModel
        The discrete model the controller predicts with.
    scenario : contractive_mpc.scenarios.Scenario
        Gives the weights ``Q`` and ``R`` and, for the algorithms of :data:`ROBUST`, the
        wind bound ``wind_bound``.
    **kwargs
        Passed to the constructor (``horizon``, ``solver``, ``backend``, ...).

    Returns
    -------
    Controller
        A new controller.
    """
    extra = {"wind_bound": scenario.wind_bound} if name in ROBUST else {}
    return cm.ALGORITHMS[name](model, scenario.Q, scenario.R, **extra, **kwargs)
