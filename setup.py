"""Package discovery for the one `dynid` namespace (metadata lives in pyproject.toml).

The top-level folders `cli/`, `pipeline/` and `trajectories/` install as `dynid.cli`,
`dynid.pipeline` and `dynid.trajectories`; the folder `dynid/` is the root package itself (only
`__main__`, for ``python -m dynid``). pyproject's static `packages.find` cannot add the
`dynid.` prefix, so every sub-package found under the three folders is listed here; a new
sub-package needs no edit anywhere.
"""

from setuptools import find_packages, setup

ROOTS = ("cli", "pipeline", "trajectories")

packages = [
    f"dynid.{name}"
    for name in find_packages(include=[f"{root}*" for root in ROOTS])
    if name.split(".")[0] in ROOTS
]
package_dir = {f"dynid.{root}": root for root in ROOTS}
package_dir["dynid"] = "dynid"
setup(packages=["dynid", *packages], package_dir=package_dir)
