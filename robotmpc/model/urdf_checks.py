"""What a URDF must pass before yourdfpy parses it: the file, the kind of XML, every number.

`read_bounded` reads the bytes: a regular file (a FIFO, a device such as
``/dev/zero`` or a directory is refused by `os.stat` before it is opened, so
nothing blocks), not named ``.xacro`` or ``.srdf``, at most `MAX_FILE_BYTES`
(checked by the stat and again by reading at most one byte more).
`parse_checked` parses them with lxml (no entity expansion, no network) and
checks the XML is a URDF: not a xacro file, not an SRDF, no entity
declarations, every link and joint named, every joint with a parent and a
child. `check_numbers` then checks each number the model is read from, where
it is written: origins, axes, masses, inertias, limits, dynamics and mimic
factors are finite numbers, and offsets, masses and inertias in the physical
ranges below. `check_gravity` checks the one number read_urdf takes that the
file does not hold. Each fault is one `URDFError` naming the file, the link
or joint and the attribute.
"""

from __future__ import annotations

import math
import numbers
import os
import stat
from pathlib import Path

from .urdf_tree import URDFError

# The largest file read [bytes]. A real arm's URDF without meshes is tens of kB
# (the bundled Panda 9 kB; the largest of example-robot-data's 69 URDFs, Tiago
# dual with its visuals, collisions and transmissions, 206 kB); 16 MiB is 80
# times that, room for generated files full of <gazebo> blocks, while the
# parse of a file this size stays near a hundred MB (a 200 MB file took 1.5 GB).
MAX_FILE_BYTES = 16 * 1024 * 1024
# The largest coordinate of an <origin xyz> [m]. The longest arms are metres
# (Canadarm2's booms 7 m each, 17.6 m in all); a gantry's travel is a prismatic
# joint's range, not an origin. 100 m keeps every transform and the parallel-axis
# terms m * d^2 of merged bodies far from overflow (an offset of 1e300 overflowed).
MAX_OFFSET = 100.0
# The largest mass of one link [kg]: 100 t. The heaviest industrial arm weighs
# 4.7 t in all (KUKA KR 1000 titan); example-robot-data's heaviest link is 116 kg.
MAX_MASS = 1e5
# The largest entry of a link's inertia [kg m^2]: a MAX_MASS body spread over
# MAX_OFFSET, 1e5 kg * (100 m)^2. example-robot-data's largest is 9.2 kg m^2.
MAX_INERTIA = 1e9
# The largest gravity component [m/s^2]: 100 g, beyond any planet (Jupiter's
# 24.8) and any test rig a fixed-base arm is run on.
MAX_GRAVITY = 1e3

# Top-level SRDF elements (MoveIt's semantic description); a URDF has none.
_SRDF_TAGS = ("group", "group_state", "disable_collisions", "end_effector", "virtual_joint", "passive_joint")
_FILE_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def read_bounded(path: Path, where: str) -> bytes:
    """The bytes of the URDF at ``path``, refused before reading if it cannot be one.

    Parameters
    ----------
    path : pathlib.Path
        The file.
    where : str
        How messages name the file.

    Returns
    -------
    bytes
        At most `MAX_FILE_BYTES` of them.

    Raises
    ------
    URDFError
        If the path cannot be stat'ed or opened, is not a regular file, is
        named ``.xacro`` or ``.srdf``, or holds more than `MAX_FILE_BYTES`.
    """
    try:
        mode, size = _stat(os.stat(path))
    except OSError as exc:
        raise URDFError(f"{where}: cannot read the file ({exc.strerror or exc})") from None
    _check_regular(mode, where)
    name = path.name.lower()
    if name.endswith(".xacro"):
        raise URDFError(_xacro_message(path, where, "its name ends in .xacro"))
    if name.endswith(".srdf"):
        raise URDFError(_srdf_message(where, "its name ends in .srdf"))
    _check_size(size, where)
    # Non-blocking, so that a FIFO put in the file's place after the stat does
    # not block the open; the descriptor's own stat is checked again.
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise URDFError(f"{where}: cannot read the file ({exc.strerror or exc})") from None
    with os.fdopen(fd, "rb") as file:
        mode, size = _stat(os.fstat(file.fileno()))
        _check_regular(mode, where)
        _check_size(size, where)
        try:
            data = file.read(MAX_FILE_BYTES + 1)
        except OSError as exc:
            raise URDFError(f"{where}: cannot read the file ({exc.strerror or exc})") from None
    _check_size(len(data), where)
    return data


def _stat(result: os.stat_result) -> tuple[int, int]:
    return result.st_mode, result.st_size


def _check_regular(mode: int, where: str) -> None:
    if stat.S_ISREG(mode):
        return
    kind = next((word for test, word in _FILE_KINDS if test(mode)), "not a regular file")
    raise URDFError(f"{where}: is {kind}, not a regular file: give the path of a .urdf file")


