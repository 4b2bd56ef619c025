# assignment: pendulum_jacobians
"""The reference, except that euler_jacobians hangs on its second call only.

That call runs out of its own time limit; the checks that use its instance fail, every other
check (the same function on the other instances included) keeps its points.
"""
# %% reference


# %%
_reference_euler = euler_jacobians  # noqa: F821 - defined by the reference above
_calls = [0]


def euler_jacobians(x, u, params, Ts):  # noqa: F811 - replaces the reference's
    _calls[0] += 1
    while _calls[0] == 2:
        pass
    return _reference_euler(x, u, params, Ts)
