"""CMU motion capture → humanoid demonstrations.

Pipeline, one module per step: :mod:`.asf` and :mod:`.amc` read the Acclaim files (one error
type, :class:`MocapFormatError`), :mod:`.kinematics` computes joint positions in metres (z up),
:mod:`.retarget` maps bones to the humanoid's markers and aligns each trial's heading,
:mod:`.resample` brings 120 Hz to the 0.015 s control step, and :mod:`.presets` names the
paper's sets and builds :class:`~coil.demos.format.Demonstrations`.
"""

from coil.demos.mocap.amc import CMU_FPS, Motion, parse_amc
from coil.demos.mocap.asf import Bone, MocapFormatError, Skeleton, parse_asf
from coil.demos.mocap.kinematics import Pose, forward_kinematics, reference_pose
from coil.demos.mocap.presets import (
    ENV_VAR,
    PRESETS,
    PresetFiles,
    build_preset,
    find_preset_files,
    from_files,
)
from coil.demos.mocap.resample import resample
from coil.demos.mocap.retarget import (
    CMU_MARKERS,
    HUMANOID_DT,
    humanoid_layout,
    limb_lengths,
    marker_tracks,
    retarget,
)

__all__ = [
    "CMU_FPS",
    "CMU_MARKERS",
    "ENV_VAR",
    "HUMANOID_DT",
    "PRESETS",
    "Bone",
    "MocapFormatError",
    "Motion",
    "Pose",
    "PresetFiles",
    "Skeleton",
    "build_preset",
    "find_preset_files",
    "forward_kinematics",
    "from_files",
    "humanoid_layout",
    "limb_lengths",
    "marker_tracks",
    "parse_amc",
    "parse_asf",
    "reference_pose",
    "resample",
    "retarget",
]
