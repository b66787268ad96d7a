"""Joint-angle (qpos) trajectories onto a coil robot: LocoMuJoCo-style files, mocap joint angles.

**File.** ``.npz``: one 1-D array per coordinate, named after the robot's joint, plus an
optional scalar ``fps`` (or ``frequency``, LocoMuJoCo's name); ``.csv``: a header of the same
names, then one row per frame. A joint with one coordinate (hinge, slide) is a column ``NAME``;
a free or ball joint's coordinates are ``NAME[0]``, ``NAME[1]``, ... in MuJoCo's ``qpos`` order
(free: x, y, z, qw, qx, qy, qz). Velocities, optional, are ``dq_NAME`` (``dq_NAME[i]`` in ``qvel``
order); LocoMuJoCo's ``q_NAME`` is read as ``NAME``.

**Retargeting rule** (what :func:`import_qpos` does, in order):

1. *Names.* ``joint_map`` renames file joints to robot joints (``{"pelvis_tx": "rootx"}``); then
   every coordinate of every robot joint must be in the file. Columns naming no robot joint are
   ignored (the provenance lists them). With ``fill_missing`` a missing coordinate is held at the
   robot's initial pose (the model as built; the cheetah's root at 0, the humanoid's root at its
   standing pose): a file of joint angles alone then moves the limbs of a body whose root is
   held still, which leaves ``pos_rel``/``pos_norm`` what they would be but not ``pos_abs`` or
   ``vel_abs``.
2. *Values as they are.* Hinge angles in radians (``degrees``: converted), slide positions in
   metres, quaternions w, x, y, z. The root is a joint like the others: its position and
   orientation are the file's, with no offset, scaling or heading change.
3. *Time.* Source frames at ``fps``; control frames at ``t = k·dt`` (the robot's control step)
   while ``t`` is within the file. Coordinates are interpolated linearly (a control time within
   1e-9 frames of a source frame takes that frame exactly); quaternions linearly, then
   normalised (signs aligned first). Velocities are the file's ``dq_`` columns interpolated alike
   when every robot degree of freedom has one, else central differences of the resampled
   ``qpos`` (MuJoCo's ``mj_differentiatePos``; one-sided at the ends).
4. *Features* through :func:`~coil.demos.recorder.features_of_states` on the robot at
   ``morphology``: what a recording of the same states holds.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

import coil.version
from coil.demos.format import Demonstrations
from coil.demos.recorder import features_of_states
from coil.envs import make
from coil.errors import CoilError
from coil.io import limit, npz_headers, sha256_bytes

_SIZES = {  # joint type → (qpos coordinates, degrees of freedom)
    mujoco.mjtJoint.mjJNT_FREE: (7, 6),
    mujoco.mjtJoint.mjJNT_BALL: (4, 3),
    mujoco.mjtJoint.mjJNT_SLIDE: (1, 1),
    mujoco.mjtJoint.mjJNT_HINGE: (1, 1),
}
_EXACT = 1e-9  # frames: a control time this close to a source frame takes it


class JointFileError(CoilError):
    """A joint-angle file is malformed or does not fit the robot; the message names the file."""


@dataclass(frozen=True)
class Joint:
    """One robot joint: its name, ``qpos``/``qvel`` slices and column names."""

    name: str
    kind: int
    qpos: slice
    qvel: slice

    @property
    def columns(self) -> list[str]:
        n = self.qpos.stop - self.qpos.start
        return [self.name] if n == 1 else [f"{self.name}[{i}]" for i in range(n)]

    @property
    def velocity_columns(self) -> list[str]:
        n = self.qvel.stop - self.qvel.start
        return [f"dq_{self.name}"] if n == 1 else [f"dq_{self.name}[{i}]" for i in range(n)]


def robot_joints(model: mujoco.MjModel) -> list[Joint]:
    """The model's joints in ``qpos`` order, with the column names a joint file uses."""
    joints = []
    for j in range(model.njnt):
        nq, nv = _SIZES[mujoco.mjtJoint(model.jnt_type[j])]
        qa, va = int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j])
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
        joints.append(Joint(name, int(model.jnt_type[j]), slice(qa, qa + nq), slice(va, va + nv)))
    return joints


