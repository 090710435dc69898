"""Packaging: pyproject.toml holds the metadata and the data layout; this file only lists the
packages.

assets/ and scenarios/ stay top-level folders of the repository and ship inside the package as
fptfc_mj/assets and fptfc_mj/scenarios (``tool.setuptools.package-dir`` maps them). A mapped
package must be named in ``packages``, which pyproject's ``packages.find`` cannot extend, so
the list is made here: every package under fptfc_mj/ plus the two mapped data packages.
"""

from setuptools import find_packages, setup

setup(packages=[*find_packages(include=["fptfc_mj", "fptfc_mj.*"]),
                "fptfc_mj.assets", "fptfc_mj.scenarios"])
