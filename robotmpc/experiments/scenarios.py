"""Scenario files (TOML): one closed-loop experiment each.

A scenario names the controller, the run length, the planned trajectory,
the disturbance and, optionally, controller settings, the stability
criterion, the arm parameters (the controller's model, from which the nominal
torques come too), the plant (``[plant]``: how the simulated arm differs
from that model; absent keys mean the model itself, see `PlantSpec`) and the
measurement supervisor (``[supervisor]``: ``jump_bound``, ``max_consecutive``,
see `robotmpc.sim.supervisor`). The files of the paper's figures ship in
``robotmpc/experiments/scenario_files/``. Loading validates every section and key: an unknown
key, a wrong type or a value outside its unit range fails with a message
naming the file, the section and the key. Finding a bundled scenario by
name (its path, the names, the closest ones to a mistyped name) is
`robotmpc.experiments.bundled_scenarios`.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from ..control import ControllerConfig
from ..control.backend import BACKENDS  # scenario files run on the generated C by default
from ..model.contract import InputError
from ..model.params import ArmParams
from ..model.robot import Robot
from ..sim.disturbance import Disturbance
from ..sim.outcome import StabilityCriterion
from ..sim.plants import PlantSpec
from ..sim.supervisor import SupervisorConfig
from ..sim.trajectory import QuinticTrajectory
from .bundled_scenarios import PAPER_SCENARIO_DIR, bundled_path, unknown_scenario
from .scenario_schema import SCHEMA as _SCHEMA  # noqa: F401 (the study files read the keys from here)
from .scenario_schema import ScenarioError, ScenarioInputError, check_types

CONTROLLER_NAMES = ("lq", "lm", "lmt", "mpc")
MAX_DURATION = 120.0  # s
# The arm's discretisation, bounded where a scenario (and so a map or a study)
# reads it, because everything downstream grows without limit in it:
# - MIN_DT: a run keeps arrays of duration / dt periods (the plan, the trace:
#   ~200 bytes a period) and steps a controller each one, so dt = 1e-9 asked
#   for 6e9 periods on lmt-late (the plan's time grid alone, 48 GB: the
#   MemoryError, after the new arm's build). 1e-4 s (a 10 kHz controller,
#   100x the paper's rate, 10x a typical 1 kHz robot controller's) keeps the
#   longest run, MAX_DURATION / MIN_DT = 1.2e6 periods, under ~0.3 GB.
# - MAX_SUBSTEPS: the generated C unrolls every RK4 substep (measured at the
#   paper's arm: ~27 kB of linearisation a model substep, 3.6 kB a plant
#   substep; gcc -O2 needs 3 s for the 8 substeps' 215 kB), so 1e5 substeps
#   asked for gigabytes of C. 64 is 8x the model's default and 4x the
#   plant's: RK4's error falls as substeps^-4, ~3e-11 per period at the
#   paper's dt, and a 0.1 s period at 64 has the paper's substep length.
MIN_DT = 1e-4  # s
MAX_SUBSTEPS = 64


def _check_arm_bounds(table: dict, where: str, section: str = "arm") -> None:
    """``[arm] dt`` >= `MIN_DT`, ``substeps`` and ``plant_substeps`` <= `MAX_SUBSTEPS`."""
    dt = table.get("dt")
    if dt is not None and dt < MIN_DT:
        raise ScenarioInputError(
            f"{where}: [{section}] dt must be >= MIN_DT = {MIN_DT:g} s (robotmpc.experiments.scenarios: a run has duration / dt "
            f"periods), got {dt:g}",
            f"{section}.dt",
            MIN_DT,
        )
    for key in ("substeps", "plant_substeps"):
        n = table.get(key)
        if n is not None and n > MAX_SUBSTEPS:
            raise ScenarioInputError(
                f"{where}: [{section}] {key} must be <= MAX_SUBSTEPS = {MAX_SUBSTEPS} (robotmpc.experiments.scenarios: the "
                f"generated C unrolls every substep), got {n}",
                f"{section}.{key}",
                MAX_SUBSTEPS,
            )


def _section_error(where: str, section: str, exc: ValueError | TypeError) -> ScenarioError:
    """``exc`` of a section's constructor as the file's error (an
    `InputError`'s argument and bound kept)."""
    message = f"{where}: [{section}] {exc}"
    if isinstance(exc, InputError):
        return ScenarioInputError(message, exc.argument, exc.bound)
    return ScenarioError(message)


@dataclass(frozen=True)
class Scenario:
    """What a scenario file describes: one closed-loop run (`load_scenario`
    reads one, `robotmpc.experiments.runs.run_scenario` runs it).

    Parameters
    ----------
    name : str
        The file's stem, e.g. ``"lmt-late"``.
    controller : str
        ``"lq"``, ``"lm"``, ``"lmt"`` or ``"mpc"``.
    duration : float
        Length of the run [s].
    trajectory : robotmpc.sim.trajectory.QuinticTrajectory
        The plan.
    disturbance : robotmpc.sim.disturbance.Disturbance
        What pushes the arm off it.
    controller_config : robotmpc.control.ControllerConfig
        The controller's settings (``[controller]``).
    stability : robotmpc.sim.outcome.StabilityCriterion
        How the run is judged (``[stability]``).
    arm : robotmpc.ArmParams or robotmpc.model.robot.Robot
        The controller's model: the paper arm's parameters (``[arm]``) or a
        robot from its URDF (``[robot]``).
    plant : robotmpc.sim.plants.PlantSpec
        How the simulated arm differs from the model (``[plant]``).
    supervisor : robotmpc.sim.supervisor.SupervisorConfig
        The measurement supervisor (``[supervisor]``).
    figure : str
        The paper's figure of this run, ``"-"`` for none.
    description : str
        One line for ``robotmpc scenarios``.
    source : str
        The file it was read from.
    backend : str
        ``"c"`` (the generated cycle) or ``"python"``.
    urdf : str or None
        The ``[robot]``'s URDF file (a MuJoCo plant compiles it); None for
        the paper arm.
    """

    name: str
    controller: str
    duration: float
    trajectory: QuinticTrajectory
    disturbance: Disturbance
    controller_config: ControllerConfig = field(default_factory=ControllerConfig)
    stability: StabilityCriterion = field(default_factory=StabilityCriterion)
    arm: ArmParams | Robot = field(default_factory=ArmParams)
    plant: PlantSpec = field(default_factory=PlantSpec)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    figure: str = "-"
    description: str = ""
    source: str = ""
    backend: str = "c"
    urdf: str | None = None

    def with_backend(self, backend: str) -> Scenario:
        if backend not in BACKENDS:
            raise ScenarioError(f"backend must be one of {BACKENDS}, got {backend!r}")
        return _replace(self, backend=backend)

    def with_controller(self, controller: str) -> Scenario:
        if controller not in CONTROLLER_NAMES:
            raise ScenarioError(f"controller must be one of {CONTROLLER_NAMES}, got {controller!r}")
        return _replace(self, controller=controller)

    def with_disturbance(self, disturbance: Disturbance) -> Scenario:
        return _replace(self, disturbance=disturbance)

    def with_plant(self, plant: PlantSpec) -> Scenario:
        return _replace(self, plant=plant)


def _replace(s: Scenario, **changes) -> Scenario:
    import dataclasses

    return dataclasses.replace(s, **changes)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file, or a bundled scenario by name.

    Parameters
    ----------
    path : path or str
        A TOML scenario file, or the name of a bundled one (``"lmt-late"``;
        `bundled_names` lists them) when no such file is here.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        With the file, section and key at fault; for a name that is neither
        a file nor bundled, the closest bundled names.
    """
    path = bundled_path(path)
    return scenario_from_dict(read_toml(path, "scenario file", ScenarioError), str(path))


def read_toml(path: Path, what: str, error: type[ValueError]) -> dict:
    """The parsed TOML of ``path``; a missing or malformed file raises
    ``error`` naming the file (scenario files here, study files in
    `robotmpc.experiments.study_file`)."""
    try:
        return tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None


def scenario_from_dict(data: dict, where: str = "<scenario>") -> Scenario:
    """Validate a scenario's plain data (a scenario file's parsed TOML).

    Parameters
    ----------
    data : dict
        The sections of a scenario file (see the module docstring).
    where : str
        What the errors call it (the file's path).

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        With ``where``, the section and the key at fault; a
        `ScenarioInputError` (also an `robotmpc.model.contract.InputError`) for a
        value past a bound (`MIN_DT`, `MAX_SUBSTEPS`,
        `robotmpc.sim.plants.base.MAX_DELAY_PERIODS`).
    """
    check_types(data, where, ScenarioError)
    sc, tr, di = data["scenario"], data["trajectory"], data["disturbance"]
    if sc["controller"] not in CONTROLLER_NAMES:
        raise ScenarioError(
            f"{where}: [scenario] controller must be one of {CONTROLLER_NAMES}, got {sc['controller']!r}"
        )
    duration = float(sc["duration"])
    if not 0 < duration <= MAX_DURATION:
        raise ScenarioError(f"{where}: [scenario] duration must be in (0, {MAX_DURATION}] s, got {duration}")
    if tr.get("kind", "quintic") != "quintic":
        raise ScenarioError(f"{where}: [trajectory] kind must be 'quintic', got {tr['kind']!r}")
    robot, urdf = _robot(data, where)
    nq = robot.nq if robot is not None else 2
    for key in ("q_start", "q_end"):
        q = tr[key]
        if len(q) != nq or not all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in q):
            what = "two angles [rad]" if robot is None else f"{nq} joint positions [rad], one per joint of {robot.name}"
            raise ScenarioError(f"{where}: [trajectory] {key} must be {what}, got {q!r}")
        if any(abs(a) > 2 * math.pi for a in q):
            raise ScenarioError(
                f"{where}: [trajectory] {key} = {q} is outside [-2 pi, 2 pi]: angles are in rad, not degrees"
            )
    try:
        trajectory = QuinticTrajectory(
            tuple(tr["q_start"]), tuple(tr["q_end"]), float(tr.get("t_start", 0.0)), float(tr["duration"])
        )
        disturbance = Disturbance(
            di["channel"], float(di.get("t_on", 0.0)), float(di.get("t_off", 0.0)), tuple(di.get("amplitude", ()))
        )
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"{where}: {exc}") from None
    need = {"state": 2 * nq, "measurement": 2 * nq, "torque": nq}.get(disturbance.channel)
    if need is not None and len(disturbance.amplitude) != need:
        arm_name = "the paper's arm" if robot is None else robot.name
        raise ScenarioError(
            f"{where}: [disturbance] amplitude must have {need} entries for channel {disturbance.channel!r} on "
            f"{arm_name} ({nq} joints), got {len(disturbance.amplitude)}"
        )
    if disturbance.channel != "none" and disturbance.t_off > duration:
        raise ScenarioError(
            f"{where}: [disturbance] window ends at {disturbance.t_off} s, after the run ({duration} s)"
        )
    ctrl_table = dict(data.get("controller", {}))
    backend = ctrl_table.pop("backend", "c")
    if backend not in BACKENDS:
        raise ScenarioError(f"{where}: [controller] backend must be one of {BACKENDS}, got {backend!r}")
    try:
        if robot is None:
            config = ControllerConfig(**ctrl_table)
        else:
            weights = {k: float(v) for k, v in data["robot"].items() if k.endswith("_weight")}
            config = ControllerConfig.for_robot(robot, **weights, **ctrl_table)
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"{where}: [controller] {exc}") from None
    try:
        stability = StabilityCriterion(**data.get("stability", {}))
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"{where}: [stability] {exc}") from None
    settle_from = stability.settle_from(disturbance.end)
    if settle_from >= duration:
        raise ScenarioError(
            f"{where}: the stability check starts at {settle_from:g} s (t_off + settle_time), "
            f"not before the run ends ({duration:g} s): lengthen [scenario] duration"
        )
    if robot is not None:
        arm = robot
    else:
        _check_arm_bounds(data.get("arm", {}), where)
        try:
            arm = ArmParams(**data.get("arm", {}))
        except (ValueError, TypeError) as exc:
            raise ScenarioError(f"{where}: [arm] {exc}") from None
    try:
        plant = PlantSpec(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.get("plant", {}).items()})
    except (ValueError, TypeError) as exc:
        raise _section_error(where, "plant", exc) from None
    try:
        supervisor = SupervisorConfig(
            **{k: tuple(v) if isinstance(v, list) else v for k, v in data.get("supervisor", {}).items()}
        )
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"{where}: [supervisor] {exc}") from None
    if supervisor.joint_limits and robot is None:
        raise ScenarioError(f"{where}: [supervisor] joint_limits needs a robot read from a URDF ([robot]): its limits")
    return Scenario(
        name=sc["name"],
        controller=sc["controller"],
        duration=duration,
        trajectory=trajectory,
        disturbance=disturbance,
        controller_config=config,
        stability=stability,
        arm=arm,
        plant=plant,
        supervisor=supervisor,
        figure=sc.get("figure", "-"),
        description=sc.get("description", ""),
        source=where,
        backend=backend,
        urdf=None if urdf is None else str(urdf),
    )


def _robot(data: dict, where: str) -> tuple[Robot | None, Path | None]:
    """The ``[robot]`` section's robot and its URDF: a bundled one (``name``)
    or a file (``urdf``, relative to the scenario file, with ``joints`` and
    ``locked``); (None, None) without the section (the paper arm of ``[arm]``)."""
    table = data.get("robot")
    if table is None:
        return None, None
    from ..model.urdf import URDFError, read_urdf
    from ..robots import BUNDLED, describe, path

    if "arm" in data:
        raise ScenarioError(f"{where}: [robot] and [arm] exclude each other ([arm] is the paper arm's parameters)")
    if ("name" in table) == ("urdf" in table):
        raise ScenarioError(f"{where}: [robot] needs exactly one of name (a bundled robot) and urdf (a file)")
    _check_arm_bounds(table, where, "robot")
    discretisation = {k: table[k] for k in ("dt", "substeps", "plant_substeps") if k in table}
    if "name" in table:
        if table["name"] not in BUNDLED:
            raise ScenarioError(
                f"{where}: [robot] name {table['name']!r} is not a bundled robot (bundled: {', '.join(BUNDLED)})"
            )
        if "joints" in table or "locked" in table:
            raise ScenarioError(f"{where}: [robot] joints and locked go with urdf, not with a bundled name")
    else:
        base = Path(where).parent if where and not where.startswith("<") else Path.cwd()
        urdf = _urdf_path(table["urdf"], base, where)
    try:
        if "name" in table:
            return describe(table["name"], **discretisation), path(table["name"])
        return read_urdf(urdf, table.get("joints"), locked=table.get("locked"), **discretisation), urdf
    except URDFError as exc:
        raise ScenarioError(f"{where}: [robot] {exc}") from None
    except (ValueError, TypeError) as exc:
        raise _section_error(where, "robot", exc) from None


def _urdf_path(value: str, base: Path, where: str) -> Path:
    """``[robot] urdf`` as a path: absolute as given, or relative to the
    scenario's folder ``base`` and inside it (a shared scenario file reads no
    file elsewhere unless it says where, absolutely)."""
    import os

    urdf = Path(value)
    if urdf.is_absolute():
        return urdf.resolve()
    folder = Path(os.path.abspath(base))
    inside = Path(os.path.abspath(folder / urdf))  # lexical: '..' is undone, symlinks are not followed
    if not inside.is_relative_to(folder):
        raise ScenarioError(
            f"{where}: [robot] urdf = {value!r} leads outside the scenario's folder ({folder}): "
            "a relative urdf path stays inside it; give an absolute path to read a file elsewhere"
        )
    return inside.resolve()


def paper_scenarios() -> list[Scenario]:
    """The shipped scenario files of the paper's figures, in a fixed order."""
    order = ["lq-late", "lm-late", "lmt-late", "lq-early", "lm-early", "lmt-early"]
    return [load_scenario(PAPER_SCENARIO_DIR / f"{name}.toml") for name in order]


def scenario_data(name_or_path: str | Path) -> dict:
    """The plain data (the parsed TOML) of a bundled scenario (by name, e.g.
    ``"lmt-late"``) or of a scenario file; validated, so a task built from it
    fails here, not in a worker. Tasks carry scenarios in this form
    (`robotmpc.experiments.tasks`)."""
    path = Path(name_or_path)
    if not path.suffix:
        path = PAPER_SCENARIO_DIR / f"{name_or_path}.toml"
        if not path.is_file():
            raise ScenarioError(unknown_scenario(str(name_or_path)))
    load_scenario(path)
    return tomllib.loads(path.read_text())
