"""The paper's mathematics, pure numpy over batched arrays of shape (batch, robots, 2).

Nothing here imports mujoco, dm_control, the simulator or the outputs: these functions serve
a single run (batch 1), a sweep of thousands and the tests alike. Each paper equation has
one home, named in its docstring.
"""
