"""Claims about argument checking: bad input raises InvalidInputError (a ValueError) naming the argument and
saying what was expected (contractive_mpc.validation, contractive_mpc.errors)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from contractive_mpc.algorithms import PlainNMPC
from contractive_mpc.cost import terminal_weight, trajectory_cost
from contractive_mpc.discretization import DiscreteModel
from contractive_mpc.errors import ContractiveMPCError, InvalidInputError
from contractive_mpc.linearization import RemainderBound, linearize, linearize_rollout
from contractive_mpc.models import Quadcopter
from contractive_mpc.validation import (
    MAX_SEED,
    as_array,
    choice,
    flag,
    integer,
    integers,
    mapping,
    numbers_list,
    positive_float,
    positive_int,
    seed,
    weight_matrix,
)

NX, NU, ND = 12, 4, 3
Q23 = np.diag([10.0, 1, 100, 10, 0, 10, 0, 10, 0, 10, 0, 10])
R23 = 0.1 * np.eye(4)
BAD_VALUES = [np.nan, np.inf, -np.inf]


@pytest.fixture(scope="module")
def quad() -> Quadcopter:
    return Quadcopter()


@pytest.fixture(scope="module")
def dm(quad) -> DiscreteModel:
    return DiscreteModel(quad, Ts=0.1)


@pytest.fixture(scope="module")
def hover(quad):
    return np.zeros(NX), quad.equilibrium_input(), np.zeros(ND)


def _with(arr, index, value):
    out = np.array(arr, dtype=float)
    out[index] = value
    return out


def test_invalid_input_error_is_a_value_error_and_a_package_error():
    assert issubclass(InvalidInputError, ValueError)
    assert issubclass(InvalidInputError, ContractiveMPCError)


# --- shapes -----------------------------------------------------------------------------------


@pytest.mark.parametrize("which, shape", [("x", (3,)), ("x", (12, 1)), ("u", (3,)), ("u", (1, 4)), ("d", (2,))])
def test_step_refuses_wrong_shapes_naming_the_argument_and_the_expected_shape(dm, hover, which, shape):
    args = dict(zip("xud", hover, strict=True))
    args[which] = np.zeros(shape)
    expected = {"x": "(12,)", "u": "(4,)", "d": "(3,)"}[which]
    with pytest.raises(InvalidInputError, match="^" + re.escape(f"{which}: expected shape {expected}, got {shape}")):
        dm.step(args["x"], args["u"], args["d"])


@pytest.mark.parametrize("which, shape", [("x", (11,)), ("u", (5,)), ("d", (3, 1))])
def test_model_f_refuses_wrong_shapes(quad, hover, which, shape):
    args = dict(zip("xud", hover, strict=True))
    args[which] = np.zeros(shape)
    with pytest.raises(InvalidInputError, match=rf"^{which}: expected shape"):
        quad.f(args["x"], args["u"], args["d"])


def test_rollout_refuses_wrong_shapes(dm, quad):
    u = np.tile(quad.equilibrium_input(), (3, 1))
    with pytest.raises(InvalidInputError, match=r"^x0: expected shape \(12,\)"):
        dm.rollout(np.zeros(4), u)
    with pytest.raises(InvalidInputError, match=r"^u: expected shape \(any, 4\), got \(4,\)"):
        dm.rollout(np.zeros(NX), u[0])  # an (nu,) vector is not an (N, nu) sequence
    with pytest.raises(InvalidInputError, match=r"^d: expected shape \(3, 3\), got \(2, 3\)"):
        dm.rollout(np.zeros(NX), u, np.zeros((2, ND)))  # d must cover the same horizon as u


def test_linearize_refuses_trajectories_of_inconsistent_length(dm, quad):
    u = np.tile(quad.equilibrium_input(), (3, 1))
    with pytest.raises(InvalidInputError, match=r"^x: expected shape \(4, 12\), got \(3, 12\)"):
        linearize(dm, np.zeros((3, NX)), u)  # x needs N + 1 rows
    with pytest.raises(InvalidInputError, match=r"^d: expected shape \(3, 3\)"):
        linearize(dm, np.zeros((4, NX)), u, np.zeros((4, ND)))
    with pytest.raises(InvalidInputError, match=r"^u: expected shape \(any, 4\)"):
        linearize(dm, np.zeros((4, NX)), u[:, :3])
    with pytest.raises(InvalidInputError, match=r"^x0: expected shape \(12,\)"):
        linearize_rollout(dm, np.zeros((1, NX)), u)


def test_linearization_predict_refuses_wrong_deviation_shapes(dm, quad):
    lin = linearize_rollout(dm, np.zeros(NX), np.tile(quad.equilibrium_input(), (3, 1)))
    with pytest.raises(InvalidInputError, match=r"^dx0: expected shape \(12,\)"):
        lin.predict(np.zeros(4), np.zeros((3, NU)))
    with pytest.raises(InvalidInputError, match=r"^du: expected shape \(3, 4\), got \(2, 4\)"):
        lin.predict(np.zeros(NX), np.zeros((2, NU)))
    with pytest.raises(InvalidInputError, match=r"^dd: expected shape \(3, 3\)"):
        lin.predict(np.zeros(NX), np.zeros((3, NU)), np.zeros((3, 2)))


def test_non_numeric_arrays_are_refused_naming_the_argument(dm, hover):
    x, u, d = hover
    with pytest.raises(InvalidInputError, match=r"^x: expected a numeric array"):
        dm.step("hover", u, d)
    with pytest.raises(InvalidInputError, match=r"^u: expected a numeric array"):
        dm.step(x, [1.0, 2.0, "three", 4.0], d)
    with pytest.raises(InvalidInputError, match=r"^u: expected"):
        dm.rollout(x, [[1.0, 2.0, 3.0, 4.0], [1.0, 2.0]])  # ragged


# --- NaN and inf ------------------------------------------------------------------------------


@pytest.mark.parametrize("bad", BAD_VALUES)
@pytest.mark.parametrize("which", ["x", "u", "d"])
def test_step_and_f_refuse_nan_and_inf(dm, quad, hover, which, bad):
    args = dict(zip("xud", hover, strict=True))
    args[which] = _with(args[which], 0, bad)
    with pytest.raises(InvalidInputError, match=rf"^{which}: contains NaN or inf"):
        dm.step(args["x"], args["u"], args["d"])
    with pytest.raises(InvalidInputError, match=rf"^{which}: contains NaN or inf"):
        quad.f(args["x"], args["u"], args["d"])


@pytest.mark.parametrize("bad", BAD_VALUES)
def test_rollout_and_linearize_refuse_nan_and_inf(dm, quad, bad):
    u = np.tile(quad.equilibrium_input(), (3, 1))
    x = dm.rollout(np.zeros(NX), u)
    d = np.zeros((3, ND))
    with pytest.raises(InvalidInputError, match=r"^x0: contains NaN or inf"):
        dm.rollout(_with(x[0], 5, bad), u)
    with pytest.raises(InvalidInputError, match=r"^u: contains NaN or inf"):
        dm.rollout(x[0], _with(u, (2, 1), bad))
    with pytest.raises(InvalidInputError, match=r"^d: contains NaN or inf"):
        dm.rollout(x[0], u, _with(d, (1, 2), bad))
    with pytest.raises(InvalidInputError, match=r"^x: contains NaN or inf"):
        linearize(dm, _with(x, (3, 0), bad), u, d)
    with pytest.raises(InvalidInputError, match=r"^u: contains NaN or inf"):
        linearize(dm, x, _with(u, (0, 0), bad), d)
    with pytest.raises(InvalidInputError, match=r"^d: contains NaN or inf"):
        linearize(dm, x, u, _with(d, (0, 0), bad))
    with pytest.raises(InvalidInputError, match=r"^u: contains NaN or inf"):
        linearize_rollout(dm, x[0], _with(u, (1, 3), bad), d)


# --- the discretization -----------------------------------------------------------------------


@pytest.mark.parametrize("Ts", [-0.1, 0.0, np.inf, np.nan, "fast", None])
def test_discrete_model_refuses_a_non_positive_sampling_period(quad, Ts):
    with pytest.raises(InvalidInputError, match=r"^Ts: expected a positive"):
        DiscreteModel(quad, Ts=Ts)


@pytest.mark.parametrize("substeps", [0, -2, 2.5, 2.0, "2", True])
def test_discrete_model_refuses_substeps_that_are_not_positive_integers(quad, substeps):
    with pytest.raises(InvalidInputError, match=r"^substeps: expected an integer >= 1"):
        DiscreteModel(quad, substeps=substeps)


def test_discrete_model_and_linearize_refuse_a_model_of_the_wrong_kind(dm, quad):
    with pytest.raises(TypeError, match="^model: expected a contractive_mpc Model"):
        DiscreteModel("quadcopter")
    with pytest.raises(TypeError, match="^model: expected a DiscreteModel"):
        linearize(quad, np.zeros((2, NX)), quad.equilibrium_input()[None])


def test_linearize_rollout_refuses_a_model_of_the_wrong_kind_naming_model(quad):
    with pytest.raises((TypeError, InvalidInputError), match="model"):
        linearize_rollout(quad, np.zeros(NX), quad.equilibrium_input()[None])


def test_discrete_model_jacobians_accepts_array_like_as_documented(dm, hover):
    x, u, d = hover
    F, A, _, _ = dm.jacobians([list(x)], [list(u)], [list(d)])
    assert A.shape == (1, NX, NX)


# --- weights ----------------------------------------------------------------------------------


def test_weight_matrix_accepts_symmetric_semidefinite_q_and_a_diagonal_vector():
    np.testing.assert_array_equal(weight_matrix("Q", np.diag(Q23), 12, definite=False), Q23)
    np.testing.assert_array_equal(weight_matrix("Q", Q23, 12, definite=False), Q23)
    np.testing.assert_array_equal(weight_matrix("R", [0.1] * 4, 4, definite=True), R23)


@pytest.mark.parametrize(
    "value, definite, message",
    [
        ([[1.0, 0.5], [0.0, 1.0]], False, "symmetric"),
        ([[1.0, 0.0], [0.0, -1.0]], False, "positive semidefinite"),
        ([[1.0, 2.0], [2.0, 1.0]], False, "positive semidefinite"),  # symmetric, eigenvalues 3 and -1
        ([1.0, -0.5], False, "positive semidefinite"),  # a diagonal vector
        ([[1.0, 0.0], [0.0, 0.0]], True, "positive definite"),  # R must be definite
        ([[1.0, 1.0], [1.0, 1.0]], True, "positive definite"),
        ([[1.0, 0.0], [0.0, np.nan]], False, "NaN"),
        (np.eye(3), False, r"expected shape \(2, 2\)"),
        ([1.0, 1.0, 1.0], True, r"expected shape \(2,\)"),
    ],
)
def test_weight_matrix_refuses_bad_weights_naming_the_argument(value, definite, message):
    with pytest.raises(InvalidInputError, match=rf"^W: .*{message}"):
        weight_matrix("W", value, 2, definite=definite)


@pytest.mark.parametrize("value", [[[1.0, "a"], ["b", 1.0]], [[1.0, 0.0], [0.0]]])
def test_weight_matrix_refuses_non_numeric_weights_naming_the_argument(value):
    with pytest.raises(InvalidInputError, match="^W: "):
        weight_matrix("W", value, 2, definite=False)


def _hover_AB(dm):
    lin = linearize(dm, np.zeros((2, NX)), dm.model.equilibrium_input()[None], np.zeros((1, ND)))
    return lin.A[0], lin.B_u[0]


def test_terminal_weight_refuses_bad_q_and_r(dm):
    A, B = _hover_AB(dm)
    Q_asym = Q23.copy()
    Q_asym[0, 1] = 1.0
    with pytest.raises(InvalidInputError, match="^Q: expected a symmetric matrix"):
        terminal_weight(A, B, Q_asym, R23)
    with pytest.raises(InvalidInputError, match="^Q: expected a positive semidefinite"):
        terminal_weight(A, B, -Q23, R23)
    with pytest.raises(InvalidInputError, match="^R: expected a positive definite"):
        terminal_weight(A, B, Q23, np.diag([0.1, 0.1, 0.1, 0.0]))
    with pytest.raises(InvalidInputError, match=r"^R: expected shape \(4, 4\)"):
        terminal_weight(A, B, Q23, np.eye(3))
    with pytest.raises(InvalidInputError, match=r"^A: expected shape \(12, 12\)"):
        terminal_weight(A[:, :6], B, Q23, R23)
    with pytest.raises(InvalidInputError, match=r"^B: expected shape \(12, any\)"):
        terminal_weight(A, B[:6], Q23, R23)
    with pytest.raises(InvalidInputError, match="^A: contains NaN or inf"):
        terminal_weight(_with(A, (0, 0), np.nan), B, Q23, R23)


def _cost_args():
    return dict(x=np.zeros((3, 2)), u=np.zeros((2, 1)), x_ref=np.zeros((3, 2)), u_ref=np.zeros((2, 1)),
                Q=np.eye(2), R=np.eye(1), P=np.eye(2))


@pytest.mark.parametrize(
    "name, value, message",
    [
        ("x", np.zeros((2, 2)), r"expected shape \(3, any\)"),
        ("x_ref", np.zeros((3, 3)), r"expected shape \(3, 2\)"),
        ("u_ref", np.zeros((2, 2)), r"expected shape \(2, 1\)"),
        ("u", np.zeros(2), r"expected shape \(any, any\)"),
        ("x", np.full((3, 2), np.inf), "contains NaN or inf"),
        ("Q", np.eye(3), r"expected shape \(2, 2\)"),
        ("P", np.eye(3), r"expected shape \(2, 2\)"),
    ],
)
def test_trajectory_cost_refuses_bad_shapes_and_values_naming_the_argument(name, value, message):
    args = _cost_args()
    args[name] = value
    with pytest.raises(InvalidInputError, match=rf"^{name}: {message}"):
        trajectory_cost(**args)


@pytest.mark.parametrize(
    "name, value, message",
    [
        ("Q", [[1.0, 0.5], [0.0, 1.0]], "symmetric"),
        ("Q", [[1.0, 0.0], [0.0, -1.0]], "positive semidefinite"),
        ("R", [[0.0]], "positive definite"),
        ("P", [[1.0, 0.0], [0.0, -2.0]], "positive definite"),
    ],
)
def test_trajectory_cost_refuses_non_symmetric_or_indefinite_weights(name, value, message):
    args = _cost_args()
    args[name] = np.asarray(value)
    with pytest.raises(InvalidInputError, match=rf"^{name}: .*{message}"):
        trajectory_cost(**args)


# --- horizons ---------------------------------------------------------------------------------


@pytest.mark.parametrize("horizon", [0, -3, 2.5, 3.0, "3", True, None])
def test_positive_int_refuses_horizons_that_are_not_positive_integers(horizon):
    with pytest.raises(InvalidInputError, match=r"^horizon: expected an integer >= 1"):
        positive_int("horizon", horizon)


def test_positive_int_accepts_numpy_integers():
    assert positive_int("horizon", np.int64(3)) == 3


@pytest.mark.parametrize("horizon", [0, 2.5, "3", True])
def test_controller_refuses_a_bad_horizon_naming_horizon(dm, horizon):
    with pytest.raises(InvalidInputError, match=r"^horizon: expected an integer >= 1"):
        PlainNMPC(dm, Q23, R23, horizon=horizon)


def test_an_input_sequence_without_a_time_axis_is_refused_naming_u(dm, quad):
    """The horizon of linearize / linearize_rollout is the length of u: a 1-D u or a scalar is not a horizon."""
    for u in (quad.equilibrium_input(), 3):
        with pytest.raises(InvalidInputError, match=r"^u: expected shape \(any, 4\)"):
            linearize_rollout(dm, np.zeros(NX), u)
        with pytest.raises(InvalidInputError, match=r"^u: expected shape \(any, 4\)"):
            linearize(dm, np.zeros((2, NX)), u)


@pytest.mark.parametrize("function", ["linearize_rollout", "linearize"])
def test_a_zero_step_horizon_is_refused_naming_u_or_gives_an_empty_linearization(dm, function):
    u = np.zeros((0, NU))
    try:
        if function == "linearize_rollout":
            lin = linearize_rollout(dm, np.zeros(NX), u)
        else:
            lin = linearize(dm, np.zeros((1, NX)), u)
    except InvalidInputError as exc:
        assert str(exc).startswith("u: ")
        return
    assert lin.horizon == 0 and lin.x.shape == (1, NX) and lin.A.shape == (0, NX, NX)


@pytest.mark.parametrize("value", [0, -1.0, np.inf, np.nan, "x"])
def test_positive_float_refuses_non_positive_or_non_finite_values(value):
    with pytest.raises(InvalidInputError, match="^Ts: expected a positive"):
        positive_float("Ts", value)


def test_as_array_message_says_any_for_free_axes():
    with pytest.raises(InvalidInputError, match=r"^u: expected shape \(any, 4\), got \(2, 3\)$"):
        as_array("u", np.zeros((2, 3)), (None, 4))


# --- the remainder bound ----------------------------------------------------------------------


def test_remainder_bound_refuses_a_bad_envelope_size_or_sample_count(dm):
    with pytest.raises(InvalidInputError, match=r"^lower: expected shape \(19,\)"):
        RemainderBound.from_envelope(dm, np.zeros(12), np.ones(19))
    with pytest.raises(InvalidInputError, match="^n_samples: expected an integer >= 1"):
        RemainderBound.from_envelope(dm, np.zeros(19), np.ones(19), n_samples=0)


@pytest.mark.parametrize("kwargs", [dict(lower=np.ones(19), upper=np.zeros(19)), dict(safety=0.5)])
def test_remainder_bound_refuses_an_inverted_envelope_or_a_safety_below_one_with_invalid_input_error(dm, kwargs):
    args = dict(lower=np.zeros(19), upper=np.ones(19), n_samples=4) | kwargs
    with pytest.raises(InvalidInputError, match="^(upper|safety): expected"):
        RemainderBound.from_envelope(dm, **args)


def test_quadcopter_refuses_an_input_range_that_excludes_hover_with_invalid_input_error():
    with pytest.raises(InvalidInputError, match="^input_range: expected"):
        Quadcopter(input_range=(1.2, 1.5))


def test_quadcopter_refuses_an_input_range_that_excludes_hover():
    with pytest.raises(ValueError, match="^input_range: expected"):
        Quadcopter(input_range=(1.2, 1.5))


# --- the rule: no silent coercion (contractive_mpc.validation module docstring) ---------------


@pytest.mark.parametrize("value", ["0.1", True, np.bool_(True), 1 + 0j, None, [0.1], np.array([0.1]), 10**400])
def test_a_number_is_a_real_number_not_something_that_converts_to_one(value):
    with pytest.raises(InvalidInputError, match=r"^Ts: expected a positive finite number, got "):
        positive_float("Ts", value)


@pytest.mark.parametrize("value, expected", [(0.1, 0.1), (3, 3.0), (np.float32(0.5), 0.5), (np.int64(2), 2.0),
                                             (np.array(0.25), 0.25)])
def test_real_numbers_of_any_numeric_type_are_accepted_as_floats(value, expected):
    out = positive_float("Ts", value)
    assert out == expected and type(out) is float


@pytest.mark.parametrize("value", [2.7, 3.0, "3", np.float64(3.0), np.array([3])])
def test_an_integer_is_never_truncated_or_parsed(value):
    with pytest.raises(InvalidInputError, match=r"^n: expected an integer"):
        integer("n", value)


def test_integer_bounds_and_numpy_integers():
    assert integer("n", np.int32(5), minimum=1, maximum=5) == 5 and integer("n", np.array(2)) == 2
    with pytest.raises(InvalidInputError, match=r"^n: expected an integer in \[1, 5\], got 6"):
        integer("n", 6, minimum=1, maximum=5)


@pytest.mark.parametrize("value", [-1, 2**63, 2**70, 1.0, "0", True])
def test_a_seed_is_an_integer_an_int64_log_can_store(value):
    with pytest.raises(InvalidInputError, match=r"^seed: expected an integer in \[0, 2\*\*63\)"):
        seed("seed", value)
    assert seed("seed", 2**63 - 1) == MAX_SEED - 1 and seed("seed", np.uint64(7)) == 7


@pytest.mark.parametrize("value", ["no", 1, 0, None, "True"])
def test_a_flag_is_true_or_false(value):
    with pytest.raises(InvalidInputError, match=r"^progress: expected True or False"):
        flag("progress", value)
    assert flag("progress", np.bool_(False)) is False


def test_choice_and_mapping_are_exact():
    assert choice("mode", "a", ("a", "b")) == "a"
    for bad in ("A", " a", 1):
        with pytest.raises(InvalidInputError, match=r"^mode: expected one of 'a', 'b'"):
            choice("mode", bad, ("a", "b"))
    assert mapping("opts", None) == {} and mapping("opts", {"k": 1}) == {"k": 1}
    with pytest.raises(InvalidInputError, match=r"^opts: expected a dict"):
        mapping("opts", "abc")
    with pytest.raises(InvalidInputError, match=r"^opts: expected string keys"):
        mapping("opts", {1: 2})


@pytest.mark.parametrize("value, kind", [(np.ones(3, dtype=bool), "bool"), (np.ones(3) + 1j, "complex"),
                                         (["1", "2", "3"], "str"), ([1, 2, 2**70], "object"),
                                         ([1.0, None, 2.0], "object")])
def test_arrays_of_non_real_entries_are_refused_naming_their_kind(value, kind):
    with pytest.raises(InvalidInputError, match=rf"^x: expected a numeric array of real numbers, got a {kind} array"):
        as_array("x", value, (3,))


def test_arrays_of_ints_are_accepted_as_floats():
    out = as_array("x", [1, 2, 3], (3,))
    assert out.dtype == np.float64 and out.tolist() == [1.0, 2.0, 3.0]


def test_lists_of_values_name_the_bad_entry():
    assert integers("horizons", range(1, 4), minimum=1) == [1, 2, 3]
    with pytest.raises(InvalidInputError, match=r"^horizons\[2\]: expected an integer >= 1, got 2.7"):
        integers("horizons", [3, 5, 2.7], minimum=1)
    with pytest.raises(InvalidInputError, match=r"^horizons: expected a list of integers, got 3"):
        integers("horizons", 3)
    with pytest.raises(InvalidInputError, match=r"^amps\[0\]: expected a positive"):
        numbers_list("amps", ["1"], minimum=0.0, exclusive_minimum=True, expected="a positive number")
