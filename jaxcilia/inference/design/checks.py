"""The refusals of a planned study: every field checked against what a fit would take (docs/contract.md §5.3).

Through the plausibility ranges of `jaxcilia._plausible` (the ones the readers use): at least
`cohort.MIN_PER_GROUP_FIT` cilia per group, distinct group names, a trap stiffness, sample
rate, lengths and errors a lab could have. `validate(design, name=...)` names a field as the
caller knows it: "field k_T_pN_per_um" in Python, "option --k-trap-pn-per-um" on the CLI.
"""

import math
from collections.abc import Callable, Mapping

from ... import _plausible
from ...errors import InputError
from ...params import Cilium
from .. import population
from ..cohort import MIN_PER_GROUP_FIT
from .error_model import minimum_duration_s
from .study import Design

WHERE = "design"


def _field(field: str) -> str:
    return f"field {field}"


def _positive(name: str, value) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} = {value!r}: needs a number", where=WHERE) from None
    if not (x > 0 and math.isfinite(x)):
        raise InputError(f"{name} = {value!r}: must be positive and finite", where=WHERE)
    return x


def validate(design: Design, base: Cilium | None = None, name: Callable[[str], str] = _field) -> Design:
    """Check every field; `InputError` naming the first bad one by `name(field)`. Returns the design."""
    if design.variant not in population.VARIANTS:
        raise InputError(f"{name('variant')}: {design.variant!r} is not one of {', '.join(population.VARIANTS)}",
                         where=WHERE)
    variant = population.get_variant(design.variant)
    if not design.groups:
        raise InputError(f"{name('groups')}: at least one group is needed", where=WHERE)
    _plausible.distinct_labels(WHERE, name("groups"), list(design.groups))
    if design.reference is not None and design.reference not in design.groups:
        raise InputError(f"{name('reference')}: {design.reference!r} is not a group ({', '.join(design.groups)})",
                         where=WHERE)
    for g, values in design.groups.items():
        for p in variant.parameters:
            if p not in values:
                raise InputError(f"{name('groups')}[{g}]: no true value of {p} (the {variant.name} model needs it)",
                                 where=WHERE)
            _positive(f"{name('groups')}[{g}][{p}]", values[p])
    if isinstance(design.n_per_group, Mapping):
        missing = [g for g in design.groups if g not in design.n_per_group]
        if missing:
            raise InputError(f"{name('n_per_group')}: no count for group {missing[0]!r}", where=WHERE)
    for g, n in zip(design.group_names, design.counts()):
        _plausible.cohort_size(WHERE, f"{name('n_per_group')}[{g}]", n, MIN_PER_GROUP_FIT)
    _plausible.trap_stiffness(WHERE, name("k_T_pN_per_um"), _positive(name("k_T_pN_per_um"), design.k_T_pN_per_um))
    _plausible.length_error_um(WHERE, name("length_sigma_um"), design.length_sigma_um)
    _plausible.sample_rate_hz(WHERE, name("sample_rate_hz"), design.sample_rate_hz)
    _plausible.relative_error(WHERE, name("msd_sigma_log"), design.msd_sigma_log, zero_ok=design.duration_s is not None)
    if design.length_distribution not in ("uniform", "lognormal"):
        raise InputError(f"{name('length_distribution')}: {design.length_distribution!r} is not uniform or lognormal",
                         where=WHERE)
    if len(design.length_um) != 2:
        raise InputError(f"{name('length_um')}: two numbers, got {design.length_um!r}", where=WHERE)
    a, b = (_positive(name("length_um"), x) for x in design.length_um)
    if design.length_distribution == "uniform":
        _plausible.length_range_um(WHERE, name("length_um"), a, b)
    else:
        _plausible.length_um(WHERE, name("length_um"), a)
        _plausible.relative_error(WHERE, name("length_um"), b)
    if design.k_T_calibration_sd_log is not None:
        _plausible.relative_error(WHERE, name("k_T_calibration_sd_log"), design.k_T_calibration_sd_log)
    if design.duration_s is not None:
        _positive(name("duration_s"), design.duration_s)
        need = minimum_duration_s(design, base)
        if design.duration_s < need:
            raise InputError(f"{name('duration_s')} = {design.duration_s:g} s is shorter than the {need:.3g} s "
                             "the analysis' fit window needs for the slowest cilium", where=WHERE)
    return design
