"""Demonstrations to and from Minari datasets (the Farama standard for offline RL data).

**Export** (:func:`export_minari`): each episode becomes a Minari episode with the recorded
observations, actions and rewards; its ``infos`` hold the features (``features``, one row per
visited state), the state (``qpos``, ``qvel``) and the body (``morphology``) where the file has
them, the keys a ``DataCollector`` on a coil environment records. The dataset's metadata carries
a ``coil`` entry (feature names, ``dt``, ``terminated``, provenance), so importing it gives back
the same arrays. A file without observations and actions (mocap, or recorded before coil kept
them) cannot be exported: a Minari episode needs both. A robot given by a body file is exported
with its body file (and MJCF, where it is not the body file's own) in the env spec, so Minari's
``recover_environment`` builds it. The dataset is written in a hidden folder of the datasets root
and renamed into place once whole: an export that fails or is killed leaves no dataset behind.

**Import** (:func:`import_minari`): a dataset coil exported comes back as it was. Any other
dataset (a ``DataCollector`` on a coil env, or a foreign one given ``robot``) is read on a coil
robot: the body from ``morphology``, else the episodes' ``infos["morphology"]``, else the
environment spec's, else the default. Features come from ``infos["features"]`` when it has the
robot's width and, where the infos name a body, that body is the one read on; otherwise they are
rebuilt by replaying each state through the robot's model
(:func:`~coil.demos.recorder.features_of_states`): a state sequence replayed on another body is
its joint-space retargeting onto that body. The state is ``infos["qpos"]`` and
``infos["qvel"]`` when present; otherwise the observation must begin with ``qpos[k:]`` then
``qvel``, as the coil robot's own observation does (``k`` leading root coordinates left out: 1 for
the cheetahs, 2 for the humanoid, found from the robot's reset observation), and the left-out
coordinates come from ``infos["x_position"]`` (and ``infos["y_position"]``). Frames from a step
marked ``infos["diverged"]`` on are dropped (they repeat the last finite state).

Minari is imported only here, when a function runs: it is an optional extra.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import warnings
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from coil.demos.format import FORMAT, FORMAT_VERSION, Demonstrations, jsonable
from coil.demos.recorder import features_of_states
from coil.envs import make
from coil.errors import CoilError, one_line, quote, require_module
from coil.markers import HEADING_AXES
from coil.robots import MJCF_ENV_ID
from coil.robots.mjcf import load_body

PIP = '"coil-coimitation[minari]"'
#: The key of a dataset's metadata holding what coil needs to read its episodes back.
METADATA_KEY = "coil"
#: Recorded arrays an export writes into the episodes' infos (under the same names).
STATE_INFOS = ("qpos", "qvel")


def _minari(command: str) -> Any:
    """The ``minari`` module, with ``h5py`` (its dataset files); missing: one line naming pip."""
    require_module("h5py", command, PIP)
    return require_module("minari", command, PIP)


# ----- export ------------------------------------------------------------------------------------
def export_minari(
    demos: Demonstrations,
    dataset_id: str,
    description: str | None = None,
    author: str | None = None,
) -> Any:
    """Write ``demos`` as the local Minari dataset ``dataset_id`` (under ``MINARI_DATASETS_PATH``,
    default ``~/.minari/datasets``) and return it (a ``MinariDataset``)."""
    minari = _minari("coil demos export --minari")
    check_dataset_id(dataset_id, Path(minari.storage.get_dataset_path()))
    missing = [k for k in ("observations", "actions", "rewards") if k not in demos.recorded]
    if missing:
        raise CoilError(
            f"{_name(demos)} holds no {', '.join(missing)} (built from mocap or joint angles, "
            "or recorded before coil kept them); a Minari episode needs observations, actions "
            "and rewards: record the policy again (coil expert record)"
        )
    if dataset_id in _local_datasets(minari):
        raise FileExistsError(
            f"the Minari dataset {dataset_id!r} exists already under {_root()}; choose another "
            "name or version (…-v1)"
        )
    root = Path(minari.storage.get_dataset_path())
    final = root / dataset_id
    if final.exists():  # a folder Minari does not list: a broken dataset, or not one
        raise FileExistsError(
            f"{final} exists already and is not a readable Minari dataset; remove it or choose "
            "another name or version (…-v1)"
        )
    obs = demos.recorded["observations"][0].shape[1:]
    act = demos.recorded["actions"][0].shape[1:]
    spec = _env_spec(demos)
    # Written in a hidden folder of the datasets root (Minari lists no hidden folder) and renamed
    # into place once whole: an export that fails or is killed leaves no half-written dataset.
    clean_killed_exports(root)
    staging = Path(tempfile.mkdtemp(prefix=f"{STAGING_PREFIX}{os.getpid()}-", dir=root))
    try:
        with _datasets_root(staging), warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # author/e-mail/permalink: user's choice
            dataset = minari.create_dataset_from_buffers(
                dataset_id,
                [_buffer(minari, demos, i) for i in range(len(demos))],
                env=spec,
                eval_env=spec,
                algorithm_name=str(demos.provenance.get("source", "coil")),
                author=author,
                observation_space=gym.spaces.Box(-np.inf, np.inf, shape=obs, dtype=np.float64),
                action_space=gym.spaces.Box(-np.inf, np.inf, shape=act, dtype=np.float64),
                description=description or f"coil demonstrations ({_name(demos)})",
            )
            dataset.storage.update_metadata({METADATA_KEY: _coil_metadata(demos)})
            del dataset  # its files closed before the folder moves
        namespace = dataset_id.rpartition("/")[0]
        if namespace and namespace not in minari.namespace.list_local_namespaces():
            minari.namespace.create_namespace(namespace)
        final.parent.mkdir(parents=True, exist_ok=True)
        os.rename(staging / dataset_id, final)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return minari.load_dataset(dataset_id)


#: An export's hidden staging folder in the datasets root: ``.coil-export-PID-XXXXXXXX``.
STAGING_PREFIX = ".coil-export-"


def clean_killed_exports(root: Path) -> list[Path]:
    """Remove the staging folders of exports whose process is gone (killed before it could
    clean up); those of live processes are theirs. Returns the folders removed."""
    removed = []
    for folder in root.glob(f"{STAGING_PREFIX}*"):
        pid = folder.name.removeprefix(STAGING_PREFIX).partition("-")[0]
        if pid.isdigit() and not _alive(int(pid)):
            shutil.rmtree(folder, ignore_errors=True)
            removed.append(folder)
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: alive
        return True
    return True


def check_dataset_id(dataset_id: str, root: Path, what: str = "--minari") -> None:
    """Refuse a dataset id that Minari's own rule (``(namespace/)name-vN``) does not read, or
    whose folder would lie outside the datasets root: such a folder breaks every later listing
    of the local datasets, or lands anywhere (``../../x-v0``)."""
    from minari.dataset.minari_dataset import parse_dataset_id

    try:
        _, _, version = parse_dataset_id(dataset_id)
    except (ValueError, TypeError):  # Minari's regex, or no -vN (its int(None))
        version = None
    if version is None:
        raise CoilError(
            f"{what} {quote(dataset_id)}: not a Minari dataset id; expected "
            "(namespace/)name-vN, of letters, digits, '-' and '_' (e.g. coil/cheetah3-expert-v0)"
        )
    where = (root / dataset_id).resolve()
    if not where.is_relative_to(root.resolve()) or where == root.resolve():
        raise CoilError(f"{what} {quote(dataset_id)}: its folder {where} is outside {root}")


def _local_datasets(minari: Any) -> list[str]:
    """Minari's local dataset ids; a folder it cannot read (an invalid name made by hand or by
    an older coil) is one line naming the root, not Minari's traceback."""
    try:
        return list(minari.list_local_datasets())
    except Exception as exc:  # Minari parses every folder's name and metadata
        raise CoilError(
            f"a folder under {_root()} (MINARI_DATASETS_PATH) is not a readable Minari dataset "
            f"({one_line(exc)}); move it away"
        ) from None


