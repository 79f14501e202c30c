"""The one locator of the package's data files (configuration YAMLs, URDFs).

Installed (pip into a venv, ``colcon build``), the data lives in the package's share directory
``<prefix>/share/modal_jump/{config,urdf}`` (``setup.py`` ``data_files``).  In a development
checkout it lives in the source tree (``config/``, ``modal_jump/urdf/``), so edits take effect
without re-installing.  Every module that needs such a file asks here::

    from modal_jump.core.package_data import config_path, urdf_path
    config_path('hopper_control.yaml')     # -> Path
    urdf_path('quadruped.urdf')            # -> Path

Search order
------------
1. Development checkout: this module lies in ``<root>/modal_jump/core/`` and ``<root>`` holds
   ``setup.py``, ``config/`` and a ``package.xml`` naming ``modal_jump``.  Only the source
   tree is searched then (an installed copy elsewhere may be stale).
2. Installed: the share directory of the prefix this copy of the module is installed under
   (``<prefix>/lib/pythonX.Y/site-packages/modal_jump/core/`` -> ``<prefix>/share/modal_jump``),
   the ament index (``ament_index_python.get_package_share_directory``, which reads
   ``AMENT_PREFIX_PATH``), ``<sys.prefix>/share/modal_jump`` and each
   ``AMENT_PREFIX_PATH`` entry; the first directory that holds the file wins.

A missing file raises :class:`~modal_jump.core.config.ConfigError` naming every directory
looked in.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

from modal_jump.core.config import ConfigError

__all__ = ['PACKAGE', 'KINDS', 'config_path', 'urdf_path', 'data_path', 'search_dirs',
           'checkout_root', 'installed_share_dirs']

PACKAGE = 'modal_jump'

#: kind of data -> (directory under share/modal_jump, directory in the source tree);
#: mirrors the ``data_files`` of setup.py
KINDS = {'config': ('config', 'config'), 'urdf': ('urdf', 'modal_jump/urdf')}

_HERE = Path(__file__).resolve()


def checkout_root(module_file: str | os.PathLike = _HERE) -> Path | None:
    """The root of the development checkout ``module_file`` lies in, else None.

    A checkout is recognised by the repository layout around the module: ``<root>/modal_jump/
    core/package_data.py`` with ``<root>/setup.py``, ``<root>/config/`` and ``<root>/package.xml``
    declaring ``<name>modal_jump</name>``.  An installed copy (``site-packages/modal_jump``)
    has none of these next to it.
    """
    root = Path(module_file).resolve().parents[2]
    xml = root / 'package.xml'
    if not ((root / 'setup.py').is_file() and (root / 'config').is_dir() and xml.is_file()):
        return None
    try:
        text = xml.read_text(encoding='utf-8')
    except OSError:
        return None
    return root if f'<name>{PACKAGE}</name>' in text else None


def installed_share_dirs(module_file: str | os.PathLike = _HERE) -> list[Path]:
    """Candidate ``share/modal_jump`` directories of an installed package, most specific first.

    The prefix of this very copy (an ancestor of ``module_file`` with
    ``share/modal_jump/package.xml``), the ament index, ``sys.prefix`` and the
    ``AMENT_PREFIX_PATH`` entries; duplicates removed, existence not required.
    """
    dirs = []
    for parent in list(Path(module_file).resolve().parents)[2:7]:
        if (parent / 'share' / PACKAGE / 'package.xml').is_file():
            dirs.append(parent / 'share' / PACKAGE)
            break
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        pass
    else:
        try:
            dirs.append(Path(get_package_share_directory(PACKAGE, print_warning=False)))
        except (LookupError, OSError, ValueError):
            pass        # not in the ament index, or AMENT_PREFIX_PATH unset
    dirs.append(Path(sys.prefix) / 'share' / PACKAGE)
    dirs += [Path(p) / 'share' / PACKAGE
             for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    out = []
    for d in dirs:
        if d not in out:
            out.append(d)
    return out


def search_dirs(kind: str) -> list[Path]:
    """Directories searched for data of ``kind`` (``'config'`` or ``'urdf'``), in order."""
    if kind not in KINDS:
        raise ConfigError(f'{kind}: unknown kind of package data (known: {", ".join(KINDS)})')
    share_sub, source_sub = KINDS[kind]
    root = checkout_root()
    if root is not None:
        return [root / source_sub]
    return [d / share_sub for d in installed_share_dirs()]


def data_path(kind: str, name: str) -> Path:
    """The packaged file ``name`` of ``kind`` (``'config'`` or ``'urdf'``).

    Raises
    ------
    ConfigError
        If no searched directory holds it; the message names every directory looked in.
    """
    dirs = search_dirs(kind)
    for d in dirs:
        if (d / name).is_file():
            return d / name
    raise ConfigError(f'{name}: packaged {kind} file not found (looked in '
                      f'{", ".join(str(d) for d in dirs)})')


def config_path(name: str) -> Path:
    """The packaged configuration file ``name``, e.g. ``config_path('robot_hopper.yaml')``."""
    return data_path('config', name)


def urdf_path(name: str) -> Path:
    """The packaged URDF ``name``, e.g. ``urdf_path('quadruped.urdf')``."""
    return data_path('urdf', name)