def read_joint_file(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], float | None]:
    """The file's columns (name → one value per frame) and its ``fps`` if it states one."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such joint-angle file")
    if path.suffix == ".npz":
        columns, fps = _read_npz(path)
    elif path.suffix == ".csv":
        columns, fps = _read_csv(path), None
    else:
        raise JointFileError(f"{path}: expected a .npz or .csv joint-angle file")
    lengths = {len(v) for v in columns.values()}
    if not columns or len(lengths) != 1:
        raise JointFileError(
            f"{path}: expected columns of one length, got {len(columns)} columns of lengths "
            f"{sorted(lengths)}"
        )
    for name, values in columns.items():
        if not np.all(np.isfinite(values)):
            frame = int(np.argwhere(~np.isfinite(values))[0][0])
            raise JointFileError(f"{path}: column {name!r} is not finite at frame {frame}")
    return columns, fps


def _read_npz(path: Path) -> tuple[dict[str, np.ndarray], float | None]:
    try:  # every member's size and header before any is inflated (a zip bomb is one line)
        headers = npz_headers(path, str(path), limit("NPZ_BYTES"))
    except CoilError as exc:
        raise JointFileError(str(exc)) from None
    frames = max((math.prod(shape) for shape, _ in headers.values()), default=0)
    if frames > limit("FRAMES"):
        raise JointFileError(
            f"{path}: a column of {frames:,} frames, more than {limit('FRAMES'):,} (the limit is "
            "COIL_MAX_FRAMES)"
        )
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {k: archive[k] for k in archive.files}
    except Exception as exc:  # not a zip, damaged, an object array
        raise JointFileError(f"{path}: not a readable .npz file ({exc})") from None
    fps = None
    for key in ("fps", "frequency"):
        if key in arrays:
            value = arrays.pop(key)
            if value.size != 1 or value.dtype.kind not in "fiu":
                raise JointFileError(f"{path}: {key!r} must be one number, got shape {value.shape}")
            fps = float(value.reshape(()))
    columns = {}
    for key, value in arrays.items():
        if value.ndim != 1 or value.dtype.kind not in "fiu":
            raise JointFileError(
                f"{path}: field {key!r} is a {value.dtype} array of shape {value.shape}, "
                "expected one number per frame"
            )
        columns[key] = value.astype(np.float64)
    return columns, fps


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    if path.stat().st_size > limit("NPZ_BYTES"):
        raise JointFileError(
            f"{path}: larger than {limit('NPZ_BYTES'):,} bytes (the limit is COIL_MAX_NPZ_BYTES)"
        )
    try:
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
    except (csv.Error, UnicodeDecodeError) as exc:  # a field of 1 MB, NUL bytes, not text
        raise JointFileError(f"{path}: not a readable CSV file ({exc})") from None
    if len(rows) < 2:
        raise JointFileError(f"{path}: expected a header of joint names and frames below it")
    header = [h.strip() for h in rows[0]]
    try:
        values = np.array([[float(x) for x in row] for row in rows[1:] if row], dtype=np.float64)
    except ValueError as exc:
        raise JointFileError(f"{path}: a frame is not numbers ({exc})") from None
    if values.ndim != 2 or values.shape[1] != len(header):
        raise JointFileError(f"{path}: every row must have {len(header)} values (the header's)")
    return {name: values[:, i] for i, name in enumerate(header)}


def _rename(
    columns: dict[str, np.ndarray], joint_map: dict[str, str], joints: list[Joint]
) -> dict[str, np.ndarray]:
    """Columns under the robot's names: ``q_`` dropped, file joints renamed by ``joint_map``."""
    known = {j.name for j in joints}
    unknown = sorted(v for v in joint_map.values() if v not in known)
    if unknown:
        raise JointFileError(
            f"joint map targets {unknown} are not joints of the robot {sorted(known)}"
        )
    renamed = {}
    for name, values in columns.items():
        prefix = "dq_" if name.startswith("dq_") else ""
        bare = name[len(prefix) :]
        bare = bare[2:] if not prefix and bare.startswith("q_") else bare
        joint, index = (bare.split("[", 1) + [""])[:2]
        joint = joint_map.get(joint, joint)
        renamed[f"{prefix}{joint}{'[' + index if index else ''}"] = values
    return renamed


