"""A calibrated twin of a user's axis, identified from the traces the backends log (docs/twin.md).

- :mod:`~taguchi_tune.twin.laws`: the controller laws as the backends apply the gains;
"""

from taguchi_tune.twin.laws import LAWS, Law, apply_law

__all__ = ["LAWS", "Law", "apply_law"]
