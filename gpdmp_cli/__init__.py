"""gpdmp: Gaussian-Process Dynamic Movement Primitives with knowledge-based cooperation.

Notation (Fanger, Umlauft, Hirche, IROS 2016 [Fanger2016]; equation numbers are the paper's):

======================  ==========================================================
x, z, g  (n,)           position, scaled velocity z = tau * xdot, goal of one agent
s, s~ = ln s            phase of the canonical system (2) and log-phase (11)
f(s~)  (n,)             forcing term: GP posterior mean (9), one GP per dimension
V(s~)                   GP posterior variance (10)
alpha, beta, gamma, tau DMP gains (1)-(2); Table I: 0.1, 0.025, 0.05, 1
kappa_i, eta_i          coupling gain (5) and phase-slowing gain (6)
c_i                     formation coupling term (7)
sigma_hat_i in [0, 1]   normalised predictive std of agent i (eq. (16) numerator)
======================  ==========================================================

Layers (docs/architecture.md): cli -> pipeline -> {io, viz} -> robot -> core; config is read
by pipeline and cli and builds the core's settings.
"""

from gpdmp_cli._version import __version__

__all__ = ["Team", "__version__"]


def __getattr__(name: str) -> object:
    """``gpdmp_cli.Team`` (the online team, ``pipeline.online``), imported on first use so
    that ``import gpdmp_cli`` stays light."""
    if name == "Team":
        from gpdmp_cli.pipeline.online import Team

        return Team
    raise AttributeError(f"module 'gpdmp_cli' has no attribute {name!r}")
