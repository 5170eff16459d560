"""Regenerate docs/cli.md from the commands' --help texts (``make docs``)."""

from pathlib import Path

from metro.cli._docs import cli_reference

TARGET = Path(__file__).resolve().parent.parent / "docs" / "cli.md"


def main() -> None:
    TARGET.write_text(cli_reference(), encoding="utf-8")
    print(f"wrote {TARGET}")


if __name__ == "__main__":
    main()
