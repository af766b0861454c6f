"""The printed LQG compensators of Yang, Cui & Yu (2013) (paper Sec. 6, notes §4) and their comparison.

:class:`ZpkForm` is a SISO transfer function as MATLAB prints it; :data:`PRINTED_COMPENSATORS`
holds the paper's compensators per channel and :func:`compensator_errors` compares two of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import control
import numpy as np

from .polynomials import _poly_str, _trim_poly

__all__ = ["PRINTED_COMPENSATORS", "ZpkForm", "compensator_errors"]


@dataclass(frozen=True)
class ZpkForm:
    """A SISO transfer function as MATLAB prints it: ``gain · Π(s − z) / Π(s − p)``.

    Attributes
    ----------
    gain : float
    zeros : tuple of complex
    poles : tuple of complex
    """

    gain: float
    zeros: tuple[complex, ...]
    poles: tuple[complex, ...]

    @classmethod
    def from_lti(cls, sys: control.LTI) -> ZpkForm:
        """The zpk form of a SISO system (leading coefficients give the gain)."""
        tf = control.tf(sys)
        num, den = _trim_poly(tf.num[0][0]), _trim_poly(tf.den[0][0])
        return cls(float(num[0] / den[0]), _sorted_roots(num), _sorted_roots(den))

    def to_tf(self) -> control.TransferFunction:
        """As a python-control transfer function."""
        num = self.gain * np.real(np.poly(self.zeros)) if self.zeros else np.array([self.gain])
        return control.tf(num, np.real(np.poly(self.poles)))

    def to_dict(self) -> dict[str, Any]:
        """``{"gain", "zeros", "poles"}``; real zeros as numbers, complex ones and all poles as ``[re, im]``."""
        return {
            "gain": self.gain,
            "zeros": [float(z.real) if z.imag == 0.0 else [float(z.real), float(z.imag)] for z in self.zeros],
            "poles": [[float(p.real), float(p.imag)] for p in self.poles],
        }

    def text(self) -> str:
        """MATLAB-like text, e.g. ``73.12 (s+0.5279) / (s^2 + 9.77 s + 46.25)``."""
        num = "".join(f"(s{-z.real:+.4g})" for z in self.zeros)
        den = _poly_str(np.real(np.poly(self.poles)))
        return f"{self.gain:.4g} {num} / ({den})".replace("  ", " ")


def _sorted_roots(c: np.ndarray) -> tuple[complex, ...]:
    r = np.roots(c) if len(c) > 1 else np.array([], dtype=complex)
    r = np.array([complex(x.real, 0.0) if abs(x.imag) <= 1e-9 * max(1.0, abs(x)) else complex(x) for x in r])
    return tuple(sorted(r, key=lambda z: (round(z.real, 9), -z.imag)))


def _pair(re: float, im: float) -> tuple[complex, complex]:
    return (complex(re, im), complex(re, -im))


# The printed compensators (paper Sec. 6); the pole pair is printed as one root (notes §1).
PRINTED_COMPENSATORS: dict[str, ZpkForm] = {
    "zdot": ZpkForm(66.53, (), (-173.0 + 0j,)),
    "phi": ZpkForm(73.12, (-0.5279 + 0j,), _pair(-4.885, 4.731)),
    "psi": ZpkForm(74.16, (-0.5217 + 0j,), _pair(-4.583, 4.426)),
}
PRINTED_COMPENSATORS["theta"] = PRINTED_COMPENSATORS["phi"]
PRINTED_COMPENSATORS["z"] = PRINTED_COMPENSATORS["zdot"]  # the paper's "Z channel": designed on ż


def compensator_errors(got: ZpkForm, ref: ZpkForm) -> dict[str, float]:
    """Relative differences (%) in gain, zeros and pole real and imaginary parts.

    Parameters
    ----------
    got, ref : ZpkForm
        Same number of zeros and poles, sorted the same way.

    Returns
    -------
    dict
        ``gain_pct``, ``zeros_pct``, ``poles_re_pct``, ``poles_im_pct`` (largest over the roots; the
        imaginary part relative to the reference's) and ``max_pct``.
    """
    if len(got.zeros) != len(ref.zeros) or len(got.poles) != len(ref.poles):
        raise ValueError(f"different structure: {got} vs {ref}")

    def rel(a, b):
        return 100.0 * abs(a - b) / abs(b) if b != 0.0 else (0.0 if a == 0.0 else math.inf)

    gz = [rel(a.real, b.real) for a, b in zip(got.zeros, ref.zeros, strict=True)]
    pr = [rel(a.real, b.real) for a, b in zip(got.poles, ref.poles, strict=True)]
    pi = [rel(abs(a.imag), abs(b.imag)) for a, b in zip(got.poles, ref.poles, strict=True) if b.imag != 0.0]
    out = {
        "gain_pct": rel(got.gain, ref.gain),
        "zeros_pct": max(gz, default=0.0),
        "poles_re_pct": max(pr, default=0.0),
        "poles_im_pct": max(pi, default=0.0),
    }
    out["max_pct"] = max(out.values())
    return out
