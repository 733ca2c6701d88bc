"""Write scenarios/data/lab_chute_rtd.csv: the breakthrough curve of scenarios/lab_chute.toml.

The engine's residence-time curve at the runout station (what ``granudisp rtd`` writes), on
200 times, in arbitrary detector units (scaled by 1000), plus Gaussian noise of 2 % of the
peak (seed 12): the measurement ``granudisp fit`` is shown on in the README.

    python scenarios/data/make_lab_chute_rtd.py
"""

from pathlib import Path

import numpy as np

from granudisp.pipeline import estimate
from granudisp.scenario import load_scenario
from granudisp.transverse import residence_curve

HERE = Path(__file__).resolve().parent
SEED = 12
NOISE = 0.02  # of the peak
DETECTOR_SCALE = 1000.0  # counts per (1/s): any scale, the fit takes a free amplitude


def main() -> None:
    scene = load_scenario(HERE.parent / "lab_chute.toml")
    result = estimate(scene, distribution=False)
    t, E, _, _ = residence_curve(scene, result, points=200)
    rng = np.random.default_rng(SEED)
    signal = DETECTOR_SCALE * (E + NOISE * E.max() * rng.standard_normal(E.size))
    lines = ["t [s],c"] + [f"{a:.6g},{b:.6g}" for a, b in zip(t, signal)]
    (HERE / "lab_chute_rtd.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
