"""One module per constraint family (paper sections "Core C-space" and "C-spaces of
Remaining Viewpoint Constraints"). The functional core is :func:`viewing.device_space`; the
named functions ``c1_*`` ... ``c9_*`` are the paper's constraints expressed through it."""
from .viewing import PositioningFrame, device_space, frame_geometry, ideal_position
from .frustum_space import c1_extreme_viewpoints, c1_homeomorphism, c1_space
from .orientation_space import c2_certified, c2_space
from .feature_geometry import c3_space
from .scaling import c3_scaling, c4_scaling, c5_scaling, paper_vertex_order
from .errors import c4_space, c5_space
from .multi import c7_space, c9_space

__all__ = [
    "PositioningFrame", "device_space", "frame_geometry", "ideal_position",
    "c1_space", "c1_extreme_viewpoints", "c1_homeomorphism",
    "c2_space", "c2_certified", "c3_space", "c3_scaling", "c4_space", "c4_scaling",
    "c5_space", "c5_scaling", "c7_space", "c9_space", "paper_vertex_order",
]
