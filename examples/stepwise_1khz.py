"""Close the loop sample by sample at 1 kHz and compare with the continuous-time run.

The controller only sees y(t_k) at t_k = k * 1 ms and returns commands that the plant holds
until the next sample (zero-order hold), as on real hardware. Run:

    python examples/stepwise_1khz.py
"""

from dataclasses import replace

import numpy as np

from arftc.realtime import SampledPlant, StepwiseController
from arftc.scenarios.paper import paper_arftc_parameters, paper_scenario
from arftc.simulate.integrate import SimulationOptions

T, DT = 40.0, 1e-3
# Sampled-data constants: Gamma_mu = Gamma_nu = 3 (see docs/stepwise.md for why 55 cannot be sampled)
params = replace(paper_arftc_parameters(), gamma_mu=3.0, gamma_nu=3.0)
sc = paper_scenario(2, params=params)

continuous = sc.run(options=SimulationOptions(t_final=T, dt=DT))

ctl = StepwiseController(sc.controller, sc.reference)
plant = SampledPlant(sc.plant, sc.faults, sc.x0)
t = np.round(np.arange(0.0, T + DT / 2, DT), 9)
y = np.empty_like(t)
y[0] = plant.y
v = ctl.reset(t[0], y[0])
for k in range(1, t.size):
    y[k] = plant.advance(t[k], v)  # the plant moves with v held over [t_{k-1}, t_k]
    v = ctl.step(t[k], y[k])  # the controller integrates its filters/estimates to t_k

z1 = y - np.sin(0.5 * t)
late = t >= 5.0
rms_step = np.sqrt(np.mean(z1[late] ** 2))
rms_cont = np.sqrt(np.mean(continuous.z1[continuous.t >= 5.0] ** 2))
print(
    f"RMS z1 (t >= 5 s): step-wise {rms_step:.5f}, continuous {rms_cont:.5f}, "
    f"difference {abs(rms_step - rms_cont) / rms_cont:.2%}"
)
