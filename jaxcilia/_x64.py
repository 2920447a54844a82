"""Turn on float64 before any array is made: every jaxcilia quantity is float64 (docs/science.md §2)."""

import jax

jax.config.update("jax_enable_x64", True)
