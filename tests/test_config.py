"""What a user can get wrong in a config file, section by section, and what is accepted.

Each table below is (TOML text, the distinctive part of the ConfigError message): read as
documentation, it lists every mistake ``gpdmp_cli.config`` refuses and what it answers. The
messages name the section and the key, say what is expected and show what was found.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from gpdmp_cli.config import (
    CERTAINTY_FLOOR,
    HYPER_NAMES,
    AgentConfig,
    Config,
    CooperationConfig,
    DmpConfig,
    GpConfig,
    IkConfig,
    LinkConfig,
    LwrConfig,
    RecordConfig,
    ReplayConfig,
    config_from_text,
    load_config,
    load_replay_settings,
    replay_settings_from_text,
)
from gpdmp_cli.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"
BASE = Path("/nowhere")  # base_dir of the text-only cases (no file is read)

TWO_AGENTS = '[[agent]]\nname = "a"\n\n[[agent]]\nname = "b"\n'
HUGE = "9" * 400  # a TOML integer beyond float range (tomllib does not enforce int64)


def section(name: str, body: str) -> str:
    """A config with table [name] holding ``body`` and two bare agents."""
    return f"[{name}]\n{body}\n\n{TWO_AGENTS}"


def agent(body: str) -> str:
    """A config with one agent "a" that also sets ``body``."""
    return f'[[agent]]\nname = "a"\n{body}\n'


def link(body: str, cooperation: str = "") -> str:
    """Agents "a" and "b", one [[link]] with ``body``, and an optional [cooperation] body."""
    coop = f"[cooperation]\n{cooperation}\n\n" if cooperation else ""
    return f"{coop}{TWO_AGENTS}\n[[link]]\n{body}\n"


def refused(text: str, message: str) -> None:
    """config_from_text(text) raises a ConfigError that contains ``message`` verbatim."""
    with pytest.raises(ConfigError, match=re.escape(message)):
        config_from_text(text, BASE)


# ---------------------------------------------------------------------------------------------
# [dmp]: alpha, beta, gamma, tau, s0: finite numbers > 0

DMP_ERRORS = [
    ("alpha = 0", "[dmp] alpha must be a finite number > 0, got 0.0"),
    ("beta = -0.025", "[dmp] beta must be a finite number > 0, got -0.025"),
    ("gamma = inf", "[dmp] gamma must be a finite number > 0, got inf"),
    ("tau = nan", "[dmp] tau must be a finite number > 0, got nan"),
    ("s0 = -1", "[dmp] s0 must be a finite number > 0, got -1.0"),
    ('tau = "1 s"', "[dmp] tau must be a number, got '1 s'"),
    ("alpha = true", "[dmp] alpha must be a number, got True"),
    ("alpha = [0.1]", "[dmp] alpha must be a number, got [0.1]"),
    (
        "alpah = 0.1",
        "unknown key 'alpah' in [dmp]; known keys: ['alpha', 'beta', 'gamma', 'orientation', 's0', "
        "'tau']",
    ),
    pytest.param(
        f"alpha = {HUGE}",
        "[dmp] alpha must be a finite number > 0",
        id="alpha = 9...9 (400 digits)",
    ),
]


@pytest.mark.parametrize(("body", "message"), DMP_ERRORS)
def test_dmp_errors(body: str, message: str) -> None:
    refused(section("dmp", body), message)


# ---------------------------------------------------------------------------------------------
# [gp]: the forcing-term regressor

GP_ERRORS = [
    ("lengthscale = []", "[gp] lengthscale must be a number or a non-empty list of numbers"),
    ("signal_std = 0", "[gp] signal_std must be positive numbers, got 0"),
    ("noise_std = [0.01, -1]", "[gp] noise_std must be positive numbers, got [0.01, -1]"),
    ('lengthscale = "long"', "[gp] lengthscale must be positive numbers, got 'long'"),
    ("lengthscale = true", "[gp] lengthscale must be positive numbers, got True"),
    ("lengthscale = inf", "[gp] lengthscale must be positive numbers, got inf"),
    (
        "lengthscale_bounds = [10.0, 0.01]",
        "[gp] lengthscale_bounds must be [low, high] with 0 < low < high, got [10.0, 0.01]",
    ),
    (
        "signal_std_bounds = [0, 1]",
        "[gp] signal_std_bounds must be [low, high] with 0 < low < high, got [0, 1]",
    ),
    (
        "noise_std_bounds = 0.1",
        "[gp] noise_std_bounds must be [low, high] with 0 < low < high, got 0.1",
    ),
    (
        "noise_std_bounds = [1e-6, inf]",
        "[gp] noise_std_bounds must be [low, high] with 0 < low < high, got [1e-06, inf]",
    ),
    (
        "lengthscale_bounds = [0.1, 1, 10]",
        "[gp] lengthscale_bounds must be [low, high] with 0 < low < high, got [0.1, 1, 10]",
    ),
    (
        "lengthscale_bounds = [true, 2]",
        "[gp] lengthscale_bounds must be [low, high] with 0 < low < high, got [True, 2]",
    ),
    ('method = "vfe"', '[gp] method must be "auto", "exact" or "hilbert", got \'vfe\''),
    ("exact_max = 0", "[gp] exact_max must be a whole number in 1..8000 (the exact GP is O(m^3))"),
    ("exact_max = 8001", "[gp] exact_max must be a whole number in 1..8000"),
    ("exact_max = 100.0", "[gp] exact_max must be a whole number in 1..8000 (the exact GP is "),
    ("exact_max = true", "got True"),
    (
        "max_basis = 8",
        "[gp] max_basis must be a whole number in 16..8192 (the reduced-rank GP costs "
        "O(max_basis^3) per likelihood evaluation), got 8",
    ),
    ("max_basis = 9000", "[gp] max_basis must be a whole number in 16..8192"),
    ("max_basis = 64.0", "[gp] max_basis must be a whole number in 16..8192"),
    ('regressor = "svm"', '[gp] regressor must be "gp" or "lwr", got \'svm\''),
    ('input = "time"', '[gp] input must be "log_phase" or "phase", got \'time\''),
    (
        'optimize = ["lengthscale", "noise"]',
        "[gp] optimize names unknown hyperparameter(s) ['noise']; use true, false or a list of "
        "['lengthscale', 'signal_std', 'noise_std']",
    ),
    ('optimize = "all"', "[gp] optimize must be true, false or a list of names, got 'all'"),
    ("optimize = [1]", "[gp] optimize must be true, false or a list of names, got [1]"),
    ("restarts = 1.5", "[gp] restarts must be a whole number >= 0, got 1.5"),
    ("restarts = true", "[gp] restarts must be a whole number >= 0, got True"),
    ("restarts = 51", "[gp] restarts must be between 0 and 50, got 51"),
    ("restarts = -1", "[gp] restarts must be between 0 and 50, got -1"),
    ("inducing_points = 100", "unknown key 'inducing_points' in [gp]; known keys: ["),
    pytest.param(
        f"lengthscale = {HUGE}",
        "[gp] lengthscale must be positive numbers",
        id="lengthscale = 9...9 (400 digits)",
    ),
]


@pytest.mark.parametrize(("body", "message"), GP_ERRORS)
def test_gp_errors(body: str, message: str) -> None:
    refused(section("gp", body), message)


# ---------------------------------------------------------------------------------------------
# [lwr]: n_basis, a whole number >= 2

LWR_ERRORS = [
    ("n_basis = 1", "[lwr] n_basis must be a whole number >= 2, got 1"),
    ("n_basis = 10.0", "[lwr] n_basis must be a whole number >= 2, got 10.0"),
    ("n_basis = true", "[lwr] n_basis must be a whole number >= 2, got True"),
    ('n_basis = "auto"', "[lwr] n_basis must be a whole number >= 2, got 'auto'"),
    ("basis = 10", "unknown key 'basis' in [lwr]; known keys: ['n_basis']"),
]


@pytest.mark.parametrize(("body", "message"), LWR_ERRORS)
def test_lwr_errors(body: str, message: str) -> None:
    refused(section("lwr", body), message)


# ---------------------------------------------------------------------------------------------
# [cooperation]: schemes, gains and the formation default of the links

COOPERATION_ERRORS = [
    (
        'scheme = "greedy"',
        "[cooperation] scheme must be one of ['none', 'constant', 'dynamic', 'leader'], "
        "got 'greedy'",
    ),
    (
        'normalize = "neighbors"',
        '[cooperation] normalize must be "team" or "neighbours", got \'neighbors\'',
    ),
    (
        'eta_scheme = "leader"',
        '[cooperation] eta_scheme must be "constant" or "dynamic", got \'leader\'',
    ),
    (
        'formation = "rigid"',
        '[cooperation] formation must be "distance", "displacement" or "pose", got \'rigid\'',
    ),
    ("kappa_max = -1", "[cooperation] kappa_max must be a finite number >= 0, got -1.0"),
    ("eta = -0.0005", "[cooperation] eta must be a finite number >= 0, got -0.0005"),
    ("eta_max = inf", "[cooperation] eta_max must be a finite number >= 0, got inf"),
    ("handover_rate = -20", "[cooperation] handover_rate must be a finite number >= 0, got -20.0"),
    (
        "certainty_floor = -0.01",
        "[cooperation] certainty_floor must be a finite number >= 0, got -0.01",
    ),
    (
        "certainty_floor = 1.5",
        "[cooperation] certainty_floor must be in [0, 1] (sigma_hat lies in [0, 1]), got 1.5",
    ),
    ('kappa_max = "10"', "[cooperation] kappa_max must be a number, got '10'"),
    ("kappa = 10", "unknown key 'kappa' in [cooperation]; known keys: ["),
]


@pytest.mark.parametrize(("body", "message"), COOPERATION_ERRORS)
def test_cooperation_errors(body: str, message: str) -> None:
    refused(section("cooperation", body), message)


# ---------------------------------------------------------------------------------------------
# [record]: recordings into demonstrations

RECORD_ERRORS = [
    ("force_threshold = -1", "[record] force_threshold must be a finite number >= 0, got -1.0"),
    ("hysteresis = -0.5", "[record] hysteresis must be a finite number >= 0, got -0.5"),
    ("min_segment = -1", "[record] min_segment must be a finite number >= 0, got -1.0"),
    ("rate = 0", "[record] rate must be a finite number > 0, got 0.0"),
    ("smooth_window = -0.1", "[record] smooth_window must be a finite number >= 0, got -0.1"),
    ("savgol_window = 0", "[record] savgol_window must be a finite number > 0, got 0.0"),
    ("idle_speed = nan", "[record] idle_speed must be a finite number > 0, got nan"),
    ('rate = "10 Hz"', "[record] rate must be a number, got '10 Hz'"),
    (
        "force_threshold = 2.0\nhysteresis = 2.0",
        "[record] hysteresis (2.0 N) must be below force_threshold (2.0 N)",
    ),
    ("hysteresis = 1.5", "[record] hysteresis (1.5 N) must be below force_threshold (1.0 N)"),
    (
        'derivative = "spline"',
        '[record] derivative must be "auto", "central" or "savgol", got \'spline\'',
    ),
    ("savgol_order = 1", "[record] savgol_order must be 2..7, got 1"),
    ("savgol_order = 8", "[record] savgol_order must be 2..7, got 8"),
    ("savgol_order = 3.0", "[record] savgol_order must be 2..7, got 3.0"),
    ("trim_idle = 1", "[record] trim_idle must be true or false, got 1"),
    ('trim_idle = "yes"', "[record] trim_idle must be true or false, got 'yes'"),
    ("threshold = 1.0", "unknown key 'threshold' in [record]; known keys: ["),
    pytest.param(
        "force_threshold = 0\nhysteresis = 5.0",
        "[record] hysteresis (5.0 N) must be below force_threshold (0.0 N)",
    ),
]


@pytest.mark.parametrize(("body", "message"), RECORD_ERRORS)
def test_record_errors(body: str, message: str) -> None:
    refused(section("record", body), message)


# ---------------------------------------------------------------------------------------------
# [replay]: integration step, duration, Rerun output

REPLAY_ERRORS = [
    ("dt = 0", "[replay] dt must be a finite number > 0, got 0.0"),
    ("duration = -150", "[replay] duration must be a finite number > 0, got -150.0"),
    ("display_rate = inf", "[replay] display_rate must be a finite number > 0, got inf"),
    ('dt = "1 ms"', "[replay] dt must be a number, got '1 ms'"),
    (
        'rerun = "web"',
        "[replay] rerun must be one of ['auto', 'none', 'save', 'spawn', 'connect', 'serve'], "
        "got 'web'",
    ),
    ("steps = 1000", "unknown key 'steps' in [replay]; known keys: ["),
]


@pytest.mark.parametrize(("body", "message"), REPLAY_ERRORS)
def test_replay_errors(body: str, message: str) -> None:
    refused(section("replay", body), message)


# ---------------------------------------------------------------------------------------------
# [ik]: inverse kinematics of the robot replay

IK_ERRORS = [
    ('orientation = "lock"', '[ik] orientation must be "taught", "hold" or "free", got \'lock\''),
    ("tolerance = 0", "[ik] tolerance must be a finite number > 0, got 0.0"),
    ("tolerance = true", "[ik] tolerance must be a number, got True"),
    ("max_iterations = 0", "[ik] max_iterations must be a whole number in 1..10000, got 0"),
    ("max_iterations = 10001", "[ik] max_iterations must be a whole number in 1..10000, got 10001"),
    ("max_iterations = 50.0", "[ik] max_iterations must be a whole number in 1..10000, got 50.0"),
    (
        'on_unreachable = "skip"',
        '[ik] on_unreachable must be "stop" or "continue", got \'skip\'',
    ),
    ('solver = "dls"', "unknown key 'solver' in [ik]; known keys: ["),
    ("min_distance = -0.01", "[ik] min_distance must be a finite number >= 0, got -0.01"),
]


@pytest.mark.parametrize(("body", "message"), IK_ERRORS)
def test_ik_errors(body: str, message: str) -> None:
    refused(section("ik", body), message)


# ---------------------------------------------------------------------------------------------
# [scene]: the floor, obstacles and carried objects of the collision check

SCENE_ERRORS = [
    ('floor = "low"', "[scene] floor must be a number, got 'low'"),
    ("object_radius = 0", "[scene] object_radius must be a finite number > 0, got 0.0"),
    ("wall = 1", "unknown key 'wall' in [scene]; known keys: ["),
    ('[[scene.obstacle]]\nkind = "cone"\nradius = 0.1',
     '[[scene.obstacle]] kind must be "sphere", "capsule" or "box", got \'cone\''),
    ('[[scene.obstacle]]\nkind = "box"\ncenter = [0, 0, 1]\nradius = 0.1',
     "[[scene.obstacle]] a box takes center and size (and rpy), not radius"),
    ('[[scene.obstacle]]\nkind = "box"\ncenter = [0, 0, 1]',
     "[[scene.obstacle]] a box needs size"),
    ('[[scene.obstacle]]\nkind = "box"\ncenter = [0, 0, 1]\nsize = [0.1, 0, 0.2]',
     "[[scene.obstacle]] size must be three edge lengths > 0 m, got [0.1, 0, 0.2]"),
    ('[[scene.obstacle]]\nkind = "sphere"\ncenter = [0, 0, 1]\nradius = 0.1\nrpy = [0, 0, 1]',
     "[[scene.obstacle]] a sphere takes center and radius, not rpy"),
    ('[[scene.obstacle]]\nkind = "sphere"\nradius = 0.1',
     "[[scene.obstacle]] a sphere needs center"),
    ('[[scene.obstacle]]\nkind = "sphere"\ncenter = [0, 0]\nradius = 0.1',
     "[[scene.obstacle]] center must be [x, y, z] in metres, got [0, 0]"),
    ('[[scene.obstacle]]\nkind = "capsule"\ncenter = [0, 0, 1]\nradius = 0.1',
     "[[scene.obstacle]] a capsule takes a, b and radius, not center"),
    ('[[scene.obstacle]]\nkind = "sphere"\ncenter = [0, 0, 1]\nradius = -1',
     "[[scene.obstacle]] radius must be a finite number > 0, got -1.0"),
]  # fmt: skip


@pytest.mark.parametrize(("body", "message"), SCENE_ERRORS)
def test_scene_errors(body: str, message: str) -> None:
    refused(section("scene", body), message)


def test_scene_becomes_the_cores() -> None:
    body = (
        'floor = -0.02\n[[scene.obstacle]]\nkind = "sphere"\ncenter = [0, 0, 1]\nradius = 0.1\n'
        '[[scene.obstacle]]\nkind = "capsule"\na = [0, 0, 0]\nb = [0, 1, 0]\nradius = 0.05\n'
        '[[scene.obstacle]]\nkind = "box"\ncenter = [0.5, 0, 0.2]\nsize = [0.4, 0.6, 0.1]\n'
        "rpy = [0, 0, 0.5]"
    )
    scene = config_from_text(section("scene", body), BASE).scene.scene()
    assert scene.floor == -0.02 and scene.object_radius is None
    assert [o.kind for o in scene.obstacles] == ["sphere", "capsule", "box"]
    box = scene.obstacles[2]
    assert box.a == (0.5, 0.0, 0.2) and box.half == (0.2, 0.3, 0.05) and box.rpy == (0, 0, 0.5)
    R = box.rotation()  # a yaw of 0.5 rad
    np.testing.assert_allclose(R, [[np.cos(0.5), -np.sin(0.5), 0], [np.sin(0.5), np.cos(0.5), 0],
                                   [0, 0, 1]], atol=1e-15)  # fmt: skip
    assert scene.obstacles[0].a == scene.obstacles[0].b == (0.0, 0.0, 1.0)
    assert scene.obstacles[1].b == (0.0, 1.0, 0.0) and scene.obstacles[1].radius == 0.05
    assert config_from_text(TWO_AGENTS, BASE).scene.scene().floor is None


# ---------------------------------------------------------------------------------------------
# [[agent]]: the keys of one agent (named "a")


AGENT_ERRORS = [
    ('robot = ""', "[[agent]] a: robot must be a robot name, got ''"),
    ("robot = 7", "[[agent]] a: robot must be a robot name, got 7"),
    (
        'robot = "panda"\nbase = [0.5, 0, 0]',
        "[[agent]] a: base must be [x, y, z, roll, pitch, yaw] (6 numbers), got 3",
    ),
    ('robot = "panda"\ntool = [0, 0]', "[[agent]] a: tool must be [x, y, z] (3 numbers), got 2"),
    (
        "base = [0.5, 0, 0, 0, 0, 0]",
        '[[agent]] a: base, q_init and tool need robot = "..." as well',
    ),
    ("tool = [0, 0, 0.05]", '[[agent]] a: base, q_init and tool need robot = "..." as well'),
    ("q_init = [0.0, 0.5]", '[[agent]] a: base, q_init and tool need robot = "..." as well'),
    (
        'format = "csv"',
        "[[agent]] a: format must be one of ['auto', 'cartesian_csv', 'joint_csv', 'fri_csv', "
        "'rosbag', 'hdf5'], got 'csv'",
    ),
    (
        'datasets = { time = "/t", q = "/q" }',
        "[[agent]] a: datasets roles are t, q, x, tau_ext, force, quat; got ['q', 'time']",
    ),
    ('datasets = "/t"', "[[agent]] datasets must be a table of dataset paths, got '/t'"),
    ('datasets = { t = "" }', "[[agent]] datasets must be a table of dataset paths, got {'t': ''}"),
    ("datasets = { t = 1 }", "[[agent]] datasets must be a table of dataset paths, got {'t': 1}"),
    ("recording = []", "[[agent]] recording must be a path or a list of paths, got []"),
    ('recording = ""', "[[agent]] recording must be a path or a list of paths, got ''"),
    ("recording = 1", "[[agent]] recording must be a path or a list of paths, got 1"),
    (
        'recording = ["a.csv", 2]',
        "[[agent]] recording must be a path or a list of paths, got ['a.csv', 2]",
    ),
    ('base = "origin"', "[[agent]] a: base must be a list of numbers, got 'origin'"),
    (
        'robot = "panda"\nq_init = [0, "x"]',
        "[[agent]] a: q_init must be a list of numbers, got [0, 'x']",
    ),
    ("tool = [0, 0, true]", "[[agent]] a: tool must be a list of numbers, got [0, 0, True]"),
    ("joints = []", "[[agent]] a: joints must be a list of names, got []"),
    ('joints = "a1"', "[[agent]] a: joints must be a list of names, got 'a1'"),
    ('joints = ["a1", ""]', "[[agent]] a: joints must be a list of names, got ['a1', '']"),
    (
        'colour = "red"',
        "unknown key 'colour' in [[agent]] a; known keys: ['base', 'datasets', 'format', "
        "'joint_topic', 'joints', 'name', 'q_init', 'recording', 'robot', 'tool', 'wrench_topic']",
    ),
    pytest.param('colour = "red"', "unknown key 'colour' in [[agent]]"),
    pytest.param('base = "origin"', "[[agent]] a: base must be a list of numbers"),
    pytest.param(
        'robot = "panda"\nbase = [nan, 0, 0, 0, 0, 0]',
        "[[agent]] a: base must be a list of finite numbers",
    ),
    pytest.param("joint_topic = 1", "[[agent]] a: joint_topic must be"),
    pytest.param('wrench_topic = ""', "[[agent]] a: wrench_topic must be"),
]


@pytest.mark.parametrize(("body", "message"), AGENT_ERRORS)
def test_agent_errors(body: str, message: str) -> None:
    refused(agent(body), message)


def eleven_agents() -> str:
    return "".join(f'[[agent]]\nname = "a{i}"\n' for i in range(11))


AGENT_LIST_ERRORS = [
    ("", "the config has no [[agent]]; add at least one [[agent]] with a name"),
    ("[dmp]\nalpha = 0.1\n", "the config has no [[agent]]; add at least one [[agent]] with a name"),
    ("agent = []", "the config has no [[agent]]; add at least one [[agent]] with a name"),
    (
        '[agent]\nname = "a"\n',
        "config: agents are given as [[agent]] tables (an array), not [agent]",
    ),
    ('agent = ["name"]', "[[agent]] number 1 must be a table, got 'name'"),
    ('[[agent]]\nrecording = "a.csv"\n', "[[agent]] number 1 has no name"),
    ('[[agent]]\nname = "a"\n[[agent]]\nrobot = "panda"\n', "[[agent]] number 2 has no name"),
    ('[[agent]]\nname = ""\n', "[[agent]] name must be a non-empty string"),
    ("[[agent]]\nname = 1\n", "[[agent]] name must be a non-empty string"),
    (
        '[[agent]]\nname = "left arm"\n',
        "[[agent]] name 'left arm' may not contain [' ']; use letters, digits, _ or -",
    ),
    ('[[agent]]\nname = "a=b,c"\n', "[[agent]] name 'a=b,c' may not contain [',', '=']"),
    ('[[agent]]\nname = "arms/left"\n', "may not contain ['/']; use letters, digits, _ or -"),
    (
        '[[agent]]\nname = "a"\n[[agent]]\nname = "b"\n[[agent]]\nname = "a"\n',
        "[[agent]] names must be unique; repeated: ['a']",
    ),
    (eleven_agents(), "at most 10 agents are supported, the config has 11"),
    pytest.param("agent = [1]", "[[agent]] number 1 must be a table"),
    pytest.param('agent = ["a"]', "[[agent]] number 1 must be a table"),
]


@pytest.mark.parametrize(("text", "message"), AGENT_LIST_ERRORS)
def test_agent_list_errors(text: str, message: str) -> None:
    refused(text, message)


# ---------------------------------------------------------------------------------------------
# [[link]]: pairs of agents "a" and "b" that keep a formation

LINK_ERRORS = [
    ("weight = 1.0", "[[link]] number 1 has no between = [a, b]"),
    ('between = ["a"]', "[[link]] between must be two agent names, got ['a']"),
    ('between = "a-b"', "[[link]] between must be two agent names, got 'a-b'"),
    ('between = ["a", 2]', "[[link]] between must be two agent names, got ['a', 2]"),
    ('between = ["a", "b", "a"]', "[[link]] between must be two agent names, got ['a', 'b', 'a']"),
    ('between = ["a", "a"]', "[[link]] between must name two different agents, got ['a', 'a']"),
    ('between = ["a", "c"]', "[[link]] names unknown agent 'c'; agents are ['a', 'b']"),
    (
        'between = ["a", "b"]\n[[link]]\nbetween = ["b", "a"]',
        "[[link]] between ['b', 'a'] is given twice",
    ),
    (
        'between = ["a", "b"]\nformation = "rigid"',
        '[[link]] [\'a\', \'b\']: formation must be "distance", "displacement" or "pose", got '
        "'rigid'",
    ),
    (
        'between = ["a", "b"]\noffset = []',
        "[[link]] ['a', 'b']: offset must be [x, y, z] (one value per position dimension, "
        "not all zero), got []",
    ),
    ('between = ["a", "b"]\noffset = [0, 0, 0]', "not all zero), got [0.0, 0.0, 0.0]"),
    (
        'between = ["a", "b"]\noffset = "x"',
        "[[link]] ['a', 'b']: offset must be a list of numbers, got 'x'",
    ),
    (
        'between = ["a", "b"]\ndistance = 0',
        "[[link]] ['a', 'b']: distance must be a finite number > 0, got 0.0",
    ),
    (
        'between = ["a", "b"]\nweight = -1',
        "[[link]] ['a', 'b']: weight must be a finite number > 0, got -1.0",
    ),
    (
        'between = ["a", "b"]\ndistance = "far"',
        "[[link]] ['a', 'b']: distance must be a number, got 'far'",
    ),
    (
        'between = ["a", "b"]\nstiffness = 1',
        "unknown key 'stiffness' in [[link]] ['a', 'b']; known keys: ['between', 'distance', "
        "'formation', 'offset', 'rotation', 'weight']",
    ),
    pytest.param(
        'between = ["a", "b"]\nweight = -1',
        "[[link]] ['a', 'b']: weight must be a finite number > 0",
    ),
]


@pytest.mark.parametrize(("body", "message"), LINK_ERRORS)
def test_link_errors(body: str, message: str) -> None:
    refused(link(body), message)


DISPLACEMENT_WITH_DISTANCE = (
    "[[link]] ['a', 'b']: distance is for a distance link, this one is a displacement link; "
    'give offset = [dx, dy, dz] (desired x_second - x_first) or formation = "distance"'
)
DISTANCE_WITH_OFFSET = (
    "[[link]] ['a', 'b']: offset is for a displacement link, this one is a distance link; "
    'give distance = ... or formation = "displacement"'
)


@pytest.mark.parametrize(
    ("body", "cooperation", "message"),
    [
        # the kind comes from [cooperation] formation (default "displacement") ...
        ('between = ["a", "b"]\ndistance = 1.0', "", DISPLACEMENT_WITH_DISTANCE),
        ('between = ["a", "b"]\noffset = [1.0]', 'formation = "distance"', DISTANCE_WITH_OFFSET),
        # ... unless the link sets its own
        (
            'between = ["a", "b"]\nformation = "displacement"\ndistance = 1.0',
            'formation = "distance"',
            DISPLACEMENT_WITH_DISTANCE,
        ),
        (
            'between = ["a", "b"]\nformation = "distance"\noffset = [1.0]',
            "",
            DISTANCE_WITH_OFFSET,
        ),
    ],
)
def test_link_key_of_the_other_kind(body: str, cooperation: str, message: str) -> None:
    refused(link(body, cooperation), message)


@pytest.mark.parametrize(
    "read",
    [
        pytest.param(lambda t: config_from_text(t + TWO_AGENTS, BASE), id="config"),
        pytest.param(replay_settings_from_text, id="replay-settings"),
    ],
)
def test_link_entry_not_a_table(read: Callable[[str], object]) -> None:
    with pytest.raises(ConfigError, match=re.escape("[[link]] number 1 must be a table")):
        read("link = [1]\n")


# ---------------------------------------------------------------------------------------------
# Top level: TOML syntax, section names, sections of the wrong type

TOP_LEVEL_ERRORS = [
    ("[dmp\nalpha = 0.1\n", "config: not valid TOML: "),
    ("[dmp]\nalpha = \n", "config: not valid TOML: "),
    ("[dmp]\nalpha = 0.1\nalpha = 0.2\n", "config: not valid TOML: "),
    (
        "seed = 1\n" + TWO_AGENTS,
        "config: unknown key or section 'seed'; known: ['agent', 'cooperation', 'dmp', 'gp', "
        "'ik', 'link', 'lwr', 'record', 'replay', 'scene']",
    ),
    ("[agents]\n" + TWO_AGENTS, "config: unknown key or section 'agents'; known: ["),
    ("[links]\n" + TWO_AGENTS, "config: unknown key or section 'links'; known: ["),
    ("dmp = 1\n" + TWO_AGENTS, "[dmp] must be a table, got int"),
    ('gp = "exact"\n' + TWO_AGENTS, "[gp] must be a table, got str"),
    ("lwr = [10]\n" + TWO_AGENTS, "[lwr] must be a table, got list"),
    ("cooperation = true\n" + TWO_AGENTS, "[cooperation] must be a table, got bool"),
    ("record = 1.0\n" + TWO_AGENTS, "[record] must be a table, got float"),
    ("replay = 1979-05-27\n" + TWO_AGENTS, "[replay] must be a table, got date"),
    ('ik = "free"\n' + TWO_AGENTS, "[ik] must be a table, got str"),
    (
        TWO_AGENTS + '[link]\nbetween = ["a", "b"]\n',
        "config: links are given as [[link]] tables (an array), not [link]",
    ),
    ('link = ["between"]\n' + TWO_AGENTS, "[[link]] number 1 must be a table, got 'between'"),
]


@pytest.mark.parametrize(("text", "message"), TOP_LEVEL_ERRORS)
def test_top_level_errors(text: str, message: str) -> None:
    refused(text, message)


def test_messages_name_the_file_when_given() -> None:
    where = Path("/cfg/team.toml")
    with pytest.raises(ConfigError, match=re.escape("/cfg/team.toml: unknown key or section")):
        config_from_text("seed = 1\n" + TWO_AGENTS, BASE, where)
    with pytest.raises(ConfigError, match=re.escape("/cfg/team.toml: not valid TOML")):
        replay_settings_from_text("[replay\n", where)


def test_unknown_key_message_lists_the_known_keys() -> None:
    """The fix for a typo is in the message: every key of the section is listed."""
    with pytest.raises(ConfigError) as info:
        config_from_text(section("cooperation", "handover = 5"), BASE)
    msg = str(info.value)
    assert msg.startswith("unknown key 'handover' in [cooperation]")
    for f in dataclasses.fields(CooperationConfig):
        assert repr(f.name) in msg


# ---------------------------------------------------------------------------------------------
# Replay-time settings (gpdmp replay --config): [cooperation], [replay], [ik], [[link]] only

REPLAY_SETTINGS_ERRORS = [
    ("[replay\n", "config: not valid TOML: "),
    ("seed = 1\n", "config: unknown key or section 'seed'; known: ['agent', 'cooperation', "),
    ('[link]\nbetween = ["a", "b"]\n', "config: links are given as [[link]] tables"),
    ("[[link]]\nweight = 2.0\n", "[[link]] number 1 has no between = [a, b]"),
    ('[[link]]\nbetween = ["a", "a"]\n', "[[link]] between must name two different agents"),
    ('[[link]]\nbetween = ["a"]\n', "[[link]] between must be two agent names, got ['a']"),
    ('[cooperation]\nscheme = "greedy"\n', "[cooperation] scheme must be one of ["),
    ("[cooperation]\ncertainty_floor = 2\n", "[cooperation] certainty_floor must be in [0, 1]"),
    ("[replay]\ndt = 0\n", "[replay] dt must be a finite number > 0, got 0.0"),
    ("[ik]\nmax_iterations = 0\n", "[ik] max_iterations must be a whole number in 1..10000"),
    ("[ik]\ntol = 1e-5\n", "unknown key 'tol' in [ik]; known keys: ["),
    ("cooperation = 1\n", "[cooperation] must be a table, got int"),
]


@pytest.mark.parametrize(("text", "message"), REPLAY_SETTINGS_ERRORS)
def test_replay_settings_errors(text: str, message: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(message)):
        replay_settings_from_text(text)


def test_replay_settings_hold_only_the_keys_the_file_sets() -> None:
    text = (
        "[gp]\nlengthscale = 0\n"  # not read at replay time, so not validated either
        "[cooperation]\nkappa_max = 4\n"
        "[ik]\n"
        '[[link]]\nbetween = ["right", "left"]\noffset = [-0.4, 0, 0]\n'
    )
    s = replay_settings_from_text(text, Path("/cfg/s.toml"))
    assert s.cooperation == {"kappa_max": 4.0}
    assert s.replay == {} and s.ik == {}
    assert s.links == ({"between": ("right", "left"), "offset": (-0.4, 0.0, 0.0)},)
    assert s.path == Path("/cfg/s.toml")


# ---------------------------------------------------------------------------------------------
# Files: load_config and load_replay_settings

Loader = Callable[[Path], object]


@pytest.mark.parametrize(
    ("load", "message"),
    [
        (load_config, "config file {p} does not exist"),
        (load_replay_settings, "--config: file {p} does not exist"),
    ],
)
def test_missing_file(tmp_path: Path, load: Loader, message: str) -> None:
    p = tmp_path / "missing.toml"
    with pytest.raises(ConfigError, match=re.escape(message.format(p=p))):
        load(p)


@pytest.mark.parametrize(
    ("load", "message"),
    [
        (load_config, "cannot read config file {p}: "),
        (load_replay_settings, "cannot read --config"),
    ],
)
def test_undecodable_file(tmp_path: Path, load: Loader, message: str) -> None:
    p = tmp_path / "latin1.toml"
    p.write_bytes('[[agent]]\nname = "bücher"\n'.encode("latin-1"))
    with pytest.raises(ConfigError, match=re.escape(message.format(p=p)) + ".*can't decode"):
        load(p)


@pytest.mark.parametrize("load", [load_config, load_replay_settings])
def test_directory_is_refused_with_its_name(tmp_path: Path, load: Loader) -> None:
    with pytest.raises(ConfigError, match=re.escape(str(tmp_path))):
        load(tmp_path)


@pytest.mark.parametrize("load", [load_config, load_replay_settings])
def test_directory_message_says_it_is_a_directory(tmp_path: Path, load: Loader) -> None:
    with pytest.raises(ConfigError, match=r"is a folder, not a file"):
        load(tmp_path)


@pytest.mark.parametrize("load", [load_config, load_replay_settings])
def test_a_byte_order_mark_is_read(tmp_path: Path, load: Loader) -> None:
    """Editors on Windows may write a UTF-8 byte-order mark; TOML has none."""
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + ("[replay]\ndt = 0.002\n" + TWO_AGENTS).encode())
    assert load(p).replay is not None


@pytest.mark.parametrize("load", [load_config, load_replay_settings])
def test_file_errors_name_the_file_once(tmp_path: Path, load: Loader) -> None:
    p = tmp_path / "team.toml"
    p.write_text("[replay]\ndt = 0\n" + TWO_AGENTS)
    with pytest.raises(ConfigError, match=re.escape(f"{p}: [replay] dt must be a finite")):
        load(p)
    p.write_text("[replay\n")  # the parser's message already starts with the path
    with pytest.raises(ConfigError) as info:
        load(p)
    assert str(info.value).startswith(f"{p.resolve()}: not valid TOML")
    assert str(info.value).count(str(p.resolve())) == 1


# ---------------------------------------------------------------------------------------------
# The dataclasses validate themselves (dataclasses.replace of a loaded config, too)


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: DmpConfig(tau=0.0), "[dmp] tau must be a finite number > 0"),
        (lambda: GpConfig(optimize=frozenset({"noise"})), "[gp] optimize names unknown"),
        (lambda: LwrConfig(n_basis=1), "[lwr] n_basis must be a whole number >= 2"),
        (lambda: CooperationConfig(certainty_floor=2.0), "[cooperation] certainty_floor must"),
        (lambda: RecordConfig(hysteresis=1.0), "[record] hysteresis (1.0 N) must be below"),
        (lambda: ReplayConfig(rerun="web"), "[replay] rerun must be one of"),
        (lambda: IkConfig(on_unreachable="skip"), "[ik] on_unreachable must be"),
        (lambda: AgentConfig(name="a", tool=(0.0,)), "[[agent]] a: tool must be [x, y, z]"),
        (lambda: LinkConfig(between=("a", "a")), "[[link]] between must name two different"),
        (lambda: Config(agents=()), "the config has no [[agent]]"),
        (
            lambda: dataclasses.replace(config_from_text(TWO_AGENTS, BASE).replay, dt=-1.0),
            "[replay] dt must be a finite number > 0, got -1.0",
        ),
        (
            lambda: LinkConfig(between=("a", "b"), distance=1.0).kind("displacement"),
            "distance is for a distance link, this one is a displacement link",
        ),
    ],
)
def test_dataclasses_validate_themselves(make: Callable[[], object], message: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(message)):
        make()


# ---------------------------------------------------------------------------------------------
# No value of any key crashes: every input is a Config or a ConfigError

ODD_VALUES = (
    "0", "-1", "1.5", "inf", "nan", "true", '""', '"x"', "[]", "[1]", '["x"]', "[0, 0, 0]",
    '["a", "a"]', "{}", "{ a = 1 }", '{ t = "/t" }', "1979-05-27", "[[1]]", "9" * 20,
)  # fmt: skip
TABLES = {
    "dmp": DmpConfig, "gp": GpConfig, "lwr": LwrConfig, "cooperation": CooperationConfig,
    "record": RecordConfig, "replay": ReplayConfig, "ik": IkConfig,
}  # fmt: skip


def odd_inputs() -> list[str]:
    """Every key of every section set to each of ODD_VALUES (agents with and without robot)."""
    texts = []
    for value in ODD_VALUES:
        for name, cls in TABLES.items():
            texts += [section(name, f"{f.name} = {value}") for f in dataclasses.fields(cls)]
        for f in dataclasses.fields(AgentConfig):
            if f.name == "name":
                texts.append(f"[[agent]]\nname = {value}\n")
            else:
                texts += [
                    agent(f"{f.name} = {value}"),
                    agent(f'robot = "panda"\n{f.name} = {value}'),
                ]
        for f in dataclasses.fields(LinkConfig):
            between = "" if f.name == "between" else 'between = ["a", "b"]\n'
            for team in ("", 'formation = "distance"'):
                texts.append(link(f"{between}{f.name} = {value}", team))
    return texts


def test_no_value_of_any_key_crashes() -> None:
    crashed = []
    for text in odd_inputs():
        for read in (lambda t: config_from_text(t, BASE), replay_settings_from_text):
            try:
                read(text)
            except ConfigError:
                pass
            except Exception as exc:
                crashed.append((text, repr(exc)))
    assert not crashed, crashed[:5]


# ---------------------------------------------------------------------------------------------
# What is accepted


def test_defaults() -> None:
    """Only [[agent]] name is required; every other key has its documented default."""
    text = '[[agent]]\nname = "solo"\n'
    cfg = config_from_text(text, BASE)
    assert cfg.agents == (AgentConfig(name="solo"),)
    assert cfg.links == ()
    assert (cfg.dmp, cfg.gp, cfg.lwr) == (DmpConfig(), GpConfig(), LwrConfig())
    assert (cfg.cooperation, cfg.record) == (CooperationConfig(), RecordConfig())
    assert (cfg.replay, cfg.ik) == (ReplayConfig(), IkConfig())
    assert (cfg.path, cfg.text) == (None, text)
    # alpha, beta, gamma derived from the demonstrations (core.dmp.dmp.gains_for_duration); tau = 1
    assert (cfg.dmp.alpha, cfg.dmp.beta, cfg.dmp.gamma, cfg.dmp.tau) == (None, None, None, 1.0)
    assert cfg.dmp.derived == ("alpha", "beta", "gamma")
    p = cfg.dmp_params(4.0)  # 25 / 4, alpha / 4, 5 / 4
    assert (p.alpha, p.beta, p.gamma, p.tau) == (6.25, 1.5625, 1.25, 1.0)
    # kappa_max = 5 N
    assert cfg.kappa_max == 5.0 and cfg.cooperation.kappa_max is None
    assert cfg.gp.optimize == frozenset(HYPER_NAMES) and cfg.gp.lengthscale is None
    c = cfg.cooperation
    assert (c.formation, c.handover_rate, c.certainty_floor) == (
        None,  # "pose" between agents with orientation, else "displacement"
        None,  # derived at training: 200 alpha, capped for the control step
        CERTAINTY_FLOOR,
    )


def test_example_sets_every_key_to_its_default() -> None:
    """configs/example.toml says every active line is the default except [record] rate."""
    cfg = load_config(CONFIGS / "example.toml")
    assert cfg.path == (CONFIGS / "example.toml").resolve()
    assert (cfg.dmp, cfg.gp, cfg.lwr) == (DmpConfig(), GpConfig(), LwrConfig())
    assert (cfg.cooperation, cfg.replay, cfg.ik) == (
        CooperationConfig(),
        ReplayConfig(),
        IkConfig(),
    )
    assert cfg.record == RecordConfig(rate=10.0)
    assert cfg.agent_names == ("agent1", "agent2")
    assert cfg.kappa_max == 10.0  # 5 N, N = 2
    assert cfg.links == (LinkConfig(between=("agent1", "agent2")),)
    assert cfg.agents[0].recording == ((REPO / "data" / "sim2_agent1.csv").resolve(),)


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*.toml")), ids=lambda p: p.name)
def test_every_bundled_config_loads(path: Path) -> None:
    cfg = load_config(path)
    assert cfg.agents and cfg.text == path.read_text(encoding="utf-8")
    for a in cfg.agents:
        assert a.recording and all(r.exists() for r in a.recording), a.recording
    for lk in cfg.links:
        lk.kind(cfg.cooperation.formation)  # raises on a key of the other kind
    assert replay_settings_from_text(cfg.text, path).path == path  # the replay reader, too


def test_recording_paths_are_relative_to_the_config_file(tmp_path: Path) -> None:
    (tmp_path / "configs").mkdir()
    p = tmp_path / "configs" / "team.toml"
    absolute = tmp_path / "elsewhere" / "c.csv"
    p.write_text(
        '[[agent]]\nname = "a"\nrecording = "../data/a.csv"\n'
        f'[[agent]]\nname = "b"\nrecording = ["b1.csv", "sub/b2.csv", "{absolute.as_posix()}"]\n'
    )
    a, b = load_config(p).agents
    assert a.recording == (tmp_path / "data" / "a.csv",)
    assert b.recording == (
        tmp_path / "configs" / "b1.csv",
        tmp_path / "configs" / "sub" / "b2.csv",
        absolute,
    )
    # config_from_text resolves against the base_dir it is given
    text = '[[agent]]\nname = "a"\nrecording = "x.csv"\n'
    assert config_from_text(text, tmp_path).agents[0].recording == (tmp_path / "x.csv",)


@pytest.mark.parametrize(
    ("team", "link_body", "kind"),
    [
        ("", "", "displacement"),  # the default of [cooperation] formation
        ('formation = "distance"', "distance = 2.0", "distance"),
        # a link's own formation wins over [cooperation] formation, either way round
        ('formation = "distance"', 'formation = "displacement"', "displacement"),
        (
            'formation = "distance"',
            'formation = "displacement"\noffset = [1.0, 0.0]',
            "displacement",
        ),
        ('formation = "displacement"', 'formation = "distance"\ndistance = 2.0', "distance"),
        ("", 'formation = "distance"', "distance"),
    ],
)
def test_link_formation_wins_over_cooperation_formation(
    team: str, link_body: str, kind: str
) -> None:
    cfg = config_from_text(link('between = ["a", "b"]\n' + link_body, team), BASE)
    (lk,) = cfg.links
    assert lk.kind(cfg.cooperation.formation) == kind


@pytest.mark.parametrize(
    ("text", "check"),
    [
        # boundaries of the ranges are inside them
        (section("gp", "restarts = 0"), lambda c: c.gp.restarts == 0),
        (section("gp", "restarts = 50"), lambda c: c.gp.restarts == 50),
        (section("gp", "exact_max = 1\nmax_basis = 16"), lambda c: c.gp.max_basis == 16),
        (section("gp", "exact_max = 8000\nmax_basis = 8192"), lambda c: c.gp.exact_max == 8000),
        (section("lwr", "n_basis = 2"), lambda c: c.lwr.n_basis == 2),
        (section("record", "savgol_order = 2"), lambda c: c.record.savgol_order == 2),
        (section("record", "savgol_order = 7"), lambda c: c.record.savgol_order == 7),
        (section("ik", "max_iterations = 1"), lambda c: c.ik.max_iterations == 1),
        (section("ik", "max_iterations = 10000"), lambda c: c.ik.max_iterations == 10_000),
        (section("cooperation", "certainty_floor = 1"), lambda c: c.cooperation.certainty_floor),
        (
            section(
                "cooperation", "kappa_max = 0\neta = 0\nhandover_rate = 0\ncertainty_floor = 0"
            ),
            lambda c: c.kappa_max == 0.0 and c.cooperation.handover_rate == 0.0,
        ),
        (
            section("record", "force_threshold = 0\nhysteresis = 0"),
            lambda c: c.record.force_threshold == 0.0,
        ),
        ("".join(f'[[agent]]\nname = "a{i}"\n' for i in range(10)), lambda c: len(c.agents) == 10),
        # integers are numbers; a hyperparameter is one value or one per dimension
        (section("dmp", "tau = 2"), lambda c: type(c.dmp.tau) is float and c.dmp.tau == 2.0),
        (section("gp", "lengthscale = 1"), lambda c: c.gp.lengthscale == (1.0,)),
        (section("gp", "noise_std = [0.1, 0.2]"), lambda c: c.gp.noise_std == (0.1, 0.2)),
        (section("gp", "noise_std_bounds = [1e-6, 1]"), lambda c: c.gp.noise_std_bounds[1] == 1.0),
        (section("gp", "optimize = false"), lambda c: c.gp.optimize == frozenset()),
        (
            section("gp", 'optimize = ["lengthscale"]'),
            lambda c: c.gp.optimize == frozenset({"lengthscale"}),
        ),
        # an agent: zeros are the defaults, so they need no robot; robot keys with a robot
        (agent("base = [0, 0, 0, 0, 0, 0]\ntool = [0, 0, 0]"), lambda c: c.agents[0].robot is None),
        (
            agent(
                'robot = "panda"\nbase = [1, 0, 0, 0, 0, 3.14]\nq_init = [0.0]\ntool = [0, 0, 1]'
            ),
            lambda c: c.agents[0].base == (1.0, 0.0, 0.0, 0.0, 0.0, 3.14),
        ),
        (
            agent('format = "hdf5"\ndatasets = { x = "/x", t = "/t" }'),
            lambda c: c.agents[0].datasets == (("t", "/t"), ("x", "/x")),
        ),
        (
            agent('format = "rosbag"\njoints = ["a1", "a2"]'),
            lambda c: c.agents[0].joints == ("a1", "a2"),
        ),
    ],
)
def test_accepted(text: str, check: Callable[[Config], bool]) -> None:
    assert check(config_from_text(text, BASE))
