"""Free-surface detectors: which particles carry the Dirichlet condition p = 0, one model a
module (`method.surface_detector`)."""
from pmps.core.registry import Model, Registry
from pmps.core.schema import PerDimension


class FreeSurfaceDetector(Model):
    """Decides, per centre, whether a particle is on the free surface."""

    def __init__(self, sim):
        pass

    def detect(self, sim, n_star, counts):
        """Boolean per centre. n_star: the centres' number density at the predicted positions;
        counts: their numbers of neighbours within the number-density radius."""
        raise NotImplementedError


# In 3D the number-density test alone lets the still tank's top layers collapse (its bottom 4 %
# under rho g H after 1 s); with the first moment and re_gradient = 2.1 it holds within 0.3 %
# (docs/validation.md, "The free-surface test and the gradient's radius in 3D")
DETECTORS = Registry("free-surface detector", "surface_detector",
                     PerDimension(((2, "number_density"), (3, "first_moment"))),
                     "free-surface test; number_density in 2D, first_moment in 3D", __name__,
                     FreeSurfaceDetector)
