"""microdisk solver: in-plane vibration of an elastic micro-ring in viscous compressible fluid.

What a script needs::

    from solver import Layer, Stack, find_modes, mode_shape, preset

    stack = preset("coated-ring")                  # or Stack((Layer.fluid(...), ...), ...)
    modes = find_modes(stack, 2, 3)                # n = 2, the 3 lowest roots, certified
    shape = mode_shape(stack, modes.modes[0])      # its fields
"""

from .fields import QUANTITIES, ModeShape, mode_shape
from .modes import Mode, ModeSet, find_modes, refine_mode
from .params import PAPER, ParameterError, Parameters
from .stack import Layer, Stack, StackError, from_dict, from_json, load, paper, preset

__all__ = ["Layer", "Mode", "ModeSet", "ModeShape", "PAPER", "ParameterError", "Parameters", "QUANTITIES",
           "Stack", "StackError", "find_modes", "from_dict", "from_json", "load", "mode_shape", "paper",
           "preset", "refine_mode"]