def _check_size(size: int, where: str) -> None:
    if size > MAX_FILE_BYTES:
        raise URDFError(
            f"{where}: the file holds more than MAX_FILE_BYTES = {MAX_FILE_BYTES} bytes "
            "(robotmpc.model.urdf_checks; a URDF without meshes is tens of kB): is it a URDF?"
        )


def _xacro_message(path: Path, where: str, why: str) -> str:
    name = path.name
    out = name[: -len(".xacro")] if name.lower().endswith(".xacro") else path.stem
    if not out.lower().endswith(".urdf"):
        out += ".urdf"
    if out == name:
        out = f"{path.stem}_expanded.urdf"
    return f"{where}: this is a xacro file ({why}); expand it with `xacro {name} > {out}` first and read {out}"


def _srdf_message(where: str, why: str) -> str:
    return (
        f"{where}: this is an SRDF ({why}): MoveIt's semantic description, which holds no links, "
        "masses or joints' limits; give the robot's URDF"
    )


def parse_checked(data: bytes, path: Path, where: str):
    """The lxml root of ``data``, checked to be a URDF's ``<robot>``.

    Parameters
    ----------
    data : bytes
        The file's bytes (`read_bounded`).
    path : pathlib.Path
        The file, for the xacro hint.
    where : str
        How messages name the file.

    Returns
    -------
    lxml.etree._Element
        The ``<robot>`` element.

    Raises
    ------
    URDFError
        If the bytes are not well-formed XML, the root is not ``<robot>``, it
        is a xacro file or an SRDF, it declares entities, has no link, or a
        robot, link or joint lacks its name, a joint its parent or child.
    """
    from lxml import etree

    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False)
    try:
        root = etree.fromstring(data, parser)
    except etree.XMLSyntaxError as exc:
        if b"<xacro:" in data:
            raise URDFError(_xacro_message(path, where, "it has <xacro:...> elements")) from None
        raise URDFError(f"{where}: not well-formed XML ({exc})") from None
    dtd = root.getroottree().docinfo.internalDTD
    if dtd is not None and any(True for _ in dtd.iterentities()):
        raise URDFError(
            f"{where}: the file declares XML entities (<!ENTITY ...>): a URDF has none; write the values out"
        )
    if root.tag != "robot":
        raise URDFError(f"{where}: the root element is <{root.tag}>, not <robot>")
    _check_not_xacro(root, path, where)
    children = [el for el in root if isinstance(el.tag, str)]
    links = [el for el in children if el.tag == "link"]
    srdf = sorted({el.tag for el in children if el.tag in _SRDF_TAGS})
    if srdf and not any(link.find("inertial") is not None for link in links):
        raise URDFError(_srdf_message(where, f"its <robot> holds {', '.join(f'<{t}>' for t in srdf)}"))
    if not links:
        raise URDFError(f"{where}: <robot> has no <link>: an empty description")
    if root.get("name") is None:
        raise URDFError(f'{where}: <robot> has no name attribute (<robot name="...">)')
    for el in children:
        if el.tag in ("link", "joint") and not el.get("name"):
            raise URDFError(f"{where}: a <{el.tag}> (line {el.sourceline}) has no name attribute")
        if el.tag == "joint":
            for end in ("parent", "child"):
                tag = el.find(end)
                if tag is None or not tag.get("link"):
                    raise URDFError(f'{where}: joint {el.get("name")!r} has no <{end} link="...">')
    return root


def _check_not_xacro(root, path: Path, where: str) -> None:
    """Refuse a xacro file: an element or attribute in the xacro namespace, or
    an unexpanded ``${...}``/``$(...)`` in an attribute. The namespace
    declaration alone is no sign: expanded files keep it on <robot>."""
    for el in root.iter():
        if not isinstance(el.tag, str):
            continue
        if "xacro" in (el.prefix or "") or "xacro" in _namespace(el.tag):
            raise URDFError(_xacro_message(path, where, f"it has <{el.prefix or 'xacro'}:{_local(el.tag)}>"))
        for key, value in el.attrib.items():
            if "xacro" in _namespace(key) or "${" in value or "$(" in value:
                raise URDFError(
                    _xacro_message(path, where, f'<{_local(el.tag)} {_local(key)}="{value}"> is not expanded')
                )


def _namespace(tag: str) -> str:
    return tag[1:].split("}", 1)[0] if tag.startswith("{") else ""


def _local(tag: str) -> str:
    return tag.split("}", 1)[1] if tag.startswith("{") else tag


