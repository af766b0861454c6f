"""Polynomial helpers of the Yang reproduction: trimming finite-difference noise, ``s``-polynomial text.

:func:`_trim_poly` drops the negligible leading coefficients of a transfer function's
polynomials; :func:`_poly_str` and :func:`_tf_str` print them (``0.1852/s^2``), for the
``tricopter linearize`` report, ``metrics.md`` and :meth:`ZpkForm.text
<tricopter.experiments.yang2013.compensators.ZpkForm.text>`.
"""

from __future__ import annotations

from collections.abc import Sequence

import control
import numpy as np

__all__: list[str] = []  # helpers of the package's other modules only


def _trim_poly(c: np.ndarray, rel: float = 1e-9) -> np.ndarray:
    c = np.atleast_1d(np.asarray(c, dtype=float))
    tol = rel * max(np.abs(c).max(), 1e-300)
    c = np.where(np.abs(c) < tol, 0.0, c)
    nz = np.flatnonzero(c)
    return c[nz[0] :] if nz.size else np.zeros(1)


def _poly_str(c: Sequence[float], var: str = "s") -> str:
    terms = []
    n = len(c) - 1
    for i, a in enumerate(c):
        if a == 0.0:
            continue
        p = n - i
        mono = "" if p == 0 else (var if p == 1 else f"{var}^{p}")
        coeff = f"{abs(a):.4g}"
        if mono and coeff == "1":
            coeff = ""
        body = f"{coeff} {mono}".strip() if coeff and mono else (coeff or mono)
        sign = "-" if a < 0 else "+"
        terms.append((sign, body))
    if not terms:
        return "0"
    text = ("-" if terms[0][0] == "-" else "") + terms[0][1]
    for sign, body in terms[1:]:
        text += f" {sign} {body}"
    return text


def _tf_str(tf: control.TransferFunction) -> str:
    num, den = _poly_str(tf.num[0][0]), _poly_str(tf.den[0][0])
    wrap = (lambda t: f"({t})") if (" " in den) else (lambda t: t)
    return f"{num}/{wrap(den)}"