def _states(
    columns: dict[str, np.ndarray],
    model: mujoco.MjModel,
    joints: list[Joint],
    fill_missing: bool,
    degrees: bool,
) -> tuple[np.ndarray, np.ndarray | None, list[str], list[str]]:
    """``qpos`` per source frame, ``qvel`` if the file has every one, the missing (filled) and
    the ignored columns."""
    frames = len(next(iter(columns.values())))
    qpos = np.tile(model.qpos0, (frames, 1))
    qvel = np.zeros((frames, model.nv))
    missing, used, velocities = [], set(), 0
    for joint in joints:
        scale = math.pi / 180 if degrees and joint.kind == mujoco.mjtJoint.mjJNT_HINGE else 1.0
        for i, column in enumerate(joint.columns):
            if column in columns:
                qpos[:, joint.qpos.start + i] = columns[column] * scale
                used.add(column)
            else:
                missing.append(column)
        for i, column in enumerate(joint.velocity_columns):
            if column in columns:
                qvel[:, joint.qvel.start + i] = columns[column] * scale
                used.add(column)
                velocities += 1
    if missing and not fill_missing:
        raise JointFileError(
            f"the file has no column for {len(missing)} robot coordinates {missing[:8]}"
            f"{' ...' if len(missing) > 8 else ''}; map file joints onto them (--map FILE=ROBOT) "
            "or hold them at the robot's initial pose (--fill-missing)"
        )
    ignored = sorted(set(columns) - used)
    return qpos, qvel if velocities == model.nv else None, missing, ignored


