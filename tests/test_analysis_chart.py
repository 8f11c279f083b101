"""Fig. 3: Eq. 8 spring constants against impeller speed."""
import math

import numpy as np

from openmmdem.analysis.params_chart import plot_spring_constant_chart, spring_constant_chart


def test_chart_values_and_picture(tmp_path):
    c = spring_constant_chart(rpm=[250.0, 500.0], overlaps=(0.01, 0.001))
    m = 641.0 * 4.0 / 3.0 * math.pi * 1e-3 ** 3
    v = 2 * math.pi * 250.0 / 60.0 * 0.033
    np.testing.assert_allclose(c.tip_speed, [v, 2 * v])
    k = (1 / 0.01) ** 2 * m * v ** 2 / 2e-3 ** 2  # about 5e3 N/m: 1 % overlap at 250 RPM
    np.testing.assert_allclose(c.k[0], [k, 4 * k], rtol=1e-12)
    np.testing.assert_allclose(c.k[1], [100 * k, 400 * k], rtol=1e-12)
    p = plot_spring_constant_chart(tmp_path / "fig03.png")
    assert p.stat().st_size > 5000
