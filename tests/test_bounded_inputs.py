"""Input whose size or shape would be discovered only while it is expanded is refused first.

Every case runs in a forked child of ``bounded_worker.py``, a process under ``RLIMIT_AS`` 2 GiB,
killed after 10 s: it must end in exit 2 and one line (nothing else on stdout or stderr), within
both caps, with no run directory created. The peak RSS of each child is recorded (it includes the
~100 MiB of imported coil a child inherits).
"""

from __future__ import annotations

import json
import resource
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from coil.demos.format import Demonstrations
from coil.envs import make

ROOT = Path(__file__).resolve().parents[1]
WORKER = Path(__file__).with_name("bounded_worker.py")
LIMIT_AS = 2 << 30
WALKER = ROOT / "examples" / "walker"


class Box:
    """The worker process: ``read(kind, arg)`` → (status, output lines, its answer)."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir, self.count = log_dir, 0
        self.proc = subprocess.Popen(
            [sys.executable, str(WORKER)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_AS, (LIMIT_AS, LIMIT_AS)),
        )

    def read(self, kind: str, arg: object) -> tuple[object, list[str], dict]:
        self.count += 1
        log = self.log_dir / f"{self.count}.log"
        request = {"kind": kind, "arg": [str(a) for a in arg] if kind == "cli" else str(arg)}
        self.proc.stdin.write(json.dumps({**request, "log": str(log)}) + "\n")
        self.proc.stdin.flush()
        answer = json.loads(self.proc.stdout.readline())
        lines = [line for line in log.read_text(errors="replace").splitlines() if line.strip()]
        return answer["status"], lines, answer

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=30)


@pytest.fixture(scope="module")
def box(tmp_path_factory):
    b = Box(tmp_path_factory.mktemp("bounded_logs"))
    yield b
    b.close()


def refused(box: Box, kind: str, arg: object, *fragments: str) -> str:
    """``arg`` read in the box: exit 2, exactly one line holding ``fragments``, within the caps."""
    status, lines, answer = box.read(kind, arg)
    assert answer["limit_as"] == LIMIT_AS and answer["cap_s"] == 10.0
    assert status == 2 and len(lines) == 1, (status, lines[-5:])
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    assert len(lines[0]) <= 1100
    assert answer["peak_rss_kib"] < LIMIT_AS // 1024
    return lines[0]


def train(tmp_path: Path, *extra: object) -> list[object]:
    return ["train", "--out", tmp_path / "run", "--no-progress", *extra]


# ------------------------------------------------------------------------------ nesting
DEEP = 10_000
DEEP_FILES = {
    "deep.json": '{"sac": {"hidden_sizes": ' + "[" * DEEP + "]" * DEEP + "}}",
    "deep.yaml": "sac:\n  hidden_sizes: " + "[" * DEEP + "]" * DEEP + "\n",
    "deep.toml": "[sac]\nhidden_sizes = " + "[" * DEEP + "]" * DEEP + "\n",
    "block.yaml": "".join(" " * i + f"k{i}:\n" for i in range(800)) + " " * 800 + "1\n",
}


@pytest.mark.parametrize("name", sorted(DEEP_FILES))
def test_a_config_nested_10000_deep_is_one_line(box, tmp_path, name):
    path = tmp_path / name
    path.write_text(DEEP_FILES[name])
    refused(box, "cli", train(tmp_path, "--config", path), name, "nested deeper than 32")
    assert not (tmp_path / "run").exists()


def test_a_body_file_nested_10000_deep_is_one_line(box, tmp_path):
    body = tmp_path / "walker.toml"
    text = (WALKER / "walker.toml").read_text()
    body.write_text(text + "\n[imitation]\nmarkers = " + "[" * DEEP + "]" * DEEP + "\n")
    refused(box, "body", body, "walker.toml", "nested deeper than 32")


def test_dotted_keys_nested_deep_are_one_line(box, tmp_path):
    path = tmp_path / "dotted.toml"
    path.write_text("[" + ".".join(["a"] * 5000) + "]\nx = 1\n")
    refused(box, "config", path, "dotted.toml", "nested deeper than 32")


# ------------------------------------------------------------------------------ YAML aliases
BOMB = "a: &a [lol, lol, lol, lol, lol, lol, lol, lol, lol]\n" + "".join(
    f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join(['*' + chr(97 + i)] * 9)}]\n" for i in range(8)
)


def test_a_yaml_alias_bomb_is_refused_before_it_expands(box, tmp_path):
    path = tmp_path / "bomb.yaml"
    path.write_text(BOMB)
    assert len(BOMB) < 1024
    line = refused(box, "cli", train(tmp_path, "--config", path), "bomb.yaml", "aliases")
    assert "lol" not in line
    assert not (tmp_path / "run").exists()


def test_an_alias_in_a_set_value_is_refused(box, tmp_path):
    value = "sac.hidden_sizes=[&a 16, *a]"
    refused(box, "cli", train(tmp_path, "--set", value), "sac.hidden_sizes", "aliases")


# ------------------------------------------------------------------------------ archives
def _npy_header(shape: tuple[int, ...], descr: str = "<f8") -> bytes:
    import io

    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buf, {"descr": descr, "fortran_order": False, "shape": shape}
    )
    return buf.getvalue()


def _zip(members: dict[str, tuple[bytes, int, bytes]]) -> bytes:
    """A zip of deflated members ``name: (header, zeros after it, compressed stream)``, built by
    hand so a member can declare gigabytes without the test making them (a member with zeros
    has no right CRC: a reader that gets as far as checking it has inflated everything)."""
    local, central = b"", b""
    for name, (header, zeros, stream) in members.items():
        encoded, size, offset = name.encode(), len(header) + zeros, len(local)
        crc = 0 if zeros else zlib.crc32(header)
        common = struct.pack("<HHHHIII", 0, 8, 0, 0, crc, len(stream), size)
        local += b"PK\x03\x04" + struct.pack("<H", 20) + common
        local += struct.pack("<HH", len(encoded), 0) + encoded + stream
        central += b"PK\x01\x02" + struct.pack("<HH", 20, 20) + common
        central += struct.pack("<HHHHHII", len(encoded), 0, 0, 0, 0, 0, offset) + encoded
    count = len(members)
    end = struct.pack("<4sHHHHIIH", b"PK\x05\x06", 0, 0, count, count, len(central), len(local), 0)
    return local + central + end


def _deflated_zeros(header: bytes, zeros: int) -> bytes:
    """A deflate stream of ``header`` then ``zeros`` zero bytes, made in blocks (fast)."""
    block = 64 << 20
    pack = zlib.compressobj(9, zlib.DEFLATED, -15)
    first = pack.compress(header) + pack.flush(zlib.Z_FULL_FLUSH)
    repeated = pack.compress(bytes(block)) + pack.flush(zlib.Z_FULL_FLUSH)
    out = [first, repeated * (zeros // block)]
    out.append(pack.compress(bytes(zeros % block)) + pack.flush(zlib.Z_FINISH))
    return b"".join(out)


def zip_bomb(path: Path, columns: dict[str, int], metadata: dict | None = None) -> Path:
    """An ``.npz`` whose float64 members inflate to ``columns[name]`` bytes each."""
    members = {}
    if metadata is not None:
        text = np.array(json.dumps(metadata))
        raw = _npy_header(text.shape, text.dtype.str) + text.tobytes()
        members["metadata.npy"] = (raw, 0, zlib.compress(raw)[2:-4])
    for name, size in columns.items():
        frames = size // 8
        header = _npy_header((frames,) if metadata is None else (frames // 17, 17))
        zeros = (frames // 17) * 17 * 8 if metadata is not None else frames * 8
        members[f"{name}.npy"] = (header, zeros, _deflated_zeros(header, zeros))
    path.write_bytes(_zip(members))
    return path


def test_a_demonstrations_zip_bomb_is_refused_from_its_directory(box, tmp_path):
    frames = (2 << 30) // 8 // 17  # what the member's header says, and the metadata
    names = [f"f{i}" for i in range(17)]
    meta = {"format": "coil-demonstrations", "format_version": 1, "dt": 0.05,
            "feature_names": names, "episode_lengths": [frames]}  # fmt: skip
    bomb = zip_bomb(tmp_path / "bomb.npz", {"episode_000": 2 << 30}, meta)
    assert bomb.stat().st_size < 4 << 20
    refused(box, "cli", train(tmp_path, "--demos", bomb), "bomb.npz", "COIL_MAX_NPZ_BYTES")
    assert not (tmp_path / "run").exists()


def test_a_joint_file_zip_bomb_is_refused_from_its_directory(box, tmp_path):
    bomb = zip_bomb(tmp_path / "bomb.npz", {"rootx": 2 << 30})
    out = tmp_path / "o.npz"
    argv = ["demos", "import-qpos", bomb, "--robot", "cheetah3", "-o", out]
    refused(box, "cli", argv, "bomb.npz", "COIL_MAX_NPZ_BYTES")
    assert not out.exists()


def test_a_member_whose_header_lies_about_its_shape_is_refused(box, tmp_path):
    demos = tmp_path / "ok.npz"
    Demonstrations([np.zeros((5, 2))], ("a", "b"), 0.05).save(demos)
    import zipfile

    with zipfile.ZipFile(demos) as z:
        files = {n: z.read(n) for n in z.namelist()}
    forged = tmp_path / "forged.npz"
    with zipfile.ZipFile(forged, "w", zipfile.ZIP_DEFLATED) as z:
        for name, raw in files.items():
            if name == "episode_000.npy":
                raw = _npy_header((10**9, 2)) + raw[128:]
            z.writestr(name, raw)
    refused(box, "demos", forged, "forged.npz", "episode_000", "header says")


def _ok_csv(path: Path) -> Path:
    from coil.demos.qpos import robot_joints

    model = make("cheetah3").unwrapped.model
    names = [c for joint in robot_joints(model) for c in joint.columns]
    rows = [",".join(names)] + [",".join(["0.1"] * len(names))] * 3
    path.write_text("\n".join(rows) + "\n")
    return path


def test_import_qpos_at_a_micro_fps_is_refused_before_resampling(box, tmp_path):
    ok = _ok_csv(tmp_path / "ok.csv")
    out = tmp_path / "o.npz"
    argv = ["demos", "import-qpos", ok, "--robot", "cheetah3", "--fps", "1e-6", "-o", out]
    refused(box, "cli", argv, "ok.csv", "COIL_MAX_FRAMES")
    assert not out.exists()


# ------------------------------------------------------------------------------ settings
@pytest.mark.parametrize(
    ("value", "fragments"),
    [
        ("sac.hidden_sizes=[100000,100000]", ["sac.hidden_sizes", "each in [1, 8192]"]),
        ("threads=100000", ["threads = 100000", "the cores here"]),
        ("sac.num_threads=100000", ["sac.num_threads = 100000", "the cores here"]),
    ],
)
def test_settings_with_physical_sense_are_bounded(box, tmp_path, value, fragments):
    refused(box, "cli", train(tmp_path, "--set", value), *fragments)
    assert not (tmp_path / "run").exists()


def test_a_rewarders_network_widths_are_bounded(box, tmp_path):
    argv = train(tmp_path, "--method", "sail", "--set", "sail.hidden=[100000,100000]")
    refused(box, "cli", argv, "sail.hidden", "each in [1, 8192]")
    assert not (tmp_path / "run").exists()


def _walker_copy(tmp_path: Path, old: str, new: str) -> Path:
    body = tmp_path / "walker.toml"
    text = (WALKER / "walker.toml").read_text()
    assert old in text
    body.write_text(text.replace(old, new, 1))
    return body


def test_an_infinite_body_bound_is_refused(box, tmp_path):
    body = _walker_copy(tmp_path, "bounds = [0.225, 0.675]", "bounds = [0.225, inf]")
    refused(box, "body", body, "walker.toml", "parameters.thigh_right.bounds", "finite")
    argv = ["rollout", "--body", body, "--morphology", "thigh_right=1e10", "--steps", "2"]
    refused(box, "cli", argv, "walker.toml", "finite")


def test_a_huge_frame_skip_is_refused(box, tmp_path):
    body = _walker_copy(tmp_path, "frame_skip = 4", "frame_skip = 1000000000000")
    refused(box, "body", body, "walker.toml", "frame_skip", "[1, 1000]")


def test_a_morphology_outside_finite_bounds_is_one_line(box, tmp_path):
    argv = ["rollout", "--body", WALKER / "walker.toml", "--morphology", "thigh_right=1e10"]
    refused(box, "cli", [*argv, "--steps", "2"], "thigh_right", "outside its bounds")


@pytest.mark.parametrize("command", ["import-qpos", "import"])
def test_an_unknown_robot_is_one_line(box, tmp_path, command):
    source = _ok_csv(tmp_path / "ok.csv") if command == "import-qpos" else "coil/none-v0"
    argv = ["demos", command, source, "--robot", "bogus", "-o", tmp_path / "o.npz"]
    refused(box, "cli", argv, "unknown robot 'bogus'", "cheetah3")


# ------------------------------------------------------------------------------ values
def test_a_duplicate_key_is_refused_naming_it(box, tmp_path):
    path = tmp_path / "dup.json"
    path.write_text('{"seed": 1, "seed": 2}')
    refused(box, "cli", train(tmp_path, "--config", path), "dup.json", "'seed' is given twice")
    yaml_path = tmp_path / "dup.yaml"
    yaml_path.write_text("seed: 1\nseed: 2\n")
    refused(box, "config", yaml_path, "dup.yaml", "'seed' is given twice")
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("suffix", [".json", ".yaml", ".toml"])
def test_a_5000_digit_integer_names_the_file_and_key(box, tmp_path, suffix):
    path = tmp_path / f"big{suffix}"
    digits = "7" * 5000
    path.write_text(
        {
            ".json": f'{{"seed": {digits}}}',
            ".yaml": f"seed: {digits}\n",
            ".toml": f"seed = {digits}\n",
        }[suffix]
    )
    refused(box, "cli", train(tmp_path, "--config", path), f"big{suffix}", "seed", "5,000 digits")


def test_a_manifest_and_demo_metadata_are_read_within_bounds(box, tmp_path):
    manifest = tmp_path / "manifest.json"
    manifest.write_text('{"files": {}, "files": {}}')
    refused(box, "manifest", manifest, "manifest.json", "given twice")
    manifest.write_text("[" * DEEP + "]" * DEEP)
    refused(box, "manifest", manifest, "manifest.json", "nested deeper")
    demos = tmp_path / "deep.npz"
    meta = np.array('{"format": "coil-demonstrations", "x": ' + "[" * DEEP + "]" * DEEP + "}")
    np.savez(demos, metadata=meta)
    refused(box, "demos", demos, "deep.npz", "metadata", "nested deeper")


# ------------------------------------------------------------------------------ fuzz
SCALARS = (
    st.none()
    | st.booleans()
    | st.integers()
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=12)
)
TREES = st.recursive(
    SCALARS,
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=16,
)


@st.composite
def hostile_text(draw) -> str:
    """A settings text made to be expanded: deep, aliased, huge numbers, keys twice, garbage."""
    kind = draw(st.sampled_from(["deep", "bomb", "digits", "twice", "tree", "huge", "garbage"]))
    if kind == "huge":
        return json.dumps({"task": "x" * draw(st.integers(1 << 19, 3 << 20))})
    if kind == "deep":
        depth = draw(st.integers(1, 20_000))
        opening = draw(st.sampled_from(["[", '{"a":', "- "]))
        closing = {"[": "]", '{"a":': "}", "- ": ""}[opening]
        return opening * depth + "1" + closing * depth
    if kind == "bomb":
        width, levels = draw(st.integers(2, 12)), draw(st.integers(1, 12))
        lines = ["a0: &a0 [x]"]
        lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]" for i in range(1, levels)]
        return "\n".join(lines) + "\n"
    if kind == "digits":
        return '{"seed": ' + "9" * draw(st.integers(1, 8000)) + "}"
    if kind == "twice":
        key = draw(st.text(min_size=1, max_size=8).map(json.dumps))
        return "{" + f"{key}: 1, {key}: 2" + "}"
    if kind == "tree":
        return json.dumps(draw(TREES))
    return draw(st.text(max_size=300))


def _write(tmp: Path, kind: str, text: str, n: int) -> tuple[str, Path]:
    """``text`` as a file for reader ``kind``."""
    if kind == "zip":
        size = 8 * 17 * (len(text) % 7 + 1) * (1 << (len(text) % 21))  # 136 B to 1 GB a member
        meta = {"format": "coil-demonstrations", "format_version": 1, "dt": 0.05,
                "feature_names": [f"f{i}" for i in range(17)],
                "episode_lengths": [size // 8 // 17]}  # fmt: skip
        return "demos", zip_bomb(tmp / f"z{n}.npz", {"episode_000": size}, meta)
    if kind == "demos":
        path = tmp / f"d{n}.npz"
        np.savez(path, metadata=np.array(text), episode_000=np.zeros((3, 2)))
        return "demos", path
    if kind == "qpos":
        path = tmp / f"q{n}.csv"
        path.write_text(text)
        return "qpos", path
    suffix = {"json": ".json", "yaml": ".yaml", "toml": ".toml", "body": ".toml"}.get(kind, ".json")
    path = tmp / f"{kind}{n}{suffix}"
    path.write_text(text)
    return {"json": "config", "yaml": "config", "toml": "config"}.get(kind, kind), path


@settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(
    kind=st.sampled_from(["json", "yaml", "toml", "body", "manifest", "demos", "zip", "qpos"]),
    text=hostile_text(),
)
def test_every_reader_ends_in_exit_0_or_one_line(box, fuzz_dir, kind, text):
    fuzz_dir.count += 1
    reader, path = _write(fuzz_dir.path, kind, text, fuzz_dir.count)
    status, lines, answer = box.read(reader, path)
    assert answer["limit_as"] == LIMIT_AS and answer["cap_s"] == 10.0
    assert status in (0, 2), (reader, text[:200], status, lines[-8:])
    if status == 2:
        assert len(lines) == 1 and len(lines[0]) <= 1100, (reader, text[:200], lines[-8:])


def test_valid_inputs_are_read(box, tmp_path):
    config = tmp_path / "ok.yaml"
    config.write_text("seed: 3\nsac:\n  hidden_sizes: [16, 16]\n")
    assert box.read("config", config)[0] == 0
    demos = tmp_path / "ok.npz"
    Demonstrations([np.zeros((5, 2))], ("a", "b"), 0.05).save(demos)
    assert box.read("demos", demos)[0] == 0
    assert box.read("body", WALKER / "walker.toml")[0] == 0
    assert box.read("qpos", _ok_csv(tmp_path / "ok.csv"))[0] == 0


class _FuzzDir:
    def __init__(self, path: Path) -> None:
        self.path, self.count = path, 0


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory) -> _FuzzDir:
    return _FuzzDir(tmp_path_factory.mktemp("fuzz"))
