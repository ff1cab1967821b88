"""Private helpers shared by the validators of the ``irl`` package.

Validation runs on the host, before anything is traced: every public entry point converts its
inputs with these helpers and raises ``ValueError`` (a wrong value) or ``TypeError`` (a wrong
kind of input) with the field name, the expectation and the value received.
"""

from __future__ import annotations

import warnings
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
    Python floats and lists of them are weakly typed: they follow the other inputs.
    """
    dtypes = []
    for value in values:
        if value is None:
            continue
        if isinstance(value, float | int) or not hasattr(value, "dtype"):
            value = np.asarray(value)
            if value.dtype == np.float64:
                continue  # weakly typed Python floats
        dtype = jnp.result_type(value)
        if jnp.issubdtype(dtype, jnp.floating):
            dtypes.append(dtype)
    if not dtypes:
        return jnp.dtype(jax.dtypes.canonicalize_dtype(jnp.float64))
    return jnp.dtype(jax.dtypes.canonicalize_dtype(jnp.result_type(*dtypes)))


class PrecisionWarning(UserWarning):
    """Float64 data is computed in float32 because ``jax_enable_x64`` is off."""


class ConvergenceWarning(UserWarning):
    """An iterative solve stopped before meeting its tolerance, or diverged."""


def _explicit_float64(value: Any) -> bool:
    dtype = getattr(value, "dtype", None)
    return dtype is not None and np.dtype(dtype) == np.float64


def resolve_dtype(requested: Any, *values: Any, name: str = "dtype") -> jnp.dtype:
    """The floating dtype to compute in, warning when float64 must be truncated to float32.

    Args:
        requested: an explicit dtype, or None to follow the promoted floating dtype of
            ``values`` (integers and Python numbers promote to JAX's default float).
        *values: the inputs (arrays, lists, scalars).
        name: what to call the dtype in the warning.

    Returns:
        The canonical JAX dtype (float32 when x64 is off).

    Raises:
        TypeError: ``requested`` is not a floating dtype.
    """
    if requested is not None:
        wanted = np.dtype(requested)
        if not np.issubdtype(wanted, np.floating):
            raise TypeError(f"{name} must be a floating dtype, got {wanted}")
        explicit = wanted == np.float64
    else:
        wanted = float_dtype(*values)
        explicit = any(_explicit_float64(value) for value in values)
    result = jnp.dtype(jax.dtypes.canonicalize_dtype(wanted))
    if explicit and result != np.float64:
        warnings.warn(
            f"float64 input is computed in {result} because jax_enable_x64 is off; enable x64 "
            f'(jax.config.update("jax_enable_x64", True)) before creating arrays, or pass '
            f"{name}=numpy.float32 to choose float32 explicitly",
            PrecisionWarning,
            stacklevel=3,
        )
    return result


def as_array(value: Any, dtype: Any) -> jax.Array:
    """Converts ``value`` to a JAX array of ``dtype``. A host value is converted on the host and
    copied with ``device_put``: ``jnp.asarray`` compiles a program for each new shape (a
    conversion, or JAX 0.10's ``stage`` copy), tens of milliseconds each."""
    if isinstance(value, jax.Array):
        return jnp.asarray(value, dtype=dtype)
    return jax.device_put(np.asarray(value, dtype=dtype))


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


def check_probability_rows(name: str, array: Any, *, axis_names: tuple[str, ...]) -> None:
    """Raises ``ValueError`` unless every row (last axis) of ``array`` is a distribution.

    Args:
        name: the argument's name.
        array: (..., K) rows over the last axis.
        axis_names: names of the leading axes, for the message (e.g. ``("t", "s")``).
    """
    host = np.asarray(array, dtype=np.float64)
    check_finite(name, host)
    if (host < 0).any():
        index = tuple(int(i) for i in np.argwhere(host < 0)[0])
        raise ValueError(
            f"{name} must be non-negative; got {float(host[index])!r} at index {index}"
        )
    sums = host.sum(axis=-1)
    error = np.abs(sums - 1.0)
    if error.size and error.max() > PROBABILITY_ATOL:
        worst = np.unravel_index(int(np.argmax(error)), error.shape)
        where = ", ".join(f"{axis}={int(i)}" for axis, i in zip(axis_names, worst, strict=True))
        raise ValueError(
            f"{name} rows must sum to 1 (tolerance {PROBABILITY_ATOL:g}); worst row ({where}) "
            f"sums to {float(sums[worst])!r}"
        )


def check_magnitude(name: str, array: Any, terms: float, dtype: Any) -> None:
    """Raises ``ValueError`` when ``terms`` times the largest ``|array|`` overflows ``dtype``.

    Soft values add up to ``terms`` rewards (the horizon, or ``1 / (1 - gamma)``); beyond
    about a quarter of the largest float they would overflow to inf and the policy to NaN.
    """
    host = np.asarray(array, dtype=np.float64)
    if host.size == 0:
        return
    peak = float(np.max(np.abs(host)))
    limit = float(jnp.finfo(dtype).max) / 4
    if peak * terms > limit:
        raise ValueError(
            f"{name} is too large: max |{name}| = {peak:.3g} accumulated over {terms:.3g} steps "
            f"overflows {jnp.dtype(dtype).name} (limit {limit:.3g})"
        )
