"""The paper's humanoid demonstration sets, and turning CMU files into :class:`Demonstrations`.

A preset lists CMU trials by subject and trial number; files are matched by their exact names
``NN.asf`` and ``NN_MM.amc`` (never a prefix glob: the authors' code matched subject 1 against
10 and 11). Trials whose motion file is absent are reported as missing; a motion without its
subject's skeleton is skipped with that reason, because every CMU subject has its own calibrated
skeleton and another subject's bone lengths would be wrong (this is the case of subject 08).

=========  ==============================================  =====================================
preset     trials                                          source
=========  ==============================================  =====================================
``walk``   07_01–07_12, 08_01–08_11                        paper: walking, subjects 07 and 08
``jog``    35_17–35_26                                     paper: jog, subject 35 trials 17–26
``soccer`` 10_01–10_03, 10_05, 10_06; 11_01                paper: soccer kick, subjects 10, 11
                                                           (10_04 is a walk, not a kick)
=========  ==============================================  =====================================
"""

from __future__ import annotations

import hashlib
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import coil.version
from coil.demos.format import Demonstrations
from coil.demos.mocap.amc import CMU_FPS, parse_amc
from coil.demos.mocap.asf import parse_asf
from coil.demos.mocap.resample import DEFAULT_CUTOFF_HZ
from coil.demos.mocap.retarget import (
    CMU_MARKERS,
    HUMANOID_DT,
    humanoid_layout,
    layout_sites,
    retarget,
)
from coil.markers import feature_names
from coil.robots.base import MarkerLayout

ENV_VAR = "COIL_CMU_DIR"

PRESETS: dict[str, dict[int, tuple[int, ...]]] = {
    "walk": {7: tuple(range(1, 13)), 8: tuple(range(1, 12))},
    "jog": {35: tuple(range(17, 27))},
    "soccer": {10: (1, 2, 3, 5, 6), 11: (1,)},
}


def skeleton_name(subject: int) -> str:
    return f"{subject:02d}.asf"


def motion_name(subject: int, trial: int) -> str:
    return f"{subject:02d}_{trial:02d}.amc"


def sha256(path: str | os.PathLike) -> str:
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


@dataclass
class PresetFiles:
    """Which of a preset's trials a directory holds.

    Attributes:
        found: subject → motion paths with their skeleton present, in trial order.
        missing: motion file names not in the directory.
        skipped: motion file name → why it is not used (no skeleton for its subject).
    """

    name: str
    directory: Path
    found: dict[int, list[Path]] = field(default_factory=dict)
    missing: list[str] = field(default_factory=list)
    skipped: dict[str, str] = field(default_factory=dict)

    @property
    def trials(self) -> list[str]:
        return [p.stem for paths in self.found.values() for p in paths]


def check_preset(name: str) -> dict[int, tuple[int, ...]]:
    """The trials of preset ``name``; the error lists the valid names."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; expected one of {sorted(PRESETS)}")
    return PRESETS[name]


def resolve_directory(directory: str | os.PathLike | None) -> Path:
    """``directory``, or ``$COIL_CMU_DIR`` when ``None``; it must exist."""
    if directory is None:
        value = os.environ.get(ENV_VAR)
        if not value:
            raise FileNotFoundError(
                f"no CMU mocap directory given and {ENV_VAR} is not set; set "
                f"{ENV_VAR} to the folder holding NN.asf / NN_MM.amc files "
                "or pass a directory"
            )
        source = f"{ENV_VAR}={value}"
        directory = value
    else:
        source = str(directory)
    path = Path(directory)
    if not path.is_dir():
        raise FileNotFoundError(
            f"CMU mocap directory {source} does not exist (set {ENV_VAR} or pass a directory)"
        )
    return path


def find_preset_files(name: str, directory: str | os.PathLike | None = None) -> PresetFiles:
    """Match preset ``name``'s trials against exact file names in ``directory``."""
    subjects = check_preset(name)
    root = resolve_directory(directory)
    files = PresetFiles(name, root)
    for subject, trials in subjects.items():
        has_skeleton = (root / skeleton_name(subject)).is_file()
        for trial in trials:
            motion = root / motion_name(subject, trial)
            if not motion.is_file():
                files.missing.append(motion.name)
            elif not has_skeleton:
                files.skipped[motion.name] = (
                    f"no skeleton {skeleton_name(subject)} for subject "
                    f"{subject:02d} (another subject's would be wrong)"
                )
            else:
                files.found.setdefault(subject, []).append(motion)
    return files


# Bone lengths (file units, CMU ``length 0.45``) of the CMU skeletons the presets use, measured
# from the published NN.asf files: every subject was calibrated on its own, so these identify
# the subject. File names alone do not (a renamed skeleton of another subject is 0.3 m off).
SUBJECT_BONES = ("lfemur", "rfemur", "ltibia", "rtibia", "lhumerus", "rhumerus")
KNOWN_SKELETONS: dict[int, tuple[float, ...]] = {
    7: (6.9246, 7.1548, 7.4051, 7.1295, 4.9676, 5.2186),
    10: (7.1457, 7.4742, 8.1396, 7.6907, 5.1996, 5.6595),
    11: (7.3316, 7.1513, 7.8083, 8.0635, 5.6732, 5.7337),
    35: (7.4101, 7.6132, 7.9255, 7.9917, 5.0651, 5.3639),
}
BONE_TOLERANCE = 0.005  # relative