@contextlib.contextmanager
def _datasets_root(path: Path) -> Iterator[None]:
    """Minari's datasets root (``MINARI_DATASETS_PATH``) set to ``path`` while the block runs."""
    before = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(path)
    try:
        yield
    finally:
        if before is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = before


def _name(demos: Demonstrations) -> str:
    return demos.source["path"] if demos.source else "the demonstrations"


def _root() -> str:
    return os.environ.get("MINARI_DATASETS_PATH", "~/.minari/datasets")


def _buffer(minari: Any, demos: Demonstrations, i: int) -> Any:
    """Episode ``i`` as a Minari ``EpisodeBuffer`` (built from arrays: no jax needed)."""
    rec = {k: v[i] for k, v in demos.recorded.items()}
    steps = len(demos.episodes[i]) - 1
    ends = [False] * (steps - 1)
    done = bool(demos.terminated[i])
    infos = {"features": demos.episodes[i], **{k: rec[k] for k in STATE_INFOS if k in rec}}
    if "morphology" in demos.provenance:
        xi = np.asarray(demos.provenance["morphology"], dtype=np.float64)
        infos["morphology"] = np.tile(xi, (steps + 1, 1))
    seed = demos.provenance.get("seed")
    return minari.data_collector.EpisodeBuffer(
        id=i,
        seed=seed + i if isinstance(seed, int) and not isinstance(seed, bool) else None,
        observations=rec["observations"],
        actions=rec["actions"],
        rewards=list(rec["rewards"]),
        terminations=[*ends, done],
        truncations=[*ends, not done],
        infos=infos,
    )


