"""What ``metro dcc`` and ``metro report`` share about the DCC: signing options, the missing-fields line."""

from __future__ import annotations

import click

# required DCC fields that no `metro annotate` option sets: what to do instead
_NOT_ANNOTATED = {"results": "no ISO 9283 characteristic was computed (nothing to certify)"}


def missing_line(fields: tuple[str, ...], out: str = "") -> str:
    """Return the one line saying why no DCC was written: each missing field and its annotate option."""
    from metro.workflows import ANNOTATION_FIELDS

    # each annotation field is set by the `metro annotate` option of its name
    # (tests/test_annotate_output.py checks that every field has one)
    words = {f: what for f, (what, _) in ANNOTATION_FIELDS.items()}
    parts = [_NOT_ANNOTATED.get(f) or f"{words.get(f, f.replace('_', ' '))} (--{f.replace('_', '-')})"
             for f in fields]
    where = f" {out}" if out else ""
    return (f"no DCC{where} written: not stated: {', '.join(parts)}; set them with `metro annotate`")


def sign_options(command: click.Command) -> click.Command:
    """Add ``--sign KEY.pem --cert CERT.pem`` to a command."""
    command = click.option("--cert", "cert", type=click.Path(exists=True, dir_okay=False), metavar="CERT.pem",
                           help="The signer's X.509 certificate (PEM), with --sign.")(command)
    return click.option("--sign", "key", type=click.Path(exists=True, dir_okay=False), metavar="KEY.pem",
                        help="Sign the DCC with this private key (PEM; enveloped XML signature).")(command)


def check_sign(key: str | None, cert: str | None) -> None:
    """Refuse ``--sign`` without ``--cert`` and the reverse; check both files before any work."""
    if (key is None) != (cert is None):
        raise click.UsageError("--sign and --cert go together (the private key and its certificate)")
    if key is not None:
        from metro import reports

        reports.check_signing(key, cert)