def check_subject(skeleton, subject: str) -> None:
    """Refuse a skeleton that is not subject ``subject``'s (``NN`` from its file name).

    Compares the ASF's ``:name`` where it names a subject, and, for the subjects of the presets,
    the lengths of the long bones with those of the subject's published skeleton.
    """
    where = Path(skeleton.path).name
    if not re.fullmatch(r"\d+", subject):
        return  # not a CMU subject number: nothing to compare with
    named = re.fullmatch(r"(?:subject\s*)?(\d+)", (skeleton.name or "").strip(), re.IGNORECASE)
    if named and int(named.group(1)) != int(subject):
        raise ValueError(
            f"{where}: its :name says subject {named.group(1)}, but the file is named for "
            f"subject {subject}: every CMU subject has its own skeleton"
        )
    expected = KNOWN_SKELETONS.get(int(subject))
    if expected is None:
        return
    missing = [b for b in SUBJECT_BONES if b not in skeleton.bones]
    if missing:
        raise ValueError(f"{where}: no bone {missing[0]!r}; not a CMU subject {subject} skeleton")
    unit = 0.45 / skeleton.length_unit  # in the units of the published files (length 0.45)
    for bone, length in zip(SUBJECT_BONES, expected, strict=True):
        actual = skeleton.bones[bone].length * unit
        if abs(actual - length) > BONE_TOLERANCE * length:
            raise ValueError(
                f"{where} is not CMU subject {subject}'s skeleton: bone {bone} is {actual:.4g} "
                f"units long, subject {subject}'s is {length:.4g} (a renamed skeleton of another "
                "subject?); every CMU subject has its own skeleton"
            )


def from_files(
    asf: str | os.PathLike,
    amcs: Sequence[str | os.PathLike],
    layout: MarkerLayout | None = None,
    dt: float = HUMANOID_DT,
    scale: float = 1.0,
    cutoff_hz: float | None = DEFAULT_CUTOFF_HZ,
) -> Demonstrations:
    """One subject's trials as :class:`Demonstrations`, one episode per AMC file."""
    if not amcs:
        raise ValueError("no motion (.amc) files given")
    subject = Path(asf).stem
    for amc in amcs:
        match = re.fullmatch(r"(\d+)_\d+", Path(amc).stem)
        if re.fullmatch(r"\d+", subject) and match and int(match.group(1)) != int(subject):
            raise ValueError(
                f"{Path(amc).name} is subject {match.group(1)} but the skeleton is "
                f"{Path(asf).name}: every CMU subject has its own skeleton"
            )
    layout = layout or humanoid_layout()
    skeleton = parse_asf(asf)
    check_subject(skeleton, subject)
    episodes, trials = [], []
    for amc in amcs:
        motion = parse_amc(amc, skeleton)  # refuses bones the skeleton lacks, or lacks
        episodes.append(retarget(skeleton, motion, layout, dt, scale, cutoff_hz=cutoff_hz))
        trials.append(Path(amc).stem)
    resampling = "PCHIP on positions, velocities from its derivative"
    if cutoff_hz is not None:
        resampling = f"zero-phase Butterworth low-pass (order 4) at lowpass_hz, then {resampling}"
    provenance = {
        "source": "cmu-mocap",
        "body": "cmu-human",
        "subject": subject,
        "trials": trials,
        "files": {Path(p).name: sha256(p) for p in (asf, *amcs)},
        "capture_fps": CMU_FPS,
        "dt": dt,
        "scale": scale,
        "markers": {site: str(CMU_MARKERS[site]) for site in layout_sites(layout)},
        "frame": "z up, x = mean facing direction, y = subject's left, torso root starts at x=y=0",
        "lowpass_hz": cutoff_hz,
        "resampling": resampling,
        "tool": "coil demos mocap",
        "tool_version": coil.version.__version__,
    }
    return Demonstrations(episodes, feature_names(layout), dt, provenance)


def build_preset(
    name: str,
    directory: str | os.PathLike | None = None,
    layout: MarkerLayout | None = None,
    scale: float = 1.0,
    cutoff_hz: float | None = DEFAULT_CUTOFF_HZ,
) -> Demonstrations:
    """Demonstrations of preset ``name`` from ``directory`` (default ``$COIL_CMU_DIR``).

    Several subjects become one set (episodes in subject, then trial order). The provenance lists
    the trials used, the missing ones and the skipped ones with their reason.
    """
    files = find_preset_files(name, directory)
    if not files.found:
        raise FileNotFoundError(
            f"preset {name!r}: none of its trials are usable in "
            f"{files.directory} (missing: {', '.join(files.missing) or '-'}; "
            f"skipped: {', '.join(files.skipped) or '-'})"
        )
    parts = [
        from_files(
            files.directory / skeleton_name(subject), amcs, layout, scale=scale, cutoff_hz=cutoff_hz
        )
        for subject, amcs in files.found.items()
    ]
    first = parts[0]
    provenance = dict(first.provenance)
    provenance.update(
        {
            "preset": name,
            "subject": [p.provenance["subject"] for p in parts],
            "trials": files.trials,
            "files": {k: v for p in parts for k, v in p.provenance["files"].items()},
            "missing_trials": files.missing,
            "skipped_trials": files.skipped,
            "tool": "coil demos preset",
        }
    )
    episodes = [e for p in parts for e in p.episodes]
    return Demonstrations(episodes, first.feature_names, first.dt, provenance)