def _env_spec(demos: Demonstrations) -> gym.envs.registration.EnvSpec | None:
    """The recording's Gymnasium spec with its body and feature frame as keywords (so Minari's
    ``recover_environment`` builds it), or ``None`` where the file names no registered env."""
    env_id = demos.provenance.get("env_id")
    if not isinstance(env_id, str) or env_id not in gym.registry:
        return None
    spec = gym.spec(env_id)
    kwargs = dict(spec.kwargs)
    if env_id == MJCF_ENV_ID:  # a body-file robot: the env needs its files to be built
        kwargs.update(_body_files(demos))
        spec = replace(spec, max_episode_steps=load_body(kwargs["body"]).max_episode_steps)
    if "morphology" in demos.provenance:
        kwargs["morphology"] = [float(x) for x in demos.provenance["morphology"]]
    if any(name.rsplit("/", 1)[-1] in HEADING_AXES for name in demos.feature_names):
        kwargs["feature_frame"] = "heading"  # the frame the table was recorded in
    return replace(spec, kwargs=kwargs)


def _body_files(demos: Demonstrations) -> dict[str, str]:
    """The body file (and MJCF, where it is not the body file's own) a body-file robot's
    recording was made on, as the keywords ``coil/Mjcf-v0`` takes."""
    body = demos.provenance.get("body_file")
    if not isinstance(body, str):
        raise CoilError(
            f"{_name(demos)} was recorded on a body-file robot but names no body_file in its "
            "provenance; record it again (coil expert record --body FILE.toml)"
        )
    if not Path(body).is_file():
        raise CoilError(
            f"{_name(demos)} was recorded on the body file {body}, which is not there: the "
            "exported dataset's environment is built from it; put it back and export again"
        )
    files = {"body": body}
    mjcf = demos.provenance.get("mjcf_file")
    if isinstance(mjcf, str) and Path(mjcf).resolve() != Path(load_body(body).mjcf_file).resolve():
        files["mjcf"] = mjcf
    return files


def _coil_metadata(demos: Demonstrations) -> dict[str, Any]:
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "feature_names": list(demos.feature_names),
        "dt": demos.dt,
        "terminated": [bool(t) for t in demos.terminated],
        "recorded": list(demos.recorded),
        "provenance": jsonable(demos.provenance),
    }


# ----- import ------------------------------------------------------------------------------------
def import_minari(
    dataset_id: str,
    robot: str | None = None,
    morphology: Any = None,
    from_states: bool = False,
    frame: str | None = None,
) -> Demonstrations:
    """The local Minari dataset ``dataset_id`` as coil demonstrations (rules: module docstring).

    ``robot`` (a coil robot name or body file) is needed where the dataset was not recorded on
    a coil environment; ``from_states`` rebuilds the features from the states even where the
    dataset holds some (a check that they agree); ``frame`` is the feature table's frame
    (default: the dataset's coil env's, else ``world``).
    """
    minari = _minari("coil demos import")
    check_dataset_id(dataset_id, Path(minari.storage.get_dataset_path()), "dataset")
    if dataset_id not in _local_datasets(minari):
        known = ", ".join(sorted(_local_datasets(minari))) or "none"
        raise FileNotFoundError(
            f"no Minari dataset {dataset_id!r} under {_root()} (MINARI_DATASETS_PATH); "
            f"local datasets: {known}"
        )
    dataset = minari.load_dataset(dataset_id)
    coil_meta = dataset.storage.metadata.get(METADATA_KEY)
    as_exported = robot is None and morphology is None and frame is None and not from_states
    if coil_meta is not None and as_exported:
        return _from_export(dataset_id, dataset, coil_meta)
    episodes = _episodes(dataset)
    env = _import_env(dataset_id, dataset, robot, morphology, frame, episodes)
    return _from_states(dataset_id, dataset, env, from_states, episodes)


