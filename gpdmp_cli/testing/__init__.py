"""Simulated kinesthetic teaching: the one simulator of robot logs in gpdmp.

A human guides an arm by its tool; the arm's sensors record the movement and the push. The
test fixtures (:mod:`~gpdmp_cli.testing.sim_logs`), the bundled raw recordings of Exps 1-2
(``data/generate_robot.py``) and the pose scenes of issue 20 (Exp 3, ``data/generate_exp3.py``;
the held-out tasks, ``benchmarks/pose_task_data.py``) are scenarios composed of the same
pieces:

===========  ==========================================================================
module       what it simulates or writes
===========  ==========================================================================
motion       joint trajectories: a minimum-jerk joint sweep, IK along a tool path or poses
guiding      the hand's force at the tool: raised-cosine envelope, push along the motion
sensors      joint torques tau_ext = J_p^T F + b + n; noisy, quantised sensor readings
timing       stamp jitter, header stamps and log times [ns], dropped/repeated/swapped samples
files        CSV text, deterministic gzip, writing by replacement
bags         JointState and WrenchStamped streams as ROS 1 and ROS 2 (sqlite3, MCAP) bags
sim_logs     the test fixtures' scenario: one log in every format gpdmp reads
rotations    axis-angle rotation matrices (Rodrigues) and the angle between two rotations
pose_scenes  two arms carrying a tray that turns and tilts: Exp 3, the held-out tray task
free_tool    a hand-held tool without an arm: positions, quaternions and the push (held out)
===========  ==========================================================================

=================  ===========================================================================
symbol             meaning [unit]
=================  ===========================================================================
t (T,)             sample times [s]; stamp (T,) recorded stamps [s]; ns (T,) stamps [ns]
q (T, nq)          joint angles [rad]
p, v (T, 3)        tool-point position [m] and velocity [m/s], world frame
F (T, 3)           the human's force at the tool point [N], world frame
J_p (T, 3, nq)     position rows of the tool-frame Jacobian, LOCAL_WORLD_ALIGNED [m/rad]
tau_ext (T, nq)    external joint torques [N m]
rng                np.random.Generator: every random draw comes from it, in a documented order
=================  ===========================================================================

Layering: ``gpdmp_cli.testing`` imports ``gpdmp_cli.robot``, ``gpdmp_cli.core`` and
``gpdmp_cli.errors`` only (and numpy; h5py and rosbags inside the writers that need them),
never io, viz, pipeline, cli or config: it writes the files those layers read.
"""

from gpdmp_cli.testing.bags import JOINT_STATE, WRENCH_STAMPED, Stream, write_bag
from gpdmp_cli.testing.files import csv_text, gzip_bytes, joint_csv_columns, write_text
from gpdmp_cli.testing.guiding import PushModel, SineSignals, envelope, push_force
from gpdmp_cli.testing.motion import follow_tool_path, joint_sweep
from gpdmp_cli.testing.sensors import external_torques, read_sensor
from gpdmp_cli.testing.sim_logs import SimulatedLog, simulate_guiding
from gpdmp_cli.testing.timing import Defects, jittered, log_times_ns, stamps_ns

__all__ = [
    "JOINT_STATE",
    "WRENCH_STAMPED",
    "Defects",
    "PushModel",
    "SimulatedLog",
    "SineSignals",
    "Stream",
    "csv_text",
    "envelope",
    "external_torques",
    "follow_tool_path",
    "gzip_bytes",
    "jittered",
    "joint_csv_columns",
    "joint_sweep",
    "log_times_ns",
    "push_force",
    "read_sensor",
    "simulate_guiding",
    "stamps_ns",
    "write_bag",
    "write_text",
]
