"""Names of a package loaded from a heavy submodule on first use (PEP 562): the one mechanism.

metro imports its heavy optional libraries only where a command needs them. Three packages
use this (docs/architecture.md, "Start-up"): :mod:`models` loads torch with the network,
training and checkpoint names; :mod:`metrology` loads pandas with the readers and writers
(``metrology._io``); :mod:`kinematics` loads scipy's optimiser with the calibration names.
Everything else is imported at module top as usual.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Iterable, Mapping


def lazy_exports(package: str, names: Mapping[str, str], fallback: str | None = None,
                 listed: Iterable[str] = ()) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """Return a package's module ``__getattr__`` and ``__dir__`` that load names on first use.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    names : mapping of str to str
        Name -> relative module that defines it (``{"train": "._train"}``).
    fallback : str, optional
        Relative module asked for any other name (``"._io"``); None: only ``names``.
    listed : iterable of str
        Further names for ``dir()`` (the fallback module's public names).

    Returns
    -------
    __getattr__, __dir__ : callable
        Assign both at the package's top level. A loaded name is stored in the package,
        so the module is imported once and later look-ups are plain attribute reads.

    Examples
    --------
    >>> getattr_, dir_ = lazy_exports("json", {"JSONDecoder": ".decoder"})
    >>> getattr_("JSONDecoder").__name__
    'JSONDecoder'
    """
    listed = tuple(listed)

    def __getattr__(name: str) -> object:  # noqa: N807 - the PEP 562 hook
        module = names.get(name, fallback)
        if module is None or name.startswith("__"):
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        try:
            value = getattr(importlib.import_module(module, package), name)
        except AttributeError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:  # noqa: N807 - the PEP 562 hook
        return sorted(set(vars(sys.modules[package])) | set(names) | set(listed))

    return __getattr__, __dir__
