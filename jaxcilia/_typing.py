"""Array shapes and dtypes of the science core, in jaxtyping's notation (checked in the tests).

`Floats` is an argument of an elementwise closed form: a Python or NumPy float or an array of
floats, of any shape broadcastable against the function's other `Floats` arguments (the result
has the broadcast shape). Named axes (e.g. "n_lags", "n") tie the arguments and results of one
call together. tests/conftest.py checks the annotations of `models`, `analysis._msd` and
`solvers._linear` at call time (jaxtyping's import hook with beartype); under `jit` or `vmap`
the check runs once, at trace time, on the traced shapes.
"""

from jaxtyping import Array, ArrayLike, Float

Floats = Float[ArrayLike, "*#batch"]
"""A float or an array of floats, broadcast against the other `Floats` of the call."""

Scalar = Float[ArrayLike, ""]
"""One float: a Python or NumPy float or a 0-d array."""

FloatLeaf = Float[Array, "*#batch"]
"""A parameter-tree leaf: a float64 array, 0-d or a batch broadcast against its Module's other leaves."""
