"""The ``metro`` command line: thin commands over the library packages."""
