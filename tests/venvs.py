"""Fresh virtual environments for the third-party install tests, without downloads: the new venv
chains this project's venv (its ``.pth`` files too, for the editable installs) so retargetkit,
pip and setuptools import, while what is pip-installed into it stays there."""

from __future__ import annotations

import site
import subprocess
import sys
from pathlib import Path


def chained_venv(venv: Path) -> Path:
    """Create ``venv`` (``--system-site-packages``, no pip of its own) and return its python."""
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", str(venv)],
                   check=True, capture_output=True, timeout=120)
    python = venv / "bin" / "python"
    site_dir = Path(subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True, capture_output=True, text=True).stdout.strip())
    # the project's own venv is not a system site: chain it
    parent_sites = [p for p in site.getsitepackages() if Path(p).is_dir()]
    (site_dir / "_parent_venv.pth").write_text("".join(f"import site; site.addsitedir({p!r})\n" for p in parent_sites))
    return python


def plugin_pyproject(name: str, package: str, entry_point: str, version: str = "0.0.1") -> str:
    """The ``pyproject.toml`` of a one-package setuptools distribution ``name`` that depends on retargetkit
    and names ``package`` as the retargetkit entry point ``entry_point``."""
    return f"""\
[build-system]
requires = ["setuptools>=61"]
build-backend = "setuptools.build_meta"

[project]
name = "{name}"
version = "{version}"
dependencies = ["retargetkit"]

[project.entry-points.retargetkit]
{entry_point} = "{package}"

[tool.setuptools]
packages = ["{package}"]
"""


def write_distribution(root: Path, pyproject: str, package: str, module: str) -> Path:
    """A one-package distribution folder: ``pyproject.toml`` and ``package/__init__.py``."""
    (root / package).mkdir(parents=True)
    (root / "pyproject.toml").write_text(pyproject)
    (root / package / "__init__.py").write_text(module)
    return root
