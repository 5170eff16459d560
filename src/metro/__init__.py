"""metro: metrology of 6-DOF parallel robots (6-UPS Stewart platforms).

Every part of metro is imported under this one name (``metro.metrology``,
``metro.kinematics``, ``metro.cli`` ...), so a user's own ``models.py`` or ``cli.py``
beside their script can never shadow metro's internals.

The subpackages are the repository's top-level folders (``kinematics/``,
``metrology/`` ...); ``src/metro/`` links each of them under this package, so an
editable install, a wheel and static tools (mypy, IDEs) all see the one tree
``metro.*`` (docs/architecture.md, "Packaging").
"""