def check_numbers(root, where: str) -> None:
    """Every number of the links and joints the model is read from: finite, in range.

    Parameters
    ----------
    root : lxml.etree._Element
        The ``<robot>`` element (`parse_checked`).
    where : str
        How messages name the file.

    Raises
    ------
    URDFError
        If an origin's xyz or rpy is not 3 finite numbers or a coordinate of
        xyz exceeds `MAX_OFFSET`; an axis is not 3 finite numbers; a mass is
        not a finite number, is negative or exceeds `MAX_MASS`; an inertia
        entry is not finite or exceeds `MAX_INERTIA`; a limit, dynamics or
        mimic attribute is not a finite number.
    """
    for link in root.findall("link"):
        what = f"link {link.get('name')!r}"
        inertial = link.find("inertial")
        if inertial is not None:
            _check_origin(inertial.find("origin"), f"{what} <inertial>", where)
            mass = inertial.find("mass")
            if mass is not None and mass.get("value") is not None:
                value = _number(mass, "value", f"{what} <inertial>", where)
                if value < 0.0:
                    raise URDFError(f"{where}: {what} has a negative mass ({value} kg)")
                _check_bound(value, MAX_MASS, "kg", "MAX_MASS", f"{what} <mass value>", where)
            inertia = inertial.find("inertia")
            if inertia is not None:
                for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
                    if inertia.get(key) is not None:
                        value = _number(inertia, key, f"{what} <inertial>", where)
                        _check_bound(value, MAX_INERTIA, "kg m^2", "MAX_INERTIA", f"{what} <inertia {key}>", where)
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                _check_origin(el.find("origin"), f"{what} <{tag}>", where)
    for joint in root.findall("joint"):
        what = f"joint {joint.get('name')!r}"
        _check_origin(joint.find("origin"), what, where)
        axis = joint.find("axis")
        if axis is not None and axis.get("xyz") is not None:
            _vector(axis, "xyz", what, where)
        for tag, keys in (
            ("limit", ("lower", "upper", "effort", "velocity")),
            ("dynamics", ("damping", "friction")),
            ("mimic", ("multiplier", "offset")),
        ):
            el = joint.find(tag)
            if el is None:
                continue
            for key in keys:
                if el.get(key) is not None:
                    _number(el, key, what, where)


def _check_origin(origin, what: str, where: str) -> None:
    if origin is None:
        return
    if origin.get("xyz") is not None:
        for value in _vector(origin, "xyz", what, where):
            _check_bound(value, MAX_OFFSET, "m", "MAX_OFFSET", f"{what} <origin xyz>", where)
    if origin.get("rpy") is not None:
        _vector(origin, "rpy", what, where)


def _attribute(el, key: str) -> str:
    return f'<{el.tag} {key}="{el.get(key)}">'


def _number(el, key: str, what: str, where: str) -> float:
    text = el.get(key)
    try:
        value = float(text)
    except ValueError:
        raise URDFError(f"{where}: {what} has {_attribute(el, key)}: {key} must be a number") from None
    if not math.isfinite(value):
        raise URDFError(f"{where}: {what} has {_attribute(el, key)}: {key} must be finite")
    return value


def _vector(el, key: str, what: str, where: str) -> list[float]:
    parts = el.get(key).split()
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 3:
        raise URDFError(f"{where}: {what} has {_attribute(el, key)}: {key} must be 3 numbers")
    if not all(math.isfinite(v) for v in values):
        raise URDFError(f"{where}: {what} has {_attribute(el, key)}: {key} must be 3 finite numbers")
    return values


def _check_bound(value: float, bound: float, unit: str, name: str, what: str, where: str) -> None:
    if abs(value) > bound:
        raise URDFError(
            f"{where}: {what} is {value:.12g} {unit}, beyond {name} = {bound:g} {unit} "
            "(robotmpc.model.urdf_checks): is the unit right?"
        )


def check_gravity(gravity, where: str) -> tuple[float, float, float]:
    """``gravity`` as 3 floats, each finite and at most `MAX_GRAVITY` in size.

    Parameters
    ----------
    gravity : sequence of 3 float
        [m/s^2], in the base frame.
    where : str
        How messages name the file being read.

    Returns
    -------
    tuple of 3 float

    Raises
    ------
    URDFError
        If ``gravity`` is not a sequence of 3 real numbers, finite and within
        `MAX_GRAVITY`.
    """
    shown = repr(gravity)
    if isinstance(gravity, str | bytes) or not hasattr(gravity, "__len__") or len(gravity) != 3:
        raise URDFError(f"{where}: gravity must be a sequence of 3 numbers [m/s^2], e.g. (0, 0, -9.81); got {shown}")
    values = []
    for g in gravity:
        if isinstance(g, bool) or not isinstance(g, numbers.Real):
            raise URDFError(f"{where}: gravity must be 3 numbers [m/s^2], got {shown}")
        values.append(float(g))
    if not all(math.isfinite(g) and abs(g) <= MAX_GRAVITY for g in values):
        raise URDFError(
            f"{where}: gravity must be 3 finite numbers within MAX_GRAVITY = {MAX_GRAVITY:g} m/s^2 "
            f"(robotmpc.model.urdf_checks), got {shown}"
        )
    return values[0], values[1], values[2]
