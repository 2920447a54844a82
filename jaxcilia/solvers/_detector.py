"""A quadrant-photodiode model: tip position → four quadrant voltages (docs/science.md §1.1).

The ideal quadrants are the inverse of the detector conversion, `jaxcilia.traces.xy_um_to_qpd`
(the formula's one home, beside `normalised_signal`). Then, in this order: a first-order diode
low-pass, white detector noise, ADC quantisation.
"""

import equinox as eqx
import jax
import jax.numpy as jnp

from .. import _defaults as D
from .. import _x64  # noqa: F401
from ..errors import InputError
from ..traces import xy_um_to_qpd


def _f64(x):
    return jnp.asarray(x, dtype=jnp.float64)


class Detector(eqx.Module):
    """Settings of the QPD and its acquisition (not physics of the cilium).

    Fields:
        sensitivity_um: β, µm of tip displacement per unit of the sum-normalised
            difference signal (written to traces as `qpd_sensitivity_um`). Default 0.5.
        sum_volts: total signal ΣQ at rest, V. Default 4 (1 V per quadrant).
        noise_volts_rms: white noise added to each quadrant sample, V rms. Default 0.
        bandwidth_hz: diode f_3dB of a first-order low-pass, Hz. Default +inf (none).
        adc_bits: ADC resolution in bits; `None` disables quantisation. Default 16.
        adc_range_volts: ADC input span [0, range], V; samples are clipped to it. Default 10.
    """

    sensitivity_um: jax.Array = eqx.field(converter=_f64, default=D.QPD_SENSITIVITY_UM)
    sum_volts: jax.Array = eqx.field(converter=_f64, default=D.SUM_VOLTS)
    noise_volts_rms: jax.Array = eqx.field(converter=_f64, default=D.NOISE_VOLTS_RMS)
    bandwidth_hz: jax.Array = eqx.field(converter=_f64, default=D.DIODE_BANDWIDTH_HZ)
    adc_bits: int | None = eqx.field(static=True, default=D.ADC_BITS)
    adc_range_volts: jax.Array = eqx.field(converter=_f64, default=D.ADC_RANGE_VOLTS)

    def __check_init__(self):
        for name in ("sensitivity_um", "sum_volts", "bandwidth_hz", "adc_range_volts"):
            value = getattr(self, name)
            if not isinstance(value, jax.core.Tracer) and not bool(value > 0):
                raise InputError(f"must be positive, got {value!r}", where=f"Detector.{name}")
        if not isinstance(self.noise_volts_rms, jax.core.Tracer) and not bool(self.noise_volts_rms >= 0):
            raise InputError(f"must be nonnegative, got {self.noise_volts_rms!r}", where="Detector.noise_volts_rms")
        if self.adc_bits is not None and not (isinstance(self.adc_bits, int) and 1 <= self.adc_bits <= 32):
            raise InputError(f"must be an integer in 1..32 or None, got {self.adc_bits!r}", where="Detector.adc_bits")


def ideal_quadrants(xy_um, detector: Detector):
    """Noise-free, unfiltered quadrant voltages (N, 4) in order Q1..Q4, V, from (N, 2) µm."""
    return xy_um_to_qpd(xy_um, detector.sensitivity_um, detector.sum_volts)


@jax.jit
def low_pass(signal, sample_rate_hz, bandwidth_hz):
    """First-order low-pass along axis 0: v_n = a v_{n−1} + (1 − a) u_n, a = e^{−2πf_3dB/f_s}.

    The exact response of τ dv/dt = u − v to an input held over each sample interval
    (τ = 1/(2πf_3dB)); v_0 = u_0. f_3dB = ∞ returns the input.
    """
    u = jnp.asarray(signal, dtype=jnp.float64)
    a = jnp.exp(-2.0 * jnp.pi * bandwidth_hz / sample_rate_hz)

    def step(v, x):
        v = a * v + (1.0 - a) * x
        return v, v

    return jax.lax.scan(step, u[0], u)[1]


def quantise(volts, detector: Detector):
    """ADC: round to the nearest of 2^bits levels spanning [0, range], clipped, V."""
    if detector.adc_bits is None:
        return volts
    step = detector.adc_range_volts / 2.0**detector.adc_bits
    levels = jnp.clip(jnp.round(volts / step), 0.0, 2.0**detector.adc_bits - 1.0)
    return levels * step


@eqx.filter_jit
def quadrant_voltages(key, xy_um, detector: Detector, sample_rate_hz):
    """Four quadrant voltages (N, 4), V, columns Q1..Q4, from tip positions (N, 2), µm.

    Low-pass (diode bandwidth), then white noise of `noise_volts_rms` per quadrant, then
    ADC quantisation. With the defaults the result maps back through
    `traces.qpd_to_xy_um(v, detector.sensitivity_um)` to `xy_um` within the ADC step.

    Arguments:
        key: JAX PRNG key for the detector noise.
        xy_um: tip positions (N, 2), µm.
        detector: the `Detector`.
        sample_rate_hz: sample rate f_s, Hz.
    """
    v = low_pass(ideal_quadrants(xy_um, detector), sample_rate_hz, detector.bandwidth_hz)
    v = v + detector.noise_volts_rms * jax.random.normal(key, v.shape, jnp.float64)
    return quantise(v, detector)
