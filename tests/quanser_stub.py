"""A Quanser Python package whose C libraries are missing, for the tests of the install message.

Quanser's wrapper loads its C libraries (``quanser_runtime``, ``hil``) with cffi when
``quanser.hardware`` is imported; without the SDK's runtime that import raises
``OSError``.  :func:`write_package_without_runtime` writes a package that does the same.
"""

from pathlib import Path

MESSAGE = "cannot load library 'quanser_runtime': quanser_runtime: cannot open shared object file: No such file"


def write_package_without_runtime(root: Path) -> Path:
    """``root/quanser/hardware/__init__.py`` raising cffi's OSError at import; returns ``root``."""
    hw = root / "quanser" / "hardware"
    hw.mkdir(parents=True)
    (root / "quanser" / "__init__.py").write_text("")
    (hw / "__init__.py").write_text(f"raise OSError({MESSAGE!r})\n")
    return root
