"""``metro sample-data``: copy the shipped sample files to a folder of yours."""

from __future__ import annotations

import click


@click.command("sample-data", epilog="Examples:\n\n\b\n  metro sample-data sample_data\n"
               "  metro sample-data ~/metro-samples")
@click.argument("dest", type=click.Path(file_okay=False))
def sample_data(dest: str) -> None:
    """Copy metro's sample robot, errors, layouts, specification, exports and demo campaign to DEST.

    DEST must be a new or empty folder. From an installed copy of metro (no source
    checkout), `metro sample-data sample_data` in a working folder gives the files the
    README's CLI tour names, at the same paths.
    """
    from metro import workflows  # the CLI's convention: `metro --help` imports no command's work

    copy = workflows.copy_sample_data(dest)
    click.echo(f"copied {copy.files} files ({copy.size_bytes / 1e6:.1f} MB) to {copy.folder}: "
               + ", ".join(copy.entries))
