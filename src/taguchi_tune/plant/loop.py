"""The simulated controller's factors: the paper's position loop (Fig. 5, docs/design.md §3.1).

The Samsung MMC / MEI DSP PID filter the plant simulates (:mod:`taguchi_tune.plant._kernel`)
takes integer gains in DSP words: KP, KI, KL (the integrator-sum limit, in encoder counts),
KF and KD. A campaign's factors are its own (:class:`taguchi_tune.control.factors.Factor`);
the Eclipse simulator's backend accepts these names only (docs/plant-model.md).
"""

from __future__ import annotations

from taguchi_tune.control.factors import Factor

__all__ = ["POSITION_LOOP"]

#: The position loop's gains, each within the DSP's 16-bit word. KD (derivative) is allowed
#: and defaults to 0.
POSITION_LOOP: tuple[Factor, ...] = (
    Factor("KP", True, 0, 32767, description="proportional gain"),
    Factor("KI", True, 0, 32767, description="integral gain"),
    Factor("KL", True, 0, 32767, unit="counts", description="integrator-sum limit"),
    Factor("KF", True, 0, 32767, description="velocity feed-forward gain"),
    Factor("KD", True, 0, 32767, description="derivative gain"),
)
