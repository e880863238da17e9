"""constraints.txt holds every install to exact versions: it must pin each declared dependency, within the
range pyproject.toml declares (a stale pin after a range change would make `make` fail to resolve)."""

import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]


def pins() -> dict[str, Version]:
    out = {}
    for n, line in enumerate((ROOT / "constraints.txt").read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        name, sep, version = line.partition("==")
        assert sep and version, f"constraints.txt:{n}: {line!r} is not an exact pin (name==version)"
        out[canonicalize_name(name)] = Version(version)
    return out


def test_every_declared_dependency_is_pinned_within_its_declared_range():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]
    declared = [Requirement(r) for r in project["dependencies"] + extras["test"] + extras["postgres"]]
    pinned = pins()
    missing = [str(r) for r in declared if canonicalize_name(r.name) not in pinned]
    assert not missing, f"constraints.txt pins none of {missing}: run `make constraints`"
    outside = [f"{r} (pinned {pinned[canonicalize_name(r.name)]})" for r in declared
               if not r.specifier.contains(pinned[canonicalize_name(r.name)], prereleases=True)]
    assert not outside, f"constraints.txt pins outside pyproject's ranges: {outside}"


def test_torch_is_pinned_to_the_cpu_build_the_makefile_installs():
    # `make` installs torch==2.13.0 (the CPU build on these machines' disk) first; the pin must be the same one.
    makefile = (ROOT / "Makefile").read_text()
    torch = pins()["torch"]
    assert f"torch=={torch}" in makefile, f"constraints.txt pins torch {torch}, the Makefile installs another"
