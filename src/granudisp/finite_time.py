"""Former home of the finite-time step and of ``verify``, kept so existing imports work.

The pipeline step is :mod:`granudisp.transverse`, the particle check :mod:`granudisp.verify`.
New code imports from those.
"""

from .transverse import (MOMENT_SIZES, MOMENT_TABLE_DEGREES, TableShape, mixing_rates, moment_models,  # noqa: F401
                         power_moment_model, power_shapes, runout_moments, table_moment_model, table_shape,
                         table_shapes)
from .verify import (VERIFY_BUDGET, VERIFY_BURN_IN, VERIFY_LAG, VERIFY_PARTICLES,  # noqa: F401
                     VERIFY_STEPS_PER_MIX, VERIFY_WINDOW, VerifyReport, verify)


def tracer_model_for(scene, result):
    """The particle model of a scene and its shape (:func:`granudisp.transverse.tracer_model`)."""
    from .transverse import tracer_model

    return tracer_model(scene, result)
