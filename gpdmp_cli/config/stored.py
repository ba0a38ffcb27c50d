"""The settings a model file stores, checked by the config's own rules: a model's agent names,
[ik], [replay] and [cooperation] values pass exactly the validation that a config file's do
(``config.team.check_agent_names``, ``sections.IkConfig``, ``ReplayConfig``,
``CooperationConfig``), so an edited model cannot carry what no config could (a name with
``/../`` that becomes an export file name, ``max_iterations = 1e12``)."""

from __future__ import annotations

from gpdmp_cli.config.sections import CooperationConfig, IkConfig, ReplayConfig
from gpdmp_cli.config.team import check_agent_names
from gpdmp_cli.core.team.model import TeamModel


def check_stored_settings(team: TeamModel) -> None:
    """ConfigError (the config's message) for a setting of ``team`` that a config may not
    hold."""
    check_agent_names(list(team.names))
    ik = team.ik
    IkConfig(orientation=ik.orientation, tolerance=ik.tolerance,
             max_iterations=ik.max_iterations, on_unreachable=ik.on_unreachable,
             min_distance=ik.min_distance, avoid=ik.avoid)  # fmt: skip
    ReplayConfig(dt=team.dt, duration=team.duration, rerun=team.rerun,
                 display_rate=team.display_rate, signal_rate=team.signal_rate)  # fmt: skip
    c = team.cooperation
    for kind in c.kinds:
        CooperationConfig(formation=kind)
    CooperationConfig(scheme=c.scheme, kappa_max=c.kappa_max, normalize=c.normalize, eta=c.eta,
                      eta_scheme=c.eta_scheme, eta_max=c.eta_max,
                      handover_rate=c.handover_rate,
                      certainty_floor=c.certainty_floor)  # fmt: skip
