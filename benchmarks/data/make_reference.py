"""Make ``hwang_hogg_reference.csv``: J and f for D/D0 = c + b s^(alpha-1) by mpmath, 30 digits.

    python benchmarks/data/make_reference.py          # rewrites the CSV beside this script (a few minutes)

What is computed (the notation of ``granudisp.physics.dispersion``): on the power family with
Hwang–Hogg diffusivity D = D_b (1 + K |dv/dz|), in units of the bed value D0 = D_b (1 + q),

    D/D0 = c + b s^(alpha-1),   c = 1/(1+q),  b = q/(1+q),  q = K (1+alpha) v_mean/h,
    J = int_0^1 s^2 ((1 - s^alpha)/alpha)^2 / (c + b s^(alpha-1)) ds,
    mean = c + b/alpha,   f = J/mean   (so D_eff = D_mean (1 + f Pe^2)).

alpha and q are the float values written in the file (``repr``), converted to mpmath exactly;
c and b are formed in mpmath from q. Each integral is mpmath's tanh-sinh ``quad``,
split at the crossover s* = (c/b)^(1/(alpha-1)) where the two terms of D are equal (the
integrand has a knee there) and at s*/100, 100 s*: once at 50 digits with extra breakpoints
10^-k (k = 1..12), once at 65 digits without them. The two must agree to 1e-33 relative or the
script stops (at 45 digits without the extra breakpoints they differ by 1e-30 at alpha = 0.65,
q = 1e-3: the check is needed); their mean is rounded to 30 significant digits. The same routine is
checked against the closed forms of paper Eq. (17) at q = 0 (constant D) and c = 0
(D ∝ |dv/dz|) before the table is written.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import mpmath as mp

HERE = Path(__file__).resolve().parent
OUTPUT = HERE / "hwang_hogg_reference.csv"
DIGITS = 30

ALPHAS = ([1e-3, 0.01] + [round(0.05 * k, 10) for k in range(1, 80)]
          + [1.0 / 3.0, 2.0 / 3.0, 3.99, 4 - 1e-3, 4 - 1e-6, 4.0, 4.5, 6.0, 10.0])
QS = [1e-9, 1e-3, 0.1, 1.0, 10.0, 1e2, 1e3, 1e4, 1e6, 1e8, 1e12, 1e20, 1e28]


def integral_J(alpha, c, b, dps, extra_points=False):
    with mp.workdps(dps):
        a, c, b = mp.mpf(alpha), mp.mpf(c), mp.mpf(b)

        def F(s):
            if s == 0:
                return mp.mpf(0)
            return s**2 * ((1 - s**a) / a) ** 2 / (c + b * s ** (a - 1))

        points = {mp.mpf(0), mp.mpf(1)}
        if c > 0 and b > 0 and a != 1:
            knee = (c / b) ** (1 / (a - 1))
            points |= {x for x in (knee / 100, knee, knee * 100) if 0 < x < 1}
        if extra_points:
            points |= {mp.mpf(10) ** -k for k in range(1, 13)}
        if c == 0 and a > 3:
            # D vanishes at the surface and F ~ s^(3-alpha) / (alpha^2 b) is close to 1/s: no
            # quadrature reaches the mass below its smallest node. With s = x^m, m = 1/(4-alpha),
            # the integrand in x is bounded.
            m = 1 / (4 - a)
            return mp.quad(lambda x: F(x**m) * m * x ** (m - 1), sorted(p ** (1 / m) for p in points))
        return mp.quad(F, sorted(points))


def reference(alpha, q):
    """J and f at DIGITS digits, checked by a second, independent-precision evaluation."""
    with mp.workdps(70):
        Q = mp.mpf(q)
        c, b = 1 / (1 + Q), Q / (1 + Q)
    J1 = integral_J(alpha, c, b, 50, extra_points=True)
    J2 = integral_J(alpha, c, b, 65)
    with mp.workdps(65):
        if abs(J1 - J2) > mp.mpf(10) ** -33 * abs(J2):
            sys.exit(f"reference disagrees with itself at alpha={alpha!r}, q={q!r}: {J1} vs {J2}")
        J = (J1 + J2) / 2
        mean = c + b / mp.mpf(alpha)
        return J, J / mean


def self_check():
    """The same integral reproduces paper Eq. (17) for the two closed models."""
    for alpha in (1e-3, 0.5, 1.5, 3.0, 3.95, 4 - 1e-6):
        with mp.workdps(60):
            a = mp.mpf(alpha)
            f_sd = a / (2 * (4 - a) * (4 + a))
            f_const = mp.mpf(2) / (3 * (9 + 9 * a + 2 * a**2))
            sd = integral_J(alpha, 0, 1, 45) * a  # mean = 1/alpha
            const = integral_J(alpha, 1, 0, 45)  # mean = 1
            for got, want, name in ((sd, f_sd, "savage-dai"), (const, f_const, "constant")):
                if abs(got / want - 1) > mp.mpf(10) ** -33:
                    sys.exit(f"closed-form check failed for {name} at alpha={alpha!r}: {got} vs {want}")


def main():
    self_check()
    rows = []
    for q in QS:
        for alpha in ALPHAS:
            J, f = reference(alpha, q)
            rows.append([repr(float(alpha)), repr(float(q)), mp.nstr(J, DIGITS, strip_zeros=False),
                         mp.nstr(f, DIGITS, strip_zeros=False)])
    with open(OUTPUT, "w", newline="", encoding="utf-8") as handle:
        handle.write("# Hwang–Hogg dispersion integrals on the power family, 30 significant digits.\n"
                     "# Made by benchmarks/data/make_reference.py (mpmath tanh-sinh, 50 and 65 digits,\n"
                     "# agreeing to 1e-33); see its docstring for the definitions of J and f.\n")
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(["alpha", "q", "J", "f"])
        writer.writerows(rows)
    print(f"wrote {len(rows)} rows to {OUTPUT}")


if __name__ == "__main__":
    main()