def resample_states(
    model: mujoco.MjModel,
    joints: list[Joint],
    qpos: np.ndarray,
    qvel: np.ndarray | None,
    fps: float,
    dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """``(qpos, qvel)`` at the control times ``k·dt`` from frames at ``fps`` (module rule 3)."""
    frames = len(qpos)
    span = (frames - 1) / fps / dt + _EXACT  # control frames, checked before any is made
    if not span < limit("FRAMES"):
        raise JointFileError(
            f"{frames} frames at {fps:g} fps are {span:.3g} control frames at dt={dt}s, more than "
            f"{limit('FRAMES'):,} (the limit is COIL_MAX_FRAMES; is the frame rate right?)"
        )
    count = int(math.floor(span)) + 1
    where = np.arange(count) * dt * fps  # fractional source frame of each control time
    exact = np.abs(where - np.round(where)) < _EXACT
    where[exact] = np.round(where[exact])
    low = np.minimum(np.floor(where).astype(int), frames - 1)
    high = np.minimum(low + 1, frames - 1)
    w = (where - low)[:, None]
    quats = [
        j for j in joints if j.kind in (mujoco.mjtJoint.mjJNT_FREE, mujoco.mjtJoint.mjJNT_BALL)
    ]
    qpos = qpos.copy()
    for joint in quats:  # q and -q are one rotation: interpolate along the shorter way
        start = joint.qpos.stop - 4
        q = qpos[:, start : start + 4]
        signs = np.sign(np.sum(q[1:] * q[:-1], axis=1))
        q[1:] *= np.cumprod(np.where(signs == 0, 1.0, signs))[:, None]
    out = np.where(exact[:, None], qpos[low], (1 - w) * qpos[low] + w * qpos[high])
    for joint in quats:
        start = joint.qpos.stop - 4
        q = out[~exact, start : start + 4]
        out[~exact, start : start + 4] = q / np.linalg.norm(q, axis=1, keepdims=True)
    if qvel is not None:
        vel = np.where(exact[:, None], qvel[low], (1 - w) * qvel[low] + w * qvel[high])
        return out, vel
    return out, differentiate(model, out, dt)


def differentiate(model: mujoco.MjModel, qpos: np.ndarray, dt: float) -> np.ndarray:
    """Velocities of a ``qpos`` trajectory at step ``dt``: central differences, one-sided at
    the ends (MuJoCo's ``mj_differentiatePos``, right for quaternions)."""
    count = len(qpos)
    qvel = np.zeros((count, model.nv))
    for k in range(count):
        a, b = max(k - 1, 0), min(k + 1, count - 1)
        mujoco.mj_differentiatePos(model, qvel[k], (b - a) * dt, qpos[a], qpos[b])
    return qvel


def import_qpos(
    paths: Sequence[str | os.PathLike],
    robot: str,
    morphology: Any = None,
    fps: float | None = None,
    joint_map: dict[str, str] | None = None,
    fill_missing: bool = False,
    degrees: bool = False,
    frame: str = "world",
) -> Demonstrations:
    """Joint-angle files (one episode each) on ``robot`` at ``morphology`` (default: its default
    body), by the module's retargeting rule; ``fps`` overrides the files' own; ``frame`` is the
    feature table's frame (:data:`coil.markers.FRAMES`)."""
    kwargs = {} if morphology is None else {"morphology": morphology}
    env = make(robot, feature_frame=frame, **kwargs)
    base = env.unwrapped
    model, joints = base.model, robot_joints(base.model)
    episodes, recorded, notes = [], {"qpos": [], "qvel": []}, []
    for path in paths:
        try:
            columns, own_fps = read_joint_file(path)
            rate = _rate(fps, own_fps)
            columns = _rename(columns, joint_map or {}, joints)
            qpos, qvel, missing, ignored = _states(columns, model, joints, fill_missing, degrees)
            velocities = "file" if qvel is not None else "differences"
            qpos, qvel = resample_states(model, joints, qpos, qvel, rate, base.dt)
        except JointFileError as exc:
            text = str(exc)
            raise JointFileError(
                text if text.startswith(str(path)) else f"{path}: {text}"
            ) from None
        if len(qpos) < 2:
            raise JointFileError(
                f"{path}: {len(qpos)} control frame at dt={base.dt}s, expected ≥ 2"
            )
        episodes.append(features_of_states(env, qpos, qvel))
        recorded["qpos"].append(qpos)
        recorded["qvel"].append(qvel)
        notes.append(_note(path, rate, missing, ignored, velocities))
    provenance = {
        "source": "qpos-file",
        "body": base.robot.name,
        "morphology": base.morphology.tolist(),
        "morphology_names": list(base.robot.space.names),
        "env_id": env.spec.id if env.spec is not None else None,
        "tool_version": coil.version.__version__,
        "retargeting": {
            "joint_map": dict(joint_map or {}),
            "fill_missing": fill_missing,
            "degrees": degrees,
            "rule": "coil.demos.qpos",
        },
        "files": notes,
    }
    return Demonstrations(
        episodes, tuple(base.feature_names), base.dt, provenance, recorded=recorded
    )


def _rate(fps: float | None, own: float | None) -> float:
    rate = fps if fps is not None else own
    if rate is None:
        raise JointFileError("states no frame rate: give --fps")
    if not (math.isfinite(rate) and rate > 0):
        raise JointFileError(f"frame rate {rate} is not a positive number of frames per second")
    return float(rate)


def _note(path: Any, fps: float, missing: list[str], ignored: list[str], velocities: str) -> dict:
    """What the provenance says about one file."""
    raw = Path(path).read_bytes()
    return {
        "file": os.path.basename(os.fspath(path)),
        "sha256": sha256_bytes(raw),
        "fps": fps,
        "filled_at_initial_pose": missing,
        "ignored_columns": ignored,
        "velocities": velocities,
    }
