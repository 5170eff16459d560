"""``--device auto|cpu|cuda``: train, evaluate, compensate and reproduce prediction."""

from __future__ import annotations

import click

DEVICES = ("auto", "cpu", "cuda")

device_option = click.option(
    "--device", type=click.Choice(DEVICES), default="auto", show_default=True,
    help="Where the network trains or predicts: auto = a CUDA GPU when there is one, else the CPU.")


def checked_device(device: str) -> str:
    """Refuse ``cuda`` without a CUDA device in one line, before any work starts.

    Parameters
    ----------
    device : str

    Returns
    -------
    str
        The device name, unchanged.
    """
    from metro import models

    try:
        models.resolve_device(device)
    except models.ModelError as exc:
        reason = str(exc).removeprefix(f"device {device!r}: ")
        raise click.ClickException(f"--device {device}: {reason}") from None
    return device