def _from_export(dataset_id: str, dataset: Any, meta: dict[str, Any]) -> Demonstrations:
    """A dataset coil exported: features and recorded arrays as they were written."""
    if meta.get("format") != FORMAT or not isinstance(meta.get("feature_names"), list):
        raise CoilError(f"Minari dataset {dataset_id!r}: metadata.{METADATA_KEY} is not coil's")
    episodes, recorded = [], {k: [] for k in meta.get("recorded", [])}
    for ep in dataset.iterate_episodes():
        if "features" not in (ep.infos or {}):
            raise CoilError(f"Minari dataset {dataset_id!r}, episode {ep.id}: no infos 'features'")
        episodes.append(np.asarray(ep.infos["features"]))
        sources = {"observations": ep.observations, "actions": ep.actions}
        sources.update(rewards=ep.rewards, **{k: ep.infos.get(k) for k in STATE_INFOS})
        for key in recorded:
            if sources.get(key) is None:
                raise CoilError(f"Minari dataset {dataset_id!r}, episode {ep.id}: no {key}")
            recorded[key].append(np.asarray(sources[key]))
    provenance = {**meta.get("provenance", {}), "minari_dataset": dataset_id}
    return Demonstrations(
        episodes,
        tuple(meta["feature_names"]),
        float(meta["dt"]),
        provenance,
        meta.get("terminated"),
        recorded=recorded,
    )


def _episodes(dataset: Any) -> list[Any]:
    """The dataset's episodes, each with an infos dictionary (Minari gives ``None`` for none)."""
    return [replace(ep, infos=ep.infos or {}) for ep in dataset.iterate_episodes()]


def _from_states(
    dataset_id: str, dataset: Any, env: gym.Env, from_states: bool, episodes: list[Any]
) -> Demonstrations:
    """Any other dataset, on a coil robot: features from infos or replayed states."""
    base = env.unwrapped
    layout = _observed_state(env)
    # the dataset's features are in the frame it was recorded in: usable only in that frame
    from_states = from_states or _recorded_frame(dataset) != base.feature_frame
    kept: list[dict[str, np.ndarray]] = []
    skipped, how = [], set()
    for ep in episodes:
        frames = _episode(dataset_id, ep, env, layout, from_states)
        if frames is None:
            skipped.append(int(ep.id))
            continue
        how.add(frames.pop("how"))
        kept.append(frames)
    if not kept:
        raise CoilError(f"Minari dataset {dataset_id!r}: no episode with 2 finite frames")
    names = ("observations", "actions", "rewards", "qpos", "qvel")
    recorded = {k: [f[k] for f in kept] for k in names if all(k in f for f in kept)}
    provenance = {
        "source": "minari",
        "minari_dataset": dataset_id,
        "env_id": dataset.spec.env_spec.id if dataset.spec.env_spec is not None else None,
        "body": base.robot.name,
        "morphology": base.morphology.tolist(),
        "morphology_names": list(base.robot.space.names),
        "features_from": sorted(how),
        "skipped_episodes": skipped,
    }
    return Demonstrations(
        [f["features"] for f in kept],
        tuple(base.feature_names),
        base.dt,
        provenance,
        [bool(f["terminated"]) for f in kept],
        recorded=recorded,
    )


def _import_env(
    dataset_id: str,
    dataset: Any,
    robot: str | None,
    morphology: Any,
    frame: str | None,
    episodes: list[Any],
) -> gym.Env:
    """The coil environment the episodes are read on, at their body."""
    spec = dataset.spec.env_spec
    chosen = {} if frame is None else {"feature_frame": frame}
    if robot is None:
        if spec is None or not spec.id.startswith("coil/"):
            where = spec.id if spec is not None else "no environment"
            raise CoilError(
                f"Minari dataset {dataset_id!r} was recorded on {where}, not a coil "
                "environment: name the coil robot to read it on (--robot)"
            )
        kwargs = {k: v for k, v in spec.kwargs.items() if k != "morphology"}
        env = gym.make(spec.id, **{**kwargs, **chosen})
    else:
        env = make(robot, **chosen)
    if morphology is None:
        bodies = [np.asarray(e.infos["morphology"][0]) for e in episodes if "morphology" in e.infos]
        if any(not np.array_equal(b, bodies[0]) for b in bodies):
            raise CoilError(
                f"Minari dataset {dataset_id!r}: its episodes are on different bodies "
                "(infos['morphology']); import each body's episodes as its own set"
            )
        default = spec.kwargs.get("morphology") if spec is not None and robot is None else None
        morphology = bodies[0] if bodies else default
    if morphology is not None:
        env.unwrapped.set_morphology(morphology)  # a bad body: ValueError naming the parameter
        env.reset(seed=0)
    return env


