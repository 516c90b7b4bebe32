"""The local (reactive) layer: one heading and body command per tick.

M1, M2, M3 (Mazurick & Ferworn 2025, Algorithms 1–3) in :mod:`tacplan.local.reactive`, T-VFH
(VFH+, Ulrich & Borenstein 1998) in :mod:`tacplan.local.tvfh`, the camera baseline CB-V in
:mod:`tacplan.local.cbv`; all conform to :class:`LocalPolicy` and are built by name with
:func:`make_policy` from :data:`POLICIES`.
"""

from tacplan.local.protocol import (
    POLICIES,
    CameraDetections,
    Decision,
    LocalPolicy,
    PolicyInput,
    make_policy,
)

__all__ = ["POLICIES", "CameraDetections", "Decision", "LocalPolicy", "PolicyInput",
           "make_policy"]
