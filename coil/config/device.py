"""Whether a torch device named in the settings exists on this machine, and the one place
that sets torch's thread count."""

from __future__ import annotations

import torch

from coil.errors import ConfigError


def check_device(device: str, name: str = "device") -> str:
    """``device`` if torch knows it and this machine has it, else one line naming ``name``
    (a setting, or an option such as ``--device``)."""
    allowed = "cpu, cuda or cuda:N (with a CUDA GPU), mps (Apple GPU)"
    what = f"{name} {device}" if name.startswith("--") else f"{name} = {device!r}"
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError):
        raise ConfigError(f"{what} is not a device; expected {allowed}") from None
    if dev.type == "cpu":
        return device
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            build = f"CUDA {torch.version.cuda}" if torch.version.cuda else "a CPU-only build"
            raise ConfigError(
                f"{what}, but CUDA is not available on this machine (torch "
                f"{torch.__version__}, {build}); use cpu"
            )
        count = torch.cuda.device_count()
        if dev.index is not None and dev.index >= count:
            raise ConfigError(f"{what}, but this machine has {count} CUDA device(s)")
        return device
    if dev.type == "mps":
        if not torch.backends.mps.is_available():
            raise ConfigError(f"{what}, but MPS is not available on this machine")
        return device
    raise ConfigError(f"{what} is not supported; expected {allowed}")


def apply_threads(threads: int | None) -> None:
    """Set this process's torch intra-op threads to ``threads`` (None: leave them as they are).

    The count is process-wide, so only entry points call this (the ``coil`` commands, a sweep
    worker, :meth:`coil.train.loop.CoImitation.run`, :func:`coil.train.expert.train_expert`):
    a library object never changes the threads of the program that built it."""
    if threads is not None:
        torch.set_num_threads(threads)
