"""Write hose_groove_moment.csv: a synthetic |M| signal of a hose at a groove edge.

Until recordings from the simulated cell exist, this is the bundled example for
``dlod detect``. Sampled every 10 ms (the paper's Δt), in N·m:

- 0-3 s   N: no contact, the hose's weight alone (8 mN·m about the sensor);
- 3 s     N -> E/F: the hose body meets the top face, |M| rises gently (3e-5 N·m per sample);
- 6 s     E/F -> E/E: it slides onto the edge, |M| rises faster (1e-4 N·m per sample);
- 9 s     E/E -> E/V -> N: it slips off; |M| drops and rings down to the weight alone
          (4 Hz, 3 mN·m, decaying in 0.33 s);

plus white noise of 2e-5 N·m (half the paper's sigma_max). Run: python make_hose_groove_moment.py
"""

from pathlib import Path

import numpy as np

from fakes.signals import damped_release, kinks, with_noise

PERIOD_S = 0.01
N, CONTACT, EDGE, SLIP = 1300, 300, 600, 900
WEIGHT_NM = 8e-3

pressed = kinks(N, [CONTACT, EDGE], [0.0, 3e-5, 1e-4], level=WEIGHT_NM)
ringing = damped_release(N, SLIP, WEIGHT_NM + 3e-3, WEIGHT_NM, damping=0.03, period=25)
moment = np.where(np.arange(N) < SLIP, pressed, ringing)
moment = with_noise(moment, 2e-5, seed=2026)
out = Path(__file__).with_name("hose_groove_moment.csv")
with out.open("w") as file:
    file.write("t_s,moment_nm\n")
    for j, m in enumerate(moment):
        file.write(f"{j * PERIOD_S:.2f},{m:.7f}\n")
print(f"wrote {out} ({N} samples)")
