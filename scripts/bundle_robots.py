"""Write the bundled robots' URDFs from example-robot-data (run by hand, not at build time).

robotmpc ships the Franka Panda's and the UR5's URDFs so that a plain install
controls them with nothing fetched. They come from the `example-robot-data`
wheel (BSD-2-Clause; the Panda's description is Apache-2.0 from franka_ros,
the UR5's BSD from ros-industrial), with the ``<visual>``, ``<collision>``,
``<gazebo>`` and ``<transmission>`` elements removed: the dynamics need only
the joints and the inertials, and the meshes they point to are not shipped.
Everything else is kept as it is, and a comment at the top names the source
file and its SHA-256, which `tests/test_robots.py` checks against the
installed package when it is present.

Usage: ``python scripts/bundle_robots.py`` (needs ``pip install example-robot-data``).
"""

from __future__ import annotations

import hashlib
import sysconfig
from importlib.metadata import version
from pathlib import Path

from lxml import etree

OUT = Path(__file__).resolve().parents[1] / "robotmpc" / "robots" / "data"
SOURCES = {
    "panda": "panda_description/urdf/panda.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
}
DROPPED = ("visual", "collision", "gazebo", "transmission")


def robots_root() -> Path:
    return Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"


def strip(source: Path) -> bytes:
    tree = etree.parse(str(source), etree.XMLParser(remove_comments=True, remove_blank_text=True))
    for tag in DROPPED:
        for element in tree.getroot().iter(tag):
            element.getparent().remove(element)
    return etree.tostring(tree, pretty_print=True, encoding="utf-8")


def main() -> None:
    root = robots_root()
    release = version("example-robot-data")
    OUT.mkdir(parents=True, exist_ok=True)
    for name, relative in SOURCES.items():
        source = root / relative
        digest = hashlib.sha256(source.read_bytes()).hexdigest()
        header = (
            '<?xml version="1.0" encoding="utf-8"?>\n'
            f"<!-- From example-robot-data {release}, robots/{relative}\n"
            f"     (sha256 {digest}), with its visual, collision, gazebo and transmission\n"
            "     elements removed by scripts/bundle_robots.py. Licences: robots/LICENSES.md. -->\n"
        )
        (OUT / f"{name}.urdf").write_text(header + strip(source).decode())
        print(f"{name}: {OUT / (name + '.urdf')} from {source}")


if __name__ == "__main__":
    main()