def _recorded_frame(dataset: Any) -> str:
    """The frame of the dataset's ``infos["features"]``: its coil export's feature names', else
    its coil environment's ``feature_frame`` (world by default)."""
    meta = dataset.storage.metadata.get(METADATA_KEY) or {}
    names = meta.get("feature_names") or []
    if names:
        return "heading" if str(names[0]).rsplit("/", 1)[-1] in HEADING_AXES else "world"
    spec = dataset.spec.env_spec
    return spec.kwargs.get("feature_frame", "world") if spec is not None else "world"


def _observed_state(env: gym.Env) -> int | None:
    """How many leading ``qpos`` coordinates the robot's observation leaves out before
    ``qpos[k:], qvel``; ``None`` where its observation does not begin with its state."""
    obs, _ = env.reset(seed=0)
    data = env.unwrapped.data
    for k in range(3):
        state = np.concatenate([data.qpos[k:], data.qvel])
        if len(obs) >= len(state) and np.array_equal(obs[: len(state)], state):
            return k
    return None


def _episode(
    dataset_id: str, ep: Any, env: gym.Env, skip: int | None, from_states: bool
) -> dict[str, Any] | None:
    """One episode's features and recorded arrays up to its first diverged frame (``None``:
    fewer than 2 frames before it)."""
    base = env.unwrapped
    n = len(ep.rewards) + 1
    diverged = np.asarray(ep.infos.get("diverged", np.zeros(n, dtype=bool)), dtype=bool)
    cut = int(np.argmax(diverged)) if diverged.any() else n
    if cut < 2:
        return None
    frames: dict[str, Any] = {"terminated": bool(ep.terminations[-1]) and cut == n}
    for key, value, size in (
        ("observations", ep.observations, cut),
        ("actions", ep.actions, cut - 1),
    ):
        if isinstance(value, np.ndarray) and value.ndim == 2:  # Box spaces only
            frames[key] = value[:size]
    frames["rewards"] = np.asarray(ep.rewards[: cut - 1], dtype=np.float64)
    features = ep.infos.get("features")
    body = ep.infos.get("morphology")
    usable = (  # the dataset's features, where they are this body's
        not from_states
        and isinstance(features, np.ndarray)
        and features.shape[1:] == (len(base.feature_names),)
        and (body is None or np.array_equal(body[0], base.morphology))
    )
    states = _states(dataset_id, ep, base, skip, required=not usable)
    if states is not None:
        frames["qpos"], frames["qvel"] = states[0][:cut], states[1][:cut]
    if usable:
        frames["features"], frames["how"] = features[:cut], "infos"
    else:
        frames["features"] = features_of_states(env, frames["qpos"], frames["qvel"])
        frames["how"] = "states"
    return frames


def _states(
    dataset_id: str, ep: Any, base: Any, skip: int | None, required: bool
) -> tuple[np.ndarray, np.ndarray] | None:
    """The episode's ``(qpos, qvel)``: from infos, else from the observation and the root
    coordinates it leaves out (module docstring); ``None`` when absent and not ``required``."""
    nq, nv = base.model.nq, base.model.nv
    infos, obs = ep.infos, ep.observations
    qpos, qvel = infos.get("qpos"), infos.get("qvel")
    if (
        qpos is not None
        and qvel is not None
        and qpos.shape[1:] == (nq,)
        and qvel.shape[1:] == (nv,)
    ):
        return np.asarray(qpos, dtype=np.float64), np.asarray(qvel, dtype=np.float64)
    roots = ("x_position", "y_position")[: skip or 0]
    width = None if skip is None else nq - skip + nv
    if (
        width is not None
        and isinstance(obs, np.ndarray)
        and obs.ndim == 2
        and obs.shape[1] >= width
        and all(key in infos for key in roots)
    ):
        head = [np.asarray(infos[key], dtype=np.float64) for key in roots]
        qpos = np.column_stack([*head, obs[:, : nq - skip]])
        return qpos, np.asarray(obs[:, nq - skip : width], dtype=np.float64)
    if not required:
        return None
    observed = (
        ""
        if width is None
        else f", or observations beginning with qpos[{skip}:] and qvel "
        f"({width} values){' with infos ' + ' and '.join(map(repr, roots)) if roots else ''}"
    )
    shape = getattr(obs, "shape", type(obs).__name__)
    raise CoilError(
        f"Minari dataset {dataset_id!r}, episode {ep.id}: rebuilding {base.robot.name}'s "
        f"features needs its state: infos 'qpos' ({nq} values) and 'qvel' ({nv}){observed}; "
        f"it has observations of shape {shape} and infos {sorted(infos)}"
    )
