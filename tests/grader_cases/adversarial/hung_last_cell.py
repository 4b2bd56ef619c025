# assignment: pendulum_jacobians
"""The reference, then a cell that never ends (a plot left running, a forgotten loop).

The cell's own time limit stops it; every function was defined before it and answers:
full marks, and the output names the cell that ran out of time.
"""
# %% reference


# %%
while True:
    pass
