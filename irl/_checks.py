"""Private helpers shared by the validators of the ``irl`` package.

Validation runs on the host, before anything is traced: every public entry point converts its
inputs with these helpers and raises ``ValueError`` (a wrong value) or ``TypeError`` (a wrong
kind of input) with the field name, the expectation and the value received.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

#: Tolerance on probability rows (transition rows, the initial distribution, policies).
PROBABILITY_ATOL = 1e-6


def is_concrete(*values: Any) -> bool:
    """Whether none of ``values`` is a JAX tracer (so their values can be inspected)."""
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree.leaves(values))


def float_dtype(*values: Any) -> jnp.dtype:
    """The floating dtype to compute in: the promoted floating dtype of ``values``.

    Integer and boolean inputs promote to JAX's default float (float32, or float64 when
    ``jax_enable_x64`` is on), so ``TabularMDP(np.eye(2)[:, None], ...)`` still works.
    """
    dtypes = []
    for value in values:
        dtype = jnp.result_type(value)
        if jnp.issubdtype(dtype, jnp.floating):
            dtypes.append(dtype)
    if not dtypes:
        return jnp.dtype(jax.dtypes.canonicalize_dtype(jnp.float64))
    return jnp.dtype(jax.dtypes.canonicalize_dtype(jnp.result_type(*dtypes)))


def as_float_array(value: Any, dtype: jnp.dtype) -> jax.Array:
    """Converts ``value`` to a JAX array of ``dtype``."""
    return jnp.asarray(value, dtype=dtype)


def shape_str(shape: tuple[int, ...]) -> str:
    """Formats a shape as ``(37, 7, 37)``."""
    return "(" + ", ".join(str(int(n)) for n in shape) + (",)" if len(shape) == 1 else ")")


def check_finite(name: str, array: Any) -> None:
    """Raises ``ValueError`` naming the first non-finite entry of ``array``."""
    host = np.asarray(array)
    bad = ~np.isfinite(host)
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"{name} must be finite; got {float(host[index])!r} at index {index}"
            f" ({int(bad.sum())} non-finite entries in all)"
        )


def check_distribution(name: str, array: Any, *, atol: float = PROBABILITY_ATOL) -> None:
    """Raises ``ValueError`` unless the 1-D ``array`` is a probability distribution."""
    host = np.asarray(array, dtype=np.float64)
    check_finite(name, host)
    if (host < 0).any():
        index = int(np.argmax(host < 0))
        raise ValueError(
            f"{name} must be non-negative; got {name}[{index}] = {float(host[index])!r}"
        )
    total = float(host.sum())
    if abs(total - 1.0) > atol:
        raise ValueError(f"{name} must sum to 1 (tolerance {atol:g}); got sum {total!r}")


def check_positive_int(name: str, value: Any) -> int:
    """Returns ``value`` as an ``int`` or raises unless it is an integer >= 1."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise TypeError(f"{name} must be an int, got {type(value).__name__} {value!r}")
    if value < 1:
        raise ValueError(f"{name} must be >= 1, got {value!r}")
    return int(value)


def check_non_negative(name: str, value: Any) -> float:
    """Returns ``value`` as a ``float`` or raises unless it is a finite number >= 0."""
    number = float(value)
    if not np.isfinite(number) or number < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return number
